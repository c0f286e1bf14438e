from __future__ import annotations

import logging
from collections.abc import Mapping

from lerobot.robots import Robot
from lerobot.utils.decorators import check_if_already_connected, check_if_not_connected

from ppg_lerobot.actions import Push
from ppg_lerobot.features import (
    NO_PUSH_LOAD,
    PUSH_LOAD_NAMES,
    SceneState,
    action_features,
    is_state_command,
    observation_features,
    to_observation,
)
from ppg_lerobot.plants import plant_setup
from ppg_lerobot.sim import PlantSim

from .config_ppg_sim import PPGSimRobotConfig
from .devices import NothingToCalibrate, log_clipping
from .stopping import stop_like_ctrl_c_on_sigterm

logger = logging.getLogger(__name__)


class PPGSimRobot(NothingToCalibrate, Robot):
    """A kinematic grabber pushing a simulated plant, seen by a simulated RGB-D camera."""

    config_class = PPGSimRobotConfig
    name = "ppg_sim"

    def __init__(self, config: PPGSimRobotConfig):
        super().__init__(config)
        self.config = config
        self.cameras = {}
        self.setup = plant_setup(config.sim.plant, config.sim.excluded_rect)
        self.scene_codes = self.setup.plant.scene_codes(config.sim.variant)
        self.sim: PlantSim | None = None
        self.trial = 0
        self.push_index = 0
        self.last_push_load = NO_PUSH_LOAD

    @property
    def observation_features(self) -> dict:
        sim = self.config.sim
        return observation_features(
            self.setup.workspace_map,
            sim.camera_height,
            sim.camera_width,
            self.config.publish_camera,
            self.config.record_push_load,
        )

    @property
    def action_features(self) -> dict:
        return action_features()

    @property
    def is_connected(self) -> bool:
        return self.sim is not None

    @check_if_already_connected
    def connect(self, calibrate: bool = True) -> None:
        if self.config.stop_on_sigterm:  # a killed recording keeps its finished episodes
            stop_like_ctrl_c_on_sigterm()
        self.sim = PlantSim(self.config.sim)
        self.trial, self.push_index, self.last_push_load = 0, 0, NO_PUSH_LOAD
        logger.info("Simulated %s (%s) ready, seed %d", self.config.sim.plant, self.config.sim.variant, self.sim.seed)

    @property
    def camera(self):
        """Intrinsics and extrinsics (workspace frame) of the simulated camera."""
        return self.sim.camera

    def new_plant(self, seed: int | None = None) -> None:
        """Replace the plant: by default the next trial's seed (or the same one for fixed-seed trials)."""
        self.trial += 1
        if seed is None:
            first = self.config.sim.seed
            seed = first + self.trial if self.config.new_plant_each_trial else first
        self.sim.reset(seed)
        self.push_index, self.last_push_load = 0, NO_PUSH_LOAD

    @check_if_not_connected
    def get_observation(self) -> dict:
        seen = self.sim.observe()
        state = SceneState(
            tool_position=seen.tool_position,
            plant_code=self.scene_codes[0],
            variant_code=self.scene_codes[1],
            scene_seed=self.sim.seed,
            push_index=self.push_index,
            last_push_load=self.last_push_load if self.config.record_push_load else None,
        )
        raw = (seen.camera_rgb, seen.camera_depth) if self.config.publish_camera else (None, None)
        return to_observation(seen.maps, self.setup.workspace_map, state, *raw)

    @check_if_not_connected
    def send_action(self, action: Mapping) -> dict:
        if is_state_command(action):
            # lerobot-rollout's return-to-initial-position sends state dicts: park the tool
            self.sim.park()
            return dict(action)
        push = Push.from_action(action)
        if push.is_end_of_trial:
            self.sim.park()
            if self.push_index:  # a trial without pushes has nothing to reset
                self.new_plant()
            return push.to_action()
        result = self.sim.push(push)
        self.push_index += 1
        self.last_push_load = tuple(getattr(result.load, name) for name in PUSH_LOAD_NAMES)
        log_clipping(push, result.executed)
        if result.reflex:
            logger.warning(
                "Push %s stopped at the contact limit (%.0f N > --robot.sim.tool_force_limit_n=%g N) and retracted",
                [round(float(v), 3) for v in result.executed.to_array()],
                result.load.peak_force_n,
                self.sim.config.tool_force_limit_n,
            )
        return result.executed.to_action()

    @check_if_not_connected
    def disconnect(self) -> None:
        self.sim.close()
        self.sim = None
