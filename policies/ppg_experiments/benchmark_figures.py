"""A benchmark run's pictures from its trials alone (so a committed results.json draws them again): the
revealed area after each push per setting and method, the paper's Figs. 5 and 6, and the calibration of
each planner, its predicted against the revealed new area per push."""

from __future__ import annotations

from pathlib import Path

from ppg_lerobot.visualize import plot_calibration, plot_revealed_curves

from .benchmark_stats import calibration_points, curves


def write_figures(out: Path, trials: dict[str, list[dict]]) -> list[Path]:
    """exploration.png, targeted.png and calibration.png in ``out``, each where the run has its trials."""
    written = []
    for experiment, title in (("exploration", "Exploration"), ("targeted", "Targeted revealing")):
        if trials.get(experiment):
            written.append(plot_revealed_curves(out / f"{experiment}.png", curves(trials[experiment]), title))
    points = calibration_points(trials.get("exploration", []))
    if points:
        written.append(plot_calibration(out / "calibration.png", points))
    return written
