"""A third plant that exists only in the tests: a few short ivy strands on a small wall, on its own
(coarser, smaller) workspace map, with its own label rule, variants and tiling pattern. Importing this
module registers it; nothing else in the project knows it."""

from __future__ import annotations

import math
from types import MappingProxyType

import numpy as np

from ppg_lerobot.actions import ActionSpace, Push, Rect
from ppg_lerobot.geometry import MapImages, WorkspaceMap
from ppg_lerobot.labels import Label, LabelRule, near_surface, pair_valid, register_rule
from ppg_lerobot.model import HeightScaling
from ppg_lerobot.plants import Plant, PlantSetup, Variant, register_plant
from ppg_lerobot.plants.vines import BLUE_BOARD
from ppg_lerobot.plants.vines.scene import VinesParams, build_vines_scene

IVY_DROP_M = 0.02  # the toy rule: board seen, or the surface 2 cm further back

TOY_IVY = PlantSetup(
    name="toy_ivy",
    action_space=ActionSpace(
        region=Rect(-0.10, 0.10, -0.10, 0.10), angles=(0.0, math.pi), z_levels=(0.012,), cell=0.04
    ),
    workspace_map=WorkspaceMap(x_min=-0.3, y_min=-0.3, cols=200, rows=200, resolution=0.003, projection="board"),
    region_of_interest=Rect(-0.25, 0.25, -0.25, 0.25),
    clearance_z=0.15,
    crop_size=100,
)


@register_rule("toy_ivy_board_or_drop")
class BoardOrDropRule(LabelRule):
    def reveal(self, before: MapImages, after: MapImages, wmap: WorkspaceMap) -> Label:
        valid = pair_valid(before, after)
        board = BLUE_BOARD.mask(after.rgb) & ~BLUE_BOARD.mask(before.rgb)
        return Label((board | (before.height - after.height > IVY_DROP_M)) & valid, valid)

    def visible(self, maps: MapImages) -> np.ndarray:
        return (BLUE_BOARD.mask(maps.rgb) & maps.valid) | near_surface(maps, IVY_DROP_M)


@register_plant("toy_ivy")
class ToyIvy(Plant):
    code = 100
    setup = TOY_IVY
    label_rules = ("toy_ivy_board_or_drop",)
    height_scaling = HeightScaling(-0.02, 0.1)
    variants = MappingProxyType(
        {
            "short": Variant(0, VinesParams(n_vines=4, length=(0.25, 0.35), rail_height=0.2, span=0.12)),
            "long": Variant(1, VinesParams(n_vines=4, length=(0.35, 0.45), rail_height=0.2, span=0.12)),
        }
    )
    size_field = "n_vines"

    def build_scene(self, params: VinesParams, seed: int):
        return build_vines_scene(params, seed)

    def tiling_pushes(self, setup: PlantSetup) -> list[Push]:
        """Two rows of pushes to the right, from the region's left edge."""
        space = setup.action_space
        return [Push(space.region.x_min, y, space.z_levels[0], 0.0, space.max_length) for y in (-0.05, 0.05)]
