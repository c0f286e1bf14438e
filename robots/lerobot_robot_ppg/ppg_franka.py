from __future__ import annotations

import logging
from collections.abc import Mapping

import numpy as np
from lerobot.robots import Robot
from lerobot.utils.decorators import check_if_already_connected, check_if_not_connected

from ppg_lerobot.actions import Push
from ppg_lerobot.arm import ArmCalibration, UnsafeMotion
from ppg_lerobot.features import (
    NO_PUSH_LOAD,
    SceneState,
    action_features,
    is_state_command,
    observation_features,
    to_observation,
)
from ppg_lerobot.geometry import CameraModel, board_lookup, capsule_footprint, make_workspace_maps
from ppg_lerobot.plants import plant_setup

from .arm_load import push_load_from_motion
from .config_ppg_franka import PPGFrankaRobotConfig
from .devices import NothingToCalibrate, log_clipping
from .franka_arm import ArmFault, ArmUntrusted, Dynamics, FrankaArm, MotionReport, import_franky
from .rgbd_camera import RGBDCamera, make_rgbd_camera
from .stopping import stop_like_ctrl_c_on_sigterm

logger = logging.getLogger(__name__)
REAL_PLANT_VARIANT_CODE = 0  # a real plant is no simulated variant; datasets store 0

TOOL_MASK_LENGTH_M = 0.30  # how much of the tool (from the tip along +z) is masked out of the image


class PushFailed(RuntimeError):
    """A push did not complete on the arm; it is not recorded as executed."""


