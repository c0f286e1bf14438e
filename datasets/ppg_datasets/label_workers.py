"""ppg-label's worker processes: each opens the source dataset once, then decodes and labels whole
trials (the Dracaena's alignment is most of the work), while the main process writes the labelled
frames in order. Labels do not depend on where they are made: the alignment's random search is seeded.
What opens a dataset and labels a trial is passed in (``label.LabelJob.open``, ``label.trial_frames``)."""

from __future__ import annotations

import functools
import multiprocessing
from collections.abc import Callable, Iterator

_job = None  # the worker's LabelJob


def check_workers(workers: int) -> int:
    if workers < 0:
        raise ValueError(f"--workers must be 0 (label in this process) or more, got {workers}")
    return workers


def label_trials(cfg, job, trials: list, trial_frames: Callable, open_job: Callable) -> Iterator[list]:
    """``trial_frames(job, trial)`` of each trial, in the order given: here, or in ``cfg.workers``
    processes that each open their own job with ``open_job(cfg)``."""
    if check_workers(cfg.workers) == 0 or len(trials) <= 1:
        return (trial_frames(job, trial) for trial in trials)
    return _in_workers(cfg, trials, min(cfg.workers, len(trials)), trial_frames, open_job)


def _in_workers(cfg, trials: list, workers: int, trial_frames: Callable, open_job: Callable) -> Iterator[list]:
    context = multiprocessing.get_context("spawn")  # torch and the video decoders do not survive fork
    with context.Pool(workers, initializer=_open, initargs=(open_job, cfg)) as pool:
        yield from pool.imap(functools.partial(_label, trial_frames), trials)


def _open(open_job: Callable, cfg) -> None:
    global _job
    _job = open_job(cfg)


def _label(trial_frames: Callable, trial) -> list:
    return trial_frames(_job, trial)
