"""Two ``ppg-benchmark`` runs of the same methods on the same seeds under different settings (a planner
option, checkpoints): per experiment, setting and method, the candidate run's final area minus the
baseline run's, paired by seed. How a setting is chosen on validation seeds before a test run."""

from __future__ import annotations

import json
from pathlib import Path
from statistics import fmean

from ppg_lerobot.evaluation import mean_ci

from .benchmark import difference_cell, read_trials_log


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


def final_by_seed(summary: dict) -> dict[tuple[str, str, str], dict[int, float]]:
    """(experiment, setting, method key) -> {seed: final revealed cm^2}."""
    finals: dict[tuple[str, str, str], dict[int, float]] = {}
    for experiment, records in summary["trials"].items():
        for t in records:
            finals.setdefault((experiment, t["setting"], t["key"]), {})[t["seed"]] = t["revealed_cm2"][-1]
    return finals


def paired_across_runs(candidate: dict, baseline: dict, methods: tuple[str, str] | None = None) -> list[dict]:
    """One row per (experiment, setting, method) that both runs hold on common seeds; with ``methods``
    (candidate's method key, baseline's), that method of the candidate run against that of the baseline."""
    ours, theirs = final_by_seed(candidate), final_by_seed(baseline)
    if methods is not None:
        ours = {(e, s, methods[0]): v for (e, s, m), v in ours.items() if m == methods[0]}
        theirs = {(e, s, methods[0]): v for (e, s, m), v in theirs.items() if m == methods[1]}
    rows = []
    for key in ours.keys() & theirs.keys():
        seeds = sorted(ours[key].keys() & theirs[key].keys())
        if not seeds:
            continue
        a, b = [ours[key][s] for s in seeds], [theirs[key][s] for s in seeds]
        difference = mean_ci([x - y for x, y in zip(a, b, strict=True)])
        rows.append(
            {
                "experiment": key[0],
                "setting": key[1],
                "method": key[2] if methods is None else f"{methods[0]} - {methods[1]}",
                "trials": len(seeds),
                "candidate_cm2": fmean(a),
                "baseline_cm2": fmean(b),
                "mean_cm2": difference.mean,
                "ci95_cm2": [difference.low, difference.high],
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
