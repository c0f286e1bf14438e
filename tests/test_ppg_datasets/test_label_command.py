import hashlib
import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch
from conftest import run_command
from lerobot.datasets import LeRobotDataset
from ppg_datasets.label import DatasetReadError, LabelConfig, label_dataset
from ppg_datasets.schema import SchemaError
from ppg_datasets.splits import split_episodes

from ppg_lerobot.features import MAP_DEPTH_KEY, MAP_RGB_KEY, REVEALED
from ppg_lerobot.label_storage import frame_labels

MM = 1e-3  # LeRobot decodes depth images (the height drop among them) in millimetres by default


def tree_digest(root: Path) -> dict[str, str]:
    return {
        str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(root.rglob("*"))
        if p.is_file()
    }


def test_ppg_label_cli_labels_every_executed_push_and_leaves_the_source_alone(recorded_vines, tmp_path):
    before = tree_digest(recorded_vines)
    target = tmp_path / "labelled"
    result = run_command(
        "ppg-label", "--source_repo_id=local/ppg_sim_test", f"--source_root={recorded_vines}", f"--target_root={target}"
    )
    assert result.returncode == 0, result.stderr[-3000:]
    assert tree_digest(recorded_vines) == before
    labelled = LeRobotDataset("local/ppg_sim_test_vines_all", root=target)
    assert labelled.num_episodes == 3 and len(labelled) == 6  # 3 trials x 2 pushes; end-of-trial frames dropped
    labels = frame_labels(labelled[0], MM)
    assert labels.revealed.shape == (400, 400) and labels.revealed.dtype == torch.bool
    # recorded through the sensor model: at the fixture's 64 px camera its 2 px thin-structure holes take
    # about a third of the map (12.8 % at 480 px)
    assert 0.5 < labels.valid.float().mean() < 0.95
    assert not (labels.revealed & ~labels.valid).any()
    assert labelled.meta.features[MAP_RGB_KEY]["dtype"] == "image"  # the layout lerobot-train reads fastest
    summary = json.loads((target / "meta" / "ppg_labels.json").read_text())
    assert summary["rule"] == "vines_all" and summary["pushes"] == 6
    assert summary["skipped_frames"]["end_of_trial"] == 3 and summary["skipped_frames"]["no_after_frame"] == 0
    info = json.loads((target / "meta" / "info.json").read_text())
    assert info["splits"] == {"train": "0:1", "val": "1:2", "test": "2:3"}
    split = summary["split_trials"]
    assert sorted(t for ts in split.values() for t in ts) == [0, 1, 2]
    # one episode per trial, in split order; each trial is one plant (the recording's trials 0, 1, 2)
    order = split["train"] + split["val"] + split["test"]
    assert [[t["trial"] for t in e] for e in summary["episodes"]] == [[k] for k in order]
    assert [e[0]["scene_seed"] for e in summary["episodes"]] == [float(k) for k in order]
    assert "Traceback" not in result.stderr


def test_labels_are_the_rule_applied_to_consecutive_frames(recorded_vines, tmp_path):
    from ppg_datasets.label import frame_maps, open_dataset

    from ppg_lerobot.plants.vines import VINES, revealed_board

    summary = label_dataset(LabelConfig("local/ppg_sim_test", str(recorded_vines), str(tmp_path / "l")))
    labelled = LeRobotDataset("x", root=tmp_path / "l")
    source = open_dataset("local/ppg_sim_test", recorded_vines)
    start = summary["episodes"][0][0]["source_frames"][0]
    expected = revealed_board(frame_maps(source[start], VINES, "a"), frame_maps(source[start + 1], VINES, "b"))
    labels = frame_labels(labelled[0], MM)
    assert np.array_equal(labels.revealed.numpy(), expected.revealed)
    assert np.array_equal(labels.valid.numpy(), expected.valid)


def test_both_map_layouts_hold_the_same_maps_and_labels(recorded_vines, tmp_path):
    image = label_dataset(LabelConfig("local/x", str(recorded_vines), str(tmp_path / "image")))
    video = label_dataset(LabelConfig("local/x", str(recorded_vines), str(tmp_path / "video"), map_storage="video"))
    assert image["pushes"] == video["pushes"]
    a = LeRobotDataset("x", root=tmp_path / "image")[0]
    b = LeRobotDataset("x", root=tmp_path / "video")[0]
    assert LeRobotDataset("x", root=tmp_path / "video").meta.features[MAP_RGB_KEY]["dtype"] == "video"
    assert torch.equal(frame_labels(a, MM).revealed, frame_labels(b, MM).revealed)
    valid = (a[MAP_DEPTH_KEY] > 0) & (b[MAP_DEPTH_KEY] > 0)
    assert (a[MAP_DEPTH_KEY] - b[MAP_DEPTH_KEY])[valid].abs().max() <= 0.5  # mm: the image stores whole mm
    assert (a[MAP_RGB_KEY] - b[MAP_RGB_KEY]).abs().mean() < 0.03  # the video is lossy AV1, the image exact
    with pytest.raises(ValueError, match="--map_storage must be one of"):
        label_dataset(LabelConfig("local/x", str(recorded_vines), str(tmp_path / "z"), map_storage="zarr"))


