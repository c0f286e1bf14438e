"""Crops of a labelled dataset's split, decoded once and kept in memory in compact form.

``lerobot-train`` decodes every sample's maps and labels again at every step; the ablation and AP
commands decode each split once instead.
"""

from __future__ import annotations

import json
import logging
from pathlib import Path

import torch
from lerobot_policy_srpnet.configuration_srpnet import SRPNetConfig
from lerobot_policy_srpnet.modeling_srpnet import check_labelled, crops_from_batch
from ppg_datasets.splits import SPLITS
from tqdm import tqdm

from ppg_lerobot.features import MAP_DEPTH_KEY, MAP_RGB_KEY
from ppg_lerobot.label_storage import label_keys
from ppg_lerobot.model import Crops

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


def concatenate(parts: list[Crops]) -> Crops:
    fields = parts[0].__dict__.keys()
    return Crops(
        **{k: None if getattr(parts[0], k) is None else torch.cat([getattr(p, k) for p in parts]) for k in fields}
    )


def load_crops(
    repo_id: str, root: Path, config: SRPNetConfig, episodes: list[int], desc: str = "decoding", num_workers: int = 2
) -> Crops:
    """Decode the given episodes of a labelled dataset and cut every push's crop and labels."""
    from lerobot.datasets import LeRobotDataset

    if not episodes:
        raise ValueError(f"Nothing to decode for {desc!r}: the split of {root} is empty (too few trials labelled?)")
    dataset = LeRobotDataset(repo_id, root=root, episodes=episodes, depth_output_unit=config.depth_unit)
    check_labelled(dataset.meta.features, config)
    keys = [MAP_RGB_KEY, MAP_DEPTH_KEY, "action", *label_keys(dataset.meta.features)]
    loader = torch.utils.data.DataLoader(dataset, batch_size=16, num_workers=num_workers)
    parts = []
    for batch in tqdm(loader, desc=desc, unit="batch"):
        parts.append(compact(crops_from_batch({k: batch[k] for k in keys}, config)))
    return concatenate(parts)
