"""How the ``ppg-*`` commands end on a user error: one line that names the problem and the fix, exit 2.

A user error is an error this project raises on purpose about its input (a bad value, a missing or
existing file, a dataset that does not fit): one of ``USER_ERRORS`` whose innermost frame is in one of
the project's packages. Anything else, such as a ``ValueError`` from inside numpy, is a bug and keeps its
traceback; so does every error with ``PPG_DEBUG=1``.
"""

from __future__ import annotations

import functools
import os
import sys
from collections.abc import Callable
from pathlib import Path

from draccus.utils import ParsingError

USER_ERRORS = (ValueError, KeyError, FileNotFoundError, FileExistsError, NotADirectoryError, IsADirectoryError)
PROJECT_PACKAGES = frozenset(
    {"ppg_lerobot", "ppg_datasets", "ppg_experiments", "lerobot_policy_srpnet", "lerobot_robot_ppg"}
)
USER_ERROR_EXIT = 2
DEBUG_ENV = "PPG_DEBUG"


def raised_by_project(err: BaseException) -> bool:
    """Whether the innermost frame of ``err``'s traceback is the project's own code."""
    tb = err.__traceback__
    if tb is None:
        return False
    while tb.tb_next is not None:
        tb = tb.tb_next
    module = tb.tb_frame.f_globals.get("__name__", "")
    return module.split(".")[0] in PROJECT_PACKAGES


def project_user_error(err: BaseException) -> BaseException | None:
    """The user error behind ``err``: itself, or the cause of draccus' ParsingError, which wraps what a
    config's ``__post_init__`` raises about an argument."""
    if isinstance(err, ParsingError) and err.__cause__ is not None:
        return project_user_error(err.__cause__)
    return err if isinstance(err, USER_ERRORS) and raised_by_project(err) else None


def user_message(err: BaseException) -> str:
    text = err.args[0] if isinstance(err, KeyError) and err.args else str(err)
    return str(text).strip() or type(err).__name__


def user_errors_exit_cleanly(main: Callable) -> Callable:
    """Wrap a command's ``main``: a user error prints ``<command>: error: <message>`` and exits 2."""

    @functools.wraps(main)
    def wrapper(*args, **kwargs):
        try:
            return main(*args, **kwargs)
        except (*USER_ERRORS, ParsingError) as err:
            cause = project_user_error(err)
            if os.environ.get(DEBUG_ENV) == "1" or cause is None:
                raise
            print(f"{Path(sys.argv[0]).name}: error: {user_message(cause)}", file=sys.stderr)
            print(f"(set {DEBUG_ENV}=1 for the traceback)", file=sys.stderr)
            sys.exit(USER_ERROR_EXIT)

    return wrapper