def test_the_5cm_rule_and_an_existing_target(recorded_vines, tmp_path):
    target = tmp_path / "l5"
    summary = label_dataset(LabelConfig("local/x", str(recorded_vines), str(target), rule="vines_5cm"))
    assert summary["rule"] == "vines_5cm"
    with pytest.raises(FileExistsError, match="--overwrite=true"):
        label_dataset(LabelConfig("local/x", str(recorded_vines), str(target), rule="vines_5cm"))
    with pytest.raises(ValueError, match="Rule 'dracaena' does not label the vines"):
        label_dataset(LabelConfig("local/x", str(recorded_vines), str(tmp_path / "d"), rule="dracaena"))
    with pytest.raises(ValueError, match="source is never modified"):
        label_dataset(LabelConfig("local/x", str(recorded_vines), str(recorded_vines), overwrite=True))


def test_dracaena_labels_carry_the_height_drop(recorded_dracaena, tmp_path):
    summary = label_dataset(LabelConfig("local/d", str(recorded_dracaena), str(tmp_path / "d")))
    assert summary["rule"] == "dracaena" and summary["pushes"] == 3
    labelled = LeRobotDataset("x", root=tmp_path / "d")
    labels = frame_labels(labelled[0], MM)
    assert labels.height_drop.shape == (386, 400) and labels.height_drop.dtype.is_floating_point
    drop, revealed = labels.height_drop.numpy(), labels.revealed.numpy()
    assert np.all(drop[revealed] >= 0.05 - 1e-6)


def test_an_interrupted_run_leaves_nothing_that_loads(recorded_vines, tmp_path, monkeypatch):
    from ppg_lerobot.plants.vines import BoardColourRule

    calls = {"n": 0}
    real = BoardColourRule.reveal

    def interrupt_on_the_third_push(*args):
        calls["n"] += 1
        if calls["n"] == 3:
            raise KeyboardInterrupt
        return real(*args)

    monkeypatch.setattr(BoardColourRule, "reveal", interrupt_on_the_third_push)
    target = tmp_path / "interrupted"
    with pytest.raises(KeyboardInterrupt):
        label_dataset(LabelConfig("local/x", str(recorded_vines), str(target)))
    assert not target.exists() and list(tmp_path.iterdir()) == []


def test_split_is_8_1_1_by_episode_and_reproducible():
    split = split_episodes(list(range(20)), seed=3)
    assert [len(split[k]) for k in ("train", "val", "test")] == [16, 2, 2]
    assert sorted(e for eps in split.values() for e in eps) == list(range(20))
    assert split == split_episodes(list(range(20)), seed=3) != split_episodes(list(range(20)), seed=4)
    assert [len(v) for v in split_episodes([0, 1, 2], seed=0).values()] == [1, 1, 1]
    with pytest.raises(ValueError, match="summing to 1"):
        split_episodes([0, 1], fractions=(0.5, 0.5, 0.5))


# ---- bad input: a clear error that names the problem, and nothing written ----------------------------


def write_dataset(root: Path, features: dict, frame: dict, frames: int = 2, use_videos: bool = False) -> Path:
    dataset = LeRobotDataset.create("local/bad", 1, features=features, root=root, use_videos=use_videos)
    for _ in range(frames):
        dataset.add_frame({**frame, "task": "t"})
    dataset.save_episode()
    dataset.finalize()
    return root


