"""Ground truth for "space revealed" by a push, from the workspace maps before and after it (paper
Sec. 4.2, S1.3, S2.3). The same rules label recorded datasets offline and update C_t online.

A rule is a ``LabelRule`` registered by name (``@register_rule``), as the paper's Table 1 names them;
each plant module registers its own (the vines: ``vines_all``, ``vines_5cm``; the Dracaena:
``dracaena``) and lists them in ``Plant.label_rules``. This module holds the registry and the parts the
rules share. A rule returns a ``Label``: ``valid`` excludes pixels invalid before or after (no depth, or
occluded by the arm), and ``revealed`` is always False where not valid.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import ClassVar

import cv2
import draccus
import numpy as np

from .geometry import MapImages, WorkspaceMap
from .plants.base import PlantSetup, load_plant_plugins
from .registration import Registration
from .registry import registered

REVEAL_HEIGHT_M = 0.05  # the paper's 5 cm: a surface that moved back this far counts as revealed
MEDIAN_KERNEL_PX = 5  # the median filter the Dracaena labels and height channel apply (paper Sec. S2.3)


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


def pair_valid(before: MapImages, after: MapImages) -> np.ndarray:
    if before.valid.shape != after.valid.shape:
        raise ValueError(f"Map shapes differ before {before.valid.shape} and after {after.valid.shape}")
    return before.valid & after.valid


# The height smoothing of the 5 cm rule: a mean over the valid neighbours within SMOOTHING_RADIUS_PX whose
# height lies within SMOOTHING_TOLERANCE_M of the pixel's. Depth noise (2-3 mm at the vines' range) flips
# pixels whose drop lies near 5 cm, and the vines hang about 5 cm in front of the board, so many do. A
# median filter (the paper's, for the Dracaena) erases vines a few pixels wide: against the rule on exact
# frames it gave IoU 0.16, this 0.84, none 0.74 (scripts/validate_labels.py, 30 pushes).
SMOOTHING_RADIUS_PX, SMOOTHING_TOLERANCE_M = 2, 0.015


def edge_preserving_height(maps: MapImages) -> np.ndarray:
    """The height map averaged over each pixel's valid neighbours of similar height (0 where invalid)."""
    r, valid = SMOOTHING_RADIUS_PX, maps.valid
    height = np.where(valid, maps.height, 0.0).astype(np.float32)
    padded, padded_valid = np.pad(height, r), np.pad(valid, r)
    total, count = np.zeros_like(height), np.zeros_like(height)
    rows, cols = height.shape
    for dy in range(2 * r + 1):
        for dx in range(2 * r + 1):
            neighbour = padded[dy : dy + rows, dx : dx + cols]
            near = padded_valid[dy : dy + rows, dx : dx + cols] & (np.abs(neighbour - height) < SMOOTHING_TOLERANCE_M)
            total += np.where(near, neighbour, 0.0)
            count += near
    return np.where(valid, total / np.maximum(count, 1), 0.0).astype(np.float32)


def revealed_height_drop(before: MapImages, after: MapImages, threshold: float = REVEAL_HEIGHT_M) -> Label:
    """``vines_5cm``: the surface seen at a pixel moved back by more than ``threshold`` metres (heights
    smoothed by ``edge_preserving_height`` first)."""
    valid = pair_valid(before, after)
    drop = edge_preserving_height(before) - edge_preserving_height(after)
    return Label((drop > threshold) & valid, valid)


def splat_heights(points: np.ndarray, wmap: WorkspaceMap) -> np.ndarray:
    """The highest of the points in each map cell; 0 (the ground) where there is none."""
    height = np.zeros(wmap.shape, dtype=np.float32)
    row, col, inside = wmap.cells_of(points[:, 0], points[:, 1])
    np.maximum.at(height, (row[inside], col[inside]), points[inside, 2].astype(np.float32))
    return height


def median_filtered(image: np.ndarray) -> np.ndarray:
    return cv2.medianBlur(np.asarray(image, dtype=np.float32), MEDIAN_KERNEL_PX)


def near_surface(maps: MapImages, threshold: float = REVEAL_HEIGHT_M) -> np.ndarray:
    """Surfaces within ``threshold`` of the board or ground: what a height rule can reveal no further."""
    return (maps.height <= threshold) & maps.valid


class LabelRule(draccus.ChoiceRegistry):
    """A way to tell revealed space from the maps before and after a push."""

    regresses_height_drop: ClassVar[bool] = False  # its labels carry ``height_drop`` (SRPNet's height head)

    def reveal(self, before: MapImages, after: MapImages, wmap: WorkspaceMap) -> Label:
        raise NotImplementedError

    def visible(self, maps: MapImages) -> np.ndarray:
        """The space already visible in one observation, which the rule can reveal no further."""
        raise NotImplementedError


def register_rule(name: str):
    """Class decorator: make a ``LabelRule`` known by ``name``."""

    def register(cls: type[LabelRule]) -> type[LabelRule]:
        get_rule.cache_clear()
        return LabelRule.register_subclass(name)(cls)

    return register


@functools.cache
def get_rule(name: str) -> LabelRule:
    return registered(LabelRule, name, "label rule", load_plant_plugins)  # plant modules register rules


def check_rule(rule: str, setup: PlantSetup) -> LabelRule:
    """The rule, after failing with the problem named on an unknown one or one made for another plant."""
    found = get_rule(rule)
    if rule not in setup.plant.label_rules:
        raise ValueError(f"Rule {rule!r} does not label the {setup.name}; its rules: {list(setup.plant.label_rules)}")
    return found


def reveal(rule: str, before: MapImages, after: MapImages, wmap: WorkspaceMap) -> Label:
    """Apply a label rule by its name."""
    return get_rule(rule).reveal(before, after, wmap)


def visible_space(rule: str, maps: MapImages) -> np.ndarray:
    return get_rule(rule).visible(maps)
