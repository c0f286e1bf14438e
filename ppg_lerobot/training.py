"""Training SRPNet on crops held in memory, with checkpoint selection on validation AP (the authors'
protocol: Adam, validate every few hundred steps, keep the best validation AP)."""

from __future__ import annotations

import copy
import dataclasses
import logging
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
from torch import nn
from tqdm import tqdm

from .evaluation import average_precision, best_f1_threshold, scores_at_threshold
from .integrity import written_whole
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
    wall_seconds: float = 0.0  # the training loop's, over every session of a resumed run
    sessions: int = 1  # processes the run took: 1, and one more each time it was resumed
    earlier_sessions_seconds: float = 0.0  # the loop's wall time before this process resumed it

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
    state_path: Path | None = None,
) -> TrainResult:
    """Train ``policy`` (``loss_on_crops`` / ``predict_revealed``) and leave it at its best validation AP.
    With ``state_path``, the whole training state is written there at every validation, and a run that
    finds one made with the same settings goes on from it, as if never stopped."""
    torch.manual_seed(settings.seed)
    generator = torch.Generator().manual_seed(settings.seed)
    optimizer = torch.optim.Adam(policy.parameters(), lr=settings.lr, weight_decay=settings.weight_decay)
    n = len(train_crops.actions)
    run = _RunState(best=TrainResult(-1.0, 0, 0.0, 0.0), order=torch.randperm(n, generator=generator))
    if state_path is not None and (saved := _load_state(state_path, settings, policy)) is not None:
        run = saved.restore(policy, optimizer, generator)
        logger.info("%s: resumed at step %d from %s", desc, run.step, state_path)
    progress = tqdm(
        range(run.step + 1, settings.steps + 1), desc=desc, unit="step", initial=run.step, total=settings.steps
    )
    loop_start = time.perf_counter() - run.best.wall_seconds
    for step in [] if run.finished else progress:
        start = time.perf_counter()
        if run.cursor + settings.batch_size > n:
            run.order, run.cursor = torch.randperm(n, generator=generator), 0
        index = run.order[run.cursor : run.cursor + settings.batch_size]
        run.cursor += settings.batch_size
        policy.train()
        loss, parts = policy.loss_on_crops(expand(train_crops.select(index)), generator)
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        run.best.train_seconds += time.perf_counter() - start
        run.seen += len(index)
        run.step = step
        if step % settings.eval_every == 0 or step == settings.steps:
            policy.eval()
            val_ap = split_average_precision(predict_split(policy.predict_revealed, val_crops, expand), val_crops)
            run.best.history.append({"step": step, "loss": loss.item(), "val_ap": val_ap, **parts})
            progress.set_postfix(loss=f"{loss.item():.3f}", val_ap=f"{val_ap:.3f}")
            run.since_best += 1
            if val_ap > run.best.best_val_ap:
                run.best.best_val_ap, run.best.best_step, run.since_best = val_ap, step, 0
                run.best_state = copy.deepcopy(policy.state_dict())
            if settings.patience and run.since_best >= settings.patience and step < settings.steps:
                logger.info("%s: no better val AP in %d validations, stopped at step %d", desc, run.since_best, step)
                run.best.stopped_early = run.finished = True
            run.finished = run.finished or step == settings.steps
            run.best.wall_seconds = time.perf_counter() - loop_start
            if state_path is not None:
                _save_state(state_path, settings, run, policy, optimizer, generator)
            if run.finished:
                break
    progress.close()
    best = run.best
    best.steps_run = run.step
    policy.load_state_dict(run.best_state)
    policy.eval()
    best.samples_per_second = run.seen / max(best.train_seconds, 1e-9)
    return best


