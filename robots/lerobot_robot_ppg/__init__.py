"""LeRobot plugins of ppg-lerobot: the simulated plant robot, a Franka arm, RGB-D cameras and the random-push
teleoperator. LeRobot imports this package in every CLI; it registers the configs only, and LeRobot loads
each device class (and MuJoCo or franky with it) from the module beside its config when it makes one."""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING

from .config_ppg_franka import PPGFrankaRobotConfig
from .config_ppg_sim import PPGSimRobotConfig
from .config_random_push import RandomPushTeleopConfig
from .config_rgbd_camera import RealSenseRGBDCameraConfig, ReplayRGBDCameraConfig

if TYPE_CHECKING:
    from .ppg_franka import PPGFrankaRobot
    from .ppg_sim import PPGSimRobot
    from .random_push import RandomPushTeleop
    from .rgbd_camera import RealSenseRGBDCamera, ReplayRGBDCamera

_DEVICES = {
    "PPGFrankaRobot": ".ppg_franka",
    "PPGSimRobot": ".ppg_sim",
    "RandomPushTeleop": ".random_push",
    "RealSenseRGBDCamera": ".rgbd_camera",
    "ReplayRGBDCamera": ".rgbd_camera",
}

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


def __getattr__(name: str):
    if name in _DEVICES:
        return getattr(importlib.import_module(_DEVICES[name], __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
