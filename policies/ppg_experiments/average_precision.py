"""``ppg-srpnet-ap``: the paper's AP protocol for SRPNet checkpoints on a labelled dataset.

AP is computed over the flat set of valid pixels of a whole split. Given a ``lerobot-train`` output
directory, every checkpoint is scored on the validation split, the best one is kept and its test AP
reported:

    ppg-srpnet-ap --policy_path=outputs/train/srpnet_vines --dataset.root=data/ppg_vines_vines_all

It also reports the F1-best reveal threshold on val, and with ``--calibrated_output=DIR`` writes the
best checkpoint there with that threshold as the planner's ``reveal_threshold``.
"""

import json
import logging
from dataclasses import dataclass, field
from pathlib import Path

import draccus
import torch
from draccus.utils import DecodingError
from lerobot.configs.policies import PreTrainedConfig
from lerobot_policy_srpnet.configuration_srpnet import PAPER_REVEAL_THRESHOLD
from lerobot_policy_srpnet.labelled_crops import expand, load_crops
from lerobot_policy_srpnet.modeling_srpnet import SRPNetPolicy

from ppg_lerobot.cli import user_errors_exit_cleanly
from ppg_lerobot.precision import precision_name
from ppg_lerobot.training import predict_split, split_average_precision, split_scores_at, split_threshold

from .experiment import AP_FILE, DatasetArgs, LabelledDataset, save_checkpoint

logger = logging.getLogger(__name__)


@dataclass
class APConfig:
    policy_path: str = ""  # a pretrained_model directory, or a lerobot-train output directory
    dataset: DatasetArgs = field(default_factory=DatasetArgs)
    output: str | None = None  # write the figures as JSON here
    # Write the best checkpoint here with reveal_threshold set to its F1-best threshold on val (the
    # planner's threshold; a briefly trained model never reaches the paper's 0.5).
    calibrated_output: str | None = None


def checkpoint_dirs(path: Path) -> list[Path]:
    """The pretrained_model directories under ``path`` (itself one, or a training run's checkpoints, with
    the EMA weights' pretrained_model_ema beside each where lerobot-train kept an EMA)."""
    if (path / "config.json").is_file():
        return [path]
    found = sorted(p.parent for p in path.glob("checkpoints/*/pretrained_model*/config.json"))
    found = [p for p in found if p.parent.name != "last"]
    if not found:
        raise FileNotFoundError(
            f"No SRPNet checkpoint at {path}: expected config.json or checkpoints/*/pretrained_model"
        )
    return found


def load_policy(path: Path, precision: str | None = None) -> SRPNetPolicy:
    """The checkpoint at ``path``, in eval mode; planning in ``precision`` where given, else its own."""
    try:
        config = PreTrainedConfig.from_pretrained(path)
        if precision is not None:
            config.precision = precision
        policy = SRPNetPolicy.from_pretrained(path, config=config)
    except (DecodingError, OSError, TypeError, ValueError, KeyError) as err:
        raise ValueError(f"Cannot load an SRPNet policy from {path}: {err}") from err
    return policy.eval()


def evaluate(cfg: APConfig) -> dict:
    if not cfg.policy_path:
        raise ValueError("Give the checkpoint with --policy_path")
    data = LabelledDataset.open(cfg.dataset)
    candidates = checkpoint_dirs(Path(cfg.policy_path))
    first = load_policy(candidates[0])
    data.policy_config(plant=first.config.plant)  # the checkpoint's plant must match the dataset's maps
    crops = {
        split: load_crops(data.repo_id, data.root, first.config, data.episodes[split], desc=f"decoding {split}")
        for split in ("val", "test")
    }
    best = None  # (val AP, path, policy, its val predictions): only the best one's are kept
    for path in candidates:
        policy = first if path == candidates[0] else load_policy(path)
        with torch.inference_mode():
            val_probabilities = predict_split(policy.predict_revealed, crops["val"], expand)
        val_ap = split_average_precision(val_probabilities, crops["val"])
        if best is None or val_ap > best[0]:
            best = (val_ap, path, policy, val_probabilities)
        logger.info("%s: val AP %.4f", path, val_ap)
    val_ap, best_path, best, val_probabilities = best
    with torch.inference_mode():
        test_ap = split_average_precision(predict_split(best.predict_revealed, crops["test"], expand), crops["test"])
    threshold, val_f1 = split_threshold(val_probabilities, crops["val"])
    result = {
        "rule": data.rule,
        "dataset": data.repo_id,
        "checkpoint": str(best_path),
        "val_ap": val_ap,
        "test_ap": test_ap,
        "val_f1_threshold": threshold,
        "val_f1": val_f1,
        "val_at_paper_threshold": split_scores_at(val_probabilities, crops["val"], PAPER_REVEAL_THRESHOLD),
        "dtype": precision_name(best.config.compute_dtype),  # evaluated in it (--policy.precision picks)
        "checkpoints_scored": len(candidates),
        "pushes": {split: len(c.actions) for split, c in crops.items()},
    }
    if cfg.calibrated_output:
        best.config.reveal_threshold = threshold
        save_checkpoint(best, Path(cfg.calibrated_output))
        (Path(cfg.calibrated_output) / AP_FILE).write_text(json.dumps(result, indent=2))
        logger.info("Wrote %s with reveal_threshold %.3f (val F1 %.3f)", cfg.calibrated_output, threshold, val_f1)
    if cfg.output:
        Path(cfg.output).parent.mkdir(parents=True, exist_ok=True)
        Path(cfg.output).write_text(json.dumps(result, indent=2))
    return result


@user_errors_exit_cleanly
@draccus.wrap()
def main(cfg: APConfig) -> None:
    logging.basicConfig(level=logging.INFO, format="%(message)s", force=True)  # LeRobot configures logging on import
    print(json.dumps(evaluate(cfg), indent=2))


if __name__ == "__main__":
    main()
