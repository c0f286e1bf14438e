import contextlib
import dataclasses
import functools
import os
import shutil
import signal
import subprocess
import sys
import threading
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")  # before anything imports mujoco

import pytest
import warm_processes
from filelock import FileLock
from ppg_datasets.recording_driver import record_trials

from ppg_lerobot.actions import Push
from ppg_lerobot.sim import PlantSim, SimConfig
from ppg_lerobot.sim.sensor import SensorConfig

# Tests that use these fixtures record or label a dataset first (tens of seconds, once per session).
RECORDING_FIXTURES = {"recorded_vines", "recorded_dracaena", "labelled_vines", "labelled_dracaena", "labelled_toy"}


# Modules whose module-scoped fixture runs several commands at once: one pytest-xdist worker runs each
# whole, so the fixture runs once.
WHOLE_MODULES = {"test_cli_help.py", "test_cli_errors.py", "test_toy_plant.py", "test_rgbd_camera.py"}


def pytest_collection_modifyitems(items):
    """Mark the tests that need a recording as slow (``pytest -m "not slow"`` skips them), and those that
    drive franky-sim as ``franky_sim``: its arm tracks within a millimetre only on a CPU it does not share
    with busy work (the reach check failed 6 times in 9 on 2 cores running other jobs), so ``make test``
    runs them alone after the rest. Under pytest-xdist, a module in ``WHOLE_MODULES`` runs on one worker."""
    for item in items:
        if RECORDING_FIXTURES & set(item.fixturenames):
            item.add_marker(pytest.mark.slow)
        if "franky_sim" in item.fixturenames:
            item.add_marker(pytest.mark.franky_sim)
            item.add_marker(pytest.mark.xdist_group("franky_sim"))
        elif item.path.name in WHOLE_MODULES:
            item.add_marker(pytest.mark.xdist_group(item.path.name))


BIN = Path(sys.executable).parent
PROJECT = Path(__file__).resolve().parents[1]
# Closed GOPs: LeRobot 0.6.1 concatenates episode videos, and x265's default open GOPs then cannot be
# decoded at the first frames of later episodes.
DEPTH_ENCODER_OPTION = (
    '--dataset.depth_encoder.extra_options={"x265-params": "lossless=1:open-gop=0:bframes=0:log-level=error"}'
)

# Small scenes keep the suite fast; the physics and rendering paths are the full ones.
# Exact frames: the geometry tests compare observations with the simulator's exact truth
EXACT = SensorConfig(enabled=False)
SMALL_VINES = SimConfig(plant="vines", size=10, camera_width=128, camera_height=128, seed=3, sensor=EXACT)
SMALL_DRACAENA = SimConfig(plant="dracaena", size=10, camera_width=128, camera_height=128, seed=3, sensor=EXACT)


@pytest.fixture
def vines_sim():
    sim = PlantSim(SMALL_VINES)
    yield sim
    sim.close()


@pytest.fixture
def dracaena_sim():
    sim = PlantSim(SMALL_DRACAENA)
    yield sim
    sim.close()


def pytest_xdist_auto_num_workers(config):
    """``-n auto``: a worker per core, at most 4 (each holds a fork server with torch and LeRobot loaded,
    about 1 GB; the suite's longest tests, not its number, bound it past that). Not more: on the 2-core
    AMD EPYC family 25, 3 workers ran the parallel part in 9 min 44 s against 2 workers' 8 min 54 s."""
    return min(os.cpu_count() or 1, 4)


def pytest_sessionstart(session):
    """The fork server for warm commands, before any test raises pytest's priority (``franky_sim``); not
    in pytest-xdist's controller, which runs no test (each worker starts its own)."""
    controls_workers = getattr(session.config, "workerinput", None) is None and session.config.getoption(
        "numprocesses", None
    )
    if not controls_workers:
        warm_processes.start_server()


def run_command(name: str, *args: str, timeout: int = 600, **env: str) -> subprocess.CompletedProcess:
    """An installed console command (a LeRobot CLI or one of ours, or ``python``) as its own process,
    output captured: forked warm (``warm_processes``) unless ``env`` changes the environment."""
    environment = {**os.environ, **env} if env else None
    return warm_processes.run([str(BIN / name), *args], timeout=timeout, env=environment)


def run_commands_concurrently(commands: dict, timeout: int = 300) -> dict:
    """``run_command`` of each value (name, *args), one per CPU at a time: key -> CompletedProcess."""
    with ThreadPoolExecutor(max_workers=os.cpu_count() or 2) as pool:
        futures = {key: pool.submit(run_command, *argv, timeout=timeout) for key, argv in commands.items()}
        return {key: future.result() for key, future in futures.items()}


