"""``--env.type=ppg_sim`` for ``lerobot-eval``: the config, and the observation step that hands map depth to
SRPNet as an image. Light: the env itself (``lerobot_env_ppg.env``) and the simulator load when gymnasium
makes it."""

from __future__ import annotations

from dataclasses import dataclass, field

import torch
from lerobot.configs import FeatureType, PipelineFeatureType, PolicyFeature
from lerobot.envs.configs import EnvConfig
from lerobot.processor import ObservationProcessorStep, PolicyProcessorPipeline
from lerobot.utils.constants import ACTION, OBS_IMAGES, OBS_STATE, OBS_STR

from ppg_lerobot.features import MAP_DEPTH, MAP_RGB, STATE_KEYS
from ppg_lerobot.plants import plant_setup
from ppg_lerobot.sim.config import SimConfig

PACKAGE = "lerobot_env_ppg"  # the gym id's namespace: LeRobot imports it when the id is not registered
TASK = "Reveal-v0"
GYM_ID = f"{PACKAGE}/{TASK}"


class MapDepthAsImage(ObservationProcessorStep):
    """lerobot-eval hands non-pixel arrays over as ``observation.<key>`` (B, H, W, 1); SRPNet, like the
    datasets, takes map depth as the image ``observation.images.map_depth`` (B, 1, H, W)."""

    SOURCE, TARGET = f"{OBS_STR}.{MAP_DEPTH}", f"{OBS_IMAGES}.{MAP_DEPTH}"

    def observation(self, observation: dict) -> dict:
        observation = dict(observation)
        depth = observation.pop(self.SOURCE, None)
        if depth is not None:
            observation[self.TARGET] = torch.as_tensor(depth).float().permute(0, 3, 1, 2)
        return observation

    def transform_features(self, features):
        """The same move on the features (lerobot-eval checks a checkpoint's inputs against them)."""
        observation = dict(features[PipelineFeatureType.OBSERVATION])
        depth = observation.pop(self.SOURCE, None)
        if depth is not None:
            rows, cols = depth.shape[:2]
            observation[self.TARGET] = PolicyFeature(FeatureType.VISUAL, (1, rows, cols))
        return {**features, PipelineFeatureType.OBSERVATION: observation}


@EnvConfig.register_subclass("ppg_sim")
@dataclass
class PPGSimEnvConfig(EnvConfig):
    """Trials of pushes on simulated plants; ``target_rect`` ([x_min, x_max, y_min, y_max] m) counts only
    the space revealed inside it (targeted revealing)."""

    task: str | None = TASK
    fps: int = 1
    # --env.sim.plant, .variant, .size, .sensor.*, ...; the seed is lerobot-eval's. The policy sees the
    # sensed frames, the reward is measured on the exact ones.
    sim: SimConfig = field(default_factory=SimConfig)
    episode_length: int = 10  # pushes per trial
    rule: str | None = None  # how revealed space is measured; None: the plant's label rule
    target_rect: list[float] | None = None
    # is_success: the trial revealed this share of the space hidden at its start (ROI or target);
    # None: the plant's (vines 0.3, Dracaena 0.2)
    success_fraction: float | None = None
    features: dict[str, PolicyFeature] = field(default_factory=dict)
    features_map: dict[str, str] = field(default_factory=dict)

    def __post_init__(self):
        rows, cols = plant_setup(self.sim.plant).workspace_map.shape
        self.features = {
            f"pixels/{MAP_RGB}": PolicyFeature(FeatureType.VISUAL, (rows, cols, 3)),
            MAP_DEPTH: PolicyFeature(FeatureType.VISUAL, (rows, cols, 1)),
            "agent_pos": PolicyFeature(FeatureType.STATE, (len(STATE_KEYS),)),
            ACTION: PolicyFeature(FeatureType.ACTION, (5,)),
        }
        self.features_map = {
            f"pixels/{MAP_RGB}": f"{OBS_IMAGES}.{MAP_RGB}",
            MAP_DEPTH: f"{OBS_IMAGES}.{MAP_DEPTH}",
            "agent_pos": OBS_STATE,
            ACTION: ACTION,
        }
        if self.episode_length < 1:
            raise ValueError(f"episode_length must be at least one push, got {self.episode_length}")
        if self.target_rect is not None and len(self.target_rect) != 4:
            raise ValueError(f"target_rect needs [x_min, x_max, y_min, y_max] in metres, got {self.target_rect}")
        if self.success_fraction is not None and not 0.0 < self.success_fraction <= 1.0:
            raise ValueError(f"success_fraction must lie in (0, 1], got {self.success_fraction}")

    @property
    def package_name(self) -> str:
        return PACKAGE

    @property
    def gym_kwargs(self) -> dict:
        return {
            "sim": self.sim,
            "rule": self.rule,
            "target_rect": self.target_rect,
            "success_fraction": self.success_fraction,
            "max_episode_steps": self.episode_length,
        }

    def get_env_processors(self):
        return PolicyProcessorPipeline(steps=[MapDepthAsImage()]), PolicyProcessorPipeline(steps=[])
