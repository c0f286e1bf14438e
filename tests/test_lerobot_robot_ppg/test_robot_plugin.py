import json
import math
import shutil
import signal
import time
from pathlib import Path

import numpy as np
import pytest
import warm_processes
from conftest import lerobot_record, lerobot_record_command, record_by_trials, run_command
from lerobot.datasets import LeRobotDataset
from lerobot.robots.utils import make_robot_from_config
from lerobot.teleoperators.utils import make_teleoperator_from_config
from lerobot_robot_ppg import PPGSimRobot, PPGSimRobotConfig, RandomPushTeleop, RandomPushTeleopConfig

from ppg_lerobot.actions import ACTION_NAMES, Push
from ppg_lerobot.features import PUSH_INDEX, SCENE_SEED, STATE_KEYS, maps_from_observation
from ppg_lerobot.plants.vines import VINES
from ppg_lerobot.sim import SimConfig
from ppg_lerobot.sim.sensor import SensorConfig

# exact frames: at 64 px the sensor model's 2 px thin-structure holes swallow a quarter of the map
TINY = dict(size=6, camera_width=64, camera_height=64, sensor=SensorConfig(enabled=False))


def tiny_robot_config(**sim) -> PPGSimRobotConfig:
    """The simulated robot on a tiny scene."""
    return PPGSimRobotConfig(sim=SimConfig(**(TINY | sim)))


@pytest.fixture
def robot():
    robot = make_robot_from_config(tiny_robot_config(seed=2))
    robot.connect()
    yield robot
    robot.disconnect()


def test_features_follow_the_shared_layout(robot):
    assert isinstance(robot, PPGSimRobot)
    obs = robot.get_observation()
    features = robot.observation_features
    assert set(obs) == set(features)
    assert features["map_depth"] == (400, 400, 1) and features["camera_rgb"] == (64, 64, 3)
    assert all(features[k] is float for k in STATE_KEYS)
    assert list(robot.action_features) == list(ACTION_NAMES)
    maps = maps_from_observation(obs, VINES.workspace_map)
    assert maps.valid.mean() > 0.9 and obs["scene_seed.pos"] == 2.0


def test_send_action_returns_the_executed_clipped_push(robot):
    sent = robot.send_action(Push(0.35, 0.0, 0.4, -0.5, 0.15).to_action())
    executed = Push.from_action(sent)
    assert executed == Push(0.2, 0.0, 0.012, 0.0, 0.0)
    assert robot.get_observation()["push_index.pos"] == 1.0


@pytest.mark.parametrize(
    "action, message",
    [
        ({"push_x.pos": 0.0}, "missing keys"),
        ({**Push(0, 0, 0.012, 0, 0.1).to_action(), "push_y.pos": float("nan")}, "not finite: push_y.pos"),
        ({**Push(0, 0, 0.012, 0, 0.1).to_action(), "push_theta.pos": None}, "push_theta.pos.*not a number"),
    ],
)
def test_bad_actions_are_refused_with_their_name(robot, action, message):
    before = robot.sim.data.qpos.copy()
    with pytest.raises(ValueError, match=message):
        robot.send_action(action)
    assert np.array_equal(robot.sim.data.qpos, before)  # nothing moved


def test_end_of_trial_brings_a_new_plant(robot):
    robot.send_action(Push(0.0, 0.0, 0.012, 0.0, 0.1).to_action())
    robot.send_action(Push.end_of_trial().to_action())
    obs = robot.get_observation()
    assert obs["scene_seed.pos"] == 3.0 and obs["push_index.pos"] == 0.0


def test_fixed_seed_trials_restart_the_same_plant():
    robot = PPGSimRobot(PPGSimRobotConfig(sim=SimConfig(seed=4, **TINY), new_plant_each_trial=False))
    robot.connect()
    first = robot.get_observation()["map_rgb"]
    robot.send_action(Push(0.0, 0.0, 0.012, math.pi, 0.15).to_action())
    robot.send_action(Push.end_of_trial().to_action())
    again = robot.get_observation()
    robot.disconnect()
    assert again["scene_seed.pos"] == 4.0 and np.array_equal(again["map_rgb"], first)


