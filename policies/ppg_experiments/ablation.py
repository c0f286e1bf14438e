"""``ppg-srpnet-ablation``: train and evaluate SRPNet's seven variants of the paper's Table 1 on one
labelled dataset; writes the table (markdown and JSON), one checkpoint per variant and a Fig. S4-like PNG.

    ppg-srpnet-ablation --dataset.root=data/ppg_vines_vines_all --output_dir=outputs/ablation/vines_all
"""

import json
import logging
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import draccus
import numpy as np
import torch
from lerobot_policy_srpnet.configuration_srpnet import PAPER_REVEAL_THRESHOLD
from lerobot_policy_srpnet.labelled_crops import expand, load_crops
from lerobot_policy_srpnet.modeling_srpnet import SRPNetPolicy

from ppg_lerobot.cli import user_errors_exit_cleanly
from ppg_lerobot.precision import precision_name
from ppg_lerobot.training import (
    TrainSettings,
    predict_split,
    split_average_precision,
    split_scores_at,
    split_threshold,
    train,
)
from ppg_lerobot.visualize import save_prediction_figure

from .experiment import AP_FILE, DatasetArgs, LabelledDataset, ModelArgs, save_checkpoint

logger = logging.getLogger(__name__)

# The rows of the paper's Table 1: name, label, config overrides.
ABLATIONS: dict[str, tuple[str, dict]] = {
    "full": ("SRPNet (full)", {}),
    "no_action": ("No action", {"use_action": False}),
    "no_height": ("No height map", {"use_height": False}),
    "no_rgb": ("No RGB", {"use_rgb": False}),
    "no_image": ("No RGB, no height map", {"use_rgb": False, "use_height": False}),
    "no_flip": ("No left/right flips", {"flip_augmentation": False}),
    "no_jitter": ("No colour jitter", {"color_jitter": 0.0}),
}


@dataclass
class AblationConfig:
    dataset: DatasetArgs = field(default_factory=DatasetArgs)
    output_dir: str = "outputs/ablation"
    variants: list[str] = field(default_factory=lambda: list(ABLATIONS))
    model: ModelArgs = field(default_factory=ModelArgs)
    train: TrainSettings = field(default_factory=TrainSettings)
    figure_pushes: int = 4  # test pushes shown in the Fig. S4-like PNG
    threads: int | None = None  # torch CPU threads; None keeps torch's default


def run_ablation(cfg: AblationConfig) -> dict:
    unknown = [v for v in cfg.variants if v not in ABLATIONS]
    if unknown:
        raise ValueError(f"Unknown variants {unknown}; choose from {list(ABLATIONS)}")
    if cfg.threads:
        torch.set_num_threads(cfg.threads)
    data = LabelledDataset.open(cfg.dataset)
    base = data.policy_config(**cfg.model.overrides())
    out = Path(cfg.output_dir)
    out.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    crops = {
        split: load_crops(data.repo_id, data.root, base, eps, desc=f"decoding {split}")
        for split, eps in data.episodes.items()
    }
    decode_seconds = time.perf_counter() - start
    results, test_probabilities = {}, {}
    for name in cfg.variants:
        label, overrides = ABLATIONS[name]
        config = data.policy_config(**cfg.model.overrides(), **overrides)
        policy = SRPNetPolicy(config)
        fit = train(policy, crops["train"], crops["val"], cfg.train, expand, desc=name)
        probabilities = predict_split(policy.predict_revealed, crops["test"], expand)
        test_ap = split_average_precision(probabilities, crops["test"])
        test_probabilities[name] = probabilities
        val_probabilities = predict_split(policy.predict_revealed, crops["val"], expand)
        threshold, val_f1 = split_threshold(val_probabilities, crops["val"])
        at_paper_threshold = split_scores_at(val_probabilities, crops["val"], PAPER_REVEAL_THRESHOLD)
        policy.config.reveal_threshold = threshold  # the planner's, chosen on val
        policy.config.optimizer_lr = cfg.train.lr
        save_checkpoint(policy, out / name)
        ap = {
            "rule": data.rule,
            "dataset": data.repo_id,
            "val_ap": fit.best_val_ap,
            "test_ap": test_ap,
            "val_f1_threshold": threshold,
            "val_f1": val_f1,
            "val_at_paper_threshold": at_paper_threshold,
            "dtype": precision_name(policy.config.compute_dtype),  # trained and evaluated in it
        }
        (out / name / AP_FILE).write_text(json.dumps(ap, indent=2))
        results[name] = {
            "label": label,
            "val_ap": fit.best_val_ap,
            "test_ap": test_ap,
            "best_step": fit.best_step,
            "val_f1_threshold": threshold,
            "val_at_paper_threshold": at_paper_threshold,
            "dtype": precision_name(policy.config.compute_dtype),
            "train_seconds": fit.train_seconds,
            "samples_per_second": fit.samples_per_second,
            "history": fit.history,
        }
        logger.info("%s: val AP %.3f, test AP %.3f (step %d)", label, fit.best_val_ap, test_ap, fit.best_step)
    summary = {
        "dataset": data.repo_id,
        "rule": data.rule,
        "pushes": {split: len(c.actions) for split, c in crops.items()},
        "test_positive_rate": positive_rate(crops["test"]),
        "decode_seconds": decode_seconds,
        "settings": {"train": asdict(cfg.train), "model": cfg.model.overrides()},
        "results": results,
    }
    (out / "results.json").write_text(json.dumps(summary, indent=2))
    (out / "table1.md").write_text(ablation_table({data.rule: summary}))
    shown = [v for v in ("no_image", "no_action", "full") if v in test_probabilities]
    if shown and cfg.figure_pushes:
        picks = _figure_pushes(crops["test"], cfg.figure_pushes)
        save_prediction_figure(
            out / "predictions.png",
            expand(crops["test"].select(picks)),
            {v: test_probabilities[v][picks] for v in shown},
            threshold=base.reveal_threshold,
            resolution=base.setup.workspace_map.resolution,
        )
    return summary


