"""Ground truth for "space revealed" by a push, from the workspace maps before and after it (paper
Sec. 4.2, S1.3, S2.3). The same functions label recorded datasets offline and update C_t online.

Rules, named as in the paper's Table 1:
- ``vines_all``: board colour visible after and not before;
- ``vines_5cm``: height decreased by more than 5 cm;
- ``dracaena``: height decreased by at least 5 cm, after discounting whole-plant wobble.
Each returns a ``Label``: ``valid`` excludes pixels invalid before or after (no depth, or occluded by the
arm), and ``revealed`` is always False where not valid.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from .geometry import WorkspaceMap, WorkspaceMaps, transform_points
from .registration import DEFAULT_REGISTRATION, Registration, RegistrationParams, plant_points, register


@dataclass
class Label:
    revealed: np.ndarray  # (rows, cols) bool
    valid: np.ndarray  # (rows, cols) bool
    height_drop: np.ndarray | None = None  # (rows, cols) float32 m, the Dracaena's regression target
    registration: Registration | None = None  # the plant's rigid motion, for the Dracaena rule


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


def revealed_board(before: WorkspaceMaps, after: WorkspaceMaps, board: HSVRange = BLUE_BOARD) -> Label:
    """``vines_all``: the board became visible."""
    valid = _pair_valid(before, after)
    return Label(board.mask(after.rgb) & ~board.mask(before.rgb) & valid, valid)


def revealed_height_drop(before: WorkspaceMaps, after: WorkspaceMaps, threshold: float = 0.05) -> Label:
    """``vines_5cm``: the surface seen at a pixel moved back by more than ``threshold`` metres."""
    valid = _pair_valid(before, after)
    return Label(((before.height - after.height) > threshold) & valid, valid)


def revealed_dracaena(
    before: WorkspaceMaps,
    after: WorkspaceMaps,
    wmap: WorkspaceMap,
    threshold: float = 0.05,
    params: RegistrationParams = DEFAULT_REGISTRATION,
) -> Label:
    """``dracaena``: height decreased by at least ``threshold`` both after aligning the plant's rigid
    wobble and without it, each difference median-filtered (paper Sec. S2.3)."""
    valid = _pair_valid(before, after)
    plant_before = plant_points(before, wmap, params.min_plant_height)
    registration = register(plant_before, plant_points(after, wmap, params.min_plant_height), params)
    moved = transform_points(registration.transform, plant_before)
    aligned_before = splat_heights(moved, wmap)
    aligned_drop = cv2.medianBlur((aligned_before - after.height).astype(np.float32), 5)
    raw_drop = cv2.medianBlur((before.height - after.height).astype(np.float32), 5)
    revealed = (aligned_drop >= threshold) & (raw_drop >= threshold) & valid
    return Label(revealed, valid, np.where(valid, aligned_drop, 0.0).astype(np.float32), registration)


def splat_heights(points: np.ndarray, wmap: WorkspaceMap) -> np.ndarray:
    """The highest of the points in each map cell; 0 (the ground) where there is none."""
    height = np.zeros(wmap.shape, dtype=np.float32)
    row, col, inside = wmap.cells_of(points[:, 0], points[:, 1])
    np.maximum.at(height, (row[inside], col[inside]), points[inside, 2].astype(np.float32))
    return height


RULES = {"vines_all": "vines", "vines_5cm": "vines", "dracaena": "dracaena"}  # rule -> the plant it labels


def check_rule(rule: str, plant: str) -> None:
    """Fail, naming the problem, on an unknown rule or one made for the other plant."""
    if rule not in RULES:
        raise ValueError(f"Unknown label rule {rule!r}; choose one of {list(RULES)}")
    if RULES[rule] != plant:
        raise ValueError(f"Rule {rule!r} labels {RULES[rule]}, but this dataset was recorded on {plant}")


def visible_space(rule: str, maps: WorkspaceMaps, threshold: float = 0.05) -> np.ndarray:
    """The space already visible in one observation, which ``rule`` can reveal no further: the board's
    colour for ``vines_all``; for the height rules, surfaces within ``threshold`` of the board or ground."""
    if rule == "vines_all":
        return BLUE_BOARD.mask(maps.rgb) & maps.valid
    if rule in ("vines_5cm", "dracaena"):
        return (maps.height <= threshold) & maps.valid
    raise ValueError(f"Unknown label rule {rule!r}; choose one of {list(RULES)}")


def reveal(rule: str, before: WorkspaceMaps, after: WorkspaceMaps, wmap: WorkspaceMap) -> Label:
    """Apply a label rule by its name in the paper's Table 1."""
    if rule == "vines_all":
        return revealed_board(before, after)
    if rule == "vines_5cm":
        return revealed_height_drop(before, after)
    if rule == "dracaena":
        return revealed_dracaena(before, after, wmap)
    raise ValueError(f"Unknown label rule {rule!r}; choose one of {list(RULES)}")