class PPGFrankaRobot(NothingToCalibrate, Robot):
    """A Franka arm pushing a real plant, seen by an RGB-D camera; the same features as ``ppg_sim``.

    ``send_action`` runs the whole primitive as one blocking franky waypoint motion: from home to above
    the start, insert, push, retract, and back home (out of the camera's view), every target checked
    against the calibration's safety envelope first. A push outside the (envelope-restricted) action
    space is clipped to the nearest feasible one, and ``send_action`` returns what was executed.
    """

    config_class = PPGFrankaRobotConfig
    name = "ppg_franka"

    def __init__(self, config: PPGFrankaRobotConfig):
        super().__init__(config)
        self.config = config
        self.calibration = ArmCalibration.load(config.calibration_path)
        if self.calibration.workspace_from_camera is None:
            raise ValueError(f"{config.calibration_path} has no workspace_from_camera; calibrate the camera first")
        self.setup = self.calibration.restrict(plant_setup(config.plant, config.excluded_rect))
        self.camera: RGBDCamera = make_rgbd_camera(config.camera)
        self.cameras = {"camera": self.camera}
        dynamics = Dynamics(config.velocity_factor, config.acceleration_factor, config.jerk_factor)
        self.arm = FrankaArm(config.robot_ip, self.calibration, dynamics, config.realtime, config.waypoint_tolerance_m)
        self.camera_model: CameraModel | None = None
        self._board = None
        self.trial = 0
        self.push_index = 0
        self.last_report: MotionReport | None = None
        self.last_push_load = NO_PUSH_LOAD

    @property
    def observation_features(self) -> dict:
        wmap, camera = self.setup.workspace_map, self.camera
        return observation_features(
            wmap, camera.height, camera.width, self.config.publish_camera, self.config.record_push_load
        )

    @property
    def action_features(self) -> dict:
        return action_features()

    @property
    def is_connected(self) -> bool:
        return self.arm.is_connected and self.camera.is_connected

    @check_if_already_connected
    def connect(self, calibrate: bool = True) -> None:
        if self.config.stop_on_sigterm:  # a killed recording keeps its finished episodes
            stop_like_ctrl_c_on_sigterm()
        self.camera.connect()
        self.camera_model = self.camera.intrinsics.camera_model(self.calibration.workspace_from_camera)
        if self.setup.workspace_map.projection == "board":
            self._board = board_lookup(self.camera_model, self.setup.workspace_map)
        self.arm.connect()
        self._go_home()
        self.trial, self.push_index, self.last_push_load = 0, 0, NO_PUSH_LOAD

    def _go_home(self) -> None:
        """Up to clearance height where the tool is, then home: never sweeps through the plant."""
        tip = self.arm.tip()
        up = [tip[0], tip[1], max(tip[2], self.setup.clearance_z)]
        self.arm.move_tip_through(np.array([up, self.calibration.home]))

    @check_if_not_connected
    def get_observation(self) -> dict:
        frame = self.camera.read_rgbd()
        tip = self.arm.tip()
        occluded = capsule_footprint(
            self.camera_model, tip, tip + np.array([0.0, 0.0, TOOL_MASK_LENGTH_M]), self.config.tool_radius
        )
        maps, _ = make_workspace_maps(
            frame.rgb, frame.depth, self.camera_model, self.setup.workspace_map, occluded, self._board
        )
        state = SceneState(
            tool_position=tip,
            plant_code=self.setup.plant.code,
            variant_code=REAL_PLANT_VARIANT_CODE,
            scene_seed=self.trial,
            push_index=self.push_index,
            last_push_load=self.last_push_load if self.config.record_push_load else None,
        )
        raw = (frame.rgb, frame.depth) if self.config.publish_camera else (None, None)
        return to_observation(maps, self.setup.workspace_map, state, *raw)

    @check_if_not_connected
    def send_action(self, action: Mapping) -> dict:
        if is_state_command(action):
            # lerobot-rollout's return-to-initial-position sends state dicts: go home
            self._run(None, self._go_home)
            return dict(action)
        push = Push.from_action(action)
        if push.is_end_of_trial:
            self._run(None, self._go_home)
            if self.push_index:
                self.trial += 1
                self.push_index, self.last_push_load = 0, NO_PUSH_LOAD
                logger.info("Trial %d ended; reset the plant now if the next trial needs a fresh one", self.trial)
            return push.to_action()
        executed = self.setup.action_space.clip(push)
        log_clipping(push, executed)
        logger.info("Pushing %s", executed)
        waypoints = self.calibration.primitive(executed, self.setup)
        report = self.last_report = self._run(executed, lambda: self.execute(waypoints))
        self.push_index += 1
        self.last_push_load = push_load_from_motion(
            report.trace, report.ee_positions, report.external_force_n, waypoints
        )
        errors = ", ".join(f"{e * 1000:.2f}" for e in report.waypoint_errors_m)
        logger.info(
            "Push executed in %.2f s; waypoint errors %s mm; felt up to %.1f N",
            report.duration_s,
            errors,
            self.last_push_load[0],
        )
        worst = float(np.max(report.waypoint_errors_m))
        if worst > self.config.tracking_warning_m:
            logger.warning(
                "The push %s tracked at %.2f mm, worse than %.1f mm (--robot.tracking_warning_m, the reach "
                "check's limit): the arm does not track well there; check the envelope with "
                "ppg-franka-check-reach, and shrink it if the check fails",
                executed,
                worst * 1000,
                self.config.tracking_warning_m * 1000,
            )
        return executed.to_action()

    def execute(self, waypoints: np.ndarray) -> MotionReport:
        """A feasible push's primitive (its waypoints), from home and back home, as one blocking motion."""
        return self.arm.run_push(waypoints, self.config.push_speed_factor)

    def _run(self, push: Push | None, motion):
        """Run a motion; on a fault recover, retract, check that the arm tracks again, and raise an error
        that says what happened. An arm that fails the check refuses every later motion."""
        franky = import_franky()
        what = f"The push {push}" if push is not None else "A move home"
        try:
            return motion()
        except UnsafeMotion:
            raise
        except ArmUntrusted as err:
            raise PushFailed(f"{what} was refused: {err}") from err
        except (ArmFault, franky.Exception, RuntimeError) as err:
            try:
                outcome = self.arm.recover(self.setup.clearance_z, err)
                outcome += "; " + self.arm.verify_tracking(self.calibration.home, self.config.tracking_check_m)
            except ArmFault as recovery_error:
                outcome = str(recovery_error)
            raise PushFailed(
                f"{what} failed on the Franka at {self.config.robot_ip}: {err}. Then {outcome}. "
                "The push was not recorded as executed; episodes saved before it are kept."
            ) from err

    @check_if_not_connected
    def disconnect(self) -> None:
        try:
            if self.arm.is_connected:
                self._go_home()
        except Exception as err:  # disconnecting after a fault must not hide the fault
            logger.warning("Could not move the Franka home while disconnecting: %s", err)
        self.arm.disconnect()
        self.camera.disconnect()
