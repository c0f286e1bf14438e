from __future__ import annotations

from dataclasses import dataclass, field

from lerobot.cameras import CameraConfig
from lerobot.robots import RobotConfig

from ppg_lerobot.sim.config import SimConfig

from .config_ppg_robot import PPGRobotConfig


@RobotConfig.register_subclass("ppg_sim")
@dataclass
class PPGSimRobotConfig(PPGRobotConfig):
    """The simulated plant test-bed as a LeRobot robot: one action is one push.

    A push with a negative length ends the trial: the tool parks and, if anything was pushed since the
    last reset, the next observation shows a fresh plant (the next seed, or the same one again with
    ``new_plant_each_trial=false``). The scene is ``sim``, the simulator's own config. Recordings see it
    through the sensor model (a depth camera's noise and holes) unless ``--robot.sim.sensor.enabled=false``.
    """

    # --robot.sim.plant, .variant, .seed (the first plant), .size, .sensor.*, ...
    sim: SimConfig = field(default_factory=SimConfig)
    new_plant_each_trial: bool = True
    # LeRobot expects robots to carry cameras; the simulator renders its own.
    cameras: dict[str, CameraConfig] = field(default_factory=dict)
