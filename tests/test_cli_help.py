"""Every command a user runs prints its help: LeRobot's CLIs with each of the project's plugin types,
and every ppg-* command (a '%' in a config comment once crashed lerobot-train --help)."""

import pytest
from conftest import run_commands_concurrently

COMMANDS = [
    ("lerobot-train", "--policy.type=srpnet"),
    ("lerobot-train", "--policy.type=srpnet", "--policy.preset=cpu", "--policy.method=tiling"),
    ("lerobot-eval", "--env.type=ppg_sim", "--policy.type=srpnet"),
    ("lerobot-eval", "--env.type=ppg_sim", "--policy.type=srpnet", "--policy.method=spaghetti"),
    ("lerobot-record", "--robot.type=ppg_sim", "--teleop.type=ppg_random_push"),
    ("lerobot-record", "--robot.type=ppg_franka", "--teleop.type=ppg_random_push"),
    ("lerobot-record", "--robot.type=ppg_franka", "--robot.camera.type=ppg_replay", "--teleop.type=ppg_random_push"),
    ("lerobot-record", "--robot.type=ppg_franka", "--robot.camera.type=ppg_realsense", "--teleop.type=ppg_random_push"),
    ("lerobot-rollout", "--robot.type=ppg_sim", "--policy.type=srpnet"),
    ("lerobot-rollout", "--robot.type=ppg_franka", "--policy.type=srpnet"),
    ("lerobot-rollout", "--robot.type=ppg_sim", "--policy.type=srpnet", "--policy.method=random"),
    ("ppg-label",),
    ("ppg-check-dataset",),
    ("ppg-repair-recording",),
    ("ppg-publish-dataset",),
    ("ppg-regenerate-datasets",),
    ("ppg-srpnet-ap",),
    ("ppg-srpnet-ablation",),
    ("ppg-publish-policy",),
    ("ppg-benchmark",),
    ("ppg-table1-campaign",),
    ("ppg-franka-calibrate",),
    ("ppg-franka-check-reach",),
    ("ppg-camera-capture",),
    ("ppg-camera-calibrate",),
]


@pytest.fixture(scope="module")
def helps() -> dict:
    """Every command's --help, side by side."""
    return run_commands_concurrently({command: (*command, "--help") for command in COMMANDS})


@pytest.mark.slow
@pytest.mark.parametrize("command", COMMANDS, ids=" ".join)
def test_help_prints_and_exits_cleanly(command, helps):
    result = helps[command]
    assert result.returncode == 0, result.stderr[-2000:]
    assert "usage:" in result.stdout and "Traceback" not in result.stderr
