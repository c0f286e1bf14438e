"""What the simulator hands out and keeps: an observation, the ground truth, a push's result, a
snapshot of the scene, and a push's progress through its phases."""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from ..actions import Push
from ..geometry import CameraModel, MapImages
from .plant_load import PlantLoad


@dataclass
class SceneObservation:
    camera_rgb: np.ndarray  # (H, W, 3) uint8
    camera_depth: np.ndarray  # (H, W) float32 metres along the optical axis, 0 = no reading
    camera: CameraModel
    maps: MapImages
    tool_position: np.ndarray  # (3,) tool tip, workspace frame
    # The maps of the exact frames, before the sensor model (``observe(with_exact_maps=True)``); ``maps``
    # itself when the sensor is off. Measurement only: what a method sees is ``maps``.
    exact_maps: MapImages | None = None


@dataclass
class GroundTruth:
    camera_classes: np.ndarray  # (H, W) uint8: CLASS_OTHER / SURFACE / PLANT / ROBOT
    map_classes: np.ndarray  # (rows, cols) uint8, resampled like the observation's maps
    plant_pose: np.ndarray | None  # workspace_from_plant 4x4 for plants that wobble


@dataclass
class PushResult:
    executed: Push
    physics_steps: int
    awake_trees: int  # kinematic trees still awake when the after-image is taken (0 = at rest)
    tool_min: np.ndarray  # bounding box of every tool position commanded during the push (workspace)
    tool_max: np.ndarray
    load: PlantLoad  # what the push did to the plant: peak contact force, work, largest bend
    reflex: bool = False  # stopped where the tool pressed harder than the config's tool_force_limit_n


@dataclass
class ToolMove:
    """One push's progress through its phases: the physics steps taken of all it plans, the plant's
    wobble on its way, the trees it woke, the tool's extent, and whether a reflex stopped it."""

    steps_total: int
    wobble_from: np.ndarray
    wobble_to: np.ndarray
    held: np.ndarray
    steps: int = 0
    reflex: bool = False
    tool_min: np.ndarray | None = None
    tool_max: np.ndarray | None = None

    def __post_init__(self):
        self.wobble_now = self.wobble_to  # where a push that wobbles nothing leaves the plant


@dataclass
class SimSnapshot:
    seed: int
    data: mujoco.MjData
    tool_position: np.ndarray
    wobble: np.ndarray
    wobble_rng_state: dict
    observations: int  # the sensor model's draws so far: a replay sees the same errors
