"""The two plant set-ups of the paper: action space, workspace map and region of interest of each.

These are the paper's nominal values (Sec. S1.1, S2.1). The simulator uses them as they are; a real robot
takes them as defaults and may override them from its calibration.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from functools import cached_property

import numpy as np

from .actions import ActionSpace, Rect
from .geometry import WorkspaceMap


@dataclass(frozen=True)
class PlantSetup:
    name: str
    action_space: ActionSpace
    workspace_map: WorkspaceMap
    region_of_interest: Rect  # where revealed space is counted
    clearance_z: float  # tool height at which it is clear of the plant (approach and retract)
    label_rule: str  # the default rule of ppg_lerobot.labels
    crop_size: int = 200  # SRPNet's crop, in map pixels

    @property
    def plant_index(self) -> int:
        return list(PLANTS).index(self.name)

    @cached_property
    def roi_mask(self) -> np.ndarray:
        r = self.region_of_interest
        return self.workspace_map.rect_mask(r.x_min, r.x_max, r.y_min, r.y_max)

    def area_cm2(self, mask: np.ndarray) -> float:
        """Area of the map pixels of ``mask`` that lie in the region of interest."""
        return float(np.count_nonzero(mask & self.roi_mask)) * self.workspace_map.pixel_area_cm2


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
    label_rule="vines_all",
)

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
    label_rule="dracaena",
)

PLANTS: dict[str, PlantSetup] = {"vines": VINES, "dracaena": DRACAENA}


def plant_setup(name: str, excluded_rect: list[float] | tuple[float, ...] | None = None) -> PlantSetup:
    """A plant's set-up; ``excluded_rect`` = (x_min, x_max, y_min, y_max) replaces the rectangle in which
    no push may start (the Dracaena's stem), an empty sequence removes it."""
    try:
        setup = PLANTS[name]
    except KeyError:
        raise ValueError(f"Unknown plant {name!r}; choose one of {sorted(PLANTS)}") from None
    if excluded_rect is None:
        return setup
    if len(excluded_rect) not in (0, 4):
        raise ValueError(f"excluded_rect needs x_min, x_max, y_min, y_max in metres, got {list(excluded_rect)}")
    excluded = Rect(*(float(v) for v in excluded_rect)) if excluded_rect else None
    return replace(setup, action_space=replace(setup.action_space, excluded=excluded))