def test_rollout_style_state_dicts_park_the_tool(robot):
    robot.send_action(Push(0.0, 0.0, 0.012, 0.0, 0.1).to_action())
    state = {k: v for k, v in robot.get_observation().items() if k in STATE_KEYS}
    assert robot.send_action(state) == state
    assert robot.get_observation()["tool_x.pos"] == pytest.approx(0.7)


def test_unknown_variant_fails_at_configuration():
    with pytest.raises(ValueError, match="Unknown vines variant 'dense'"):
        SimConfig(variant="dense")


def test_the_teleop_stops_after_its_trials_and_extra_ends_move_nothing(robot):
    teleop = RandomPushTeleop(RandomPushTeleopConfig(pushes_per_trial=1, trials=2))
    teleop.connect()
    actions = [Push.from_action(teleop.get_action()) for _ in range(6)]
    assert [a.is_end_of_trial for a in actions] == [False, True, False, True, True, True]
    for a in actions:
        robot.send_action(a.to_action())
    assert robot.get_observation()["scene_seed.pos"] == 4.0  # two trials, two new plants, no more


def test_random_push_teleop_ends_each_trial():
    teleop = make_teleoperator_from_config(RandomPushTeleopConfig(pushes_per_trial=2, angles_deg=[0, 180], seed=1))
    assert isinstance(teleop, RandomPushTeleop)
    teleop.connect()
    actions = [Push.from_action(teleop.get_action()) for _ in range(6)]
    assert [a.is_end_of_trial for a in actions] == [False, False, True, False, False, True]
    assert {round(a.theta, 6) for a in actions if not a.is_end_of_trial} <= {0.0, round(math.pi, 6)}
    assert all(VINES.action_space.is_feasible(a) for a in actions if not a.is_end_of_trial)


def test_stock_lerobot_record_discovers_the_plugins_and_records_pushes(recorded_vines):
    from lerobot.datasets import LeRobotDataset

    dataset = LeRobotDataset("local/ppg_sim_test", root=recorded_vines, episodes=[0])
    assert len(dataset) == 3
    assert dataset.meta.features["observation.images.map_depth"]["info"]["is_depth_map"]
    actions = [Push.from_array(dataset[i]["action"].numpy()) for i in range(3)]
    assert [a.is_end_of_trial for a in actions] == [False, False, True]  # the last frame is the after-image
    pushes = [dataset[i]["observation.state"][STATE_KEYS.index("push_index.pos")].item() for i in range(3)]
    assert pushes == [0.0, 1.0, 2.0]
    seeds = {dataset[i]["observation.state"][STATE_KEYS.index("scene_seed.pos")].item() for i in range(3)}
    assert seeds == {0.0}


def test_every_trial_is_recorded_whole_on_a_fresh_plant(recorded_vines):
    """Every trial asked for (3 of 2 pushes) is in the recording with all its pushes and its end frame, each
    on its own plant, however the machine's speed spread them over lerobot-record's timed episodes."""
    from lerobot.datasets import LeRobotDataset

    states = LeRobotDataset("local/ppg_sim_test", root=recorded_vines).hf_dataset.with_format("numpy")
    state = np.asarray(states["observation.state"])
    seed, index = STATE_KEYS.index("scene_seed.pos"), STATE_KEYS.index("push_index.pos")
    frames = {(int(s), int(i)) for s, i in zip(state[:, seed], state[:, index], strict=True)}
    assert {(plant, push) for plant in range(3) for push in range(3)} <= frames


@pytest.mark.slow
def test_lerobot_record_names_a_bad_robot_option(tmp_path):
    result = lerobot_record(tmp_path / "dataset", "--robot.sim.variant=dense")
    assert result.returncode != 0
    assert "Unknown vines variant 'dense'" in result.stderr + result.stdout


def test_dracaena_pushes_never_start_in_the_configured_stem_rectangle():
    robot = PPGSimRobot(tiny_robot_config(plant="dracaena", excluded_rect=[-0.1, 0.1, -0.1, 0.1]))
    robot.connect()
    executed = Push.from_action(robot.send_action(Push(0.02, 0.09, 0.3, 0.0, 0.15).to_action()))
    robot.disconnect()
    assert (executed.x, executed.y) == pytest.approx((0.02, 0.1))


