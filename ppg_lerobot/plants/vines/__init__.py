"""Hanging vines in front of a board, seen face-on (paper Sec. S1): pushes are horizontal strokes at a
fixed insertion depth, and revealed space is board that becomes visible."""

from __future__ import annotations

import math
from types import MappingProxyType

import numpy as np

from ...actions import ActionSpace, Push, Rect
from ...geometry import MapImages, WorkspaceMap, fill_polygons
from ...labels import HSVRange, Label, LabelRule, near_surface, pair_valid, register_rule, revealed_height_drop
from ...model import HeightScaling
from ..base import Plant, PlantSetup, Variant, register_plant
from .scene import VinesParams, build_vines_scene

# The simulated board is blue; a real board's range comes from its calibration.
BLUE_BOARD = HSVRange(hue_min=195.0, hue_max=250.0, sat_min=0.35, val_min=0.12)

VINES = PlantSetup(
    name="vines",
    action_space=ActionSpace(
        region=Rect(-0.20, 0.20, -0.20, 0.20),
        angles=tuple(k * math.pi / 6 for k in range(7)),
        z_levels=(0.012,),  # fixed insertion: the grabber axis 12 mm in front of the board
        theta_range=(0.0, math.pi),  # never push downwards: that drags the vines and the board
    ),
    workspace_map=WorkspaceMap(x_min=-0.4, y_min=-0.4, cols=400, rows=400, resolution=0.002, projection="board"),
    region_of_interest=Rect(-0.30, 0.30, -0.30, 0.30),
    clearance_z=0.15,
)

# The tiling baseline: columns TILE_STEP_M apart from TILE_MARGIN_M inside the region's left edge, one
# more TILE_MARGIN_M inside its right edge, and TILE_ROWS rows evenly spaced strictly inside it.
TILE_STEP_M = 0.15
TILE_MARGIN_M = 0.03
TILE_ROWS = 4
GRIPPER_HALF_WIDTH = 0.045  # m; the hanging-spaghetti model shifts the push by it on its trailing side


def revealed_board(before: MapImages, after: MapImages, board: HSVRange = BLUE_BOARD) -> Label:
    """``vines_all``: the board became visible."""
    valid = pair_valid(before, after)
    return Label(board.mask(after.rgb) & ~board.mask(before.rgb) & valid, valid)


@register_rule("vines_all")
class BoardColourRule(LabelRule):
    """Board colour visible after the push and not before."""

    def reveal(self, before, after, wmap) -> Label:
        return revealed_board(before, after)

    def visible(self, maps: MapImages) -> np.ndarray:
        return BLUE_BOARD.mask(maps.rgb) & maps.valid


@register_rule("vines_5cm")
class HeightDropRule(LabelRule):
    """The surface seen at a pixel moved back by more than 5 cm."""

    def reveal(self, before, after, wmap) -> Label:
        return revealed_height_drop(before, after)

    def visible(self, maps: MapImages) -> np.ndarray:
        return near_surface(maps)


@register_plant("vines")
class Vines(Plant):
    code = 0
    setup = VINES
    label_rules = ("vines_all", "vines_5cm")
    height_scaling = HeightScaling(-0.05, 0.25)  # the authors': heights clipped to [-5 cm, 20 cm]
    variants = MappingProxyType(
        {
            "base": Variant(0, VinesParams()),
            "sparse": Variant(1, VinesParams(n_vines=20)),
            "separated": Variant(2, VinesParams(layout="separated")),
        }
    )
    size_field = "n_vines"
    default_checkpoints = MappingProxyType({"srpnet": "vines", "srpnet_no_image": "vines_no_image"})
    fast_checkpoints = MappingProxyType({"srpnet": "vines_fast"})
    # revealed after 10 pushes on validation seeds 70001-70003: SRPNet 0.31-0.36, tiling 0.19-0.27, random 0.15-0.29
    success_fraction = 0.3
    random_baseline_name = "Random horizontal"
    spaghetti_baseline_name = "PPG w/ hanging spaghetti"

    def build_scene(self, params: VinesParams, seed: int):
        return build_vines_scene(params, seed)

    def tiling_pushes(self, setup: PlantSetup) -> list[Push]:
        """Horizontal pushes on a tile grid, all to the right except the last column, which pushes left."""
        space = setup.action_space
        r = space.region
        xs = [*np.arange(r.x_min + TILE_MARGIN_M, r.x_max - TILE_MARGIN_M, TILE_STEP_M), r.x_max - TILE_MARGIN_M]
        ys = np.linspace(r.y_min, r.y_max, TILE_ROWS + 2)[1:-1]
        pushes = []
        for i, x in enumerate(xs):
            theta = math.pi if i == len(xs) - 1 else 0.0
            pushes += [Push(x, y, space.z_levels[0], theta, space.length_limit(x, y, theta)) for y in ys]
        return pushes

    def random_angle(self, setup: PlantSetup, x: float, y: float, rng: np.random.Generator) -> float:
        """Horizontal: right or left."""
        return float(rng.choice([0.0, math.pi]))

    def spaghetti_mask(self, setup: PlantSetup, push: Push) -> np.ndarray:
        """ "Hanging spaghetti": vines hang from the top, so a push drags everything above its path: the
        triangle (x_start, top of the region), (x_end, y_end), (x_start, y_end), and everything below y_end
        between x_start and x_end, with the start moved back by half the gripper width."""
        (x0, _), (x1, y1) = push.start, push.end
        direction = 1.0 if x1 >= x0 else -1.0
        x0 = x0 - direction * GRIPPER_HALF_WIDTH
        top, bottom = setup.region_of_interest.y_max, setup.region_of_interest.y_min
        return fill_polygons(
            setup.workspace_map,
            [[(x0, top), (x1, y1), (x0, y1)], [(x0, y1), (x1, y1), (x1, bottom), (x0, bottom)]],
        )