def record_dataset_flags(repo_id: str, root: Path, episodes: int, episode_time_s: float) -> list[str]:
    """lerobot-record's dataset options for a local, offline recording at one push per second."""
    return [
        f"--dataset.repo_id={repo_id}",
        f"--dataset.root={root}",
        f"--dataset.num_episodes={episodes}",
        "--dataset.fps=1",
        f"--dataset.episode_time_s={episode_time_s}",
        "--dataset.reset_time_s=0",
        "--dataset.push_to_hub=false",
        "--dataset.no_stamp=true",
        "--dataset.single_task=reveal what is behind the leaves",
        "--play_sounds=false",
        DEPTH_ENCODER_OPTION,
    ]


def lerobot_record_command(root: Path, *options: str, plant: str = "vines", pushes: int = 2, episodes: int = 1):
    """The stock lerobot-record on a tiny simulated plant, with the random-push teleoperator (argv)."""
    size = "--robot.sim.size=6" if plant == "vines" else "--robot.sim.size=8"  # vines, or Dracaena leaves
    return [
        str(BIN / "lerobot-record"),
        "--robot.type=ppg_sim",
        f"--robot.sim.plant={plant}",
        size,
        "--robot.sim.camera_width=64",
        "--robot.sim.camera_height=64",
        "--teleop.type=ppg_random_push",
        f"--teleop.plant={plant}",
        f"--teleop.pushes_per_trial={pushes}",
        *record_dataset_flags("local/ppg_sim_test", root, episodes, episode_time_s=pushes + 1),
        *options,
    ]


def lerobot_record(root: Path, *options: str, plant: str = "vines", pushes: int = 2, episodes: int = 1):
    """``lerobot_record_command``, run to its end."""
    command = lerobot_record_command(root, *options, plant=plant, pushes=pushes, episodes=episodes)
    return warm_processes.run(command, timeout=600)


def made_once_per_run(tmp_path_factory, name: str, make: Callable[[Path], None]) -> Path:
    """``make(root)`` once for the whole run, however many pytest-xdist workers ask: the first makes it
    under a lock in the run's shared temporary directory, the others wait and read it (read-only)."""
    shared = tmp_path_factory.getbasetemp()
    if os.environ.get("PYTEST_XDIST_WORKER"):
        shared = shared.parent  # the run's directory, above each worker's own
    root = shared / "made_once" / name
    done, lock = root.with_name(f"{root.name}.done"), root.with_name(f"{root.name}.lock")
    root.parent.mkdir(parents=True, exist_ok=True)
    with FileLock(lock):
        if not done.exists():
            shutil.rmtree(root, ignore_errors=True)  # a worker that failed making it left this
            make(root)
            done.touch()
    return root


def record_by_trials(root: Path, *options: str, plant: str = "vines", pushes: int = 2, episodes: int = 1) -> str:
    """``episodes`` trials of ``pushes`` with the stock lerobot-record, one episode each however loaded the
    CPU: the regeneration's driver ends each episode after its trial, the episode time only a ceiling (an
    episode ended by time cuts trials on a busy machine). Returns its log."""
    ceiling = f"--dataset.episode_time_s={30 * (pushes + 1)}"
    trials = f"--teleop.trials={episodes}"
    command = lerobot_record_command(root, trials, ceiling, *options, plant=plant, pushes=pushes, episodes=episodes)
    log = root.with_name(f"{root.name}.log")
    assert record_trials(command, episodes, log) == episodes, log.read_text()[-3000:]
    return log.read_text()


def record_checked(root: Path, clean_log: bool = False, **options) -> None:
    """``record_by_trials``; with ``clean_log``, also without a traceback in its log (LeRobot logs some
    errors and goes on)."""
    log = record_by_trials(root, **options)
    assert not clean_log or "Traceback" not in log, log[-3000:]


@pytest.fixture(scope="session")
def recorded_vines(tmp_path_factory) -> Path:
    """A raw vines interaction log, 3 trials of 2 pushes, recorded once for the run."""
    make = functools.partial(record_checked, clean_log=True, episodes=3)
    return made_once_per_run(tmp_path_factory, "recorded/vines", make)


@pytest.fixture(scope="session")
def recorded_dracaena(tmp_path_factory) -> Path:
    make = functools.partial(record_checked, plant="dracaena", pushes=3, episodes=1)
    return made_once_per_run(tmp_path_factory, "recorded/dracaena", make)


# A narrow SRPNet at quarter resolution: the same code paths as the paper's, fast on a CPU.
TINY_SRPNET = {"widths": [8, 8, 16, 16, 32], "network_size": 50, "action_channels": 16}
TINY_SRPNET_FLAGS = ["--policy.widths=[8,8,16,16,32]", "--policy.network_size=50", "--policy.action_channels=16"]


