"""LeRobot plugins of ppg-lerobot: the simulated plant robot, a Franka arm, RGB-D cameras and the random-push
teleoperator. LeRobot imports this package in every CLI; it registers the configs only, and LeRobot loads
each device class (and MuJoCo or franky with it) from the module beside its config when it makes one."""

from __future__ import annotations

from typing import TYPE_CHECKING

from ppg_lerobot.lazy import lazy_exports

from .config_ppg_franka import PPGFrankaRobotConfig
from .config_ppg_sim import PPGSimRobotConfig
from .config_random_push import RandomPushTeleopConfig
from .config_rgbd_camera import RealSenseRGBDCameraConfig, ReplayRGBDCameraConfig

if TYPE_CHECKING:
    from .ppg_franka import PPGFrankaRobot
    from .ppg_sim import PPGSimRobot
    from .random_push import RandomPushTeleop
    from .rgbd_camera import RealSenseRGBDCamera, ReplayRGBDCamera

__getattr__ = lazy_exports(
    __name__,
    {
        "PPGFrankaRobot": ".ppg_franka",
        "PPGSimRobot": ".ppg_sim",
        "RandomPushTeleop": ".random_push",
        "RealSenseRGBDCamera": ".rgbd_camera",
        "ReplayRGBDCamera": ".rgbd_camera",
    },
)

__all__ = [
    "PPGFrankaRobot",
    "PPGFrankaRobotConfig",
    "PPGSimRobot",
    "PPGSimRobotConfig",
    "RandomPushTeleop",
    "RandomPushTeleopConfig",
    "RealSenseRGBDCamera",
    "RealSenseRGBDCameraConfig",
    "ReplayRGBDCamera",
    "ReplayRGBDCameraConfig",
]
