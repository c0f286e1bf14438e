"""The markdown tables ``ppg-benchmark`` writes to ``results.md``: areas per setting and method, paired
differences and calibration, from a run's trials (``benchmark_tables`` builds the README's from them)."""

from __future__ import annotations

import numpy as np

from ppg_lerobot.evaluation import mean_ci

from .benchmark_stats import (
    FRUITLESS_CM2,
    PLANT_LOADS,
    REFLEXES,
    calibration,
    curves,
    difference_cell,
    fruitless_pushes,
    paired_differences,
    plant_loads,
)


def calibration_table(rows: list[dict]) -> list[str]:
    lines = [
        "### Calibration: the planned push's predicted new area against the area it revealed (cm^2 per push)",
        "",
        "| experiment | setting | method | pushes | predicted | revealed | revealed / predicted | correlation |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        ratio = "-" if r["revealed_over_predicted"] is None else f"{r['revealed_over_predicted']:.2f}"
        corr = "-" if r["correlation"] is None else f"{r['correlation']:.2f}"
        lines.append(
            f"| {r['experiment']} | {r['setting']} | {r['method']} | {r['pushes']} | {r['predicted_cm2_per_push']:.1f} "
            f"| {r['revealed_cm2_per_push']:.1f} | {ratio} | {corr} |"
        )
    return [*lines, ""]


def differences_table(rows: list[dict]) -> list[str]:
    lines = [
        "### Paired differences: final area of one method minus another's on the same seeds (cm^2), mean [95% CI]",
        "",
        "| experiment | setting | method | minus | trials | difference |",
        "|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['experiment']} | {r['setting']} | {r['method']} | {r['minus']} | {r['trials']} | {difference_cell(r)} |"
        )
    return [*lines, ""]


def fruitless_table(rows: list[dict]) -> list[str]:
    lines = [
        f"### Fruitless pushes: pushes of a trial that revealed under {FRUITLESS_CM2:g} cm^2, mean per trial [95% CI]",
        "",
        "| experiment | setting | method | trials | pushes a trial | fruitless |",
        "|---|---|---|---|---|---|",
    ]
    for r in sorted(rows, key=lambda r: (r["experiment"], r["setting"], r["fruitless_per_trial"])):
        low, high = r["ci95"]
        lines.append(
            f"| {r['experiment']} | {r['setting']} | {r['method']} | {r['trials']} | {r['pushes_per_trial']} "
            f"| {r['fruitless_per_trial']:.1f} [{low:.1f}, {high:.1f}] |"
        )
    return [*lines, ""]


def plant_load_table(rows: list[dict]) -> list[str]:
    heads = " | ".join(label for _, label in (*PLANT_LOADS, REFLEXES))
    lines = [
        "### What a push does to the plant: mean / 95th percentile over pushes",
        "",
        f"| experiment | setting | method | pushes | {heads} |",
        "|---|---|---|---|" + "---|" * (len(PLANT_LOADS) + 1),
    ]
    for r in sorted(rows, key=lambda r: (r["experiment"], r["setting"], r["peak_force_n"]["p95"])):
        cells = " | ".join(f"{r[name]['mean']:.1f} / {r[name]['p95']:.1f}" for name, _ in PLANT_LOADS)
        cells += f" | {r.get('reflexes', 0)}"
        lines.append(f"| {r['experiment']} | {r['setting']} | {r['method']} | {r['pushes']} | {cells} |")
    return [*lines, ""]


def results_table(trials: dict[str, list[dict]], compared_with: dict[str, tuple[str, ...]]) -> str:
    """Every experiment's areas, then SRPNet's paired differences with the methods of ``compared_with``, the
    calibration of each planner, the fruitless pushes of each method and what its pushes did to the plant."""
    lines = []
    for experiment, title in (
        ("single_step", "Single push: area revealed by the first push (cm^2), mean [95% CI]"),
        ("exploration", "Exploration: cumulative area revealed (cm^2) after the last push, mean [95% CI]"),
        ("targeted", "Targeted revealing: area revealed inside the target (cm^2) after the last push, mean [95% CI]"),
    ):
        if not trials[experiment]:
            continue
        lines += [
            f"### {title}",
            "",
            "| setting | method | trials | area | planning s/push (median) |",
            "|---|---|---|---|---|",
        ]
        for setting, methods in curves(trials[experiment]).items():
            for method, values in sorted(methods.items(), key=lambda kv: -kv[1][:, -1].mean()):
                planning = [
                    s
                    for t in trials[experiment]
                    if t["setting"] == setting and t["method"] == method
                    for s in t["planning_s"]
                ]
                ci = mean_ci(values[:, -1])
                lines.append(
                    f"| {setting} | {method} | {ci.n} | {ci.mean:.1f} [{ci.low:.1f}, {ci.high:.1f}] | {np.median(planning):.2f} |"
                )
        lines.append("")
    differences = paired_differences(trials, compared_with)
    if differences:
        lines += differences_table(differences)
    rows = calibration(trials)
    if rows:
        lines += calibration_table(rows)
    fruitless = fruitless_pushes(trials)
    if fruitless:
        lines += fruitless_table(fruitless)
    loads = plant_loads(trials)
    if loads:
        lines += plant_load_table(loads)
    return "\n".join(lines)
