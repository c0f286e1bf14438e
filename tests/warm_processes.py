"""Commands as processes forked from a server that has imported torch and LeRobot already.

Importing LeRobot costs 12-15 s of CPU per process on the project's 2-core machines, and the suite starts
about a hundred commands. ``multiprocessing``'s fork server imports ``PRELOAD`` once; each command is
then a child forked from it that runs the console script's real entry point (or ``python <script>``)
with its own pid, argv, working directory, stdout and stderr, and exits with the status the command
would (a signal's death as ``-signal``, as ``subprocess`` reports it). Only the import is shared.

A command runs warm only where nothing read at import could differ: every variable the server started
with must be unchanged, and the caller must ask for no other environment. Variables set since (libraries
set some for themselves in this process) are passed on to the child. Anything else (another
environment, stdin, a launcher) runs as a plain subprocess.
"""

from __future__ import annotations

import atexit
import faulthandler
import multiprocessing
import multiprocessing.forkserver
import os
import runpy
import signal
import subprocess
import sys
import tempfile
import threading
from importlib.metadata import entry_points
from pathlib import Path

PRELOAD = [
    "torch",
    "lerobot.scripts.lerobot_record",
    "lerobot.scripts.lerobot_train",
    "lerobot.scripts.lerobot_eval",
    "lerobot.scripts.lerobot_rollout",
    "mujoco",
]
# set per test by pytest, and read by nothing a command imports
VOLATILE = ("PYTEST_CURRENT_TEST",)
_context = multiprocessing.get_context("forkserver")
_server_environment: dict | None = None
_starting = threading.Lock()


def start_server() -> None:
    """Start the fork server now, at this process's priority and environment (call it once, early: a
    server started while a test runs at real-time priority would pass that priority to every command)."""
    global _server_environment
    _context.set_forkserver_preload(PRELOAD)
    multiprocessing.forkserver.ensure_running()
    _server_environment = _environment(os.environ)


def _environment(env) -> dict:
    return {k: v for k, v in env.items() if k not in VOLATILE}


def runs_warm(argv: list[str], env: dict | None) -> bool:
    """Whether ``argv`` can run forked from the server: a console script of this environment, or
    ``python <script>``, in an environment that keeps every variable the server started with."""
    if _server_environment is None or (env is not None and _environment(env) != _environment(os.environ)):
        return False
    now = _environment(os.environ)
    if any(now.get(key) != value for key, value in _server_environment.items()):
        return False
    return argv[0] in ("python", sys.executable) or _entry_point(argv[0]) is not None


def _entry_point(command: str):
    found = entry_points(group="console_scripts", name=Path(command).name)
    return next(iter(found), None) if Path(command).parent in (Path(), Path(sys.executable).parent) else None


def _child(argv: list[str], environment: dict, cwd: str, stdout: str, stderr: str, stacks_on_fault: bool) -> None:
    """In the forked child: the command's environment, directory, output files and argv, then its entry
    point."""
    os.environ.update(environment)
    os.chdir(cwd)
    for fd, path in ((1, stdout), (2, stderr)):
        target = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC)
        os.dup2(target, fd)
        os.close(target)
    signal.signal(signal.SIGINT, signal.default_int_handler)  # as a fresh interpreter has it
    # and its default start method: a forkserver child inherits "forkserver", so every process the command
    # started (LeRobot's episode saving) would cold-start a fork server of its own, 15 s an episode
    multiprocessing.set_start_method(None, force=True)
    if stacks_on_fault:
        faulthandler.enable()
    try:
        if argv[0] in ("python", sys.executable):
            sys.argv = argv[1:]
            runpy.run_path(argv[1], run_name="__main__")
        else:
            sys.argv = [str(Path(sys.executable).parent / Path(argv[0]).name), *argv[1:]]
            sys.exit(_entry_point(argv[0]).load()())
    finally:
        atexit._run_exitfuncs()  # multiprocessing's children skip them; a finished interpreter runs them


class WarmProcess:
    """A command forked from the server, with the part of ``subprocess.Popen``'s interface the tests use:
    ``pid``, ``poll``, ``wait``, ``send_signal``, ``kill``, ``returncode``, and ``output()`` once it ended."""

    def __init__(self, argv: list[str], stacks_on_fault: bool = False):
        self.args = list(argv)
        self._files = tempfile.TemporaryDirectory(prefix="warm_process_")
        self._stdout, self._stderr = (str(Path(self._files.name) / name) for name in ("stdout", "stderr"))
        self._process = _context.Process(
            target=_child, args=(self.args, dict(os.environ), os.getcwd(), self._stdout, self._stderr, stacks_on_fault)
        )
        with _starting:
            self._process.start()
            # Only the thread that runs a command reads its exit status. Process.start() in any thread polls
            # every child multiprocessing lists, and of two threads polling one forkserver child the one that
            # finds the status already read records 255 over it (CPython gh-130895).
            multiprocessing.process._children.discard(self._process)
        self.pid = self._process.pid

    @property
    def returncode(self) -> int | None:
        return self._process.exitcode

    def poll(self) -> int | None:
        return self._process.exitcode

    def wait(self, timeout: float | None = None) -> int:
        self._process.join(timeout)
        if self._process.exitcode is None:
            raise subprocess.TimeoutExpired(self.args, timeout)
        return self._process.exitcode

    def send_signal(self, sig: int) -> None:
        if self._process.exitcode is None:
            os.kill(self.pid, sig)

    def kill(self) -> None:
        self.send_signal(signal.SIGKILL)

    def output(self) -> tuple[str, str]:
        return tuple(Path(path).read_text(errors="replace") for path in (self._stdout, self._stderr))

    def completed(self, timeout: float | None) -> subprocess.CompletedProcess:
        """Wait for the end (killed past ``timeout``, then TimeoutExpired) and return what it printed."""
        try:
            self.wait(timeout)
        except subprocess.TimeoutExpired:
            self.kill()
            self.wait()
            stdout, stderr = self.output()
            raise subprocess.TimeoutExpired(self.args, timeout, output=stdout, stderr=stderr) from None
        stdout, stderr = self.output()
        self._files.cleanup()
        return subprocess.CompletedProcess(self.args, self.returncode, stdout, stderr)


def run(argv: list[str], timeout: float | None = None, env: dict | None = None, **flags) -> subprocess.CompletedProcess:
    """``subprocess.run(argv, capture_output=True, text=True, timeout=..., env=...)``, forked warm where
    ``runs_warm`` allows."""
    argv = [str(a) for a in argv]
    if runs_warm(argv, env):
        return WarmProcess(argv, **flags).completed(timeout)
    return subprocess.run(argv, capture_output=True, text=True, timeout=timeout, env=env)


def popen(argv: list[str]) -> WarmProcess | subprocess.Popen:
    """A command started in the background, output kept (``output()`` on a WarmProcess)."""
    argv = [str(a) for a in argv]
    if runs_warm(argv, None):
        return WarmProcess(argv)
    return subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
