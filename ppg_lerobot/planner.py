"""Choosing the push that reveals the most new space (the paper's Algorithm 1, Sec. 4.3).

A candidate's score is the number of map pixels inside the region of interest that a model predicts
revealed (probability >= threshold, where the map has depth) and that are not yet in the space revealed
so far, C_t. ``exhaustive`` scores every grid push; ``cem`` runs the cross-entropy method over the grid.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

import numpy as np
import torch

from .actions import ActionSpace, Push
from .geometry import WorkspaceMaps
from .labels import reveal, visible_space
from .model import Crops, RevealPredictor, crops_of_map, median_blur
from .plants import PlantSetup


@dataclass
class MapState:
    """One observation's workspace maps as tensors: rgb (3, H, W) in [0, 1], height (1, H, W) metres,
    depth_valid (H, W)."""

    rgb: torch.Tensor
    height: torch.Tensor
    depth_valid: torch.Tensor

    @classmethod
    def from_maps(cls, maps: WorkspaceMaps, median_blur_kernel: int = 0) -> MapState:
        """From numpy workspace maps; ``median_blur_kernel`` blurs the heights as a model's inputs expect."""
        height = median_blur(
            torch.from_numpy(np.where(maps.valid, maps.height, 0.0)).float()[None, None], median_blur_kernel
        )
        rgb = torch.from_numpy(np.ascontiguousarray(maps.rgb)).permute(2, 0, 1).float() / 255
        return cls(rgb, height[0], torch.from_numpy(np.asarray(maps.valid, dtype=bool)))


class RevealModel(Protocol):
    """What the planner asks of a model: prepare one observation, then the (B, S, S) crops (S =
    ``crop_size``, centred at each push start, as ``crop_maps`` cuts them) of where each push is predicted
    to reveal space."""

    crop_size: int

    def prepare(self, state: MapState) -> object: ...

    def revealed(self, prepared: object, actions: torch.Tensor) -> torch.Tensor: ...


class CropModel:
    """A model that predicts from cut crops (``predict(Crops) -> (B, S, S)`` probabilities), thresholded:
    the hand-crafted models, and SRPNet run the naive way (one full forward pass per push)."""

    def __init__(self, setup: PlantSetup, predict: Callable[[Crops], torch.Tensor], crop_size: int, threshold=0.5):
        self.setup, self.predict, self.crop_size, self.threshold = setup, predict, crop_size, threshold

    def prepare(self, state: MapState) -> torch.Tensor:
        return torch.cat([state.rgb, state.height, state.depth_valid[None].float()])

    def revealed(self, maps: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        cut = crops_of_map(self.setup.workspace_map, maps, actions, self.crop_size)
        return self.predict(Crops(cut[:, :3], cut[:, 3:4], cut[:, 4] > 0.5, actions)) >= self.threshold


class NetworkModel:
    """SRPNet for planning: the input channels are prepared once per map, each distinct crop is encoded
    once, and the prediction is thresholded on the logit margin. Scores equal ``CropModel`` over
    ``RevealPredictor.forward`` up to float rounding (tested)."""

    def __init__(self, setup: PlantSetup, predictor: RevealPredictor, threshold: float = 0.5):
        if not 0.0 < threshold < 1.0:
            raise ValueError(f"The reveal threshold must lie in (0, 1), got {threshold}")
        self.setup, self.predictor = setup, predictor
        self.margin = math.log(threshold / (1.0 - threshold))

    @property
    def crop_size(self) -> int:
        return self.predictor.inputs.crop_size

    def prepare(self, state: MapState) -> torch.Tensor:
        return self.predictor.planning_map(state.rgb, state.height, state.depth_valid)

    def revealed(self, planning_map: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        starts, crop_of = torch.unique(actions[:, :2], dim=0, return_inverse=True)
        images = self.predictor.images_at(self.setup.workspace_map, planning_map, starts)
        return self.predictor.revealed_margin(images, crop_of, actions) >= self.margin


class PushScorer:
    """Scores pushes (N, 5) by the pixels ``model`` predicts revealed in their crops that are inside the
    region of interest, have depth, and are not yet in C_t. Pushes repeated on the grid are scored once,
    and a push whose crop holds no such pixel scores 0 without running the model."""

    def __init__(self, setup: PlantSetup, model: RevealModel, batch_size: int = 32):
        self.setup, self.model, self.batch_size = setup, model, batch_size
        self.roi = torch.from_numpy(setup.roi_mask)

    def __call__(self, state: MapState, pushes: np.ndarray, revealed_so_far: np.ndarray) -> np.ndarray:
        """(N,) predicted new revealed pixels of each push."""
        pushes = np.asarray(pushes, dtype=np.float64).reshape(-1, 5)
        unique, inverse = np.unique(pushes, axis=0, return_inverse=True)  # sorted: shared starts are adjacent
        countable = torch.from_numpy(~np.asarray(revealed_so_far, dtype=bool)) & self.roi & state.depth_valid
        prepared = self.model.prepare(state)
        scores = np.zeros(len(unique), dtype=np.int64)
        for start in range(0, len(unique), self.batch_size):
            actions = torch.from_numpy(unique[start : start + self.batch_size]).float()
            counted = crops_of_map(self.setup.workspace_map, countable[None], actions, self.model.crop_size)[:, 0]
            active = counted.flatten(1).any(1)
            if active.any():
                predicted = self.model.revealed(prepared, actions[active])
                batch = scores[start : start + len(actions)]
                counts = (predicted & counted[active]).view(torch.uint8).sum((1, 2), dtype=torch.int32)
                batch[active.numpy()] = counts.numpy()
        return scores[inverse.reshape(-1)]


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


PLANNERS = ("cem", "exhaustive")


class PushChooser:
    """Chooses the pushes of one trial from the workspace maps and C_t: PPG with a reveal model, or a
    baseline that ignores the scene. ``reset`` starts a trial with its own random stream."""

    name: str = ""
    last_plan: PlanResult | None = None  # the search behind the last push, for choosers that plan

    def reset(self, rng: np.random.Generator) -> None:
        self.rng = rng

    def choose(self, maps: WorkspaceMaps, revealed: np.ndarray) -> Push:
        raise NotImplementedError


class PPG(PushChooser):
    """Algorithm 1 with a reveal model: the push predicted to reveal the most space outside C_t.
    ``median_blur`` is the model's height preparation (the Dracaena SRPNet's 5 x 5 median)."""

    def __init__(
        self,
        name: str,
        setup: PlantSetup,
        model: RevealModel,
        median_blur: int = 0,
        planner: str = "cem",
        cem_settings: CEMSettings | None = None,
        batch_size: int = 32,
    ):
        if planner not in PLANNERS:
            raise ValueError(f"planner must be one of {PLANNERS}, got {planner!r}")
        self.name, self.setup, self.median_blur = name, setup, median_blur
        self.scorer = PushScorer(setup, model, batch_size)
        self.planner, self.cem_settings = planner, cem_settings or CEMSettings()

    def choose(self, maps: WorkspaceMaps, revealed: np.ndarray) -> Push:
        state = MapState.from_maps(maps, self.median_blur)

        def score(pushes):
            return self.scorer(state, pushes, revealed)

        space = self.setup.action_space
        if self.planner == "exhaustive":
            self.last_plan = exhaustive(score, space)
        else:
            self.last_plan = cem(score, space, self.rng, self.cem_settings)
        return Push.from_array(self.last_plan.push)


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
