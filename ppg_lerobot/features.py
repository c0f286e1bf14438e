"""The observation and action layout shared by every ppg robot (simulated or real), the datasets and the
policy: the one place feature keys are spelled, on LeRobot's own constants.

A LeRobot frame is one push: its observation is the scene before the push, its action the push.
- Scalars (all named ``*.pos``, since ``lerobot-rollout`` only carries such keys):
  ``tool_{x,y,z}.pos``: the tool tip in the workspace frame (m);
  ``scene_plant.pos``: the plant's fixed code (the table in ``ppg_lerobot.plants``);
  ``scene_variant.pos``: the simulated variant's fixed code (0 on a real robot);
  ``scene_seed.pos``: seed of the simulated plant (the trial counter on a real robot);
  ``push_index.pos``: pushes executed on this plant since it was (re)set;
  with the robot's ``record_push_load``, ``last_push_peak_force_n.pos``, ``last_push_work_mj.pos`` and
  ``last_push_peak_bend_deg.pos``: what the push before this observation did to the plant (its peak
  tool-plant contact force in N, the work the tool put in, in mJ, the largest bend of a plant joint in
  degrees; 0 before a plant's first push). ``ppg-label`` gives each labelled push its own as
  ``observation.push_load``.
- Images: ``camera_rgb`` / ``camera_depth`` (raw RGB-D, depth in metres) and ``map_rgb`` / ``map_depth``
  (the workspace map; ``map_depth`` is the height published as depth below a virtual plane, and 0
  marks invalid pixels: no reading, or occluded by the robot).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from lerobot.utils.constants import ACTION, OBS_IMAGES, OBS_STATE, OBS_STR

from .actions import ACTION_NAMES
from .geometry import MapImages, WorkspaceMap

# Keys of a robot's observation dict
TOOL_KEYS = ("tool_x.pos", "tool_y.pos", "tool_z.pos")
SCENE_PLANT, SCENE_VARIANT, SCENE_SEED, PUSH_INDEX = (
    "scene_plant.pos",
    "scene_variant.pos",
    "scene_seed.pos",
    "push_index.pos",
)
SCENE_KEYS = (SCENE_PLANT, SCENE_VARIANT, SCENE_SEED, PUSH_INDEX)
STATE_KEYS = TOOL_KEYS + SCENE_KEYS
# What a push did to the plant: sim.plant_load.PlantLoad's fields (peak force N, work mJ, peak bend deg);
# a robot that records it observes the previous push's as PUSH_LOAD_KEYS
PUSH_LOAD_NAMES = ("peak_force_n", "work_mj", "peak_bend_deg")
PUSH_LOAD_KEYS = tuple(f"last_push_{name}.pos" for name in PUSH_LOAD_NAMES)
NO_PUSH_LOAD = (0.0, 0.0, 0.0)  # what a robot observes before a plant's first push
CAMERA_RGB, CAMERA_DEPTH, MAP_RGB, MAP_DEPTH = "camera_rgb", "camera_depth", "map_rgb", "map_depth"

# Keys of a dataset frame and a policy batch
STATE = OBS_STATE
ACTION_KEY = ACTION
MAP_RGB_KEY = f"{OBS_IMAGES}.{MAP_RGB}"
MAP_DEPTH_KEY = f"{OBS_IMAGES}.{MAP_DEPTH}"
CAMERA_RGB_KEY = f"{OBS_IMAGES}.{CAMERA_RGB}"
CAMERA_DEPTH_KEY = f"{OBS_IMAGES}.{CAMERA_DEPTH}"
# The labels ppg-label adds, under ``observation.`` as the design asks
REVEALED = f"{OBS_STR}.revealed"
REVEALED_VALID = f"{OBS_STR}.revealed_valid"
HEIGHT_DROP = f"{OBS_STR}.height_drop"
LABEL_KEYS = (REVEALED, REVEALED_VALID, HEIGHT_DROP)
# A labelled push's own load (PUSH_LOAD_NAMES), from its after-frame's PUSH_LOAD_KEYS
PUSH_LOAD = f"{OBS_STR}.push_load"


@dataclass
class SceneState:
    """The scalar part of an observation."""

    tool_position: np.ndarray
    plant_code: int
    variant_code: int
    scene_seed: int
    push_index: int
    last_push_load: tuple[float, float, float] | None = None  # PUSH_LOAD_KEYS' values, where recorded

    def to_dict(self) -> dict[str, float]:
        values = (
            *np.asarray(self.tool_position, dtype=float),
            self.plant_code,
            self.variant_code,
            self.scene_seed,
            self.push_index,
        )
        state = dict(zip(STATE_KEYS, (float(v) for v in values), strict=True))
        if self.last_push_load is not None:
            state.update(zip(PUSH_LOAD_KEYS, (float(v) for v in self.last_push_load), strict=True))
        return state


def observation_features(
    wmap: WorkspaceMap, camera_height: int, camera_width: int, with_camera: bool = True, with_push_load: bool = False
) -> dict:
    features: dict = dict.fromkeys(STATE_KEYS + (PUSH_LOAD_KEYS if with_push_load else ()), float)
    if with_camera:
        features[CAMERA_RGB] = (camera_height, camera_width, 3)
        features[CAMERA_DEPTH] = (camera_height, camera_width, 1)
    features[MAP_RGB] = (wmap.rows, wmap.cols, 3)
    features[MAP_DEPTH] = (wmap.rows, wmap.cols, 1)
    return features


def action_features() -> dict:
    return dict.fromkeys(ACTION_NAMES, float)


def is_state_command(action: Mapping) -> bool:
    """A dict of state keys and no push keys: lerobot-rollout's return-to-initial-position command,
    which a ppg robot answers by parking its tool instead of pushing."""
    return bool(action) and not any(k in action for k in ACTION_NAMES) and set(action) <= set(STATE_KEYS)


def to_observation(
    maps: MapImages,
    wmap: WorkspaceMap,
    state: SceneState,
    camera_rgb: np.ndarray | None = None,
    camera_depth: np.ndarray | None = None,
) -> dict:
    obs = state.to_dict()
    if camera_rgb is not None:
        obs[CAMERA_RGB] = camera_rgb
        obs[CAMERA_DEPTH] = np.asarray(camera_depth, dtype=np.float32)[..., None]
    obs[MAP_RGB] = maps.rgb
    obs[MAP_DEPTH] = wmap.height_to_depth(maps.height, maps.valid)[..., None]
    return obs


def maps_from_observation(obs: Mapping, wmap: WorkspaceMap) -> MapImages:
    """The workspace maps of an observation dict, naming what is missing or malformed."""
    missing = [k for k in (MAP_RGB, MAP_DEPTH) if k not in obs]
    if missing:
        raise ValueError(f"Observation lacks the workspace map streams {missing}")
    rgb = np.asarray(obs[MAP_RGB])
    if rgb.shape != (*wmap.shape, 3):
        raise ValueError(f"{MAP_RGB} must be {(*wmap.shape, 3)} for this plant's map, got {rgb.shape}")
    height, valid = wmap.depth_to_height(obs[MAP_DEPTH])
    if height.shape != wmap.shape:
        raise ValueError(f"{MAP_DEPTH} must be {wmap.shape} for this plant's map, got {height.shape}")
    return MapImages(rgb=rgb.astype(np.uint8), height=height, valid=valid)
