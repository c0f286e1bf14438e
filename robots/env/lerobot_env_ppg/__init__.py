"""The simulated plant as a LeRobot env plugin: ``lerobot-eval --env.type=ppg_sim``. LeRobot imports this
package in every CLI (its distribution name starts with ``lerobot_env_``), and imports it again by the gym
id's namespace when it makes the env. It registers the config and the gym id; the env and the simulator
load when gymnasium makes it."""

import gymnasium as gym

from .configuration_ppg_sim import GYM_ID, MapDepthAsImage, PPGSimEnvConfig

if GYM_ID not in gym.registry:
    gym.register(id=GYM_ID, entry_point="lerobot_env_ppg.env:PPGRevealEnv")

__all__ = ["GYM_ID", "MapDepthAsImage", "PPGSimEnvConfig"]
