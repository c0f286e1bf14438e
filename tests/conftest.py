import os
import subprocess
import sys
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")  # before anything imports mujoco

import pytest

from ppg_lerobot.sim import PlantSim, SimConfig

BIN = Path(sys.executable).parent
# Closed GOPs: LeRobot 0.6.1 concatenates episode videos, and x265's default open GOPs then cannot be
# decoded at the first frames of later episodes.
DEPTH_ENCODER_OPTION = (
    '--dataset.depth_encoder.extra_options={"x265-params": "lossless=1:open-gop=0:bframes=0:log-level=error"}'
)

# Small scenes keep the suite fast; the physics and rendering paths are the full ones.
SMALL_VINES = SimConfig(plant="vines", n_vines=10, camera_width=128, camera_height=128, seed=3)
SMALL_DRACAENA = SimConfig(plant="dracaena", n_leaves=10, camera_width=128, camera_height=128, seed=3)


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


def run_command(name: str, *args: str, timeout: int = 600) -> subprocess.CompletedProcess:
    """An installed console command (a LeRobot CLI or one of ours) as a subprocess, output captured."""
    return subprocess.run([str(BIN / name), *args], capture_output=True, text=True, timeout=timeout)


def lerobot_record(root: Path, *options: str, plant: str = "vines", pushes: int = 2, episodes: int = 1):
    """The stock lerobot-record on a tiny simulated plant, with the random-push teleoperator."""
    size = "--robot.n_vines=6" if plant == "vines" else "--robot.n_leaves=8"
    return subprocess.run(
        [
            str(BIN / "lerobot-record"),
            "--robot.type=ppg_sim",
            f"--robot.plant={plant}",
            size,
            "--robot.camera_width=64",
            "--robot.camera_height=64",
            "--teleop.type=ppg_random_push",
            f"--teleop.plant={plant}",
            f"--teleop.pushes_per_trial={pushes}",
            "--dataset.repo_id=local/ppg_sim_test",
            f"--dataset.root={root}",
            f"--dataset.num_episodes={episodes}",
            "--dataset.fps=1",
            f"--dataset.episode_time_s={pushes + 1}",
            "--dataset.reset_time_s=0",
            "--dataset.push_to_hub=false",
            "--dataset.no_stamp=true",
            "--dataset.single_task=reveal what is behind the leaves",
            "--play_sounds=false",
            DEPTH_ENCODER_OPTION,
            *options,
        ],
        capture_output=True,
        text=True,
        timeout=600,
    )


@pytest.fixture(scope="session")
def recorded_vines(tmp_path_factory) -> Path:
    """A raw vines interaction log, 3 trials of 2 pushes, recorded once for the session."""
    root = tmp_path_factory.mktemp("recorded") / "vines"
    result = lerobot_record(root, episodes=3)
    assert result.returncode == 0, result.stderr[-3000:]
    return root


@pytest.fixture(scope="session")
def recorded_dracaena(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("recorded") / "dracaena"
    result = lerobot_record(root, plant="dracaena", pushes=3, episodes=1)
    assert result.returncode == 0, result.stderr[-3000:]
    return root


# A narrow SRPNet at quarter resolution: the same code paths as the paper's, fast on a CPU.
TINY_SRPNET = {"widths": [8, 8, 16, 16, 32], "network_size": 50, "action_channels": 16}
TINY_SRPNET_FLAGS = ["--policy.widths=[8,8,16,16,32]", "--policy.network_size=50", "--policy.action_channels=16"]


@pytest.fixture(scope="session")
def labelled_vines(recorded_vines, tmp_path_factory) -> Path:
    """``recorded_vines`` labelled with vines_all: 3 episodes of 2 pushes, one per split."""
    from ppg_datasets.label import LabelConfig, label_dataset

    root = tmp_path_factory.mktemp("labelled") / "vines"
    label_dataset(LabelConfig("local/ppg_sim_test", str(recorded_vines), str(root), target_repo_id="local/vines_all"))
    return root


@pytest.fixture(scope="session")
def labelled_dracaena(recorded_dracaena, tmp_path_factory) -> Path:
    from ppg_datasets.label import LabelConfig, label_dataset

    root = tmp_path_factory.mktemp("labelled") / "dracaena"
    label_dataset(LabelConfig("local/ppg_sim_test", str(recorded_dracaena), str(root), target_repo_id="local/dracaena"))
    return root
