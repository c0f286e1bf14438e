"""Searching the push grid for the best-scoring push: ``exhaustive`` scores every grid push, ``cem`` runs the
cross-entropy method over the grid (the paper's 3 x 300 samples, top 20%). Pure numpy over a score
function, so it is tested alone.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .actions import ActionSpace


@dataclass(frozen=True)
class CEMSettings:
    """The paper: 3 iterations of 300 samples, the top 20% as elites."""

    iterations: int = 3
    samples: int = 300
    elite_fraction: float = 0.2
    theta_std_bonus_deg: float = 10.0  # added to the elites' angle spread, as the authors do
    min_std_cells: float = 0.5  # no spread collapses below half a grid cell
    max_redraws: int = 100  # batches of Gaussian samples drawn to find enough feasible pushes; then uniform

    def __post_init__(self):
        if self.iterations < 1 or self.samples < 1 or not 0 < self.elite_fraction <= 1:
            raise ValueError(f"CEM needs iterations >= 1, samples >= 1 and 0 < elite_fraction <= 1, got {self}")


@dataclass
class PlanResult:
    push: np.ndarray  # (5,)
    score: float  # predicted new revealed pixels (expected ones with ``expected`` scoring)
    evaluated: int  # distinct pushes scored


def exhaustive(score: Callable[[np.ndarray], np.ndarray], space: ActionSpace) -> PlanResult:
    grid = space.grid()
    scores = score(grid)
    best = int(np.argmax(scores))
    return PlanResult(grid[best], float(scores[best]), len(grid))


class GridIndex:
    """The push grid as integer coordinates (x cell, y cell, height, angle), in a push's order, and back.
    ``GridIndex.of(space)`` builds it once per action space."""

    def __init__(self, space: ActionSpace):
        self.space = space
        self.axes = (space.grid_x, space.grid_y, np.asarray(space.z_levels), np.asarray(space.angles))
        grid = space.grid()
        keys = np.stack([np.abs(grid[:, i, None] - axis[None]).argmin(1) for i, axis in enumerate(self.axes)], 1)
        self.pushes = dict(zip(map(tuple, keys.tolist()), grid, strict=True))  # its keys are the feasible grid

    @staticmethod
    @functools.cache
    def of(space: ActionSpace) -> GridIndex:
        return GridIndex(space)

    def key(self, push: np.ndarray) -> tuple[int, int, int, int]:
        return tuple(int(np.argmin(np.abs(axis - v))) for axis, v in zip(self.axes, push[:4], strict=True))

    @property
    def sizes(self) -> np.ndarray:
        return np.array([len(a) for a in self.axes])


def cem(
    score: Callable[[np.ndarray], np.ndarray],
    space: ActionSpace,
    rng: np.random.Generator,
    settings: CEMSettings = CEMSettings(),
) -> PlanResult:
    """Cross-entropy method over the discrete push grid: uniform first samples, then a per-dimension
    Gaussian fitted to the elites, discretised to the grid; infeasible samples are redrawn."""
    grid = GridIndex.of(space)
    keys = list(grid.pushes)
    angle_step = float(np.diff(space.angles).min()) if len(space.angles) > 1 else np.pi
    std_floor = np.array([settings.min_std_cells] * 4)
    n_elite = max(1, round(settings.elite_fraction * settings.samples))
    best, scored, mean, std = None, {}, None, None
    for iteration in range(settings.iterations):
        if iteration == 0:
            samples = [keys[i] for i in rng.integers(0, len(keys), settings.samples)]
        else:
            samples = []
            for _ in range(settings.max_redraws):
                draw = np.floor(rng.normal(mean, std, size=(settings.samples, 4)) + 0.5).astype(int)
                draw = np.clip(draw, 0, grid.sizes - 1)
                samples += [k for k in map(tuple, draw.tolist()) if k in grid.pushes]
                if len(samples) >= settings.samples:
                    break
            samples = samples[: settings.samples] or [keys[i] for i in rng.integers(0, len(keys), settings.samples)]
        fresh = list(dict.fromkeys(k for k in samples if k not in scored))  # each push is scored once per step
        if fresh:
            scored.update(zip(fresh, score(np.stack([grid.pushes[k] for k in fresh])).tolist(), strict=True))
        pushes = np.stack([grid.pushes[k] for k in samples])
        scores = np.array([scored[k] for k in samples], dtype=np.float64)
        order = np.argsort(-scores, kind="stable")
        if best is None or scores[order[0]] > best.score:
            best = PlanResult(pushes[order[0]], float(scores[order[0]]), 0)
        elites = np.array([samples[i] for i in order[:n_elite]], dtype=np.float64)
        mean = elites.mean(0)
        std = np.maximum(elites.std(0), std_floor)
        std[3] += np.deg2rad(settings.theta_std_bonus_deg) / angle_step
    best.evaluated = len(scored)
    return best


PLANNERS = ("cem", "exhaustive")