@dataclass
class _RunState:
    """What a run needs to go on where it stopped, besides the weights, optimizer and generator."""

    best: TrainResult
    order: torch.Tensor
    step: int = 0
    cursor: int = 0
    seen: int = 0
    since_best: int = 0
    finished: bool = False
    best_state: dict | None = None
    weights: dict | None = None
    optimizer: dict | None = None
    generator: torch.Tensor | None = None
    global_rng: torch.Tensor | None = None

    def restore(self, policy: nn.Module, optimizer: torch.optim.Optimizer, generator: torch.Generator) -> _RunState:
        policy.load_state_dict(self.weights)
        optimizer.load_state_dict(self.optimizer)
        generator.set_state(self.generator)
        torch.set_rng_state(self.global_rng)
        self.weights = self.optimizer = self.generator = self.global_rng = None
        if not self.finished:
            self.best.sessions += 1
            self.best.earlier_sessions_seconds = self.best.wall_seconds
        return self


def _save_state(path: Path, settings: TrainSettings, run: _RunState, policy, optimizer, generator) -> None:
    """The run's state at ``path``, written whole beside it and renamed into place (a kill leaves the last)."""
    state = dataclasses.replace(
        run,
        weights=policy.state_dict(),
        optimizer=optimizer.state_dict(),
        generator=generator.get_state(),
        global_rng=torch.get_rng_state(),
    )
    with written_whole(path) as partial:
        torch.save({**_made_by(settings, policy), "run": dataclasses.asdict(state)}, partial)


def _made_by(settings: TrainSettings, policy: nn.Module) -> dict:
    """What made a state: the training settings and the network (its config's training signature, where it
    has one; else the config). A state is only taken up by the same."""
    config = getattr(policy, "config", type(policy).__name__)
    signature = getattr(config, "training_signature", None)
    return {"settings": dataclasses.asdict(settings), "model": signature() if signature else repr(config)}


def _made_by_the_same(saved: dict, settings: TrainSettings, policy: nn.Module) -> bool:
    made_by = _made_by(settings, policy)
    if saved["settings"] != made_by["settings"]:
        return False
    # states saved before the training signature name the whole config: the same config takes them up
    return saved["model"] in (made_by["model"], repr(getattr(policy, "config", None)))


def saved_progress(path: Path) -> dict | None:
    """How far the run whose state is at ``path`` got: its step, best val AP and step, sessions and loop
    wall time; None when there is no state."""
    if not path.is_file():
        return None
    run = torch.load(path, weights_only=True)["run"]
    best = run["best"]
    return {
        "step": run["step"],
        "finished": run["finished"],
        "best_val_ap": best["best_val_ap"],
        "best_step": best["best_step"],
        "sessions": best["sessions"],
        "wall_seconds": best["wall_seconds"],
    }


def _set_aside(path: Path) -> Path:
    """``path`` renamed to a free ``<stem>.superseded-<time>[-n]<suffix>`` beside it."""
    stamp, n = time.strftime("%Y%m%d-%H%M%S"), 0
    while (kept := path.with_name(f"{path.stem}.superseded-{stamp}{f'-{n}' if n else ''}{path.suffix}")).exists():
        n += 1
    return path.rename(kept)


def _load_state(path: Path, settings: TrainSettings, policy: nn.Module) -> _RunState | None:
    """The run saved at ``path`` if it was trained with ``settings`` on the same network; None when there
    is none or it was not."""
    if not path.is_file():
        return None
    saved = torch.load(path, weights_only=True)  # tensors, numbers and strings only
    if not _made_by_the_same(saved, settings, policy):
        kept = _set_aside(path)  # never overwritten: a run that should have resumed can still take it up
        ours = dataclasses.asdict(settings)
        differ = {k: (v, ours.get(k)) for k, v in saved["settings"].items() if ours.get(k) != v}
        logger.warning(
            "%s was made by another run (%s): starting afresh. That state is kept as %s; to go on from it, "
            "train as it was trained and rename it back",
            path,
            f"settings it had / these: {differ}" if differ else "another network: its config's training fields differ",
            kept,
        )
        return None
    fields = saved["run"]
    return _RunState(**{**fields, "best": TrainResult(**fields["best"])})