def positive_rate(crops) -> float:
    """The share of valid pixels that are revealed: the AP of a predictor that knows nothing."""
    return float((crops.revealed & crops.valid).sum() / crops.valid.sum().clamp(min=1))


def _figure_pushes(crops, count: int) -> list[int]:
    """The test pushes that reveal the most, spread over the split (deterministic)."""
    revealed = (crops.revealed & crops.valid).flatten(1).sum(1).numpy()
    ranked = np.argsort(-revealed, kind="stable")[: max(count * 3, count)]
    return sorted(ranked[:: max(1, len(ranked) // count)][:count].tolist())


def test_aps(runs: list[dict], name: str) -> list[float]:
    """The test AP (%) of one variant in each run (training seed) that trained it."""
    return [100 * run["results"][name]["test_ap"] for run in runs if name in run["results"]]


def ap_cell(values: list[float]) -> str:
    if not values:
        return "—"
    if len(values) == 1:
        return f"{values[0]:.1f}"
    return f"{np.mean(values):.1f} ± {np.std(values, ddof=1):.1f}"


def ablation_table(summaries: dict[str, dict | list[dict]]) -> str:
    """The paper's Table 1 as markdown: test AP (%) per variant (rows) and label rule (columns). A rule
    may carry several runs (training seeds): its cells are then mean ± standard deviation over them, and
    a line per rule says whether the full model beats no-action and no-image beyond the seed spread (its
    worst seed above their best)."""
    runs = {rule: value if isinstance(value, list) else [value] for rule, value in summaries.items()}
    rules = list(runs)
    lines = ["| Method | " + " | ".join(rules) + " |", "|---|" + "---|" * len(rules)]
    for name, (label, _) in ABLATIONS.items():
        lines.append(f"| {label} | " + " | ".join(ap_cell(test_aps(runs[rule], name)) for rule in rules) + " |")
    lines.append("")
    lines.append(
        "Test AP in %, at the checkpoint of best validation AP; pushes (train/val/test): "
        + "; ".join(
            f"{rule} {r[0]['pushes']['train']}/{r[0]['pushes']['val']}/{r[0]['pushes']['test']}"
            for rule, r in runs.items()
        )
    )
    for rule, rule_runs in runs.items():
        full = test_aps(rule_runs, "full")
        seeds = sorted({r["settings"]["train"]["seed"] for r in rule_runs})  # runs may split the variants
        if len(seeds) < 2 or not full:
            continue
        verdicts = []
        for other in ("no_action", "no_image"):
            values = test_aps(rule_runs, other)
            if values:
                beyond = min(full) > max(values)
                verdicts.append(f"full {'beats' if beyond else 'does not beat'} {other} beyond the seed spread")
        lines.append(f"{rule}: {len(seeds)} training seeds {seeds}; " + "; ".join(verdicts))
    return "\n".join(lines) + "\n"


@user_errors_exit_cleanly
@draccus.wrap()
def main(cfg: AblationConfig) -> None:
    logging.basicConfig(level=logging.INFO, format="%(message)s", force=True)  # LeRobot configures logging on import
    summary = run_ablation(cfg)
    print(ablation_table({summary["rule"]: summary}))


if __name__ == "__main__":
    main()
