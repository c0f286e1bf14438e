"""The trials a recording holds: consecutive frames on one plant, their executed pushes, and those the
recording cut short (read by ``ppg-label`` and the regeneration's manifest)."""

import logging
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ppg_lerobot.features import PUSH_INDEX, SCENE_SEED, SCENE_VARIANT

from .schema import InteractionLog

logger = logging.getLogger(__name__)


@dataclass
class RecordedTrial:
    """Consecutive frames on one plant, from a reset to the next (the unit of labels and splits)."""

    first: int  # global frame indices [first, last)
    last: int
    pushes: list[int]  # global indices of executed pushes; each one's after-image is the next frame
    ended: bool = False  # it holds an end-of-trial frame (the teleoperator finished it)


def trials(log: InteractionLog, states: np.ndarray, actions: np.ndarray) -> tuple[list[RecordedTrial], dict[str, int]]:
    """Split a recording into trials and find the executed pushes of each.

    A trial ends where the plant changes (scene seed or variant) or is reset (the push count drops).
    lerobot-record ends its episodes by time, so its episodes need not match trials: a slow tick can
    leave a push's after-image in the next episode. Trials follow the plant, so nothing recorded is lost.
    """
    scene = [(log.value(s, SCENE_VARIANT), log.value(s, SCENE_SEED)) for s in states]
    count = [log.value(s, PUSH_INDEX) for s in states]
    starts = [0] + [i for i in range(1, len(states)) if scene[i] != scene[i - 1] or count[i] < count[i - 1]]
    found, skipped = [], {"end_of_trial": 0, "no_after_frame": 0, "not_executed": 0}
    for first, last in zip(starts, [*starts[1:], len(states)], strict=True):
        pushes, ended = [], False
        for i in range(first, last):
            if log.push(actions[i]).is_end_of_trial:
                skipped["end_of_trial"] += 1
                ended = True
            elif i + 1 == last:
                skipped["no_after_frame"] += 1
            elif count[i + 1] != count[i] + 1:
                skipped["not_executed"] += 1
            else:
                pushes.append(i)
        found.append(RecordedTrial(first, last, pushes, ended))
    return found, skipped


def incomplete_trials(log: InteractionLog, found: list[RecordedTrial], states: np.ndarray) -> list[dict]:
    """Trials of a recording made in trials (with end-of-trial frames) that have none: the recording
    stopped before the teleoperator finished them. Their pushes are labelled all the same."""
    if not any(t.ended for t in found):
        return []  # not recorded in trials (e.g. lerobot-rollout): nothing to compare with
    return [
        {
            "scene_seed": log.value(states[t.first], SCENE_SEED),
            "source_frames": [t.first, t.last],
            "pushes": len(t.pushes),
        }
        for t in found
        if not t.ended
    ]


def warn_incomplete(incomplete: list[dict], root: Path) -> None:
    for trial in incomplete:
        logger.warning(
            "WARNING: the trial on scene seed %g (frames %d-%d of %s) has %d pushes and no end-of-trial frame: "
            "the recording stopped before it finished. Its pushes are labelled. Next time end episodes by trials "
            "(docs/recording.md: press n when ppg_random_push logs a trial done, or record with ppg-regenerate-datasets)",
            trial["scene_seed"],
            trial["source_frames"][0],
            trial["source_frames"][1] - 1,
            root,
            trial["pushes"],
        )
