"""Statistics of ``ppg-benchmark`` trials, in one place for the benchmark, its README tables and run
comparisons: final areas by seed, paired differences with 95% bootstrap CIs, revealed-area curves, and the
calibration of each planner (predicted against revealed new area per push), fruitless pushes, and what the
pushes did to the plant."""

from __future__ import annotations

from statistics import fmean

import numpy as np

from ppg_lerobot.evaluation import mean_ci


def final_areas(records: list[dict]) -> dict[tuple[str, str], list[float]]:
    """(setting, method key) -> the final revealed area of each trial."""
    areas: dict[tuple[str, str], list[float]] = {}
    for t in records:
        areas.setdefault((t["setting"], t["key"]), []).append(t["revealed_cm2"][-1])
    return areas


def final_by_seed(summary: dict) -> dict[tuple[str, str, str], dict[int, float]]:
    """(experiment, setting, method key) -> {seed: final revealed cm^2}."""
    finals: dict[tuple[str, str, str], dict[int, float]] = {}
    for experiment, records in summary["trials"].items():
        for t in records:
            finals.setdefault((experiment, t["setting"], t["key"]), {})[t["seed"]] = t["revealed_cm2"][-1]
    return finals


def paired_difference(ours: dict[int, float], theirs: dict[int, float]) -> dict | None:
    """Mean [95% bootstrap CI] of ours minus theirs over their common seeds, with both means and the
    number of trials; None where they share no seed."""
    seeds = sorted(ours.keys() & theirs.keys())
    if not seeds:
        return None
    a, b = [ours[s] for s in seeds], [theirs[s] for s in seeds]
    ci = mean_ci([x - y for x, y in zip(a, b, strict=True)])
    return {
        "trials": ci.n,
        "ours_cm2": fmean(a),
        "theirs_cm2": fmean(b),
        "mean_cm2": ci.mean,
        "ci95_cm2": [ci.low, ci.high],
    }


def paired_differences(trials: dict[str, list[dict]], compared_with: dict[str, tuple[str, ...]]) -> list[dict]:
    """Per experiment and setting, each method's final area minus each of ``compared_with[method]``'s on
    the same seeds, mean with a 95% bootstrap CI."""
    finals = final_by_seed({"trials": trials})
    rows = []
    for experiment, records in trials.items():
        labels = {t["key"]: t["method"] for t in records}
        for setting in dict.fromkeys(t["setting"] for t in records):
            for method, others in compared_with.items():
                for other in others:
                    ours, theirs = finals.get((experiment, setting, method)), finals.get((experiment, setting, other))
                    row = None if ours is None or theirs is None else paired_difference(ours, theirs)
                    if row is None:
                        continue
                    rows.append(
                        {
                            "experiment": experiment,
                            "setting": setting,
                            "method": labels[method],
                            "minus": labels[other],
                            "trials": row["trials"],
                            "mean_cm2": row["mean_cm2"],
                            "ci95_cm2": row["ci95_cm2"],
                        }
                    )
    return rows


def difference_cell(row: dict, sign: str = "") -> str:
    """A paired difference as ``mean [low, high]``, marked where its CI excludes 0 (``sign="+"`` signs them)."""
    low, high = row["ci95_cm2"]
    mark = " (above 0)" if low > 0 else " (below 0)" if high < 0 else ""
    return f"{row['mean_cm2']:{sign}.1f} [{low:{sign}.1f}, {high:{sign}.1f}]{mark}"


def curves(records: list[dict]) -> dict[str, dict[str, np.ndarray]]:
    """{setting: {method label: (trials, steps + 1) revealed cm^2}}."""
    grouped: dict[str, dict[str, list]] = {}
    for t in records:
        grouped.setdefault(t["setting"], {}).setdefault(t["method"], []).append(t["revealed_cm2"])
    return {s: {m: np.array(v) for m, v in methods.items()} for s, methods in grouped.items()}


def calibration_points(records: list[dict]) -> dict[str, dict[str, tuple[np.ndarray, np.ndarray]]]:
    """{setting: {method: (predicted, revealed)}}: each planned push's predicted new area and the area it
    revealed (cm^2), for the methods that plan."""
    points: dict[str, dict[str, tuple[list, list]]] = {}
    for t in records:
        for predicted, revealed in zip(t.get("predicted_cm2", []), np.diff(t["revealed_cm2"]), strict=False):
            if predicted is not None:
                pair = points.setdefault(t["setting"], {}).setdefault(t["method"], ([], []))
                pair[0].append(predicted)
                pair[1].append(float(revealed))
    return {s: {m: (np.array(p), np.array(r)) for m, (p, r) in ms.items()} for s, ms in points.items()}