def ppg_like(recorded: Path, drop: tuple = (), state_names=None):
    """Features and one frame shaped like a ppg log (image storage, so depth may hold anything)."""
    source = LeRobotDataset("x", root=recorded)
    features = {}
    for key in ("action", "observation.state", "observation.images.map_rgb", "observation.images.map_depth"):
        if key in drop:
            continue
        spec = source.meta.features[key]
        features[key] = {
            "dtype": "image" if spec["dtype"] == "video" else spec["dtype"],
            "shape": tuple(spec["shape"]),
            "names": spec["names"],
        }
        if spec["dtype"] == "video":
            features[key]["info"] = {"is_depth_map": spec["info"]["is_depth_map"]}
    if state_names is not None:
        features["observation.state"] = {"dtype": "float32", "shape": (len(state_names),), "names": state_names}
    item = source[0]
    frame = {
        "action": item["action"].numpy(),
        "observation.state": np.zeros(len(features["observation.state"]["names"]), np.float32),
        "observation.images.map_rgb": (item["observation.images.map_rgb"].numpy().transpose(1, 2, 0) * 255).astype(
            np.uint8
        ),
        "observation.images.map_depth": np.full((400, 400, 1), 0.9, np.float32),
    }
    return features, {k: v for k, v in frame.items() if k in features}


def test_a_dataset_without_depth_is_refused(recorded_vines, tmp_path):
    features, frame = ppg_like(recorded_vines, drop=("observation.images.map_depth",))
    source = write_dataset(tmp_path / "nodepth", features, frame)
    with pytest.raises(SchemaError, match=r"no depth stream 'observation\.images\.map_depth'"):
        label_dataset(LabelConfig("local/bad", str(source), str(tmp_path / "out")))
    assert not (tmp_path / "out").exists()


def test_another_robots_dataset_is_refused(recorded_vines, tmp_path):
    features, frame = ppg_like(recorded_vines, state_names=["shoulder_pan.pos", "gripper.pos"])
    source = write_dataset(tmp_path / "so100", features, frame)
    with pytest.raises(SchemaError, match=r"lacks \['tool_x.pos'.*another robot"):
        label_dataset(LabelConfig("local/bad", str(source), str(tmp_path / "out")))


def test_nan_depth_is_named_with_its_frame(recorded_vines, tmp_path):
    features, frame = ppg_like(recorded_vines)
    state = np.zeros(7, np.float32)
    frames = []
    for push_index in range(3):
        state = state.copy()
        state[6] = push_index
        frames.append(state)
    frame["observation.images.map_depth"][10:20, 10:20] = np.nan
    dataset = LeRobotDataset.create("local/bad", 1, features=features, root=tmp_path / "nan", use_videos=False)
    for s in frames:
        dataset.add_frame({**frame, "observation.state": s, "task": "t"})
    dataset.save_episode()
    dataset.finalize()
    with pytest.raises(ValueError, match=r"nan frame 0: Map depth contains 100 non-finite values"):
        label_dataset(LabelConfig("local/bad", str(tmp_path / "nan"), str(tmp_path / "out")))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["nan"]


