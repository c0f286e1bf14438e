"""A potted Dracaena seen from above (paper Sec. S2): pushes at three heights among the leaves, and
revealed space is a height decrease that remains after discounting the whole plant's wobble."""

from __future__ import annotations

import math
from types import MappingProxyType

import numpy as np

from ...actions import ActionSpace, Push, Rect
from ...geometry import MapImages, WorkspaceMap, fill_polygons, transform_points
from ...labels import (
    MEDIAN_KERNEL_PX,
    REVEAL_HEIGHT_M,
    Label,
    LabelRule,
    median_filtered,
    near_surface,
    pair_valid,
    register_rule,
    splat_heights,
)
from ...model import HeightScaling
from ...registration import DEFAULT_REGISTRATION, RegistrationParams, plant_points, register
from ..base import Plant, PlantSetup, Variant, register_plant
from .scene import DracaenaParams, build_dracaena_scene

DRACAENA_PLANT_TOP = 0.45

DRACAENA = PlantSetup(
    name="dracaena",
    action_space=ActionSpace(
        region=Rect(-0.29, 0.29, -0.27, 0.27),  # 29 x 27 cells of 2 cm
        angles=tuple(k * math.pi / 4 for k in range(8)),
        z_levels=tuple(DRACAENA_PLANT_TOP - d for d in (0.225, 0.175, 0.125)),
        excluded=Rect(-0.06, 0.06, -0.06, 0.06),  # around the stem: pushing there displaces the plant
    ),
    workspace_map=WorkspaceMap(x_min=-0.6, y_min=-0.58, cols=400, rows=386, resolution=0.003, projection="top_down"),
    region_of_interest=Rect(-0.40, 0.40, -0.40, 0.40),
    clearance_z=DRACAENA_PLANT_TOP + 0.10,
)

# The tiling baseline: tangential pushes both ways from starts about TILE_SPACING_M apart on rings
# around the stem, at the lowest z; shorter ones than MIN_TANGENTIAL_LENGTH_M (clipped at the region's
# edge) are dropped.
TILE_RING_RADII_M = (0.15, 0.20, 0.25, 0.30)
TILE_SPACING_M = 0.1
MIN_RING_STARTS = 4
MIN_TANGENTIAL_LENGTH_M = 0.10
PLANT_RADIUS_M = 0.35  # the radial-spaghetti model's plant circle
SECTOR_ARC_POINTS = 32


def revealed_dracaena(
    before: MapImages,
    after: MapImages,
    wmap: WorkspaceMap,
    threshold: float = REVEAL_HEIGHT_M,
    params: RegistrationParams = DEFAULT_REGISTRATION,
) -> Label:
    """``dracaena``: height decreased by at least ``threshold`` both after aligning the plant's rigid
    wobble and without it, each difference median-filtered (paper Sec. S2.3)."""
    valid = pair_valid(before, after)
    plant_before = plant_points(before, wmap, params.min_plant_height)
    registration = register(plant_before, plant_points(after, wmap, params.min_plant_height), params)
    moved = transform_points(registration.transform, plant_before)
    aligned_drop = median_filtered(splat_heights(moved, wmap) - after.height)
    raw_drop = median_filtered(before.height - after.height)
    revealed = (aligned_drop >= threshold) & (raw_drop >= threshold) & valid
    return Label(revealed, valid, np.where(valid, aligned_drop, 0.0).astype(np.float32), registration)


@register_rule("dracaena")
class AlignedHeightDropRule(LabelRule):
    """A height decrease of at least 5 cm, with and without aligning the plant's rigid wobble."""

    regresses_height_drop = True

    def reveal(self, before, after, wmap) -> Label:
        return revealed_dracaena(before, after, wmap)

    def visible(self, maps: MapImages) -> np.ndarray:
        return near_surface(maps)


@register_plant("dracaena")
class Dracaena(Plant):
    code = 1
    setup = DRACAENA
    label_rules = ("dracaena",)
    # the authors': heights clipped to [0, 1 m] after a median over the map
    height_scaling = HeightScaling(0.0, 1.0, median_blur=MEDIAN_KERNEL_PX)
    variants = MappingProxyType(
        {
            "base": Variant(0, DracaenaParams()),
            # two months later (the paper's June -> August test): longer leaves
            "grown": Variant(1, DracaenaParams(leaf_length=(0.31, 0.44), n_leaves=30)),
        }
    )
    size_field = "n_leaves"
    default_checkpoints = MappingProxyType({"srpnet": "dracaena", "srpnet_no_image": "dracaena_no_image"})
    fast_checkpoints = MappingProxyType({"srpnet": "dracaena_fast"})
    # revealed after 10 pushes on validation seeds 70001-70003: SRPNet 0.21-0.25, tiling 0.05-0.15, random 0.07-0.10
    success_fraction = 0.2
    random_baseline_name = "Random tangential"
    spaghetti_baseline_name = "PPG w/ radial spaghetti"

    def build_scene(self, params: DracaenaParams, seed: int):
        return build_dracaena_scene(params, seed)

    def tiling_pushes(self, setup: PlantSetup) -> list[Push]:
        space = setup.action_space
        pushes = []
        for radius in TILE_RING_RADII_M:
            n = max(MIN_RING_STARTS, round(2 * math.pi * radius / TILE_SPACING_M))
            for phi in np.arange(n) * 2 * math.pi / n:
                x, y = radius * math.cos(phi), radius * math.sin(phi)
                if not space.region.contains(x, y) or (space.excluded is not None and space.excluded.contains(x, y)):
                    continue
                for theta in (phi + math.pi / 2, phi - math.pi / 2):
                    push = space.clip(Push(x, y, min(space.z_levels), theta, space.max_length))
                    if push.length >= MIN_TANGENTIAL_LENGTH_M:
                        pushes.append(push)
        return pushes

    def random_angle(self, setup: PlantSetup, x: float, y: float, rng: np.random.Generator) -> float:
        """Tangential: either way round the stem."""
        return math.atan2(y, x) + float(rng.choice([math.pi / 2, -math.pi / 2]))

    def spaghetti_mask(self, setup: PlantSetup, push: Push) -> np.ndarray:
        """Radial spaghetti: the sector of the plant circle between the push's start and end polar angles,
        if they span at most 90 degrees."""
        (x0, y0), (x1, y1) = push.start, push.end
        a0, a1 = math.atan2(y0, x0), math.atan2(y1, x1)
        span = math.remainder(a1 - a0, 2 * math.pi)
        if not 1e-6 < abs(span) <= math.pi / 2:  # a radial push sweeps no sector
            return np.zeros(setup.workspace_map.shape, dtype=bool)
        arc = a0 + np.linspace(0.0, span, SECTOR_ARC_POINTS)
        sector = [(0.0, 0.0), *zip(PLANT_RADIUS_M * np.cos(arc), PLANT_RADIUS_M * np.sin(arc), strict=True)]
        return fill_polygons(setup.workspace_map, [sector])