def lerobot_train(
    dataset_root,
    output,
    *flags,
    steps: int = 3,
    batch_size: int = 2,
    launcher: tuple[str, ...] = (),
    command: str | None = None,
    timeout: int = 300,
    trackio_dir: Path | None = None,
    stacks_on_timeout: bool = False,
) -> subprocess.CompletedProcess:
    """The stock lerobot-train on a tiny dataset, CPU, a checkpoint at the last step (``launcher``: e.g.
    ``accelerate launch ...`` in front of it, which then gets ``command``, default the script's path).
    Trackio is off, or with ``trackio_dir`` logs locally there and never to the Hub. With
    ``stacks_on_timeout``, a run past ``timeout`` raises TimeoutExpired carrying every process's Python stack."""
    tracking = ["--trackio.enable=false"] if trackio_dir is None else ["--trackio.push_to_hub=false"]
    environment = None  # warm, with faulthandler on
    if trackio_dir is not None or launcher:
        environment = {**os.environ, "PYTHONFAULTHANDLER": "1"}
    if trackio_dir is not None:
        environment.update(TRACKIO_DIR=str(trackio_dir), HF_HUB_OFFLINE="1")
    if stacks_on_timeout:
        run = run_with_stacks_on_timeout
    else:
        run = functools.partial(warm_processes.run, stacks_on_fault=True)
    return run(
        [
            *launcher,
            command or str(BIN / "lerobot-train"),
            *flags,
            f"--dataset.repo_id=local/{dataset_root.name}",
            f"--dataset.root={dataset_root}",
            f"--steps={steps}",
            f"--batch_size={batch_size}",
            "--log_freq=1",
            f"--save_freq={steps}",
            f"--output_dir={output}",
            "--policy.device=cpu",
            "--num_workers=0",
            *tracking,
        ],
        timeout=timeout,
        env=environment,
    )


def run_with_stacks_on_timeout(argv, timeout: float, env=None) -> subprocess.CompletedProcess:
    """``subprocess.run(argv, capture_output=True, text=True)``; past ``timeout``, every process of the tree
    gets SIGABRT, so that faulthandler (PYTHONFAULTHANDLER=1) prints where each Python one waits, and the
    TimeoutExpired raised carries that output."""
    import psutil

    process = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    try:
        stdout, stderr = process.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        root = psutil.Process(process.pid)
        for member in [*root.children(recursive=True), root]:
            with contextlib.suppress(psutil.NoSuchProcess):
                member.send_signal(signal.SIGABRT)
        try:
            stdout, stderr = process.communicate(timeout=30)
        except subprocess.TimeoutExpired:
            process.kill()
            stdout, stderr = process.communicate()
        raise subprocess.TimeoutExpired(argv, timeout, output=stdout, stderr=stderr[-20000:]) from None
    return subprocess.CompletedProcess(argv, process.returncode, stdout, stderr)


def dataset_config(root: Path, **overrides):
    """A tiny SRPNet's config, fitted to the labelled dataset at ``root``."""
    from ppg_experiments.experiment import DatasetArgs, LabelledDataset

    return LabelledDataset.open(DatasetArgs(root.name, str(root))).policy_config(**{**TINY_SRPNET, **overrides})


def tiny_policy(setup, **overrides):
    """A small SRPNet for ``setup``'s maps, with random weights (torch seed 0), in eval mode."""
    import torch
    from lerobot.configs.types import FeatureType, PolicyFeature
    from lerobot_policy_srpnet import SRPNetConfig, SRPNetPolicy

    rows, cols = setup.workspace_map.shape
    config = SRPNetConfig(**{**TINY_SRPNET, "device": "cpu", **overrides})
    config.input_features = {
        "observation.images.map_rgb": PolicyFeature(FeatureType.VISUAL, (3, rows, cols)),
        "observation.images.map_depth": PolicyFeature(FeatureType.VISUAL, (1, rows, cols)),
    }
    config.output_features = {"action": PolicyFeature(FeatureType.ACTION, (5,))}
    torch.manual_seed(0)
    return SRPNetPolicy(config).eval()


def preprocessed_frames(config, dataset, indices) -> list[dict]:
    """Dataset frames, each a batch of one, as SRPNet's preprocessor hands them to the policy."""
    from lerobot_policy_srpnet import make_srpnet_pre_post_processors

    preprocessor, _ = make_srpnet_pre_post_processors(config)
    frames = [{k: v[None] for k, v in dataset[i].items() if hasattr(v, "ndim")} for i in indices]
    return [preprocessor(frame) for frame in frames]


