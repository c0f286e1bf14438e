"""Choosing the push that reveals the most new space (the paper's Algorithm 1, Sec. 4.3).

A candidate's score is the number of map pixels inside the region of interest that a model predicts
revealed (probability >= threshold, where the map has depth) and that are not yet in the space revealed
so far, C_t. ``exhaustive`` scores every grid push; ``cem`` runs the cross-entropy method over the grid.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import torch

from .actions import ActionSpace
from .geometry import WorkspaceMaps
from .labels import reveal, visible_space
from .model import Crops, crop_maps
from .plants import PlantSetup


@dataclass
class MapState:
    """One observation's workspace maps as tensors: rgb (3, H, W) in [0, 1], height (1, H, W) metres,
    depth_valid (H, W)."""

    rgb: torch.Tensor
    height: torch.Tensor
    depth_valid: torch.Tensor


SharedPredictor = Callable[[Crops, torch.Tensor, torch.Tensor], torch.Tensor]


class PushScorer:
    """Scores pushes by their predicted new revealed pixels.

    ``predict`` maps Crops to (B, S, S) probabilities. ``predict_shared(crops, crop_of, actions)``, when
    given, is used instead: one crop per push start, so a model can encode each crop once for all the
    pushes that start there (SRPNet's encoder does not see the push); results are the same.
    """

    def __init__(
        self,
        setup: PlantSetup,
        predict: Callable[[Crops], torch.Tensor],
        crop_size: int,
        threshold: float = 0.5,
        batch_size: int = 300,
        predict_shared: SharedPredictor | None = None,
    ):
        self.setup, self.predict, self.crop_size = setup, predict, crop_size
        self.threshold, self.batch_size, self.predict_shared = threshold, batch_size, predict_shared
        self.roi = torch.from_numpy(setup.roi_mask)

    def __call__(self, state: MapState, pushes: np.ndarray, revealed_so_far: np.ndarray) -> np.ndarray:
        """(N,) predicted new revealed pixels of each push (N, 5)."""
        pushes = np.asarray(pushes, dtype=np.float64).reshape(-1, 5)
        # CEM samples repeat on the grid; sorting also groups the pushes that share a start
        unique, inverse = np.unique(pushes, axis=0, return_inverse=True)
        countable = torch.from_numpy(~np.asarray(revealed_so_far, dtype=bool)) & self.roi & state.depth_valid
        maps = torch.cat([state.rgb, state.height, state.depth_valid[None].float(), countable[None].float()])
        scores = np.empty(len(unique), dtype=np.int64)
        for start in range(0, len(unique), self.batch_size):
            actions = torch.from_numpy(unique[start : start + self.batch_size]).float()
            if self.predict_shared is None:
                cut = self._crops(maps, actions)
                probability = self.predict(Crops(cut[:, :3], cut[:, 3:4], cut[:, 4] > 0.5, actions))
            else:
                _, first, crop_of = np.unique(actions[:, :2].numpy(), axis=0, return_index=True, return_inverse=True)
                crop_of = torch.from_numpy(crop_of.reshape(-1))
                starts = actions[torch.from_numpy(first)]
                cut = self._crops(maps, starts)
                probability = self.predict_shared(
                    Crops(cut[:, :3], cut[:, 3:4], cut[:, 4] > 0.5, starts), crop_of, actions
                )
                cut = cut[crop_of]
            predicted = probability >= self.threshold
            scores[start : start + len(actions)] = (predicted & (cut[:, 5] > 0.5)).flatten(1).sum(1).numpy()
        return scores[inverse.reshape(-1)]

    def _crops(self, maps: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        return crop_maps(self.setup.workspace_map, maps[None].expand(len(actions), -1, -1, -1), actions, self.crop_size)


@dataclass(frozen=True)
class CEMSettings:
    """The paper: 3 iterations of 300 samples, the top 20% as elites."""

    iterations: int = 3
    samples: int = 300
    elite_fraction: float = 0.2
    theta_std_bonus_deg: float = 10.0  # added to the elites' angle spread, as the authors do
    min_std_cells: float = 0.5  # no spread collapses below half a grid cell

    def __post_init__(self):
        if self.iterations < 1 or self.samples < 1 or not 0 < self.elite_fraction <= 1:
            raise ValueError(f"CEM needs iterations >= 1, samples >= 1 and 0 < elite_fraction <= 1, got {self}")


@dataclass
class PlanResult:
    push: np.ndarray  # (5,)
    score: int
    evaluated: int  # distinct pushes scored


def exhaustive(score: Callable[[np.ndarray], np.ndarray], space: ActionSpace) -> PlanResult:
    grid = space.grid()
    scores = score(grid)
    best = int(np.argmax(scores))
    return PlanResult(grid[best], int(scores[best]), len(grid))


class GridIndex:
    """The push grid as integer coordinates (x cell, y cell, height, angle), in a push's order, and back."""

    def __init__(self, space: ActionSpace):
        self.space = space
        self.axes = (space.grid_x, space.grid_y, np.asarray(space.z_levels), np.asarray(space.angles))
        self.pushes = {self.key(p): p for p in space.grid()}  # its keys are the feasible grid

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
    grid = GridIndex(space)
    keys = list(grid.pushes)
    angle_step = float(np.diff(space.angles).min()) if len(space.angles) > 1 else np.pi
    std_floor = np.array([settings.min_std_cells] * 4)
    n_elite = max(1, round(settings.elite_fraction * settings.samples))
    best, evaluated, mean, std = None, set(), None, None
    for iteration in range(settings.iterations):
        if iteration == 0:
            samples = [keys[i] for i in rng.integers(0, len(keys), settings.samples)]
        else:
            samples = []
            for _ in range(100):
                draw = np.floor(rng.normal(mean, std, size=(settings.samples, 4)) + 0.5).astype(int)
                draw = np.clip(draw, 0, grid.sizes - 1)
                samples += [k for k in map(tuple, draw.tolist()) if k in grid.pushes]
                if len(samples) >= settings.samples:
                    break
            samples = samples[: settings.samples] or [keys[i] for i in rng.integers(0, len(keys), settings.samples)]
        pushes = np.stack([grid.pushes[k] for k in samples])
        scores = score(pushes)
        evaluated.update(samples)
        order = np.argsort(-scores, kind="stable")
        if best is None or scores[order[0]] > best.score:
            best = PlanResult(pushes[order[0]], int(scores[order[0]]), 0)
        elites = np.array([samples[i] for i in order[:n_elite]], dtype=np.float64)
        mean = elites.mean(0)
        std = np.maximum(elites.std(0), std_floor)
        std[3] += np.deg2rad(settings.theta_std_bonus_deg) / angle_step
    best.evaluated = len(evaluated)
    return best


class RevealedSpace:
    """C_t of Algorithm 1: C_0 is the space visible at the start (or, for targeted revealing, everything
    outside the target), and each observation adds what the last push revealed by ``rule``."""

    def __init__(self, setup: PlantSetup, rule: str, target: np.ndarray | None = None):
        if target is not None and target.shape != setup.workspace_map.shape:
            raise ValueError(f"The target mask is {target.shape}, the workspace map {setup.workspace_map.shape}")
        self.setup, self.rule, self.target = setup, rule, target
        self.revealed: np.ndarray | None = None
        self.previous: WorkspaceMaps | None = None

    def observe(self, maps: WorkspaceMaps) -> np.ndarray:
        """Update C_t with a new observation; returns the space newly revealed since the previous one."""
        if self.previous is None:
            start = visible_space(self.rule, maps)
            self.revealed = start if self.target is None else start | ~self.target
            new = np.zeros_like(self.revealed)
        else:
            new = reveal(self.rule, self.previous, maps, self.setup.workspace_map).revealed & ~self.revealed
            self.revealed = self.revealed | new
        self.previous = maps
        return new
