"""SRPNet: the model and its inputs, the LeRobot policy plugin under lerobot-train, AP, ablation, sharing."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
import warm_processes
from conftest import BIN, TINY_SRPNET, TINY_SRPNET_FLAGS, dataset_config, lerobot_train, preprocessed_frames
from lerobot.configs.policies import PreTrainedConfig
from lerobot.datasets import LeRobotDataset
from lerobot_policy_srpnet import SRPNetPolicy, make_srpnet_pre_post_processors
from lerobot_policy_srpnet.labelled_crops import expand, load_crops
from ppg_experiments.average_precision import APConfig, evaluate, load_policy
from ppg_experiments.experiment import DatasetArgs, LabelledDataset, save_checkpoint

from ppg_lerobot.actions import Push
from ppg_lerobot.features import HEIGHT_DROP, REVEALED, REVEALED_VALID
from ppg_lerobot.label_storage import batch_labels
from ppg_lerobot.plants.vines import VINES


def test_the_plant_is_inferred_from_the_maps_and_the_labels_leave_the_inputs(labelled_vines, labelled_dracaena):
    vines = dataset_config(labelled_vines)
    assert vines.plant == "vines" and not vines.predicts_height_drop
    assert set(vines.input_features) & {REVEALED, REVEALED_VALID, HEIGHT_DROP} == set()
    dracaena = dataset_config(labelled_dracaena)
    assert dracaena.plant == "dracaena" and dracaena.predicts_height_drop
    with pytest.raises(ValueError, match="policy is for dracaena but the maps are"):
        dataset_config(labelled_vines, plant="dracaena")


def test_labels_reach_forward_unchanged_through_srpnets_processor(labelled_vines):
    config = dataset_config(labelled_vines)
    labelled = LeRobotDataset("local/vines_all", root=labelled_vines)
    preprocessor, _ = make_srpnet_pre_post_processors(config, labelled.meta.stats)
    batch = next(iter(torch.utils.data.DataLoader(labelled, batch_size=2)))
    processed = preprocessor(batch)
    for key in (REVEALED, "observation.images.map_rgb", "action"):
        assert torch.equal(processed[key], batch[key]), key  # LeRobot decoded RGB and labels in [0, 1]
    assert torch.equal(processed["observation.images.map_depth"], batch["observation.images.map_depth"] * 1e-3)
    assert processed[REVEALED].shape == (2, 3, 400, 400)  # the label image: red revealed, green valid
    policy = SRPNetPolicy(config)
    loss, parts = policy.forward(processed)
    assert torch.isfinite(loss) and set(parts) == {"ce"}
    # an earlier version's layout (bool arrays) trains to the same loss
    labels = batch_labels(processed)
    legacy = {**processed, REVEALED: labels.revealed, REVEALED_VALID: labels.valid}
    assert torch.allclose(policy.eval().forward(legacy)[0], policy.forward(processed)[0])
    jittered = {**processed, REVEALED: processed[REVEALED] * 0.9}  # what LeRobot's image transforms do
    with pytest.raises(ValueError, match="image_transforms"):
        policy.forward(jittered)


def test_the_dracaena_model_learns_the_height_decrease_too(labelled_dracaena, tmp_path):
    config = dataset_config(labelled_dracaena)
    labelled = LeRobotDataset("local/dracaena", root=labelled_dracaena)
    batch = next(iter(torch.utils.data.DataLoader(labelled, batch_size=3)))
    preprocessor, _ = make_srpnet_pre_post_processors(config)
    loss, parts = SRPNetPolicy(config).forward(preprocessor(batch))
    assert set(parts) == {"ce", "height"} and torch.isfinite(loss)
    # under lerobot-train, to a checkpoint with the height head that plans a feasible push
    result = lerobot_train(labelled_dracaena, tmp_path / "run", "--policy.type=srpnet", *TINY_SRPNET_FLAGS, steps=2)
    assert result.returncode == 0, result.stderr[-3000:]
    policy = SRPNetPolicy.from_pretrained(tmp_path / "run" / "checkpoints" / "000002" / "pretrained_model")
    assert policy.config.predicts_height_drop
    push = policy.select_action(preprocessed_frames(policy.config, labelled, [0])[0])
    assert policy.config.setup.action_space.is_feasible(Push.from_array(push[0].numpy()))


def test_loss_falls_when_overfitting_a_handful_of_pushes(labelled_vines):
    config = dataset_config(labelled_vines, flip_augmentation=False, color_jitter=0.0)
    episodes = [e for eps in LabelledDataset.open(DatasetArgs("x", str(labelled_vines))).episodes.values() for e in eps]
    crops = load_crops("local/vines_all", labelled_vines, config, episodes, num_workers=0)
    assert len(crops.actions) == 6
    torch.manual_seed(0)
    policy = SRPNetPolicy(config)
    optimizer = torch.optim.Adam(policy.parameters(), lr=3e-3)
    batch = expand(crops)
    losses = []
    for _ in range(40):
        loss, _ = policy.loss_on_crops(batch)
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        losses.append(loss.item())
    assert losses[-1] < 0.5 * losses[0], losses


@pytest.mark.slow
def logged_to_trackio(trackio_dir: Path, key: str) -> list[tuple[int, float]]:
    """(step, value) of ``key`` in every run of the local Trackio store at ``trackio_dir`` (project lerobot)."""
    script = (
        "import json; from trackio.sqlite_storage import SQLiteStorage as S; "
        f"print(json.dumps([(log['step'], log[{key!r}]) for run in S.get_runs('lerobot') "
        f"for log in S.get_logs('lerobot', run) if {key!r} in log]))"
    )
    result = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, env={"TRACKIO_DIR": str(trackio_dir)}
    )
    assert result.returncode == 0, result.stderr
    return [tuple(pair) for pair in json.loads(result.stdout)]


def test_lerobot_train_trains_srpnet_logs_its_val_ap_locally_and_fine_tunes_it(labelled_vines, tmp_path):
    result = lerobot_train(
        labelled_vines,
        tmp_path / "run",
        "--policy.type=srpnet",
        "--policy.val_ap_freq=2",
        *TINY_SRPNET_FLAGS,
        steps=4,
        trackio_dir=tmp_path / "trackio",
    )
    assert result.returncode == 0, result.stderr[-3000:]
    assert "ce:" in result.stderr + result.stdout  # SRPNet's own loss term is logged
    val_ap = logged_to_trackio(tmp_path / "trackio", "eval/val_ap")  # the val split of ppg-label's splits
    assert [step for step, _ in val_ap] == [2, 4] and all(0 < ap <= 1 for _, ap in val_ap), val_ap
    checkpoint = tmp_path / "run" / "checkpoints" / "000004" / "pretrained_model"
    saved = json.loads((checkpoint / "config.json").read_text())
    assert saved["type"] == "srpnet" and saved["plant"] == "vines" and saved["widths"] == TINY_SRPNET["widths"]
    assert REVEALED not in saved["input_features"]
    tuned = lerobot_train(labelled_vines, tmp_path / "tuned", f"--policy.path={checkpoint}")
    assert tuned.returncode == 0, tuned.stderr[-3000:]
    assert "Traceback" not in tuned.stderr
    # the AP command scores every checkpoint of the run on val and reports test AP of the best
    ap = evaluate(APConfig(str(tmp_path / "run"), DatasetArgs("local/vines_all", str(labelled_vines))))
    assert ap["rule"] == "vines_all" and ap["checkpoints_scored"] == 1 and 0 < ap["test_ap"] <= 1
    assert ap["val_at_paper_threshold"]["threshold"] == 0.5


@pytest.mark.slow
def test_a_checkpoint_trained_in_bfloat16_records_the_request_and_plans_in_float32(labelled_vines, tmp_path):
    result = lerobot_train(
        labelled_vines, tmp_path / "run", "--policy.type=srpnet", "--policy.precision=bfloat16", *TINY_SRPNET_FLAGS
    )
    assert result.returncode == 0, result.stderr[-3000:]
    checkpoint = tmp_path / "run" / "checkpoints" / "000003" / "pretrained_model"
    saved = json.loads((checkpoint / "config.json").read_text())
    assert saved["precision"] == "bfloat16" and saved["dtype"] is None  # LeRobot's dtype: float32 weights
    config = PreTrainedConfig.from_pretrained(checkpoint)
    config.precision = "float32"  # what --policy.precision=float32 does in a LeRobot CLI
    policy = SRPNetPolicy.from_pretrained(checkpoint, config=config)
    assert policy.reveal_model().dtype == torch.float32 and not policy.model.channels_last
    frame = preprocessed_frames(config, LeRobotDataset("local/vines_all", root=labelled_vines), [0])[0]
    push = policy.select_action(frame)
    assert VINES.action_space.is_feasible(Push.from_array(push[0].numpy()))


@pytest.mark.slow
def test_a_raw_dataset_is_refused_for_training(recorded_vines, tmp_path):
    result = lerobot_train(recorded_vines, tmp_path / "o", "--policy.type=srpnet", *TINY_SRPNET_FLAGS, steps=1)
    assert result.returncode != 0
    assert "lacks the label streams ['observation.revealed']" in result.stderr


def test_depth_in_the_wrong_unit_is_named_and_unprocessed_maps_are_refused(labelled_vines):
    config = dataset_config(labelled_vines, depth_unit="m")  # LeRobot's default decodes to mm
    batch = next(
        iter(torch.utils.data.DataLoader(LeRobotDataset("local/vines_all", root=labelled_vines), batch_size=1))
    )
    preprocessor, _ = make_srpnet_pre_post_processors(config)
    with pytest.raises(ValueError, match="is the depth in mm"):
        preprocessor(batch)
    robot_depth = {"observation.images.map_depth": torch.full((1, 1, 4, 4), 0.95)}  # metres, as robots give
    preprocessor, _ = make_srpnet_pre_post_processors(dataset_config(labelled_vines))
    with pytest.raises(ValueError, match=r"Pass --policy\.depth_unit=m"):
        preprocessor(robot_depth)
    policy = SRPNetPolicy(dataset_config(labelled_vines))
    with pytest.raises(ValueError, match="takes batches through its preprocessor"):
        policy.forward(batch)  # mm where the network takes metres
    uint8 = preprocessed_frames(policy.config, LeRobotDataset("local/vines_all", root=labelled_vines), [0])[0]
    uint8["observation.images.map_rgb"] = (uint8["observation.images.map_rgb"] * 255).to(torch.uint8)
    with pytest.raises(TypeError, match="takes batches through its preprocessor"):
        policy.select_action(uint8)


def test_save_and_load_round_trip_and_a_mismatched_checkpoint_is_named(labelled_vines, tmp_path):
    config = dataset_config(labelled_vines)
    policy = SRPNetPolicy(config).eval()
    save_checkpoint(policy, tmp_path / "ckpt")
    loaded = load_policy(tmp_path / "ckpt")
    crops = expand(load_crops("local/vines_all", labelled_vines, config, [0], num_workers=0))
    assert torch.equal(policy.predict_revealed(crops), loaded.predict_revealed(crops))
    saved = json.loads((tmp_path / "ckpt" / "config.json").read_text())
    (tmp_path / "wider").mkdir()
    (tmp_path / "wider" / "config.json").write_text(json.dumps({**saved, "widths": [8, 8, 16, 16, 64]}))
    (tmp_path / "wider" / "model.safetensors").write_bytes((tmp_path / "ckpt" / "model.safetensors").read_bytes())
    with pytest.raises(ValueError, match=r"weights at .* do not fit its config\.json"):
        load_policy(tmp_path / "wider")
    (tmp_path / "wider" / "config.json").write_text(json.dumps({**saved, "n_layers": 3}))
    with pytest.raises(ValueError, match="`n_layers` are not valid for SRPNetConfig"):
        load_policy(tmp_path / "wider")


def test_select_action_plans_a_feasible_push_and_keeps_the_revealed_space(labelled_vines):
    labelled = LeRobotDataset("local/vines_all", root=labelled_vines)
    policy = SRPNetPolicy(
        dataset_config(
            labelled_vines, cem_samples=40, revisit_discount=0.5, revisit_from_trial=True, predicted_area_scale=0.5
        )
    )
    assert policy.chooser.revisit.factor == 0.5 and policy.chooser.revisit.from_trial
    assert policy.chooser.predicted_scale == 0.5 and "learned from the trial" in policy.chooser.name
    frames = preprocessed_frames(policy.config, labelled, range(2))
    push = policy.select_action(frames[0])
    assert push.shape == (1, 5) and VINES.action_space.is_feasible(Push.from_array(push[0].numpy()))
    start = policy.revealed_space.revealed.copy()
    assert start.any()
    policy.select_action(frames[1])
    assert (policy.revealed_space.revealed >= start).all()
    assert len(policy.chooser.trial.starts) == 2  # the pushes the revisit discount keeps away from
    trial = policy.chooser.trial  # the first push's reveal is known once the second observation is in
    assert trial.revealed[0] == (policy.revealed_space.revealed & ~start & VINES.roi_mask).sum()
    assert np.isnan(trial.revealed[1]) and trial.predicted[0] >= 0
    policy.reset()
    assert policy.revealed_space.revealed is None and not policy.chooser.trial.starts
    batch = {k: torch.cat([frames[0][k], frames[1][k]]) for k in frames[0] if isinstance(frames[0][k], torch.Tensor)}
    with pytest.raises(ValueError, match="one trial at a time"):
        policy.select_action(batch)


def test_lerobot_rollout_runs_the_planner_on_the_simulated_robot(labelled_vines, tmp_path):
    save_checkpoint(SRPNetPolicy(dataset_config(labelled_vines)), tmp_path / "ckpt")
    result = warm_processes.run(
        [
            str(BIN / "lerobot-rollout"),
            "--robot.type=ppg_sim",
            "--robot.sim.size=6",
            "--robot.sim.camera_width=64",
            "--robot.sim.camera_height=64",
            f"--policy.path={tmp_path / 'ckpt'}",
            "--policy.cem_samples=20",
            "--policy.depth_unit=m",  # the robot publishes metres; datasets decode to mm
            "--duration=5",
            "--fps=1",
            "--task=reveal the board",
            "--play_sounds=false",
            "--return_to_initial_position=false",
        ],
        timeout=300,
    )
    assert result.returncode == 0, result.stderr[-3000:]
    assert result.stderr.count("SRPNet plans push") >= 2 and "Traceback" not in result.stderr
    assert "Push clipped" not in result.stderr  # the planner's pushes are feasible as they are


@pytest.mark.slow
def test_lerobot_train_pushes_srpnet_with_its_card_to_the_hub(labelled_vines, tmp_path):
    record = tmp_path / "calls.json"
    flags = [
        "--policy.type=srpnet",
        *TINY_SRPNET_FLAGS,
        "--policy.push_to_hub=true",
        "--policy.repo_id=me/srpnet_vines",
    ]
    launcher = (sys.executable, str(Path(__file__).parents[1] / "stubbed_hub.py"), str(record))
    result = lerobot_train(labelled_vines, tmp_path / "run", *flags, launcher=launcher, command="lerobot-train")
    assert result.returncode == 0, result.stderr[-3000:]
    calls = json.loads(record.read_text())
    uploads = [c for c in calls if c["call"] == "upload_folder"]
    # LeRobot 0.7: the policy, then the pre- and postprocessor, then LeRobot's card with the train config
    assert [u["repo_id"] for u in uploads] == ["me/srpnet_vines"] * 4
    assert {"config.json", "model.safetensors"} <= set(uploads[0]["files"])
    assert any("policy_preprocessor.json" in u["files"] for u in uploads[1:3])
    assert {"README.md", "train_config.json"} <= set(uploads[3]["files"])
    card = uploads[3]["readme"]
    assert "library_name: lerobot" in card and "- srpnet" in card and "observation.images.map_rgb" in card


def test_a_preset_sizes_the_network_and_explicit_fields_override_it():
    from lerobot_policy_srpnet import SRPNetConfig

    cpu = SRPNetConfig(preset="cpu")
    assert (cpu.widths, cpu.network_size, cpu.action_channels, cpu.optimizer_lr) == (
        [16, 16, 32, 64, 128],
        100,
        128,
        1e-3,
    )
    paper = SRPNetConfig()
    assert (paper.widths, paper.network_size, paper.optimizer_lr) == ([64, 64, 128, 256, 512], 200, 1e-5)
    assert SRPNetConfig(preset="cpu", network_size=50).network_size == 50
    full_resolution = SRPNetConfig(preset="cpu_200px")
    assert (full_resolution.widths, full_resolution.network_size) == (cpu.widths, full_resolution.crop_size)
    with pytest.raises(ValueError, match="preset must be one of"):
        SRPNetConfig(preset="huge")
    with pytest.raises(ValueError, match=r"revisit radius must be positive"):
        SRPNetConfig(revisit_radius_m=0.0)
    with pytest.raises(ValueError, match=r"predicted_area_scale must be positive"):
        SRPNetConfig(predicted_area_scale=0.0)
