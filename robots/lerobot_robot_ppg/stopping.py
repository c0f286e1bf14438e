"""A recording stopped with SIGTERM (``kill <pid>``, a job scheduler) ends as Ctrl-C ends it, where the robot's
config opts in (``--robot.stop_on_sigterm=true``): the handler is process-wide.

Python's default for SIGTERM is to exit at once, and LeRobot writes a dataset's parquet footer and its
episode metadata only when it finalizes: a recording killed so leaves nothing that loads. As a
KeyboardInterrupt, LeRobot's ``record`` finalizes and keeps every finished episode (the one in progress
is dropped, as with Ctrl-C). SIGKILL cannot be caught; nothing helps there.
"""

from __future__ import annotations

import logging
import signal
import threading

logger = logging.getLogger(__name__)


def _interrupt(signum, frame) -> None:
    raise KeyboardInterrupt(f"stopped by signal {signal.Signals(signum).name}")


def stop_like_ctrl_c_on_sigterm() -> None:
    """Make SIGTERM raise KeyboardInterrupt in the main thread, unless the process already handles it."""
    if threading.current_thread() is not threading.main_thread():
        return
    if signal.getsignal(signal.SIGTERM) is not signal.SIG_DFL:
        return  # the host program has its own handler
    signal.signal(signal.SIGTERM, _interrupt)
    logger.debug("SIGTERM now stops the process as Ctrl-C does")