def test_a_truncated_file_is_named(recorded_vines, tmp_path):
    copy = tmp_path / "copy"
    shutil.copytree(recorded_vines, copy)
    video = next((copy / "videos" / "observation.images.map_rgb").rglob("*.mp4"))
    video.write_bytes(video.read_bytes()[: video.stat().st_size // 3])
    with pytest.raises(DatasetReadError, match="Cannot read"):
        label_dataset(LabelConfig("local/x", str(copy), str(tmp_path / "out")))
    assert not (tmp_path / "out").exists() and not (tmp_path / ".out.partial").exists()
    data = next((copy / "data").rglob("*.parquet"))
    data.write_bytes(data.read_bytes()[:100])
    with pytest.raises(DatasetReadError, match=r"Cannot read the dataset at .*copy"):
        label_dataset(LabelConfig("local/x", str(copy), str(tmp_path / "out")))


def test_a_missing_dataset_is_named(tmp_path):
    with pytest.raises(FileNotFoundError, match=r"meta/info\.json is missing"):
        label_dataset(LabelConfig("local/x", str(tmp_path / "nowhere"), str(tmp_path / "out")))


def test_trials_follow_the_plant_not_the_time_based_episodes():
    from ppg_datasets.recorded_trials import trials
    from ppg_datasets.schema import check_interaction_log

    from ppg_lerobot.actions import ACTION_NAMES, Push
    from ppg_lerobot.features import STATE_KEYS

    log = check_interaction_log(
        {
            "action": {"names": list(ACTION_NAMES)},
            "observation.state": {"names": list(STATE_KEYS)},
            "observation.images.map_rgb": {},
            "observation.images.map_depth": {"info": {"is_depth_map": True}},
        }
    )

    def state(seed, count):
        s = np.zeros(len(STATE_KEYS))
        s[STATE_KEYS.index("scene_seed.pos")], s[STATE_KEYS.index("push_index.pos")] = seed, count
        return s

    push, end = Push(0, 0, 0.012, 0, 0.1).to_array(), Push.end_of_trial().to_array()
    # plant 0: two pushes and the end; plant 1: a push, the end, then the same seed again from count 0
    states = [state(0, 0), state(0, 1), state(0, 2), state(1, 0), state(1, 1), state(1, 0), state(1, 1)]
    actions = [push, push, end, push, end, push, push]
    found, skipped = trials(log, np.array(states), np.array(actions))
    assert [(t.first, t.last, t.pushes) for t in found] == [(0, 3, [0, 1]), (3, 5, [3]), (5, 7, [5])]
    assert skipped == {"end_of_trial": 2, "no_after_frame": 1, "not_executed": 0}


def test_one_push_trials_share_an_episode_and_tiny_splits_join_train():
    from ppg_datasets.label import episode_groups

    split = {"train": [0, 1, 2, 3], "val": [4], "test": [5, 6]}
    pushes = [3, 1, 1, 1, 1, 2, 5]
    assert episode_groups(split, pushes) == {"train": [[0], [1, 2], [3, 4]], "val": [], "test": [[5], [6]]}
    with pytest.raises(SchemaError, match="at least two executed pushes"):
        episode_groups({"train": [0], "val": [], "test": []}, [1])


@pytest.mark.slow
def test_a_trial_the_recording_cut_short_is_reported_loudly(tmp_path):
    from conftest import lerobot_record

    # 2 trials of 3 pushes need 8 ticks; 7 s of recording ends the second one early
    recorded = lerobot_record(tmp_path / "raw", "--teleop.trials=2", "--dataset.episode_time_s=7", pushes=3)
    assert recorded.returncode == 0, recorded.stderr[-3000:]
    result = run_command(
        "ppg-label",
        "--source_repo_id=local/x",
        f"--source_root={tmp_path / 'raw'}",
        f"--target_root={tmp_path / 'labelled'}",
    )
    assert result.returncode == 0, result.stderr[-3000:]
    summary = json.loads((tmp_path / "labelled" / "meta" / "ppg_labels.json").read_text())
    assert len(summary["incomplete_trials"]) == 1
    cut = summary["incomplete_trials"][0]
    assert cut["scene_seed"] == 1.0 and cut["pushes"] < 3
    assert "WARNING: the trial on scene seed 1" in result.stderr and "no end-of-trial frame" in result.stderr
    assert summary["pushes"] == 3 + cut["pushes"]  # the finished trial's pushes and the cut one's


@pytest.mark.slow
def test_lerobot_dataset_viz_shows_raw_and_labelled_datasets(recorded_vines, labelled_vines, tmp_path):
    for name, root in (("raw", recorded_vines), ("labelled", labelled_vines)):
        result = run_command(
            "lerobot-dataset-viz",
            "--repo-id=local/x",
            f"--root={root}",
            "--episode-index=0",
            "--save=1",
            f"--output-dir={tmp_path / name}",
            "--num-workers=0",
            timeout=300,
        )
        assert result.returncode == 0, result.stderr[-3000:]
        assert (tmp_path / name / "local_x_episode_0.rrd").stat().st_size > 10_000, name


@pytest.mark.slow
def test_damage_that_still_decodes_is_refused_before_scoring_or_training(labelled_vines, tmp_path):
    from ppg_experiments.experiment import DatasetArgs, LabelledDataset

    from ppg_lerobot.integrity import CHECKSUMS_FILE, DamagedDatasetError, verify_checksums

    assert verify_checksums(labelled_vines)  # ppg-label wrote them
    copy = tmp_path / "copy"
    shutil.copytree(labelled_vines, copy)
    data = next((copy / "data").rglob("*.parquet"))
    raw = bytearray(data.read_bytes())
    raw[len(raw) // 2] ^= 0x10  # one bit inside the row data
    data.write_bytes(bytes(raw))
    with pytest.raises(DamagedDatasetError, match=r"data/chunk-000/file-000.parquet differs from what ppg-label wrote"):
        LabelledDataset.open(DatasetArgs("local/x", str(copy)))
    from lerobot.datasets import LeRobotDatasetMetadata
    from lerobot_policy_srpnet import SRPNetPolicy

    config = LabelledDataset.open(DatasetArgs("local/x", str(labelled_vines))).policy_config(
        widths=[8, 8, 16, 16, 32], network_size=50
    )
    result = run_command("ppg-check-dataset", f"--root={copy}")  # the preflight reads every byte
    assert result.returncode == 2 and "file-000.parquet differs from what ppg-label wrote" in result.stderr
    assert "Traceback" not in result.stderr
    assert run_command("ppg-check-dataset", f"--root={labelled_vines}").returncode == 0
    meta = LeRobotDatasetMetadata("local/x", root=copy)
    SRPNetPolicy(config, dataset_meta=meta)  # lerobot-train checks sizes only: a flipped bit passes there
    with data.open("ab") as f:
        f.write(b"x")  # a file of another size (truncated, appended) is refused where lerobot-train builds it
    with pytest.raises(DamagedDatasetError, match=r"differs from what ppg-label wrote \(size\)"):
        SRPNetPolicy(config, dataset_meta=meta)
    shutil.copy(labelled_vines / data.relative_to(copy), data)  # sound again
    shutil.copy(data, data.with_name("file-001.parquet"))  # an extra file: LeRobot would read more frames
    with pytest.raises(DamagedDatasetError, match=r"has files that were not written with it: data/chunk-000/file-001"):
        SRPNetPolicy(config, dataset_meta=meta)
    (copy / CHECKSUMS_FILE).unlink()  # an earlier version's labelled dataset: nothing to check
    assert not verify_checksums(copy)


def test_labels_made_in_worker_processes_are_those_made_in_one(recorded_vines, tmp_path):
    one = label_dataset(LabelConfig("local/v", str(recorded_vines), str(tmp_path / "one"), workers=0))
    two = label_dataset(LabelConfig("local/v", str(recorded_vines), str(tmp_path / "two"), workers=2))
    assert len(one["split_trials"]["train"]) + len(one["split_trials"]["val"]) + len(one["split_trials"]["test"]) > 2
    assert one["episodes"] == two["episodes"] and one["statistics"] == two["statistics"]
    a, b = LeRobotDataset("x", root=tmp_path / "one"), LeRobotDataset("x", root=tmp_path / "two")
    assert len(a) == len(b) == one["pushes"]
    for i in range(len(a)):
        for key in (REVEALED, MAP_RGB_KEY, MAP_DEPTH_KEY, "action"):
            assert torch.equal(a[i][key], b[i][key]), (i, key)
    with pytest.raises(ValueError, match="--workers must be 0"):
        label_dataset(LabelConfig("local/v", str(recorded_vines), str(tmp_path / "z"), workers=-1))


def test_a_recorded_push_load_labels_each_push_with_what_it_did_to_the_plant(recorded_dracaena, tmp_path):
    from conftest import lerobot_record
    from lerobot.utils.feature_utils import dataset_to_policy_features
    from lerobot_policy_srpnet import SRPNetConfig

    from ppg_lerobot.actions import Push
    from ppg_lerobot.features import ACTION_KEY, PUSH_LOAD, STATE, STATE_KEYS
    from ppg_lerobot.sim import PlantSim, SimConfig

    root = tmp_path / "rec"
    recorded = lerobot_record(root, "--robot.record_push_load=true", plant="dracaena", pushes=3)
    assert recorded.returncode == 0, recorded.stderr[-3000:]
    summary = label_dataset(LabelConfig("local/d", str(root), str(tmp_path / "d")))
    labelled = LeRobotDataset("x", root=tmp_path / "d")
    assert labelled.meta.features[PUSH_LOAD]["names"] == ["peak_force_n", "work_mj", "peak_bend_deg"]
    assert labelled.meta.features[STATE]["names"] == list(STATE_KEYS)  # the scene before the push, as ever
    policy = SRPNetConfig()
    policy.input_features = dataset_to_policy_features(labelled.meta.features)
    policy.output_features = {ACTION_KEY: policy.input_features.pop(ACTION_KEY)}
    policy.validate_features()
    assert PUSH_LOAD not in policy.input_features  # known only after the push
    # each push's own load: the same pushes replayed on the same plant press it the same
    sim = PlantSim(SimConfig(plant="dracaena", size=8, camera_width=64, camera_height=64))
    for k in range(summary["pushes"]):
        load = sim.push(Push.from_array(labelled[k][ACTION_KEY].numpy().astype(float))).load
        expected = [load.peak_force_n, load.work_mj, load.peak_bend_deg]
        assert labelled[k][PUSH_LOAD].numpy() == pytest.approx(expected, rel=1e-5, abs=1e-4)
    assert max(float(labelled[k][PUSH_LOAD][0]) for k in range(summary["pushes"])) > 0  # a push touched it
    # a recording without it labels as before
    plain = label_dataset(LabelConfig("local/p", str(recorded_dracaena), str(tmp_path / "p")))
    assert PUSH_LOAD not in LeRobotDataset("y", root=tmp_path / "p").meta.features and plain["pushes"] == 3