def calibration(trials: dict[str, list[dict]]) -> list[dict]:
    """Per experiment, setting and planning method: the mean predicted and revealed new area per push,
    their ratio and correlation (evidence for why a planner wins or loses)."""
    rows = []
    for experiment, records in trials.items():
        for setting, methods in calibration_points(records).items():
            for method, (predicted, revealed) in methods.items():
                spread = len(predicted) > 1 and predicted.std() > 0 and revealed.std() > 0
                rows.append(
                    {
                        "experiment": experiment,
                        "setting": setting,
                        "method": method,
                        "pushes": len(predicted),
                        "predicted_cm2_per_push": float(predicted.mean()),
                        "revealed_cm2_per_push": float(revealed.mean()),
                        "revealed_over_predicted": float(revealed.mean() / predicted.mean())
                        if predicted.mean()
                        else None,
                        "correlation": float(np.corrcoef(predicted, revealed)[0, 1]) if spread else None,
                    }
                )
    return rows


FRUITLESS_CM2 = 10.0  # a push revealing less than this achieved next to nothing (issue 29's measure)


def fruitless_pushes(trials: dict[str, list[dict]], below_cm2: float = FRUITLESS_CM2) -> list[dict]:
    """Per multi-push experiment, setting and method: the pushes of a trial that revealed under
    ``below_cm2``, mean per trial with a 95% bootstrap CI (over trials)."""
    rows = []
    for experiment, records in trials.items():
        counts: dict[tuple[str, str], list[int]] = {}
        for t in records:
            gains = np.diff(t["revealed_cm2"])
            if len(gains) > 1:
                counts.setdefault((t["setting"], t["method"]), []).append(int((gains < below_cm2).sum()))
        for (setting, method), per_trial in counts.items():
            ci = mean_ci(per_trial)
            rows.append(
                {
                    "experiment": experiment,
                    "setting": setting,
                    "method": method,
                    "trials": ci.n,
                    "pushes_per_trial": len(np.diff(records[0]["revealed_cm2"])),
                    "fruitless_per_trial": ci.mean,
                    "ci95": [ci.low, ci.high],
                }
            )
    return rows


PLANT_LOADS = (
    ("peak_force_n", "peak contact force (N)"),
    ("work_mj", "work on the plant (mJ)"),
    ("peak_bend_deg", "largest bend (deg)"),
)
REFLEXES = ("reflexes", "stopped at the arm's contact limit")


def plant_loads(trials: dict[str, list[dict]]) -> list[dict]:
    """Per experiment, setting and method: the mean and 95th percentile over pushes of each plant load
    (``PLANT_LOADS``). Trials recorded before the loads were measured are left out."""
    rows = []
    for experiment, records in trials.items():
        pushes: dict[tuple[str, str], dict[str, list[float]]] = {}
        for t in records:
            if not t.get("peak_force_n"):
                continue
            found = pushes.setdefault((t["setting"], t["method"]), {name: [] for name, _ in (*PLANT_LOADS, REFLEXES)})
            for name, _ in PLANT_LOADS:
                found[name] += t[name]
            found["reflexes"] += t.get("reflexes", [])  # trials before the contact limit had none
        for (setting, method), values in pushes.items():
            row = {"experiment": experiment, "setting": setting, "method": method, "pushes": len(values["work_mj"])}
            for name, _ in PLANT_LOADS:
                row[name] = {"mean": fmean(values[name]), "p95": float(np.percentile(values[name], 95))}
            row["reflexes"] = sum(values["reflexes"])
            rows.append(row)
    return rows


def force_tradeoff(reference: list[dict], gentle: dict[float, list[dict]]) -> list[dict]:
    """Per force budget: the gentle planner's final area against the reference's on the same seeds (mean
    of each, the paired difference with its 95% CI, the area kept), and both peak contact forces' mean and
    95th percentile over pushes (the p95 lowered by). ``reference`` and each ``gentle[budget]``: one
    setting's exploration trials."""
    ours_by_seed = {t["seed"]: t["revealed_cm2"][-1] for t in reference}
    forces = [f for t in reference for f in t["peak_force_n"]]
    p95 = float(np.percentile(forces, 95))
    rows = []
    for budget, trials in sorted(gentle.items()):
        paired = paired_difference({t["seed"]: t["revealed_cm2"][-1] for t in trials}, ours_by_seed)
        if paired is None:
            raise ValueError(f"The trials under the {budget} N budget share no seed with the reference's")
        theirs = [f for t in trials for f in t["peak_force_n"]]
        gentle_p95 = float(np.percentile(theirs, 95))
        rows.append(
            {
                "budget_n": budget,
                **paired,
                "area_kept": paired["ours_cm2"] / paired["theirs_cm2"],
                "peak_force_n": {"mean": fmean(theirs), "p95": gentle_p95},
                "reference_peak_force_n": {"mean": fmean(forces), "p95": p95},
                "p95_lowered_by": 1.0 - gentle_p95 / p95,
            }
        )
    return rows
