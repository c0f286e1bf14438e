"""How a labelled dataset stores the space-revealed labels of each push, and how a batch reads them back.

The labels are LeRobot image features, which ``lerobot-train``'s data loader decodes about seven times
faster than the per-frame parquet arrays of earlier versions (``scripts/speed_training.py``):

- ``observation.revealed``: an RGB image, red = revealed, green = valid (both 0 or 255, blue 0); seen
  in a viewer, revealed space is yellow, valid unrevealed space green, and invalid pixels black;
- ``observation.height_drop`` (rules that regress it, the Dracaena's): a float32 depth image of the
  height decrease in metres (negative where the surface rose), decoded in the dataset's depth unit.

Labelled datasets of earlier versions (bool ``observation.revealed`` and ``observation.revealed_valid``
arrays, a float ``observation.height_drop`` array) are still read.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from .features import HEIGHT_DROP, REVEALED, REVEALED_VALID
from .labels import Label

REVEALED_CHANNEL, VALID_CHANNEL = 0, 1


def label_features(shape: tuple[int, int], with_height_drop: bool) -> dict:
    """The label features ppg-label adds to a labelled dataset of ``shape`` workspace maps."""
    features = {REVEALED: {"dtype": "image", "shape": (*shape, 3), "names": ["height", "width", "channels"]}}
    if with_height_drop:
        features[HEIGHT_DROP] = {
            "dtype": "image",
            "shape": (*shape, 1),
            "names": ["height", "width", "channels"],
            "info": {"is_depth_map": True},
        }
    return features


def label_frame(label: Label, with_height_drop: bool) -> dict:
    """The label part of a LeRobot frame (``add_frame``) for one push."""
    image = np.zeros((*label.revealed.shape, 3), dtype=np.uint8)
    image[..., REVEALED_CHANNEL] = label.revealed * 255
    image[..., VALID_CHANNEL] = label.valid * 255
    frame = {REVEALED: image}
    if with_height_drop:
        frame[HEIGHT_DROP] = np.asarray(label.height_drop, dtype=np.float32)[..., None]
    return frame


@dataclass
class BatchLabels:
    """A batch's labels on the full workspace maps: revealed / valid (B, H, W) bool, height_drop metres."""

    revealed: torch.Tensor
    valid: torch.Tensor
    height_drop: torch.Tensor | None


def has_labels(features_or_batch) -> bool:
    return REVEALED in features_or_batch


def label_keys(features: dict) -> list[str]:
    """The label streams a labelled dataset holds (either layout)."""
    return [k for k in (REVEALED, REVEALED_VALID, HEIGHT_DROP) if k in features]


def batch_labels(batch: dict[str, torch.Tensor], metres_per_depth_unit: float = 1.0) -> BatchLabels:
    """The labels of a batch as ``lerobot-train`` delivers it, in either layout.

    Image labels must still be exactly 0 or 1: LeRobot's image transforms (``--dataset.image_transforms``)
    would alter them like a camera image, and SRPNet does its own augmentation.
    """
    stored = batch[REVEALED]
    if stored.ndim == 4:  # (B, 3, H, W) image in [0, 1]
        marks = stored[:, [REVEALED_CHANNEL, VALID_CHANNEL]]
        if not ((marks == 0) | (marks == 1)).all():
            raise ValueError(
                f"{REVEALED} is not a 0/1 label image: were LeRobot's image transforms turned on "
                "(--dataset.image_transforms.enable)? Turn them off; SRPNet augments its inputs itself "
                "(--policy.flip_augmentation, --policy.color_jitter)"
            )
        revealed, valid = marks[:, 0] > 0.5, marks[:, 1] > 0.5
    else:  # an earlier version's bool arrays
        if REVEALED_VALID not in batch:
            raise KeyError(f"The batch has {REVEALED} but no {REVEALED_VALID}: the labelled dataset is incomplete")
        revealed, valid = batch[REVEALED].bool(), batch[REVEALED_VALID].bool()
    drop = batch.get(HEIGHT_DROP)
    if drop is not None:
        drop = drop[:, 0] * metres_per_depth_unit if drop.ndim == 4 else drop.float()
    return BatchLabels(revealed, valid, drop)


def frame_labels(item: dict[str, torch.Tensor], metres_per_depth_unit: float) -> BatchLabels:
    """The labels of one frame of a labelled dataset (``dataset[i]``), each (H, W)."""
    labels = batch_labels({k: item[k][None] for k in label_keys(item)}, metres_per_depth_unit)
    drop = None if labels.height_drop is None else labels.height_drop[0]
    return BatchLabels(labels.revealed[0], labels.valid[0], drop)
