"""SRPNet: the model and its inputs, the LeRobot policy plugin under lerobot-train, AP, ablation, sharing."""

import json
import math
import subprocess

import numpy as np
import pytest
import torch
from conftest import BIN, TINY_SRPNET, TINY_SRPNET_FLAGS
from lerobot.configs.policies import PreTrainedConfig
from lerobot.datasets import LeRobotDataset
from lerobot_policy_srpnet import SRPNetConfig, SRPNetPolicy, make_srpnet_pre_post_processors
from ppg_experiments.ablation import AblationConfig, run_ablation
from ppg_experiments.average_precision import APConfig, evaluate, load_policy
from ppg_experiments.experiment import DatasetArgs, LabelledDataset, ModelArgs, save_checkpoint
from ppg_experiments.labelled_crops import expand, load_crops

from ppg_lerobot.actions import Push
from ppg_lerobot.augmentation import Augmentation, flip_crops
from ppg_lerobot.evaluation import average_precision
from ppg_lerobot.features import HEIGHT_DROP, REVEALED, REVEALED_VALID
from ppg_lerobot.model import ActionEncoder, Crops, check_crop_fits, crop_at_pushes
from ppg_lerobot.plants.dracaena import DRACAENA
from ppg_lerobot.plants.vines import VINES
from ppg_lerobot.training import TrainSettings, train


def dataset_config(root, **overrides) -> SRPNetConfig:
    return LabelledDataset.open(DatasetArgs(root.name, str(root))).policy_config(**{**TINY_SRPNET, **overrides})


def test_average_precision_matches_a_hand_computed_case():
    # ranked: 0.9 T, 0.8 F, 0.7 T, 0.6 F -> AP = 0.5 * 1 + 0.5 * 2/3
    assert average_precision([0.6, 0.9, 0.7, 0.8], [0, 1, 1, 0]) == pytest.approx(0.5 + 0.5 * 2 / 3)
    # tied scores are one threshold: {0.5: T, F} then 0.1: T -> 0.5 * 0.5 + 0.5 * 2/3
    assert average_precision([0.5, 0.5, 0.1], [1, 0, 1]) == pytest.approx(0.25 + 1 / 3)
    assert average_precision([0.1, 0.2, 0.9], [0, 0, 1]) == 1.0
    with pytest.raises(ValueError, match="without a single positive"):
        average_precision([0.3, 0.4], [0, 0])


def test_the_action_vector_is_one_hot_angle_and_height_and_the_end_point():
    vines = ActionEncoder(VINES.action_space)(torch.tensor([[0.0, 0.0, 0.012, math.pi / 2, 0.15]]))
    assert vines.shape == (1, 9) and vines[0, :7].tolist() == [0, 0, 0, 1, 0, 0, 0]
    assert vines[0, 7:].tolist() == pytest.approx([0.5, 1.0], abs=1e-6)  # (d cos + .15) / .3, (d sin + .15) / .3
    z = DRACAENA.action_space.z_levels[2]
    dracaena = ActionEncoder(DRACAENA.action_space)(torch.tensor([[0.1, 0.1, z, 7 * math.pi / 4, 0.0]]))
    assert dracaena.shape == (1, 13) and dracaena[0, 7] == 1 and dracaena[0, 8:11].tolist() == [0, 0, 1]


def push_stroke(actions: torch.Tensor, size: int, resolution: float) -> torch.Tensor:
    """Crop pixels on the segment from each push's start (the crop centre) along its direction."""
    rows, cols = torch.meshgrid(torch.arange(size) + 0.5, torch.arange(size) + 0.5, indexing="ij")
    x, y = (cols - size / 2) * resolution, (size / 2 - rows) * resolution
    masks = []
    for _, _, _, theta, length in actions.tolist():
        along = x * math.cos(theta) + y * math.sin(theta)
        across = -x * math.sin(theta) + y * math.cos(theta)
        masks.append((along >= 0) & (along <= length) & (across.abs() <= 3 * resolution))
    return torch.stack(masks)