def test_lerobot_record_resumes_a_recording(recorded_vines, tmp_path):
    """--resume=true (LeRobot's deepdiff extra, which the install brings) appends episodes: here one to a
    copy of the session's 3-trial recording."""
    root = tmp_path / "dataset"
    shutil.copytree(recorded_vines, root)
    before = json.loads((root / "meta" / "info.json").read_text())["total_episodes"]
    record_by_trials(root, "--resume=true", "--robot.sim.seed=100", episodes=1)
    info = json.loads((root / "meta" / "info.json").read_text())
    assert info["total_episodes"] == before + 1  # one appended
    state = np.asarray(LeRobotDataset("local/x", root=root).hf_dataset.with_format("numpy")["observation.state"])
    seed, index = STATE_KEYS.index("scene_seed.pos"), STATE_KEYS.index("push_index.pos")
    frames = {(int(s), int(i)) for s, i in zip(state[:, seed], state[:, index], strict=True)}
    # each recording's trials of 2 pushes whole: the first plants', and the resumed one's past them
    assert {(plant, push) for plant in (0, 1, 2, 100) for push in range(3)} <= frames


def saved_episodes(root: Path) -> int:
    """Episodes a recording in progress has saved (0 while LeRobot rewrites its info.json)."""
    try:
        return json.loads((root / "meta" / "info.json").read_text())["total_episodes"]
    except (FileNotFoundError, json.JSONDecodeError):
        return 0


def complete_pushes(root: Path) -> int:
    """Pushes of a raw recording whose after-image (the next frame, same plant, one push later) is there."""
    columns = LeRobotDataset("local/x", root=root).hf_dataset.with_format("numpy")
    state, action = np.asarray(columns["observation.state"]), np.asarray(columns["action"])
    seed, count = state[:, STATE_KEYS.index(SCENE_SEED)], state[:, STATE_KEYS.index(PUSH_INDEX)]
    return sum(
        1
        for i in range(len(state) - 1)
        if action[i, 4] >= 0 and seed[i + 1] == seed[i] and count[i + 1] == count[i] + 1
    )


def stop_recording_in_its_third_episode(root, stop: signal.Signals) -> None:
    """A recording of trials of 3 pushes in 3 s episodes (trials straddle episodes, so stopping cuts
    one), stopped with ``stop`` in its third episode, once a frame of it is on disk."""
    options = ["--teleop.trials=4", "--dataset.episode_time_s=3"]
    if stop == signal.SIGTERM:
        options.append("--robot.stop_on_sigterm=true")
    command = lerobot_record_command(root, *options, pushes=3, episodes=6)
    recording = warm_processes.popen(command)
    deadline = time.monotonic() + 240
    while saved_episodes(root) < 2:
        assert recording.poll() is None and time.monotonic() < deadline, "the recording never saved 2 episodes"
        time.sleep(0.2)
    while not any(root.glob("images/*/episode-000002/frame-*")):  # a loaded CPU may take seconds a push
        assert recording.poll() is None and time.monotonic() < deadline, "the third episode never wrote a frame"
        time.sleep(0.1)
    time.sleep(0.5)
    recording.send_signal(stop)
    recording.wait(timeout=120)


def resume_with_one_trial(root) -> None:
    """--resume=true with seeds past the plants recorded before (see the README)."""
    record_by_trials(root, "--resume=true", "--robot.sim.seed=100", "--teleop.seed=100", pushes=3, episodes=1)


@pytest.mark.slow
def test_a_recording_stopped_mid_trial_resumes_and_labels_every_complete_push(tmp_path):
    """SIGTERM in the middle of a trial, with --robot.stop_on_sigterm=true: the ppg robots raise Ctrl-C's
    KeyboardInterrupt in the main thread (so this is Ctrl-C's path too), LeRobot keeps the finished
    episodes, resuming appends, and every complete push is labelled once."""
    from ppg_datasets.label import LabelConfig, label_dataset

    root = tmp_path / "dataset"
    stop_recording_in_its_third_episode(root, signal.SIGTERM)
    before = LeRobotDataset("local/x", root=root)
    episodes_before, frames_before = before.num_episodes, len(before)
    kept = {k: np.asarray(before.hf_dataset.with_format("numpy")[k]) for k in ("action", "observation.state")}
    assert episodes_before >= 2
    resume_with_one_trial(root)
    after = LeRobotDataset("local/x", root=root)
    assert after.num_episodes == episodes_before + 1 and len(after) > frames_before
    columns = after.hf_dataset.with_format("numpy")
    for key, values in kept.items():  # the finished episodes, unchanged
        assert np.array_equal(np.asarray(columns[key])[:frames_before], values), key
    summary = label_dataset(LabelConfig("local/x", str(root), str(tmp_path / "labelled")))
    assert summary["pushes"] == complete_pushes(root)  # each complete push once, none against another scene
    print(
        f"episodes {episodes_before} -> {after.num_episodes}, frames {frames_before} -> {len(after)}, "
        f"{summary['pushes']} pushes labelled of {complete_pushes(root)} complete, "
        f"incomplete trials {summary['incomplete_trials']}"
    )


