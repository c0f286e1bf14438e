"""``ppg-srpnet-screen``: screen a planner idea offline, on a labelled dataset's val split, before a
benchmark spends half an hour on it.

    ppg-srpnet-screen --checkpoints='[outputs/a/full, outputs/b/full]' \\
        --dataset.root=$HF_LEROBOT_HOME/ppg_lerobot/dracaena_paper_dracaena --figure=screen.png

For every push of the split, each model predicts the new area as the planner scores a push (the pixels at
or over the checkpoint's reveal threshold, or with ``--scoring=expected`` their summed probabilities,
times its ``predicted_area_scale``), over the push's crop where the label is valid; the label gives the
area the push revealed there. Per model:

- calibration: revealed over predicted, summed over the split and per quintile of the prediction;
- Spearman's rank correlation of predicted and revealed;
- the mean revealed area of the pushes the model ranks in its top ``top_fraction``, against the split's
  mean and the top a perfect ranking would take: the argmax draws from the top of the ranking, so an
  idea that over-predicts there loses here first.

With several checkpoints (training seeds, or bootstrap resamples) their ensemble is screened too: the
members' mean, and the pessimistic lower bound ``mean - pessimism * sd`` of their predictions, which
an argmax cannot win by one member's over-prediction.

The val pushes are random pushes in different scenes, so the top here is across scenes, not among one
scene's candidates: a screen, not the benchmark.
"""

import json
import logging
from dataclasses import dataclass, field
from pathlib import Path

import draccus
import numpy as np
import torch

from ppg_lerobot.cli import user_errors_exit_cleanly
from ppg_lerobot.scorers import check_scoring
from ppg_lerobot.training import predict_split

from .average_precision import load_policy
from .experiment import DatasetArgs, LabelledDataset

logger = logging.getLogger(__name__)

QUANTILE_BINS = 5
ENSEMBLE_MEAN, ENSEMBLE_LOWER = "ensemble mean", "ensemble lower bound"


@dataclass
class ScreenConfig:
    checkpoints: list[str] = field(default_factory=list)  # pretrained_model directories of one plant
    dataset: DatasetArgs = field(default_factory=DatasetArgs)
    split: str = "val"  # val for choices; test only once a choice is made
    scoring: str | None = None  # count | expected; default: each checkpoint's own
    ensemble: bool = True  # also screen the checkpoints' ensemble (give members of one variant)
    pessimism: float = 1.0  # the ensemble's lower bound: members' mean minus this many standard deviations
    top_fraction: float = 0.1  # the share of pushes a model ranks highest, whose revealed area is reported
    output: str | None = None  # the figures as JSON
    figure: str | None = None  # calibration per quintile of the prediction, one line per model (PNG)

    def __post_init__(self):
        if self.scoring is not None:
            check_scoring(self.scoring)
        if not 0 < self.top_fraction <= 1:
            raise ValueError(f"--top_fraction must lie in (0, 1], got {self.top_fraction}")
        if self.pessimism < 0:
            raise ValueError(f"--pessimism must be 0 or more (0: the ensemble's mean), got {self.pessimism}")


def ranks(values: np.ndarray) -> np.ndarray:
    """Ranks from 0, ties sharing their mean rank (as Spearman's correlation needs)."""
    order = np.argsort(values, kind="stable")
    ranked = np.empty(len(values))
    ranked[order] = np.arange(len(values), dtype=float)
    _, inverse, counts = np.unique(values, return_inverse=True, return_counts=True)
    sums = np.bincount(inverse, weights=ranked)
    return sums[inverse] / counts[inverse]


def spearman(a: np.ndarray, b: np.ndarray) -> float:
    ra, rb = ranks(np.asarray(a, dtype=float)), ranks(np.asarray(b, dtype=float))
    if ra.std() == 0 or rb.std() == 0:
        return float("nan")  # a constant ranks nothing
    return float(np.corrcoef(ra, rb)[0, 1])


def screen_scores(predicted: np.ndarray, revealed: np.ndarray, top_fraction: float) -> dict:
    """How well ``predicted`` (cm^2 per push) ranks and calibrates ``revealed`` (cm^2 per push)."""
    predicted, revealed = np.asarray(predicted, dtype=float), np.asarray(revealed, dtype=float)
    top = max(1, round(top_fraction * len(predicted)))
    ranked = np.argsort(-predicted, kind="stable")
    bins = np.array_split(np.argsort(predicted, kind="stable"), QUANTILE_BINS)
    return {
        "pushes": len(predicted),
        "predicted_cm2": float(predicted.mean()),
        "revealed_cm2": float(revealed.mean()),
        "calibration": float(revealed.sum() / predicted.sum()) if predicted.sum() > 0 else float("nan"),
        "spearman": spearman(predicted, revealed),
        "top_pushes": top,
        "top_predicted_cm2": float(predicted[ranked[:top]].mean()),
        "top_revealed_cm2": float(revealed[ranked[:top]].mean()),
        "best_possible_top_revealed_cm2": float(np.sort(revealed)[::-1][:top].mean()),
        "quintiles": [
            {"predicted_cm2": float(predicted[b].mean()), "revealed_cm2": float(revealed[b].mean()), "pushes": len(b)}
            for b in bins
            if len(b)
        ],
    }