def test_flipping_maps_the_push_and_its_label_consistently():
    actions = torch.tensor([[0.0, 0.0, 0.012, a, 0.1] for a in VINES.action_space.angles])
    n, size = len(actions), 100
    label = push_stroke(actions, size, VINES.workspace_map.resolution)
    crops = Crops(
        torch.rand(n, 3, size, size),
        torch.rand(n, 1, size, size),
        torch.ones(n, size, size, dtype=bool),
        actions,
        label,
        torch.ones(n, size, size, dtype=bool),
        torch.rand(n, size, size),
    )
    flipped = flip_crops(crops, torch.ones(n, dtype=bool))
    # the label of a flipped crop is the stroke of its flipped push (theta -> pi - theta), pixel for pixel
    assert torch.equal(flipped.revealed, push_stroke(flipped.actions, size, VINES.workspace_map.resolution))
    assert flipped.actions[:, 3].tolist() == pytest.approx([math.pi - a for a in VINES.action_space.angles], abs=1e-6)
    assert torch.equal(flipped.rgb, crops.rgb.flip(-1)) and torch.equal(flipped.height_drop, crops.height_drop.flip(-1))
    assert torch.equal(flipped.actions[:, [0, 1, 2, 4]], actions[:, [0, 1, 2, 4]])
    # the one-hot angle follows: vines index i -> 6 - i
    encode = ActionEncoder(VINES.action_space)
    assert torch.equal(encode(flipped.actions)[:, :7], encode(actions)[:, :7].flip(-1))
    # colour jitter touches RGB only, and only on the training path's random half
    jittered = Augmentation(flip=False)(crops, torch.Generator().manual_seed(0))
    assert torch.equal(jittered.height, crops.height) and torch.equal(jittered.revealed, crops.revealed)
    changed = (jittered.rgb != crops.rgb).flatten(1).any(1)
    assert 0 < int(changed.sum()) < n


def test_crops_are_centred_at_the_push_start_and_must_fit_the_map():
    wmap = VINES.workspace_map
    maps = torch.zeros(1, 1, *wmap.shape)
    row, col = (int(round(float(v))) for v in wmap.pixel_of(0.1, -0.05))
    maps[0, 0, row, col] = 1.0
    crop = crop_at_pushes(wmap, maps, torch.tensor([[0.1, -0.05, 0.012, 0.0, 0.1]]), 200)
    assert crop.shape == (1, 1, 200, 200) and crop[0, 0, 99:101, 99:101].sum() == 1.0
    check_crop_fits(wmap, VINES.action_space, 200)  # the default fits both plants exactly
    check_crop_fits(DRACAENA.workspace_map, DRACAENA.action_space, 200)
    with pytest.raises(ValueError, match="leaves the 400 x 400 workspace map"):
        check_crop_fits(wmap, VINES.action_space, 202)
    config = SRPNetConfig(crop_size=240, network_size=60)
    config.input_features = dataset_features_of_vines()
    config.output_features = {"action": action_feature()}
    with pytest.raises(ValueError, match="choose a smaller crop_size"):
        config.validate_features()
    with pytest.raises(ValueError, match="multiple of network_size"):
        SRPNetConfig(crop_size=200, network_size=60)


def dataset_features_of_vines():
    from lerobot.configs.types import FeatureType, PolicyFeature

    return {
        "observation.images.map_rgb": PolicyFeature(FeatureType.VISUAL, (3, 400, 400)),
        "observation.images.map_depth": PolicyFeature(FeatureType.VISUAL, (1, 400, 400)),
    }


def action_feature():
    from lerobot.configs.types import FeatureType, PolicyFeature

    return PolicyFeature(FeatureType.ACTION, (5,))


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
    for key in (REVEALED, REVEALED_VALID, "observation.images.map_rgb", "observation.images.map_depth", "action"):
        assert torch.equal(processed[key], batch[key]), key  # SRPNet scales its own inputs
    assert processed[REVEALED].dtype == torch.bool and processed[REVEALED].shape == (2, 400, 400)
    policy = SRPNetPolicy(config)
    loss, parts = policy.forward(processed)
    assert torch.isfinite(loss) and set(parts) == {"ce"}


def test_the_dracaena_model_learns_the_height_decrease_too(labelled_dracaena):
    config = dataset_config(labelled_dracaena)
    labelled = LeRobotDataset("local/dracaena", root=labelled_dracaena)
    batch = next(iter(torch.utils.data.DataLoader(labelled, batch_size=3)))
    loss, parts = SRPNetPolicy(config).forward(batch)
    assert set(parts) == {"ce", "height"} and torch.isfinite(loss)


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


