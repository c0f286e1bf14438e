"""Choosing the push that reveals the most new space (the paper's Algorithm 1, Sec. 4.3): ``PPG`` scores
candidates with a ``PushScorer`` and searches the grid (``search``); a ``RevisitDiscount`` lowers the
scores of pushes that start where the trial pushed before, by a fixed factor or by what those pushes
revealed against what the model predicted (``TrialPushes``); a ``ForceBudget`` keeps out pushes predicted
to press the plant too hard; a ``TrialLearner`` fine-tunes the network on the trial's pushes as it goes.
``PushChooser`` is what the baselines implement too.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .actions import Push
from .force_model import ForceModel
from .geometry import MapImages
from .online_learning import TrialLearner
from .plants import PlantSetup
from .scorers import MapState, PushScorer, RevealScorer
from .search import PLANNERS, CEMSettings, PlanResult, cem, exhaustive


@dataclass
class TrialPushes:
    """The trial's pushes so far, as the planner learns from them: where each started, the new space the
    model predicted it to reveal and the new space it revealed (both in workspace-map pixels; revealed is
    NaN until the next observation shows it)."""

    starts: list[np.ndarray] = field(default_factory=list)
    predicted: list[float] = field(default_factory=list)
    revealed: list[float] = field(default_factory=list)

    def add(self, push: np.ndarray, predicted: float) -> None:
        self.starts.append(np.asarray(push[:2], dtype=np.float64).copy())
        self.predicted.append(float(predicted))
        self.revealed.append(float("nan"))

    def observe(self, revealed_px: float) -> None:
        """What the last push revealed, once the observation after it is in."""
        if self.revealed and np.isnan(self.revealed[-1]):
            self.revealed[-1] = float(revealed_px)

    def start_array(self) -> np.ndarray:
        return np.array(self.starts, dtype=np.float64).reshape(-1, 2)


@dataclass(frozen=True)
class RevisitDiscount:
    """Scores of pushes starting within ``radius_m`` of an earlier push start of the trial, times
    ``factor``. A push where the trial pushed before reveals about half what one elsewhere does (foliage
    swings back into place), while every model, seeing one frame, predicts it as much (the committed test
    benchmark of the standard networks, pretrained/benchmark_standard_amx.json, all plants and models). 1 is
    the paper's planner.

    ``from_trial``: the factor is learned instead, per candidate, from the trial's own earlier pushes
    within the radius: what they revealed over what the model predicted for them, at most 1. Where the
    model's predictions held up, pushing there again costs nothing; where they did not, its scores there
    shrink by as much. ``factor`` is then unused."""

    factor: float = 1.0
    radius_m: float = 0.05
    from_trial: bool = False

    def __post_init__(self):
        if not 0.0 < self.factor <= 1.0:
            raise ValueError(f"The revisit discount factor must lie in (0, 1] (1: none), got {self.factor}")
        if self.radius_m <= 0.0:
            raise ValueError(f"The revisit radius must be positive (metres), got {self.radius_m}")

    def weights(self, pushes: np.ndarray, trial: TrialPushes) -> np.ndarray:
        """(N,) factor for pushes (N, 5) given the trial's earlier pushes; 1 away from all of them."""
        starts = trial.start_array()
        if len(starts) == 0 or (self.factor == 1.0 and not self.from_trial):
            return np.ones(len(pushes))
        near = np.linalg.norm(pushes[:, None, :2] - starts[None], axis=2) < self.radius_m  # (N, M)
        if not self.from_trial:
            return np.where(near.any(1), self.factor, 1.0)
        predicted, revealed = np.array(trial.predicted), np.array(trial.revealed)
        near &= (~np.isnan(revealed) & (predicted > 0))[None]  # pairs the trial has seen through
        predicted_near, revealed_near = near @ predicted, near @ np.nan_to_num(revealed)
        ratio = np.divide(revealed_near, predicted_near, out=np.ones(len(pushes)), where=predicted_near > 0)
        return np.minimum(ratio, 1.0)


