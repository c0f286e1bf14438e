"""ppg-label's worker processes: each opens the source dataset once, then decodes and labels whole
trials (the Dracaena's alignment is most of the work), while the main process writes the labelled
frames in order. Labels do not depend on where they are made: the alignment's random search is seeded."""

from __future__ import annotations

import multiprocessing
from collections.abc import Iterator

_job = None  # the worker's LabelJob


def check_workers(workers: int) -> int:
    if workers < 0:
        raise ValueError(f"--workers must be 0 (label in this process) or more, got {workers}")
    return workers


def label_trials(cfg, job, trials: list) -> Iterator[list]:
    """Each trial's labelled frames and statistics (``label.trial_frames``), in the order given."""
    from .label import trial_frames

    workers = check_workers(cfg.workers)
    if workers == 0 or len(trials) <= 1:
        return (trial_frames(job, trial) for trial in trials)
    return _in_workers(cfg, trials, workers)


def _in_workers(cfg, trials: list, workers: int) -> Iterator[list]:
    context = multiprocessing.get_context("spawn")  # torch and the video decoders do not survive fork
    with context.Pool(min(workers, len(trials)), initializer=_open, initargs=(cfg,)) as pool:
        yield from pool.imap(_label, trials)


def _open(cfg) -> None:
    global _job
    from .label import LabelJob

    _job = LabelJob.open(cfg)


def _label(trial) -> list:
    from .label import trial_frames

    return trial_frames(_job, trial)
