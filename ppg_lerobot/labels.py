"""Ground truth for "space revealed" by a push, from the workspace maps before and after it (paper
Sec. 4.2, S1.3, S2.3). The same functions label recorded datasets offline and update C_t online.

Rules, named as in the paper's Table 1:
- ``vines_all``: board colour visible after and not before;
- ``vines_5cm``: height decreased by more than 5 cm;
- ``dracaena``: height decreased by at least 5 cm, after discounting whole-plant wobble.
Each returns ``(revealed, valid)``: ``valid`` excludes pixels invalid before or after (no depth, or
occluded by the arm), and ``revealed`` is always False where not valid.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from .geometry import WorkspaceMaps


@dataclass(frozen=True)
class HSVRange:
    """A colour range in HSV, hue in degrees [0, 360), saturation and value in [0, 1]."""

    hue_min: float
    hue_max: float
    sat_min: float
    val_min: float

    def mask(self, rgb: np.ndarray) -> np.ndarray:
        if rgb.dtype != np.uint8 or rgb.shape[-1] != 3:
            raise ValueError(f"Expected an RGB uint8 image, got {rgb.dtype} {rgb.shape}")
        hsv = cv2.cvtColor(np.ascontiguousarray(rgb), cv2.COLOR_RGB2HSV)  # H in [0, 180), S and V in [0, 255]
        hue = hsv[..., 0].astype(np.float32) * 2.0
        return (
            (hue >= self.hue_min)
            & (hue <= self.hue_max)
            & (hsv[..., 1] >= self.sat_min * 255)
            & (hsv[..., 2] >= self.val_min * 255)
        )


# The simulated board is blue; a real board's range comes from its calibration.
BLUE_BOARD = HSVRange(hue_min=195.0, hue_max=250.0, sat_min=0.35, val_min=0.12)


def _pair_valid(before: WorkspaceMaps, after: WorkspaceMaps) -> np.ndarray:
    if before.valid.shape != after.valid.shape:
        raise ValueError(f"Map shapes differ before {before.valid.shape} and after {after.valid.shape}")
    return before.valid & after.valid


def revealed_board(
    before: WorkspaceMaps, after: WorkspaceMaps, board: HSVRange = BLUE_BOARD
) -> tuple[np.ndarray, np.ndarray]:
    """``vines_all``: the board became visible."""
    valid = _pair_valid(before, after)
    revealed = board.mask(after.rgb) & ~board.mask(before.rgb) & valid
    return revealed, valid


def revealed_height_drop(
    before: WorkspaceMaps, after: WorkspaceMaps, threshold: float = 0.05
) -> tuple[np.ndarray, np.ndarray]:
    """``vines_5cm``: the surface seen at a pixel moved back by more than ``threshold`` metres."""
    valid = _pair_valid(before, after)
    revealed = ((before.height - after.height) > threshold) & valid
    return revealed, valid


RULES = {"vines_all": revealed_board, "vines_5cm": revealed_height_drop}


def reveal(rule: str, before: WorkspaceMaps, after: WorkspaceMaps) -> tuple[np.ndarray, np.ndarray]:
    """Apply a label rule by name."""
    try:
        fn = RULES[rule]
    except KeyError:
        raise ValueError(f"Unknown label rule {rule!r}; choose one of {sorted(RULES)}") from None
    return fn(before, after)
