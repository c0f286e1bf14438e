from __future__ import annotations

from dataclasses import dataclass, field

from lerobot.cameras import CameraConfig
from lerobot.robots import RobotConfig

from ppg_lerobot.sim.simulator import SimConfig, check_sim_config


@RobotConfig.register_subclass("ppg_sim")
@dataclass
class PPGSimRobotConfig(RobotConfig):
    """The simulated plant test-bed as a LeRobot robot: one action is one push.

    A push with a negative length ends the trial: the tool parks and, if anything was pushed since the
    last reset, the next observation shows a fresh plant (the next seed, or the same one again with
    ``new_plant_each_trial=false``).
    """

    plant: str = "vines"  # vines | dracaena
    variant: str = "base"  # vines: base | sparse | separated; dracaena: base | grown
    seed: int = 0  # seed of the first plant
    new_plant_each_trial: bool = True
    camera_width: int = 480
    camera_height: int = 480
    publish_camera: bool = True  # also publish the raw camera RGB-D, not only the workspace maps
    n_vines: int | None = None  # override of the variant's size, e.g. for quick tests
    n_leaves: int | None = None
    # Where no push may start, [x_min, x_max, y_min, y_max] in metres (default: 12 cm around the
    # Dracaena's stem; [] for none).
    excluded_rect: list[float] | None = None
    # LeRobot expects robots to carry cameras; the simulator renders its own.
    cameras: dict[str, CameraConfig] = field(default_factory=dict)

    def __post_init__(self):
        super().__post_init__()
        check_sim_config(self.sim_config(self.seed))

    def sim_config(self, seed: int) -> SimConfig:
        return SimConfig(
            plant=self.plant,
            variant=self.variant,
            seed=seed,
            camera_width=self.camera_width,
            camera_height=self.camera_height,
            n_vines=self.n_vines,
            n_leaves=self.n_leaves,
            excluded_rect=self.excluded_rect,
        )
