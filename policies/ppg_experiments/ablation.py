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

from ppg_lerobot.allocator import keep_freed_memory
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

# The paper's Table 1 (test AP, %), by label rule and variant
PAPER_TABLE1: dict[str, dict[str, float]] = {
    "vines_all": dict(
        full=46.3, no_action=30.2, no_height=46.9, no_rgb=33.4, no_image=28.4, no_flip=44.1, no_jitter=41.0
    ),
    "vines_5cm": dict(
        full=54.4, no_action=43.5, no_height=49.1, no_rgb=46.4, no_image=35.2, no_flip=52.7, no_jitter=51.4
    ),
    "dracaena": dict(
        full=44.2, no_action=28.4, no_height=40.6, no_rgb=28.7, no_image=10.5, no_flip=34.6, no_jitter=30.7
    ),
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
    # keep each variant's training state in output_dir at every validation, and go on from one found there
    # (trained with the same settings): a killed run resumes at its last validation
    resume: bool = False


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
        state = out / f"{name}.training_state.pt" if cfg.resume else None
        fit = train(policy, crops["train"], crops["val"], cfg.train, expand, desc=name, state_path=state)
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
            "steps_run": fit.steps_run,
            "stopped_early": fit.stopped_early,
            "plateaued": fit.plateaued,
            "val_f1_threshold": threshold,
            "val_at_paper_threshold": at_paper_threshold,
            "dtype": precision_name(policy.config.compute_dtype),
            "train_seconds": fit.train_seconds,
            "sessions": fit.sessions,
            "earlier_sessions_seconds": fit.earlier_sessions_seconds,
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


RULE_ORDER = ("vines_all", "vines_5cm", "dracaena")  # the paper's columns


def by_column(summaries: list[dict]) -> dict[str, list[dict]]:
    """Runs grouped into Table 1's columns, one per label rule and network size, in the paper's order."""
    columns: dict[str, list[dict]] = {}
    for summary in summaries:
        preset = summary["settings"]["model"].get("preset")
        columns.setdefault(f"{summary['rule']} ({preset})" if preset else summary["rule"], []).append(summary)

    def order(item):
        rule, preset = item[1][0]["rule"], item[1][0]["settings"]["model"].get("preset") or ""
        return (RULE_ORDER.index(rule) if rule in RULE_ORDER else len(RULE_ORDER), rule, preset)

    return dict(sorted(columns.items(), key=order))


def test_aps(runs: list[dict], name: str) -> list[float]:
    """The test AP (%) of one variant in each run (training seed) that trained it."""
    return [100 * run["results"][name]["test_ap"] for run in runs if name in run["results"]]


def ap_cell(values: list[float], rate: float | None = None) -> str:
    """Mean ± standard deviation over seeds, and with the test positive rate (%) that mean's multiple of it."""
    if not values:
        return "—"
    cell = f"{values[0]:.1f}" if len(values) == 1 else f"{np.mean(values):.1f} ± {np.std(values, ddof=1):.1f}"
    return f"{cell} ({np.mean(values) / rate:.0f}x)" if rate else cell


def test_rate(runs: list[dict]) -> float | None:
    """The test split's positive pixel rate (%) of a rule's runs, the AP of a model that knows nothing."""
    rates = {round(100 * r["test_positive_rate"], 6) for r in runs if "test_positive_rate" in r}
    if len(rates) > 1:
        raise ValueError(f"The runs of one column have different test splits (positive rates {sorted(rates)})")
    return rates.pop() if rates else None


def ablation_table(summaries: dict[str, dict | list[dict]], with_paper: bool = False) -> str:
    """The paper's Table 1 as markdown: test AP (%) per variant (rows) and label rule (columns). A rule
    may carry several runs (training seeds): its cells are then mean ± standard deviation over them, and
    a line per rule says whether the full model beats no-action and no-image beyond the seed spread (its
    worst seed above their best)."""
    runs = {rule: value if isinstance(value, list) else [value] for rule, value in summaries.items()}
    rules = list(runs)
    rates = {rule: test_rate(runs[rule]) for rule in rules}
    paper = {rule: PAPER_TABLE1.get(runs[rule][0]["rule"]) if with_paper else None for rule in rules}
    heads = [f"{rule} | paper" if paper[rule] else rule for rule in rules]
    lines = ["| Method | " + " | ".join(heads) + " |", "|---|" + "---|" * sum(1 + bool(p) for p in paper.values())]
    for name, (label, _) in ABLATIONS.items():
        cells = []
        for rule in rules:
            cells.append(ap_cell(test_aps(runs[rule], name), rates[rule]))
            cells += [f"{paper[rule][name]:.1f}"] if paper[rule] else []
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    if any(rates.values()):
        cells = [
            f"{rates[rule]:.2f}" + (" | not given" if paper[rule] else "") if rates[rule] else "—" for rule in rules
        ]
        lines.append("| Test positive rate | " + " | ".join(cells) + " |")
    lines.append("")
    lines.append(
        "Test AP in %, at the checkpoint of best validation AP (mean ± standard deviation where a column has "
        "several seeds; in brackets its multiple of the test positive rate, the AP of a model that knows nothing); "
        "pushes (train/val/test): "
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
                counts = "" if len(values) == len(full) else f" ({len(full)} seeds against {len(values)})"
                verdicts.append(f"full {'beats' if beyond else 'does not beat'} {other} beyond the seed spread{counts}")
        lines.append(f"{rule}: {len(seeds)} training seeds {seeds}; " + "; ".join(verdicts))
    return "\n".join(lines) + "\n"


@user_errors_exit_cleanly
@draccus.wrap()
def main(cfg: AblationConfig) -> None:
    logging.basicConfig(level=logging.INFO, format="%(message)s", force=True)  # LeRobot configures logging on import
    keep_freed_memory()  # half a 200 px training step's CPU went to page faults (ppg_lerobot.allocator)
    summary = run_ablation(cfg)
    print(ablation_table({summary["rule"]: summary}))


if __name__ == "__main__":
    main()
