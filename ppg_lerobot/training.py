"""Training SRPNet on crops held in memory, with checkpoint selection on validation AP (the authors'
protocol: Adam, validate every few hundred steps, keep the best validation AP)."""

from __future__ import annotations

import copy
import logging
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import torch
from torch import nn
from tqdm import tqdm

from .evaluation import average_precision, best_f1_threshold, scores_at_threshold
from .model import Crops

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class TrainSettings:
    steps: int = 2000  # the cap, with early stopping
    batch_size: int = 32
    lr: float = 1e-3
    weight_decay: float = 1e-8
    eval_every: int = 200
    seed: int = 0
    # Early stopping: stop after this many validations in a row without a better val AP; 0 never stops early
    patience: int = 0

    def __post_init__(self):
        if self.patience < 0:
            raise ValueError(f"train.patience must be 0 (no early stopping) or more validations, got {self.patience}")


@dataclass
class TrainResult:
    best_val_ap: float
    best_step: int
    train_seconds: float
    samples_per_second: float
    history: list[dict] = field(default_factory=list)
    steps_run: int = 0
    stopped_early: bool = False

    @property
    def plateaued(self) -> bool:
        return plateaued(self.history, self.best_step)


def plateaued(history: list[dict], best_step: int) -> bool:
    """A run plateaued when its best val AP came before the last quarter of its validations: later ones
    did not improve on it, so more steps would not have either (by this rule)."""
    steps = [h["step"] for h in history]
    return best_step in steps and steps.index(best_step) < 0.75 * len(steps)


def predict_split(predict: Callable[[Crops], torch.Tensor], crops: Crops, expand, batch_size: int = 32) -> np.ndarray:
    """Predicted revealed probabilities of every crop pixel, (N, S, S) float32."""
    out = [
        predict(expand(crops.select(slice(i, i + batch_size)))).numpy()
        for i in range(0, len(crops.actions), batch_size)
    ]
    return np.concatenate(out).astype(np.float32)


def split_threshold(probabilities: np.ndarray, crops: Crops) -> tuple[float, float]:
    """The F1-best reveal threshold over a split's valid pixels, and its F1: a briefly trained model's
    probabilities stay below the paper's 0.5, so the planner's threshold is chosen on validation data."""
    return best_f1_threshold(*_valid_pixels(probabilities, crops))


def split_scores_at(probabilities: np.ndarray, crops: Crops, threshold: float = 0.5) -> dict[str, float]:
    """Precision, recall, F1 and predicted share at a fixed threshold (the paper's 0.5) over a split's valid
    pixels, with the highest probability: whether a model reaches that threshold uncalibrated."""
    return scores_at_threshold(*_valid_pixels(probabilities, crops), threshold)


def split_average_precision(probabilities: np.ndarray, crops: Crops) -> float:
    """The paper's AP: over the flat set of valid pixels of the whole split."""
    return average_precision(*_valid_pixels(probabilities, crops))


def _valid_pixels(probabilities: np.ndarray, crops: Crops) -> tuple[np.ndarray, np.ndarray]:
    """A split's predictions and labels over its valid pixels, flat."""
    valid = crops.valid.numpy()
    return probabilities[valid], crops.revealed.numpy()[valid]


def train(
    policy: nn.Module,
    train_crops: Crops,
    val_crops: Crops,
    settings: TrainSettings,
    expand: Callable[[Crops], Crops],
    desc: str = "training",
) -> TrainResult:
    """Train ``policy`` (``loss_on_crops`` / ``predict_revealed``) and leave it at its best validation AP."""
    torch.manual_seed(settings.seed)
    generator = torch.Generator().manual_seed(settings.seed)
    optimizer = torch.optim.Adam(policy.parameters(), lr=settings.lr, weight_decay=settings.weight_decay)
    n = len(train_crops.actions)
    best = TrainResult(-1.0, 0, 0.0, 0.0)
    best_state = None
    order = torch.randperm(n, generator=generator)
    cursor, seen, train_time, since_best = 0, 0, 0.0, 0
    progress = tqdm(range(1, settings.steps + 1), desc=desc, unit="step")
    for step in progress:
        start = time.perf_counter()
        if cursor + settings.batch_size > n:
            order, cursor = torch.randperm(n, generator=generator), 0
        index = order[cursor : cursor + settings.batch_size]
        cursor += settings.batch_size
        policy.train()
        loss, parts = policy.loss_on_crops(expand(train_crops.select(index)), generator)
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        train_time += time.perf_counter() - start
        seen += len(index)
        if step % settings.eval_every == 0 or step == settings.steps:
            policy.eval()
            val_ap = split_average_precision(predict_split(policy.predict_revealed, val_crops, expand), val_crops)
            best.history.append({"step": step, "loss": loss.item(), "val_ap": val_ap, **parts})
            progress.set_postfix(loss=f"{loss.item():.3f}", val_ap=f"{val_ap:.3f}")
            since_best += 1
            if val_ap > best.best_val_ap:
                best.best_val_ap, best.best_step, since_best = val_ap, step, 0
                best_state = copy.deepcopy(policy.state_dict())
            if settings.patience and since_best >= settings.patience and step < settings.steps:
                logger.info("%s: no better val AP in %d validations, stopped at step %d", desc, since_best, step)
                best.stopped_early = True
                break
    best.steps_run = step
    progress.close()
    policy.load_state_dict(best_state)
    policy.eval()
    best.train_seconds = train_time
    best.samples_per_second = seen / max(train_time, 1e-9)
    return best
