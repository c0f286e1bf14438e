"""The simulated plant as a gymnasium env for ``lerobot-eval``: one step is one push, the reward is the
area it newly revealed (cm^2, by the plant's label rule, inside the region of interest), and an episode
is a trial of ``episode_length`` pushes on a fresh plant (the seed that ``lerobot-eval`` passes).

    lerobot-eval --env.type=ppg_sim --env.sim.plant=vines --policy.path=... --policy.depth_unit=m \
        --eval.n_episodes=10 --eval.batch_size=1
Map depth is in metres, as the robots give it (``--policy.depth_unit=m``; datasets decode to mm).
``lerobot-eval``'s summed reward is then the cumulative revealed area of the paper's 10-step trials.
A trial succeeds (``is_success``, lerobot-eval's ``pc_success``) once it has revealed ``success_fraction``
of the space hidden at its start, in the region of interest or the target (default: the plant's, vines
0.3 and Dracaena 0.2); ``info`` also carries ``revealed_cm2`` and ``revealed_fraction``.

The config (``configuration_ppg_sim``) is what LeRobot imports with the plugin; this module, and the
simulator with it, loads when gymnasium makes the env.
"""

from __future__ import annotations

from dataclasses import replace
from typing import ClassVar

import gymnasium as gym
import numpy as np

from ppg_lerobot.actions import Push
from ppg_lerobot.features import MAP_DEPTH, MAP_RGB, STATE_KEYS, SceneState
from ppg_lerobot.geometry import MapImages
from ppg_lerobot.labels import check_rule
from ppg_lerobot.plants import plant_setup
from ppg_lerobot.sim import PlantSim, SimConfig
from ppg_lerobot.trials import RevealedArea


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
        depth = self.setup.workspace_map.height_to_depth(seen.maps.height, seen.maps.valid)  # metres, as the robots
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