@dataclass(frozen=True)
class ForceBudget:
    """Pushes the force model predicts to press the plant harder than ``max_n`` newtons are not chosen
    while any other is left: their scores become minus their predicted force, below every allowed push's,
    so that where none is allowed the gentlest is."""

    model: ForceModel
    max_n: float

    def __post_init__(self):
        if self.max_n <= 0:
            raise ValueError(f"The force budget must be positive (newtons), got {self.max_n}")

    def limit(self, pushes: np.ndarray, scores: np.ndarray) -> np.ndarray:
        predicted = self.model.predict(pushes)
        return np.where(predicted > self.max_n, -predicted, scores)

    def allows(self, push: np.ndarray) -> bool:
        return bool(self.model.predict(push[None])[0] <= self.max_n)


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
    ``median_blur`` is the model's height preparation (the Dracaena SRPNet's 5 x 5 median).
    ``predicted_scale`` calibrates the model's predictions (what its chosen pushes revealed per predicted
    pixel on validation seeds): it changes no choice by itself, but the predictions it reports and those a
    discount learned from the trial is measured against are the calibrated ones. ``force_budget`` keeps out
    pushes predicted to press the plant too hard. ``learner`` fine-tunes ``model``'s network on each push
    once the next observation labels it, before the next push is planned."""

    def __init__(
        self,
        name: str,
        setup: PlantSetup,
        model: RevealScorer,
        median_blur: int = 0,
        planner: str = "cem",
        cem_settings: CEMSettings | None = None,
        revisit: RevisitDiscount | None = None,
        predicted_scale: float = 1.0,
        force_budget: ForceBudget | None = None,
        learner: TrialLearner | None = None,
    ):
        if planner not in PLANNERS:
            raise ValueError(f"planner must be one of {PLANNERS}, got {planner!r}")
        self.name, self.setup, self.median_blur = name, setup, median_blur
        self.scorer = PushScorer(setup, model)
        self.planner, self.cem_settings = planner, cem_settings or CEMSettings()
        self.revisit = revisit or RevisitDiscount()
        if predicted_scale <= 0:
            raise ValueError(f"The predicted-area scale must be positive (1: the model's own), got {predicted_scale}")
        self.predicted_scale = predicted_scale
        self.force_budget, self.learner = force_budget, learner
        self.trial = TrialPushes()
        self._revealed_before: np.ndarray | None = None

    def reset(self, rng: np.random.Generator) -> None:
        super().reset(rng)
        self.trial, self._revealed_before = TrialPushes(), None
        if self.learner is not None:
            self.learner.reset()

    def choose(self, maps: MapImages, revealed: np.ndarray) -> Push:
        if self.learner is not None:
            self.learner.observe(maps)  # the last push, labelled by this observation, learned from
        state = MapState.from_maps(maps, self.median_blur)
        revealed = np.asarray(revealed, dtype=bool)
        if self._revealed_before is not None:  # what the last push revealed, counted as its score counts
            self.trial.observe(int((revealed & ~self._revealed_before & self.setup.roi_mask).sum()))
        self._revealed_before = revealed.copy()

        def score(pushes):
            scores = self.scorer(state, pushes, revealed) * self.revisit.weights(pushes, self.trial)
            return scores if self.force_budget is None else self.force_budget.limit(pushes, scores)

        space = self.setup.action_space
        if self.planner == "exhaustive":
            plan = exhaustive(score, space)
        else:
            plan = cem(score, space, self.rng, self.cem_settings)
        weight = float(self.revisit.weights(plan.push[None], self.trial)[0])
        within = self.force_budget is None or self.force_budget.allows(plan.push)
        # the model's own prediction (a zero weight, or a push over the budget, leaves no score to divide:
        # score the push again), calibrated
        own = plan.score / weight if weight > 0 and within else float(self.scorer(state, plan.push[None], revealed)[0])
        plan.score = own * self.predicted_scale
        self.last_plan = plan
        self.trial.add(plan.push, plan.score)
        if self.learner is not None:
            self.learner.pushed(maps, plan.push)
        return Push.from_array(plan.push)
