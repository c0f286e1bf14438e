"""Choosing the push that reveals the most new space (the paper's Algorithm 1, Sec. 4.3): ``PPG`` scores
candidates with a ``PushScorer`` and searches the grid (``search``); a ``RevisitDiscount`` below 1 lowers
the scores of pushes that start where the trial pushed before. ``PushChooser`` is what the baselines
implement too.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .actions import Push
from .geometry import MapImages
from .plants import PlantSetup
from .scorers import MapState, PushScorer, RevealScorer
from .search import PLANNERS, CEMSettings, PlanResult, cem, exhaustive


@dataclass(frozen=True)
class RevisitDiscount:
    """Scores of pushes starting within ``radius_m`` of an earlier push start of the trial, times
    ``factor``. A push where the trial pushed before reveals about half what one elsewhere does (foliage
    swings back into place), while every model, seeing one frame, predicts it as much (the committed test
    benchmark, pretrained/benchmark_results.json, all plants and models). 1 is the paper's planner."""

    factor: float = 1.0
    radius_m: float = 0.05

    def __post_init__(self):
        if not 0.0 < self.factor <= 1.0:
            raise ValueError(f"The revisit discount factor must lie in (0, 1] (1: none), got {self.factor}")
        if self.radius_m <= 0.0:
            raise ValueError(f"The revisit radius must be positive (metres), got {self.radius_m}")

    def weights(self, pushes: np.ndarray, earlier_starts: np.ndarray) -> np.ndarray:
        """(N,) factor for pushes (N, 5) within the radius of any of ``earlier_starts`` (M, 2), else 1."""
        if self.factor == 1.0 or len(earlier_starts) == 0:
            return np.ones(len(pushes))
        distance = np.linalg.norm(pushes[:, None, :2] - earlier_starts[None], axis=2).min(1)
        return np.where(distance < self.radius_m, self.factor, 1.0)


class PushChooser:
    """Chooses the pushes of one trial from the workspace maps and C_t: PPG with a reveal model, or a
    baseline that ignores the scene. ``reset`` starts a trial with its own random stream."""

    name: str = ""
    last_plan: PlanResult | None = None  # the search behind the last push, for choosers that plan

    def reset(self, rng: np.random.Generator) -> None:
        self.rng = rng

    def choose(self, maps: MapImages, revealed: np.ndarray) -> Push:
        raise NotImplementedError


class PPG(PushChooser):
    """Algorithm 1 with a reveal model: the push predicted to reveal the most space outside C_t.
    ``median_blur`` is the model's height preparation (the Dracaena SRPNet's 5 x 5 median)."""

    def __init__(
        self,
        name: str,
        setup: PlantSetup,
        model: RevealScorer,
        median_blur: int = 0,
        planner: str = "cem",
        cem_settings: CEMSettings | None = None,
        revisit: RevisitDiscount | None = None,
    ):
        if planner not in PLANNERS:
            raise ValueError(f"planner must be one of {PLANNERS}, got {planner!r}")
        self.name, self.setup, self.median_blur = name, setup, median_blur
        self.scorer = PushScorer(setup, model)
        self.planner, self.cem_settings = planner, cem_settings or CEMSettings()
        self.revisit = revisit or RevisitDiscount()
        self.earlier_starts: list[np.ndarray] = []

    def reset(self, rng: np.random.Generator) -> None:
        super().reset(rng)
        self.earlier_starts = []

    def choose(self, maps: MapImages, revealed: np.ndarray) -> Push:
        state = MapState.from_maps(maps, self.median_blur)
        earlier = np.array(self.earlier_starts).reshape(-1, 2)

        def score(pushes):
            return self.scorer(state, pushes, revealed) * self.revisit.weights(pushes, earlier)

        space = self.setup.action_space
        if self.planner == "exhaustive":
            plan = exhaustive(score, space)
        else:
            plan = cem(score, space, self.rng, self.cem_settings)
        plan.score /= float(self.revisit.weights(plan.push[None], earlier)[0])  # the model's own prediction
        self.last_plan = plan
        self.earlier_starts.append(plan.push[:2].copy())
        return Push.from_array(plan.push)