def frames_per_episode(columns) -> list[int]:
    """Each episode's frame count, checking that its frame_index runs 0, 1, ... and index runs on."""
    episode, frame, index = (np.asarray(columns[k]) for k in ("episode_index", "frame_index", "index"))
    assert np.array_equal(index, np.arange(len(index)))
    counts = np.bincount(episode).tolist()
    assert np.array_equal(frame, np.concatenate([np.arange(n) for n in counts]))
    return counts


@pytest.mark.slow
def test_a_sigkilled_recording_is_repaired_then_resumes_and_labels_every_complete_push(tmp_path):
    """SIGKILL in the middle of a trial cannot be caught: LeRobot leaves the data parquet without its
    footer and no episode metadata, and nothing loads. ppg-repair-recording rebuilds them: the finished
    episodes load, resuming appends, and every complete push is labelled once."""
    from ppg_datasets.label import LabelConfig, label_dataset
    from ppg_datasets.reading import DatasetReadError, open_dataset

    root = tmp_path / "dataset"
    stop_recording_in_its_third_episode(root, signal.SIGKILL)
    info = json.loads((root / "meta" / "info.json").read_text())
    episodes_before, frames_before = info["total_episodes"], info["total_frames"]
    assert episodes_before >= 2
    with pytest.raises(DatasetReadError, match="looks killed mid-write"):
        open_dataset("local/x", root)
    repaired = run_command("ppg-repair-recording", f"--root={root}")
    assert repaired.returncode == 0, repaired.stderr[-3000:]
    report = json.loads(repaired.stdout)
    assert (report["episodes"], report["frames"], report["dropped"]) == (episodes_before, frames_before, [])
    assert any(f"episode-{episodes_before:06d}" in p for p in report["moved_out"])  # the unfinished episode's frames
    repaired_dataset = LeRobotDataset("local/x", root=root)
    assert (repaired_dataset.num_episodes, len(repaired_dataset)) == (episodes_before, frames_before)
    columns = repaired_dataset.hf_dataset.with_format("numpy")
    # 3 s episodes at 1 fps: at most 3 frames each, fewer where a push overran its second on a loaded machine
    assert all(1 <= n <= 3 for n in frames_per_episode(columns))
    kept = {k: np.asarray(columns[k]) for k in ("action", "observation.state")}
    pushes_repaired = complete_pushes(root)
    assert pushes_repaired >= episodes_before  # pushes with after-images, on the same plant one push later
    resume_with_one_trial(root)
    after = LeRobotDataset("local/x", root=root)
    assert after.num_episodes == episodes_before + 1 and len(after) > frames_before
    columns = after.hf_dataset.with_format("numpy")
    frames_per_episode(columns)
    for key, values in kept.items():  # the repaired episodes, unchanged
        assert np.array_equal(np.asarray(columns[key])[:frames_before], values), key
    summary = label_dataset(LabelConfig("local/x", str(root), str(tmp_path / "labelled")))
    assert summary["pushes"] == complete_pushes(root)
    print(
        f"killed with {episodes_before} episodes and {frames_before} frames saved; repaired: "
        f"{report['episodes']} episodes, {report['frames']} frames, {pushes_repaired} complete pushes; resumed: "
        f"{after.num_episodes} episodes, {len(after)} frames; {summary['pushes']} pushes labelled of "
        f"{complete_pushes(root)} complete, incomplete trials {summary['incomplete_trials']}"
    )