def lerobot_train(dataset_root, output, *flags, steps: int = 3):
    """The stock lerobot-train on a tiny dataset, CPU, a checkpoint at the last step."""
    return subprocess.run(
        [
            str(BIN / "lerobot-train"),
            *flags,
            f"--dataset.repo_id=local/{dataset_root.name}",
            f"--dataset.root={dataset_root}",
            f"--steps={steps}",
            "--batch_size=2",
            "--log_freq=1",
            f"--save_freq={steps}",
            f"--output_dir={output}",
            "--policy.device=cpu",
            "--num_workers=0",
            "--wandb.enable=false",
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )


def test_lerobot_train_trains_srpnet_and_fine_tunes_its_checkpoint(labelled_vines, tmp_path):
    result = lerobot_train(labelled_vines, tmp_path / "run", "--policy.type=srpnet", *TINY_SRPNET_FLAGS)
    assert result.returncode == 0, result.stderr[-3000:]
    assert "ce:" in result.stderr + result.stdout  # SRPNet's own loss term is logged
    checkpoint = tmp_path / "run" / "checkpoints" / "000003" / "pretrained_model"
    saved = json.loads((checkpoint / "config.json").read_text())
    assert saved["type"] == "srpnet" and saved["plant"] == "vines" and saved["widths"] == TINY_SRPNET["widths"]
    assert REVEALED not in saved["input_features"]
    tuned = lerobot_train(labelled_vines, tmp_path / "tuned", f"--policy.path={checkpoint}")
    assert tuned.returncode == 0, tuned.stderr[-3000:]
    assert "Traceback" not in tuned.stderr
    # the AP command scores every checkpoint of the run on val and reports test AP of the best
    ap = evaluate(APConfig(str(tmp_path / "run"), DatasetArgs("local/vines_all", str(labelled_vines))))
    assert ap["rule"] == "vines_all" and ap["checkpoints_scored"] == 1 and 0 < ap["test_ap"] <= 1


def test_a_checkpoint_trained_in_bfloat16_records_it_and_plans_in_float32(labelled_vines, tmp_path):
    result = lerobot_train(labelled_vines, tmp_path / "run", "--policy.type=srpnet", "--policy.dtype=bfloat16", *TINY_SRPNET_FLAGS)
    assert result.returncode == 0, result.stderr[-3000:]
    checkpoint = tmp_path / "run" / "checkpoints" / "000003" / "pretrained_model"
    assert json.loads((checkpoint / "config.json").read_text())["dtype"] == "bfloat16"
    config = PreTrainedConfig.from_pretrained(checkpoint)
    config.dtype = "float32"  # what --policy.dtype=float32 does in a LeRobot CLI
    policy = SRPNetPolicy.from_pretrained(checkpoint, config=config)
    assert policy.reveal_model().dtype == torch.float32 and not policy.model.channels_last
    frame = {k: v[None] for k, v in LeRobotDataset("local/vines_all", root=labelled_vines)[0].items() if isinstance(v, torch.Tensor)}
    push = policy.select_action(frame)
    assert VINES.action_space.is_feasible(Push.from_array(push[0].numpy()))


def test_a_raw_dataset_is_refused_for_training(recorded_vines, tmp_path):
    result = lerobot_train(recorded_vines, tmp_path / "o", "--policy.type=srpnet", *TINY_SRPNET_FLAGS, steps=1)
    assert result.returncode != 0
    assert "lacks the label streams ['observation.revealed', 'observation.revealed_valid']" in result.stderr


def test_depth_in_the_wrong_unit_is_named(labelled_vines):
    config = dataset_config(labelled_vines, depth_unit="m")  # LeRobot's default decodes to mm
    batch = next(
        iter(torch.utils.data.DataLoader(LeRobotDataset("local/vines_all", root=labelled_vines), batch_size=1))
    )
    with pytest.raises(ValueError, match="is the depth really in 'm'"):
        SRPNetPolicy(config).forward(batch)
    from lerobot_policy_srpnet.modeling_srpnet import map_height

    robot_depth = torch.full((1, 1, 4, 4), 0.95)  # metres, as a robot publishes them
    with pytest.raises(ValueError, match=r"Pass --policy\.depth_unit=m"):
        map_height(robot_depth, "mm", depth_plane=1.0)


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


def test_the_ablation_command_writes_table_1_checkpoints_and_the_figure(labelled_vines, tmp_path):
    cfg = AblationConfig(
        dataset=DatasetArgs("local/vines_all", str(labelled_vines)),
        output_dir=str(tmp_path / "ablation"),
        variants=["full", "no_action", "no_image"],
        model=ModelArgs(**TINY_SRPNET),
        train=TrainSettings(steps=4, batch_size=2, eval_every=2),
        figure_pushes=2,
    )
    summary = run_ablation(cfg)
    out = tmp_path / "ablation"
    table = (out / "table1.md").read_text()
    assert "| SRPNet (full) |" in table and "| No action |" in table and "| No colour jitter | — |" in table
    for name in cfg.variants:
        result = summary["results"][name]
        assert 0 < result["test_ap"] <= 1 and result["best_step"] in (2, 4)
        assert json.loads((out / name / "ap.json").read_text())["test_ap"] == result["test_ap"]
        assert load_policy(out / name).config.use_action == (name != "no_action")
    assert (out / "predictions.png").stat().st_size > 10_000
    # the variants differ in what they see: no_image ignores the maps
    policy = load_policy(out / "no_image")
    crops = expand(load_crops("local/vines_all", labelled_vines, policy.config, [0], num_workers=0))
    blank = Crops(**{**crops.__dict__, "rgb": torch.zeros_like(crops.rgb), "height": torch.zeros_like(crops.height)})
    assert torch.equal(policy.predict_revealed(crops), policy.predict_revealed(blank))


def test_training_keeps_the_checkpoint_of_best_validation_ap(labelled_vines):
    config = dataset_config(labelled_vines)
    episodes = LabelledDataset.open(DatasetArgs("x", str(labelled_vines))).episodes
    crops = {s: load_crops("local/vines_all", labelled_vines, config, e, num_workers=0) for s, e in episodes.items()}
    policy = SRPNetPolicy(config)
    result = train(policy, crops["train"], crops["val"], TrainSettings(steps=6, batch_size=2, eval_every=2), expand)
    best = max(result.history, key=lambda h: h["val_ap"])
    assert result.best_step == best["step"] and result.best_val_ap == best["val_ap"]
    from ppg_lerobot.training import predict_split, split_average_precision

    again = split_average_precision(predict_split(policy.predict_revealed, crops["val"], expand), crops["val"])
    assert again == pytest.approx(result.best_val_ap, abs=1e-6)
    assert np.isfinite(result.samples_per_second) and result.samples_per_second > 0


class StubHfApi:
    """The network boundary: records what would be uploaded, copying the folder before it is deleted."""

    uploads: list

    def __init__(self, *args, **kwargs):
        pass

    def create_repo(self, repo_id, **kwargs):
        return type("RepoUrl", (), {"repo_id": repo_id})()

    def upload_folder(self, folder_path, **kwargs):
        from pathlib import Path

        files = {p.name: p.read_bytes() for p in Path(folder_path).iterdir()}
        StubHfApi.uploads.append((kwargs, files))


def test_publishing_a_checkpoint_uploads_it_with_a_card_carrying_its_ap(labelled_vines, tmp_path, monkeypatch):
    import ppg_experiments.hub as hub

    config = dataset_config(labelled_vines)
    save_checkpoint(SRPNetPolicy(config), tmp_path / "ckpt")
    ap = {"rule": "vines_all", "dataset": "me/ppg_vines_all", "val_ap": 0.4321, "test_ap": 0.4012}
    (tmp_path / "ckpt" / "ap.json").write_text(json.dumps(ap))
    StubHfApi.uploads = []
    monkeypatch.setattr(hub, "HfApi", StubHfApi)
    hub.publish(tmp_path / "ckpt", "me/srpnet_vines", tags=["sim"])
    ((kwargs, files),) = StubHfApi.uploads
    assert kwargs["repo_id"] == "me/srpnet_vines" and kwargs["repo_type"] == "model"
    assert {
        "config.json",
        "model.safetensors",
        "policy_preprocessor.json",
        "policy_postprocessor.json",
        "ap.json",
        "README.md",
    } <= set(files)
    card = files["README.md"].decode()
    assert "| `vines_all` | `me/ppg_vines_all` | 43.2 | 40.1 |" in card
    assert "library_name: lerobot" in card and "- srpnet" in card and "- sim" in card
    # what was uploaded loads back as the same policy
    (tmp_path / "downloaded").mkdir()
    for name, data in files.items():
        (tmp_path / "downloaded" / name).write_bytes(data)
    assert load_policy(tmp_path / "downloaded").config.widths == TINY_SRPNET["widths"]


def test_select_action_plans_a_feasible_push_and_keeps_the_revealed_space(labelled_vines):
    labelled = LeRobotDataset("local/vines_all", root=labelled_vines)
    policy = SRPNetPolicy(dataset_config(labelled_vines, cem_samples=40))
    frames = [{k: v[None] for k, v in labelled[i].items() if isinstance(v, torch.Tensor)} for i in range(2)]
    push = policy.select_action(frames[0])
    assert push.shape == (1, 5) and VINES.action_space.is_feasible(Push.from_array(push[0].numpy()))
    start = policy.revealed_space.revealed.copy()
    assert start.any()
    policy.select_action(frames[1])
    assert (policy.revealed_space.revealed >= start).all()
    policy.reset()
    assert policy.revealed_space.revealed is None
    batch = {k: torch.cat([frames[0][k], frames[1][k]]) for k in frames[0]}
    with pytest.raises(ValueError, match="one trial at a time"):
        policy.select_action(batch)


def test_lerobot_rollout_runs_the_planner_on_the_simulated_robot(labelled_vines, tmp_path):
    save_checkpoint(SRPNetPolicy(dataset_config(labelled_vines)), tmp_path / "ckpt")
    result = subprocess.run(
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
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert result.returncode == 0, result.stderr[-3000:]
    assert result.stderr.count("SRPNet plans push") >= 2 and "Traceback" not in result.stderr
    assert "Push clipped" not in result.stderr  # the planner's pushes are feasible as they are
