"""LeRobot plugins of ppg-lerobot. Importing this package registers them with LeRobot's CLIs."""

from .config_ppg_franka import PPGFrankaRobotConfig
from .config_ppg_sim import PPGSimRobotConfig
from .config_random_push import RandomPushTeleopConfig
from .config_rgbd_camera import RealSenseRGBDCameraConfig, ReplayRGBDCameraConfig
from .env_ppg_sim import PPGRevealEnv, PPGSimEnvConfig
from .ppg_franka import PPGFrankaRobot
from .ppg_sim import PPGSimRobot
from .random_push import RandomPushTeleop
from .rgbd_camera import RealSenseRGBDCamera, ReplayRGBDCamera

__all__ = [
    "PPGFrankaRobot",
    "PPGFrankaRobotConfig",
    "PPGRevealEnv",
    "PPGSimEnvConfig",
    "PPGSimRobot",
    "PPGSimRobotConfig",
    "RandomPushTeleop",
    "RandomPushTeleopConfig",
    "RealSenseRGBDCamera",
    "RealSenseRGBDCameraConfig",
    "ReplayRGBDCamera",
    "ReplayRGBDCameraConfig",
]
