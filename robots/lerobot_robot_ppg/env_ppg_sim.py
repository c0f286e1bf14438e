"""The simulated plant as a gymnasium env for ``lerobot-eval``: one step is one push, the reward is the
area it newly revealed (cm^2, by the plant's label rule, inside the region of interest), and an episode
is a trial of ``episode_length`` pushes on a fresh plant (the seed that ``lerobot-eval`` passes).

    lerobot-eval --env.type=ppg_sim --env.sim.plant=vines --policy.path=... --eval.n_episodes=10 --eval.batch_size=1

``lerobot-eval``'s summed reward is then the cumulative revealed area of the paper's 10-step trials.
A trial succeeds (``is_success``, lerobot-eval's ``pc_success``) once it has revealed ``success_fraction``
of the space hidden at its start, in the region of interest or the target (default: the plant's, vines
0.3 and Dracaena 0.2); ``info`` also carries ``revealed_cm2`` and ``revealed_fraction``.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import ClassVar

import gymnasium as gym
import numpy as np
import torch
from lerobot.configs import FeatureType, PipelineFeatureType, PolicyFeature
from lerobot.envs.configs import EnvConfig
from lerobot.processor import ObservationProcessorStep, PolicyProcessorPipeline
from lerobot.utils.constants import ACTION, OBS_IMAGES, OBS_STATE, OBS_STR

from ppg_lerobot.actions import Push
from ppg_lerobot.features import MAP_DEPTH, MAP_RGB, STATE_KEYS, SceneState
from ppg_lerobot.geometry import MapImages
from ppg_lerobot.labels import check_rule
from ppg_lerobot.plants import plant_setup
from ppg_lerobot.sim import PlantSim, SimConfig
from ppg_lerobot.trials import RevealedArea

GYM_ID = "gym_ppg_sim/Reveal-v0"
DEPTH_UNIT_MM = 1000.0  # map depth reaches the policy in mm, as LeRobot decodes it from datasets


class PPGRevealEnv(gym.Env):
    metadata: ClassVar[dict] = {"render_modes": ["rgb_array"], "render_fps": 1}

    def __init__(
        self,
        sim: SimConfig | None = None,
        rule: str | None = None,
        target_rect: list[float] | None = None,
        render_mode: str = "rgb_array",
        success_fraction: float | None = None,
    ):
        self.sim_config = sim or SimConfig()
        self.setup = plant_setup(self.sim_config.plant, self.sim_config.excluded_rect)
        self.rule = rule or self.setup.label_rule
        check_rule(self.rule, self.setup)
        plant = self.setup.plant
        self.scene_codes = plant.scene_codes(self.sim_config.variant)
        wmap = self.setup.workspace_map
        self.area = RevealedArea(self.setup, self.rule, target_rect)
        self.success_fraction = plant.success_fraction if success_fraction is None else success_fraction
        self.render_mode = render_mode
        self.observation_space = gym.spaces.Dict(
            {
                "pixels": gym.spaces.Dict({MAP_RGB: gym.spaces.Box(0, 255, (*wmap.shape, 3), np.uint8)}),
                MAP_DEPTH: gym.spaces.Box(0.0, np.inf, (*wmap.shape, 1), np.float32),
                "agent_pos": gym.spaces.Box(-np.inf, np.inf, (len(STATE_KEYS),), np.float32),
            }
        )
        region, space = self.setup.action_space.region, self.setup.action_space
        self.action_space = gym.spaces.Box(
            # z from the surface up: the robot clamps it into its insertion levels
            np.array([region.x_min, region.y_min, 0.0, 0.0, -1.0], dtype=np.float32),
            np.array([region.x_max, region.y_max, max(space.z_levels), 2 * np.pi, space.max_length], dtype=np.float32),
        )
        self.sim: PlantSim | None = None
        self.task_description = self.task = f"reveal the space behind the {plant.name}"

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        scene_seed = int(self.np_random.integers(2**31)) if seed is None else int(seed)
        if self.sim is None:
            self.sim = PlantSim(replace(self.sim_config, seed=scene_seed))
        else:
            self.sim.reset(scene_seed)
        self.pushes = 0
        observation, exact_maps = self._observe()
        self.area.start(exact_maps)
        return observation, self._info()

    def step(self, action):
        push = Push.from_array(np.asarray(action, dtype=np.float64).reshape(-1)[:5])  # refuses NaN, names it
        executed = self.sim.push(push).executed
        self.pushes += 1
        observation, exact_maps = self._observe()
        reward = self.area.observe(exact_maps)
        return observation, reward, False, False, {**self._info(), "executed": executed.to_array()}

    def _info(self) -> dict:
        fraction = self.area.revealed_fraction
        return {
            "revealed_cm2": self.area.total_cm2,
            "revealed_fraction": fraction,
            "is_success": bool(fraction >= self.success_fraction),
        }

    def _observe(self) -> tuple[dict, MapImages]:
        """The observation, as the policy sees it, and the exact maps the reward is measured on."""
        seen = self.sim.observe(with_exact_maps=True)
        self.last_rgb = seen.maps.rgb
        state = SceneState(seen.tool_position, *self.scene_codes, self.sim.seed, self.pushes)
        depth = self.setup.workspace_map.height_to_depth(seen.maps.height, seen.maps.valid) * DEPTH_UNIT_MM
        return {
            "pixels": {MAP_RGB: seen.maps.rgb},
            MAP_DEPTH: depth[..., None].astype(np.float32),
            "agent_pos": np.array(list(state.to_dict().values()), dtype=np.float32),
        }, seen.exact_maps

    def render(self) -> np.ndarray:
        return self.last_rgb

    def close(self) -> None:
        if self.sim is not None:
            self.sim.close()
            self.sim = None


class MapDepthAsImage(ObservationProcessorStep):
    """lerobot-eval hands non-pixel arrays over as ``observation.<key>`` (B, H, W, 1); SRPNet, like the
    datasets, takes map depth as the image ``observation.images.map_depth`` (B, 1, H, W)."""

    def observation(self, observation: dict) -> dict:
        observation = dict(observation)
        depth = observation.pop(f"{OBS_STR}.{MAP_DEPTH}", None)
        if depth is not None:
            observation[f"{OBS_IMAGES}.{MAP_DEPTH}"] = torch.as_tensor(depth).float().permute(0, 3, 1, 2)
        return observation

    def transform_features(self, features):
        """The same move on the features (lerobot-eval checks a checkpoint's inputs against them)."""
        observation = dict(features[PipelineFeatureType.OBSERVATION])
        depth = observation.pop(f"{OBS_STR}.{MAP_DEPTH}", None)
        if depth is not None:
            rows, cols = depth.shape[:2]
            observation[f"{OBS_IMAGES}.{MAP_DEPTH}"] = PolicyFeature(FeatureType.VISUAL, (1, rows, cols))
        return {**features, PipelineFeatureType.OBSERVATION: observation}


@EnvConfig.register_subclass("ppg_sim")
@dataclass
class PPGSimEnvConfig(EnvConfig):
    """Trials of pushes on simulated plants; ``target_rect`` ([x_min, x_max, y_min, y_max] m) counts only
    the space revealed inside it (targeted revealing)."""

    task: str | None = "Reveal-v0"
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


if GYM_ID not in gym.registry:
    gym.register(id=GYM_ID, entry_point=f"{__name__}:PPGRevealEnv")
