from __future__ import annotations

from dataclasses import dataclass, field

from lerobot.cameras import CameraConfig
from lerobot.robots import RobotConfig

from ppg_lerobot.plants import plant_setup

from .config_ppg_robot import PPGRobotConfig
from .config_rgbd_camera import RealSenseRGBDCameraConfig


@RobotConfig.register_subclass("ppg_franka")
@dataclass
class PPGFrankaRobotConfig(PPGRobotConfig):
    """A Franka arm (franky-control) with an RGB-D camera: one action is one push, as on ``ppg_sim``.

    ``calibration_path`` is the set-up's calibration file (``ppg_lerobot.arm``): workspace frame <-> robot
    base, the safety envelope, the home position and the camera pose. See docs/franka.md.
    """

    robot_ip: str = "172.16.0.2"
    plant: str = "vines"  # vines | dracaena
    calibration_path: str = ""
    camera: CameraConfig = field(default_factory=RealSenseRGBDCameraConfig)
    # franky's relative dynamics factors for the whole primitive, and the insert + push segments' share
    velocity_factor: float = 0.2
    acceleration_factor: float = 0.1
    jerk_factor: float = 0.1
    push_speed_factor: float = 0.5
    waypoint_tolerance_m: float = 0.005  # a waypoint missed by more is a fault
    tracking_check_m: float = 0.001  # after a recovery, home and a check motion must track this well
    # A push whose waypoints the arm missed by more is warned about (once per push): the reach check's own
    # limit, so that a place the check did not sample and the arm does not track there is not silent
    tracking_warning_m: float = 0.001
    realtime: bool = True  # false only for franky-sim or bench tests on a kernel without PREEMPT_RT
    excluded_rect: list[float] | None = None  # as on ppg_sim: where no push may start
    tool_radius: float = 0.03  # the tool's footprint, masked out of the camera image (m)

    def __post_init__(self):
        super().__post_init__()
        if not self.calibration_path:
            raise ValueError("The Franka robot needs --robot.calibration_path=<calibration JSON>; see docs/franka.md")
        plant_setup(self.plant, self.excluded_rect)
        if not 0.0 < self.push_speed_factor <= 1.0:
            raise ValueError(f"push_speed_factor must be in (0, 1], got {self.push_speed_factor}")
        for name in ("waypoint_tolerance_m", "tracking_check_m", "tracking_warning_m"):
            if getattr(self, name) <= 0:
                raise ValueError(f"{name} must be positive, got {getattr(self, name)}")