def predicted_areas(policy, probabilities: np.ndarray, valid: np.ndarray, scoring: str) -> np.ndarray:
    """Each push's predicted new area (cm^2) over its crop's valid pixels, as the planner scores it."""
    config = policy.config
    counted = probabilities >= config.reveal_threshold if scoring == "count" else probabilities
    pixels = (counted * valid).reshape(len(valid), -1).sum(axis=1)
    return pixels * config.setup.workspace_map.pixel_area_cm2 * config.predicted_area_scale


def ensemble_areas(members: list[np.ndarray], pessimism: float) -> dict[str, np.ndarray]:
    stacked = np.stack(members)
    mean = stacked.mean(axis=0)
    return {ENSEMBLE_MEAN: mean, ENSEMBLE_LOWER: np.maximum(mean - pessimism * stacked.std(axis=0, ddof=1), 0.0)}


def check_members(policies: dict[str, object]) -> None:
    """One plant and one crop (size and height blur): the split's crops are cut once, for all."""
    shapes = {
        name: (p.config.plant, p.config.crop_size, p.config.model_inputs.height_scaling.median_blur)
        for name, p in policies.items()
    }
    if len(set(shapes.values())) > 1:
        raise ValueError(
            f"Screen checkpoints of one plant and one crop (plant, crop size, median blur) together; got {shapes}. "
            "Screen the others in a run of their own"
        )


def screen(cfg: ScreenConfig) -> dict:
    from lerobot_policy_srpnet.labelled_crops import expand, load_crops

    if not cfg.checkpoints:
        raise ValueError("Give the SRPNet checkpoints to screen with --checkpoints='[DIR, ...]'")
    data = LabelledDataset.open(cfg.dataset)
    if cfg.split not in data.episodes:
        raise ValueError(f"{data.root} has no {cfg.split!r} split; it has {sorted(data.episodes)}")
    policies = {path: load_policy(Path(path)) for path in cfg.checkpoints}
    check_members(policies)
    first = next(iter(policies.values()))
    data.policy_config(plant=first.config.plant)  # the checkpoints' plant must match the dataset's maps
    crops = load_crops(data.repo_id, data.root, first.config, data.episodes[cfg.split], desc=f"decoding {cfg.split}")
    valid = crops.valid.numpy()
    pixel_area = first.config.setup.workspace_map.pixel_area_cm2
    revealed = (crops.revealed.numpy() & valid).reshape(len(valid), -1).sum(axis=1) * pixel_area
    areas = {}
    for path, policy in policies.items():
        with torch.inference_mode():
            probabilities = predict_split(policy.predict_revealed, crops, expand)
        areas[path] = predicted_areas(policy, probabilities, valid, cfg.scoring or policy.config.scoring)
        logger.info("%s: %d pushes predicted", path, len(areas[path]))
    if cfg.ensemble and len(policies) > 1:
        areas.update(ensemble_areas(list(areas.values()), cfg.pessimism))
    result = {
        "dataset": str(data.root),
        "split": cfg.split,
        "rule": data.rule,
        "scoring": cfg.scoring,
        "pessimism": cfg.pessimism,
        "models": {name: screen_scores(a, revealed, cfg.top_fraction) for name, a in areas.items()},
    }
    if cfg.output:
        Path(cfg.output).parent.mkdir(parents=True, exist_ok=True)
        Path(cfg.output).write_text(json.dumps(result, indent=2) + "\n")
    if cfg.figure:
        calibration_figure(result, Path(cfg.figure))
    return result


def calibration_figure(result: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")  # no display needed; only this command's process
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5.5, 4.5))
    top = 0.0
    for name, scores in result["models"].items():
        xs = [q["predicted_cm2"] for q in scores["quintiles"]]
        ys = [q["revealed_cm2"] for q in scores["quintiles"]]
        ax.plot(xs, ys, marker="o", label=f"{'/'.join(Path(name).parts[-2:])} (rho {scores['spearman']:.2f})")
        top = max(top, *xs, *ys)
    ax.plot([0, top], [0, top], color="grey", linestyle=":", label="calibrated")
    ax.set_xlabel("predicted new area per push (cm$^2$), quintile mean")
    ax.set_ylabel("revealed area per push (cm$^2$)")
    ax.set_title(f"{result['rule']}, {result['split']} split: calibration by quintile")
    ax.legend(fontsize=7)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)


def summary_lines(result: dict) -> list[str]:
    lines = [
        f"{result['rule']}, {result['split']} split: revealed / predicted, Spearman, and the top "
        "pushes' revealed area (cm^2) against the best possible",
    ]
    for name, s in result["models"].items():
        lines.append(
            f"  {name}: calibration {s['calibration']:.2f}, rho {s['spearman']:.3f}, top {s['top_pushes']}: "
            f"{s['top_revealed_cm2']:.1f} of {s['best_possible_top_revealed_cm2']:.1f} "
            f"(predicted {s['top_predicted_cm2']:.1f}; split mean {s['revealed_cm2']:.1f})"
        )
    return lines


@user_errors_exit_cleanly
@draccus.wrap()
def main(cfg: ScreenConfig) -> None:
    logging.basicConfig(level=logging.INFO, format="%(message)s", force=True)  # LeRobot configures logging on import
    print("\n".join(summary_lines(screen(cfg))))


if __name__ == "__main__":
    main()
