"""LeRobot plugins of ppg-lerobot. Importing this package registers them with LeRobot's CLIs."""

from .config_ppg_sim import PPGSimRobotConfig
from .config_random_push import RandomPushTeleopConfig
from .ppg_sim import PPGSimRobot
from .random_push import RandomPushTeleop

__all__ = ["PPGSimRobot", "PPGSimRobotConfig", "RandomPushTeleop", "RandomPushTeleopConfig"]
