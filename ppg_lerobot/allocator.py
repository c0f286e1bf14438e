"""Freed memory kept for reuse. glibc's malloc gives every block above its mmap threshold (at most 32 MB
by default) back to the kernel when it is freed, so each training step of 200 px crops mapped its large
activations afresh and faulted them in page by page: on a 2-core AMD EPYC the kernel took as much CPU as
the training (2.9 s of system time against 3.3 s of user time a step, 750,000 page faults;
docs/training.md); a vines planning step spent a third of its CPU so (docs/planning.md). A process that
trains or plans raises the threshold and the trim threshold once, at its start."""

import ctypes
import logging
import os

logger = logging.getLogger(__name__)

M_TRIM_THRESHOLD, M_MMAP_THRESHOLD = -1, -3  # glibc's mallopt parameters
MMAP_THRESHOLD = 1 << 30  # blocks below 1 GB come from the heap, and are reused there once freed
TRIM_THRESHOLD = 2**31 - 1  # the heap's free top is kept (mallopt takes an int)
# the user's own malloc settings, which this leaves as they are
USER_SETTINGS = ("MALLOC_MMAP_THRESHOLD_", "MALLOC_TRIM_THRESHOLD_", "GLIBC_TUNABLES")


def keep_freed_memory() -> bool:
    """Have glibc's malloc keep freed blocks for reuse in this process; whether it now does. A process-wide
    setting, so only entry points that own their process call it (never on import). Not glibc, or malloc
    settings of the user's own in the environment: nothing changes."""
    if any(name in os.environ for name in USER_SETTINGS):
        return False
    try:
        mallopt = ctypes.CDLL("libc.so.6").mallopt
    except (OSError, AttributeError):  # not glibc (macOS, musl): their allocators differ
        return False
    kept = bool(mallopt(M_MMAP_THRESHOLD, MMAP_THRESHOLD)) and bool(mallopt(M_TRIM_THRESHOLD, TRIM_THRESHOLD))
    logger.debug("glibc malloc keeps freed blocks for reuse: %s", kept)
    return kept
