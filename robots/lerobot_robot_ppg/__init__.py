"""LeRobot plugins of ppg-lerobot. Importing this package registers them with LeRobot's CLIs."""

from .config_ppg_sim import PPGSimRobotConfig
from .config_random_push import RandomPushTeleopConfig
from .env_ppg_sim import PPGRevealEnv, PPGSimEnvConfig
from .ppg_sim import PPGSimRobot
from .random_push import RandomPushTeleop

__all__ = [
    "PPGRevealEnv",
    "PPGSimEnvConfig",
    "PPGSimRobot",
    "PPGSimRobotConfig",
    "RandomPushTeleop",
    "RandomPushTeleopConfig",
]
