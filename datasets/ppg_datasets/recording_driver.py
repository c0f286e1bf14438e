"""Running the stock ``lerobot-record`` on the simulator so that every trial it asks for is recorded,
whatever the machine's load.

``lerobot-record`` ends an episode by time, and a simulated push takes as long as the CPU needs, so a
time budget either cuts trials (a loaded CPU) or records idle frames (a fast one). LeRobot 0.7.1 lets no
robot or teleoperator end an episode, but its recording controls read the keys of the terminal it runs
in: ``n`` ends the episode (and saves it), ``q`` stops the recording (and saves the episode in progress).
So the recording runs on a pseudo-terminal, and this driver presses ``n`` when ``ppg_random_push`` logs
that a trial is done, and ``q`` once all are: one episode per trial, and the episode time only a
ceiling. A person recording in a terminal can do the same by hand."""

from __future__ import annotations

import contextlib
import logging
import os
import pty
import signal
import subprocess
from collections.abc import Callable, Sequence
from pathlib import Path

from ppg_lerobot.recording_progress import ALL_TRIALS_DONE_PATTERN, TRIAL_DONE_PATTERN

logger = logging.getLogger(__name__)

NEXT_EPISODE, STOP_RECORDING = b"n", b"q"


class RecordingFailed(RuntimeError):
    """lerobot-record exited with an error; the message holds the end of its log."""


def log_tail(log_path: Path, lines: int = 15) -> str:
    text = log_path.read_text(errors="replace").splitlines()
    return "\n".join(text[-lines:])


def record_trials(
    command: Sequence[str],
    trials: int,
    log_path: Path,
    on_trial: Callable[[int, int], None] | None = None,
    on_start: Callable[[subprocess.Popen], None] | None = None,
) -> int:
    """Run ``command`` (a lerobot-record with ``--teleop.type=ppg_random_push --teleop.trials=<trials>``)
    and end each episode after its trial; returns the trials the teleoperator reported done. Its output
    goes to ``log_path``; ``on_trial(done, trials)`` follows the progress, ``on_start(process)`` is told
    of the process, which runs in its own process group (whoever stops the run stops it). Raises
    RecordingFailed with the log's end if lerobot-record fails."""
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}  # not pynput
    done = 0
    keys, terminal = pty.openpty()  # lerobot-record reads its controls from a terminal on stdin
    log = log_path.open("w")
    try:
        process = subprocess.Popen(
            list(command),
            stdin=terminal,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            env=env,
            text=True,
            errors="replace",  # one undecodable byte in its output must not end the recording
            start_new_session=True,  # its own process group: stopped as a whole, with what it forks
        )
    except BaseException:
        os.close(keys)
        log.close()
        raise
    finally:
        os.close(terminal)
    with log:
        if on_start is not None:
            on_start(process)
        try:
            for line in process.stdout:
                log.write(line)
                if (match := TRIAL_DONE_PATTERN.search(line)) is not None:
                    done = int(match.group(1))
                    os.write(keys, NEXT_EPISODE)
                elif (match := ALL_TRIALS_DONE_PATTERN.search(line)) is not None:
                    done = int(match.group(1))
                    os.write(keys, STOP_RECORDING)
                else:
                    continue
                log.flush()
                if on_trial is not None:
                    on_trial(done, trials)
            returncode = process.wait()
        except BaseException:
            with contextlib.suppress(ProcessLookupError):  # its whole group, as the run's stop does
                os.killpg(process.pid, signal.SIGKILL)
            process.wait()
            raise
        finally:
            os.close(keys)
    if returncode != 0:
        raise RecordingFailed(
            f"lerobot-record failed (exit {returncode}); the end of {log_path}:\n{log_tail(log_path)}"
        )
    return done
