"""A user error in a ppg-* command is one or two lines and exit status 2; a bug keeps its traceback."""

import numpy as np
import pytest
from conftest import run_command, run_commands_concurrently

from ppg_lerobot.cli import USER_ERROR_EXIT, user_errors_exit_cleanly
from ppg_lerobot.plants import get_plant

USER_ERRORS = {  # command line -> what the message must name
    "missing dataset": (
        ["ppg-label", "--source_repo_id=me/x", "--source_root=/nonexistent/ppg", "--target_root=/tmp/x"],
        "No LeRobot dataset at /nonexistent/ppg",
    ),
    "missing recording": (
        ["ppg-repair-recording", "--root=/nonexistent/ppg"],
        "No recording at /nonexistent/ppg",
    ),
    "shrink without output": (
        ["ppg-franka-check-reach", "--calibration_path=robots/calibration/franky_sim_vines.json", "--shrink=true"],
        "--shrink=true writes the shrunk calibration: give --output=<file>",
    ),
    "unknown plant": (
        ["ppg-benchmark", "--sim.plant=cactus", "--output_dir=/tmp/x"],
        "Unknown plant 'cactus'; choose one of",
    ),
    "bad revisit discount": (
        ["ppg-benchmark", "--revisit_discount=0", "--output_dir=/tmp/x"],
        "The revisit discount factor must lie in (0, 1] (1: none), got 0",
    ),
    "unknown dataset plan": (
        ["ppg-regenerate-datasets", "--plan=huge", "--root=/tmp/x"],
        "Unknown plan 'huge': give one of ['paper', 'sample', 'tiny']",
    ),
    "missing checkpoint": (
        ["ppg-publish-policy", "--policy_path=/nonexistent/run", "--repo_id=me/srpnet"],
        "Cannot load an SRPNet policy from /nonexistent/run",
    ),
}


@pytest.fixture(scope="module")
def user_error_runs() -> dict:
    return run_commands_concurrently({case: argv for case, (argv, _) in USER_ERRORS.items()})


@pytest.mark.parametrize("case", sorted(USER_ERRORS))
def test_a_user_error_is_two_lines_and_exit_2(case, user_error_runs):
    argv, names = USER_ERRORS[case]
    result = user_error_runs[case]
    assert result.returncode == USER_ERROR_EXIT, result.stderr[-2000:]
    lines = result.stderr.strip().splitlines()
    assert lines[-2].startswith(f"{argv[0]}: error: ") and names in lines[-2], result.stderr[-2000:]
    assert lines[-1] == "(set PPG_DEBUG=1 for the traceback)"
    assert "Traceback" not in result.stderr


def test_ppg_debug_shows_the_traceback():
    argv, names = USER_ERRORS["missing dataset"]
    result = run_command(*argv, PPG_DEBUG="1")
    assert result.returncode != 0 and "Traceback" in result.stderr and names in result.stderr


def test_a_bug_keeps_its_traceback():
    @user_errors_exit_cleanly
    def buggy():
        return np.zeros(2).reshape(3)  # a ValueError raised inside numpy: not an error about the input

    with pytest.raises(ValueError, match="cannot reshape"):
        buggy()

    @user_errors_exit_cleanly
    def refuses():
        return get_plant("cactus")  # the project's own error about an argument

    with pytest.raises(SystemExit) as exit_info:
        refuses()
    assert exit_info.value.code == USER_ERROR_EXIT
