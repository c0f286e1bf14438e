"""The paper's online experiments in simulation (Sec. 5.2, Table 2, Figs. 5 and 6): trials of pushes on
fresh simulated plants, each method choosing its pushes, the revealed area measured after every push.

A trial measures what the paper measures: the space revealed so far, by the plant's label rule
(``RevealedSpace``: C_t minus C_0), inside the region of interest (and the target, when targeted). With
the sensor model on, methods see the sensed maps and keep their own C_t from them; the measurement uses
the exact maps, so sensor noise neither earns nor costs area. Every method sees the same scene seeds, so
the comparison is paired.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np

from .actions import Push
from .geometry import MapImages
from .planner import PushChooser
from .plants import PlantSetup
from .revealed_space import RevealedSpace
from .sim import PlantSim, SimConfig


@dataclass
class Setting:
    """Where trials run: a simulated scene (its plant, variant and size; the seed is each trial's) and
    optionally a target region (targeted revealing)."""

    sim: SimConfig
    target_rect: list[float] | None = None

    @property
    def plant(self) -> str:
        return self.sim.plant

    @property
    def name(self) -> str:
        return f"{self.sim.plant}/{self.sim.variant}" + ("/targeted" if self.target_rect else "")

    def sim_config(self, seed: int) -> SimConfig:
        return replace(self.sim, seed=seed)


class RevealedArea:
    """What a trial measures: the area (cm^2) revealed since its start, by ``rule`` on the maps it is given,
    inside the region of interest and, when given, the target rectangle [x_min, x_max, y_min, y_max] m."""

    def __init__(self, setup: PlantSetup, rule: str, target_rect: list[float] | None = None):
        self.setup, self.rule = setup, rule
        self.target = None if target_rect is None else setup.workspace_map.rect_mask(*target_rect)

    def start(self, maps: MapImages) -> None:
        self.space = RevealedSpace(self.setup, self.rule, self.target)
        self.space.observe(maps)
        self.total_cm2 = 0.0
        self.hidden_cm2 = self.setup.area_cm2(~self.space.revealed)  # what the trial could reveal

    @property
    def revealed_fraction(self) -> float:
        """The share of the space hidden at the start (in the region of interest, or the target) revealed."""
        return self.total_cm2 / self.hidden_cm2 if self.hidden_cm2 > 0 else 1.0

    @property
    def revealed(self) -> np.ndarray:
        """C_t, as the planner needs it."""
        return self.space.revealed

    def observe(self, maps: MapImages) -> float:
        """The area the last push newly revealed; ``total_cm2`` sums them, ``newly_revealed`` is its mask."""
        new = self.space.observe(maps)
        self.newly_revealed = new if self.target is None else new & self.target
        cm2 = self.setup.area_cm2(self.newly_revealed)
        self.total_cm2 += cm2
        return cm2


@dataclass
class TrialResult:
    """One trial's measurements: the revealed area after every push, the pushes, the planning times, for a
    method that plans, the new area it predicted for each push it chose (its plan's score), and what each
    push did to the plant."""

    setting: str
    method: str
    seed: int
    revealed_cm2: list[float]  # after 0, 1, ..., steps pushes
    pushes: list[list[float]] = field(default_factory=list)
    planning_s: list[float] = field(default_factory=list)
    predicted_cm2: list[float | None] = field(default_factory=list)  # None: the method does not plan
    # what each push did to the plant (``sim.plant_load``): peak tool contact force, work, largest bend
    peak_force_n: list[float] = field(default_factory=list)
    work_mj: list[float] = field(default_factory=list)
    peak_bend_deg: list[float] = field(default_factory=list)
    reflexes: list[bool] = field(
        default_factory=list
    )  # stopped by the arm's contact limit (SimConfig.tool_force_limit_n)


@dataclass
class TrialStep:
    """One push of a trial as a picture needs it: the maps before and after, the executed push, what it
    revealed, C_t after it, and the peak contact force it took."""

    before: MapImages
    push: Push
    after: MapImages
    newly_revealed: np.ndarray
    revealed_so_far: np.ndarray
    revealed_cm2: float
    peak_force_n: float | None = None


class TrialRunner:
    """Runs trials in one process, keeping one simulator per setting."""

    def __init__(self):
        self.sims: dict[str, PlantSim] = {}

    def run(
        self,
        setting: Setting,
        method: PushChooser,
        seed: int,
        steps: int,
        rule: str,
        on_step: Callable[[TrialStep], None] | None = None,
    ) -> TrialResult:
        """One trial; ``on_step`` sees every push (for pictures of the trial)."""
        sim = self.sims.get(setting.name)
        if sim is None:
            sim = self.sims[setting.name] = PlantSim(setting.sim_config(seed))
        else:
            sim.reset(seed)
        # the method keeps C_t from what it sees (the sensed maps); the trial measures on the exact ones,
        # which are the same maps when the sensor is off (then one rule run per push serves both)
        observation = sim.observe(with_exact_maps=True)
        maps = observation.maps
        seen = RevealedArea(sim.setup, rule, setting.target_rect)
        area = seen if observation.exact_maps is maps else RevealedArea(sim.setup, rule, setting.target_rect)
        seen.start(maps)
        if area is not seen:
            area.start(observation.exact_maps)
        method.reset(np.random.default_rng(seed))
        trial = TrialResult(setting.name, method.name, seed, [0.0])
        for _ in range(steps):
            t0 = time.perf_counter()
            method.last_plan = None
            push = method.choose(maps, seen.revealed)
            trial.planning_s.append(time.perf_counter() - t0)
            plan = method.last_plan
            trial.predicted_cm2.append(None if plan is None else plan.score * sim.setup.workspace_map.pixel_area_cm2)
            result = sim.push(push)
            executed, load = result.executed, result.load
            trial.peak_force_n.append(round(load.peak_force_n, 3))
            trial.work_mj.append(round(load.work_mj, 3))
            trial.peak_bend_deg.append(round(load.peak_bend_deg, 3))
            trial.reflexes.append(result.reflex)
            observation = sim.observe(with_exact_maps=True)
            before, maps = maps, observation.maps
            cm2 = seen.observe(maps)
            if area is not seen:
                cm2 = area.observe(observation.exact_maps)
            if on_step is not None:
                on_step(
                    TrialStep(before, executed, maps, area.newly_revealed, area.revealed.copy(), cm2, load.peak_force_n)
                )
            trial.revealed_cm2.append(area.total_cm2)
            trial.pushes.append(executed.to_array().round(4).tolist())
        return trial

    def close(self) -> None:
        for sim in self.sims.values():
            sim.close()
        self.sims.clear()
