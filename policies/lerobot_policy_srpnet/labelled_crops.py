"""Crops of a labelled dataset's split, decoded once and kept in memory in compact form, and the val AP
that ``lerobot-train`` logs from them.

``lerobot-train`` decodes every sample's maps and labels again at every step; the ablation and AP
commands, and the val AP, decode each split once instead.
"""

from __future__ import annotations

import json
import logging
import sys
from pathlib import Path

import torch
from ppg_datasets.splits import SPLITS
from tqdm import tqdm

from ppg_lerobot.features import MAP_DEPTH_KEY, MAP_RGB_KEY
from ppg_lerobot.label_storage import label_keys
from ppg_lerobot.model import Crops

from .batch_inputs import check_labelled, crops_from_batch
from .configuration_srpnet import SRPNetConfig

logger = logging.getLogger(__name__)


def episodes_by_split(root: Path) -> dict[str, list[int]]:
    """The episodes of each split, from the ``splits`` ranges that ppg-label writes into meta/info.json."""
    info_path = Path(root) / "meta" / "info.json"
    if not info_path.is_file():
        raise FileNotFoundError(f"No LeRobot dataset at {root} (meta/info.json is missing)")
    splits = json.loads(info_path.read_text()).get("splits") or {}
    if "train" not in splits:
        raise ValueError(f"The dataset at {root} has no train split; label it with ppg-label")
    ranges = {name: tuple(int(v) for v in splits.get(name, "0:0").split(":")) for name in SPLITS}
    return {name: list(range(a, b)) for name, (a, b) in ranges.items()}  # ppg-label omits empty splits


def compact(crops: Crops) -> Crops:
    """Store RGB as uint8 and heights as float16 (a 200 px crop and its labels take about 0.3 MB)."""
    return Crops(
        rgb=(crops.rgb * 255).round().to(torch.uint8),
        height=crops.height.half(),
        depth_valid=crops.depth_valid,
        actions=crops.actions,
        revealed=crops.revealed,
        valid=crops.valid,
        height_drop=None if crops.height_drop is None else crops.height_drop.half(),
    )


def expand(crops: Crops) -> Crops:
    """The float crops the model takes, from compact ones."""
    return Crops(
        rgb=crops.rgb.float() / 255,
        height=crops.height.float(),
        depth_valid=crops.depth_valid,
        actions=crops.actions.float(),
        revealed=crops.revealed,
        valid=crops.valid,
        height_drop=None if crops.height_drop is None else crops.height_drop.float(),
    )


def load_crops(
    repo_id: str, root: Path, config: SRPNetConfig, episodes: list[int], desc: str = "decoding", num_workers: int = 2
) -> Crops:
    """Decode the given episodes of a labelled dataset and cut every push's crop and labels."""
    from lerobot.datasets import LeRobotDataset

    if not episodes:
        raise ValueError(f"Nothing to decode for {desc!r}: the split of {root} is empty (too few trials labelled?)")
    # decoded straight to the network's units: depth in metres, RGB in [0, 1]
    dataset = LeRobotDataset(repo_id, root=root, episodes=episodes, depth_output_unit="m")
    check_labelled(dataset.meta.features, config)
    keys = [MAP_RGB_KEY, MAP_DEPTH_KEY, "action", *label_keys(dataset.meta.features)]
    loader = torch.utils.data.DataLoader(dataset, batch_size=16, num_workers=num_workers)
    parts = []
    for batch in tqdm(loader, desc=desc, unit="batch"):
        parts.append(compact(crops_from_batch({k: batch[k] for k in keys}, config)))
    return Crops.concatenate(parts)


class ValidationAP:
    """The paper's AP on a labelled dataset's val split, every ``every`` training steps of a policy, logged
    to the console and, under ``lerobot-train`` with Trackio on, to its run as ``eval/val_ap``. The split is
    decoded once, when first needed. Only the main process scores (the others would repeat it)."""

    def __init__(self, repo_id: str, root: Path, every: int):
        self.repo_id, self.root, self.every = repo_id, Path(root), every
        self.episodes = episodes_by_split(self.root)["val"]
        self.steps = 0
        self._crops: Crops | None = None

    @classmethod
    def for_dataset(cls, dataset_meta, every: int) -> ValidationAP | None:
        """The val-AP hook for the dataset ``lerobot-train`` trains on, or None where it has no val split."""
        if every <= 0 or dataset_meta is None:
            return None
        try:
            hook = cls(dataset_meta.repo_id, dataset_meta.root, every)
        except (OSError, ValueError) as err:
            logger.warning("SRPNet logs no val AP: %s", err)
            return None
        if not hook.episodes:
            logger.warning("SRPNet logs no val AP: the dataset at %s has no val split", dataset_meta.root)
            return None
        return hook

    def after_step(self, policy) -> float | None:
        """Count a training step; on every ``every``-th, log and return the val AP of ``policy`` as it is.
        (Not through ``forward``'s output dict: lerobot-train would log it as 0 at the steps between.)"""
        self.steps += 1
        main = not torch.distributed.is_initialized() or torch.distributed.get_rank() == 0
        if self.steps % self.every or not main:
            return None
        from ppg_lerobot.training import predict_split, split_average_precision

        if self._crops is None:
            self._crops = load_crops(self.repo_id, self.root, policy.config, self.episodes, "val split", 0)
        was_training = policy.training
        policy.eval()
        try:
            probabilities = predict_split(policy.predict_revealed, self._crops, expand)
        finally:
            policy.train(was_training)
        ap = split_average_precision(probabilities, self._crops)
        logger.info("SRPNet val AP %.4f after %d steps (%d val pushes)", ap, self.steps, len(self._crops.actions))
        log_to_trackio({"eval/val_ap": ap}, self.steps)
        return ap


def log_to_trackio(metrics: dict[str, float], step: int) -> None:
    """Log to the Trackio run that lerobot-train started in this process, if there is one (never imports
    trackio, never starts a run)."""
    trackio = sys.modules.get("trackio")
    if trackio is None or trackio.context_vars.current_run.get() is None:
        return
    trackio.log(metrics, step=step)
