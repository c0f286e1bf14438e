"""Two ``ppg-benchmark`` runs of the same methods on the same seeds under different settings (a planner
option, checkpoints): per experiment, setting and method, the candidate run's final area minus the
baseline run's, paired by seed. How a setting is chosen on validation seeds before a test run."""

from __future__ import annotations

import json
from pathlib import Path

from .benchmark_log import read_trials_log
from .benchmark_stats import difference_cell, final_by_seed, paired_difference


def load_run(path: Path) -> dict:
    """A run's trials from its results.json, or from its trials.jsonl (a run still going, or stopped)."""
    if path.suffix == ".jsonl":
        trials: dict[str, list[dict]] = {}
        for record in read_trials_log(path):
            trials.setdefault(record.pop("experiment"), []).append(record)
        return {"trials": trials}
    summary = json.loads(path.read_text())
    if "trials" not in summary:
        raise ValueError(f"{path} is no ppg-benchmark results.json: it has no trials")
    return summary


def paired_across_runs(candidate: dict, baseline: dict, methods: tuple[str, str] | None = None) -> list[dict]:
    """One row per (experiment, setting, method) that both runs hold on common seeds; with ``methods``
    (candidate's method key, baseline's), that method of the candidate run against that of the baseline."""
    ours, theirs = final_by_seed(candidate), final_by_seed(baseline)
    if methods is not None:
        ours = {(e, s, methods[0]): v for (e, s, m), v in ours.items() if m == methods[0]}
        theirs = {(e, s, methods[0]): v for (e, s, m), v in theirs.items() if m == methods[1]}
    rows = []
    for key in ours.keys() & theirs.keys():
        row = paired_difference(ours[key], theirs[key])
        if row is None:
            continue
        rows.append(
            {
                "experiment": key[0],
                "setting": key[1],
                "method": key[2] if methods is None else f"{methods[0]} - {methods[1]}",
                "trials": row["trials"],
                "candidate_cm2": row["ours_cm2"],
                "baseline_cm2": row["theirs_cm2"],
                "mean_cm2": row["mean_cm2"],
                "ci95_cm2": row["ci95_cm2"],
            }
        )
    return sorted(rows, key=lambda r: (r["experiment"], r["setting"], r["method"]))


def comparison_table(rows: list[dict], candidate: str, baseline: str) -> list[str]:
    if not rows:
        raise ValueError("The two runs share no trials (experiment, setting, method and seed): nothing to pair")
    lines = [
        f"| experiment | setting | method | trials | {candidate} | {baseline} | difference [95% CI] |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['experiment']} | {r['setting']} | {r['method']} | {r['trials']} | {r['candidate_cm2']:.1f} | "
            f"{r['baseline_cm2']:.1f} | {difference_cell(r, '+')} |"
        )
    return lines