def project_checkpoint(name: str) -> Path:
    """One of the project's committed SRPNet checkpoints."""
    from lerobot_policy_srpnet import PRETRAINED_DIR

    return PRETRAINED_DIR / name


def label_into(source: Path, target_repo_id: str, root: Path) -> None:
    from ppg_datasets.label import LabelConfig, label_dataset

    label_dataset(LabelConfig("local/ppg_sim_test", str(source), str(root), target_repo_id=target_repo_id))


@pytest.fixture(scope="session")
def labelled_vines(recorded_vines, tmp_path_factory) -> Path:
    """``recorded_vines`` labelled with vines_all: 3 episodes of 2 pushes, one per split."""
    make = functools.partial(label_into, recorded_vines, "local/vines_all")
    return made_once_per_run(tmp_path_factory, "labelled/vines", make)


@pytest.fixture(scope="session")
def labelled_dracaena(recorded_dracaena, tmp_path_factory) -> Path:
    make = functools.partial(label_into, recorded_dracaena, "local/dracaena")
    return made_once_per_run(tmp_path_factory, "labelled/dracaena", make)


# ---- the Franka: franky-sim on loopback, and a replayed camera ----------------------------------------
CALIBRATIONS = PROJECT / "robots" / "calibration"
_next_host = iter(range(2, 250))


def _real_time_if_allowed() -> None:
    """Run the simulated arm's controller at real-time priority where the OS allows it, as a real arm's
    controller runs: at normal priority a loaded machine delays its 1 kHz loop, and recovering from a
    frozen connection then fails at random."""
    with contextlib.suppress(PermissionError):
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(os.sched_get_priority_max(os.SCHED_FIFO)))


@contextlib.contextmanager
def franky_sim_server(log: list[str] | None = None):
    """franky-sim's FR3 behind the libfranka protocol, in its own process on a fresh loopback address
    (libfranka always uses port 1337, so every server needs its own address, per xdist worker too).
    With ``log``, the server logs verbosely and a thread appends its lines there."""
    worker = int(os.environ.get("PYTEST_XDIST_WORKER", "gw0").removeprefix("gw"))
    host = f"127.{worker + 20}.{os.getpid() % 200 + 20}.{next(_next_host)}"
    server = subprocess.Popen(
        [
            str(BIN / "franky-sim"),
            "--simulator",
            "mujoco",
            "--hostname",
            host,
            *(["--verbose"] if log is not None else []),
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        preexec_fn=_real_time_if_allowed,
    )
    try:
        for line in server.stdout:
            if "Connect to the server" in line:
                break
        else:
            raise RuntimeError(f"franky-sim did not start on {host} (exit code {server.wait()})")
        if log is not None:  # drained, so that a verbose server never blocks on a full pipe
            threading.Thread(target=lambda: log.extend(server.stdout), daemon=True).start()
        yield host, server
    finally:
        server.kill()
        server.wait()


@pytest.fixture
def franky_sim():
    """A franky-sim server for one test. Connecting franky raises the connecting thread (here pytest's
    main thread) to SCHED_FIFO 99 where it may, and every process started from it later inherits that;
    the fixture puts the thread back afterwards, so later tests' subprocesses run at normal priority."""
    policy, param = os.sched_getscheduler(0), os.sched_getparam(0)
    try:
        with franky_sim_server() as running:
            yield running
    finally:
        os.sched_setscheduler(0, policy, param)


def replay_setup(directory: Path, plant: str, frames: int = 2, camera_size: int = 128) -> tuple[Path, Path, list]:
    """A recording of the real simulator's camera and the example franky-sim calibration with that
    camera's pose: returns (recording dir, calibration file, the simulator's workspace maps per frame)."""
    from lerobot_robot_ppg.rgbd_camera import RGBDFrame, save_recording

    from ppg_lerobot.arm import ArmCalibration

    config = SMALL_VINES if plant == "vines" else SMALL_DRACAENA
    sim = PlantSim(dataclasses.replace(config, camera_width=camera_size, camera_height=camera_size))
    try:
        camera = sim.camera
        recorded, maps = [], []
        for _ in range(frames):
            seen = sim.observe()
            recorded.append(RGBDFrame(seen.camera_rgb, seen.camera_depth))
            maps.append(seen.maps)
            sim.push(Push(0.0, 0.05, 0.3, 0.0, 0.1))  # clipped to the plant's action space
    finally:
        sim.close()
    recording = directory / f"{plant}_recording"
    save_recording(recording, camera.pinhole, recorded)
    example = ArmCalibration.load(CALIBRATIONS / f"franky_sim_{plant}.json")
    calibration = directory / f"{plant}_calibration.json"
    dataclasses.replace(example, workspace_from_camera=camera.workspace_from_camera).save(calibration)
    return recording, calibration, maps
