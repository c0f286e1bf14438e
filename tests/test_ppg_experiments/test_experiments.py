"""The ablation command, training on labelled crops and publishing a checkpoint."""

import json

import numpy as np
import pytest
import torch
from conftest import TINY_SRPNET, dataset_config
from lerobot_policy_srpnet import SRPNetPolicy
from lerobot_policy_srpnet.labelled_crops import expand, load_crops
from ppg_experiments.ablation import AblationConfig, run_ablation
from ppg_experiments.average_precision import load_policy
from ppg_experiments.experiment import DatasetArgs, LabelledDataset, ModelArgs, save_checkpoint

from ppg_lerobot.model import Crops
from ppg_lerobot.training import TrainSettings, train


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
        at_half = result["val_at_paper_threshold"]  # whether the model reaches the paper's 0.5 uncalibrated
        assert at_half["threshold"] == 0.5 and 0 <= at_half["predicted_share"] <= 1
        assert (at_half["predicted_share"] > 0) == (at_half["max_score"] >= 0.5)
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


def test_table_1_over_training_seeds_gives_mean_and_spread_and_says_what_separates():
    from ppg_experiments.ablation import ablation_table

    def run(seed, full, no_action, no_image):
        aps = {"full": full, "no_action": no_action, "no_image": no_image}
        return {
            "pushes": {"train": 80, "val": 10, "test": 10},
            "settings": {"train": {"seed": seed}},
            "results": {name: {"test_ap": ap} for name, ap in aps.items()},
        }

    table = ablation_table(
        {"vines_all": [run(0, 0.30, 0.20, 0.10), run(1, 0.34, 0.27, 0.12), run(2, 0.32, 0.33, 0.11)]}
    )
    assert "| SRPNet (full) | 32.0 ± 2.0 |" in table and "| No action | 26.7 ± 6.5 |" in table
    assert "| No height map | — |" in table
    assert "3 training seeds [0, 1, 2]" in table
    assert "full does not beat no_action beyond the seed spread" in table  # seed 2's no-action tops full's worst
    assert "full beats no_image beyond the seed spread" in table
    rest = {**run(0, 0, 0, 0), "results": {"no_flip": {"test_ap": 0.25}}}  # seed 0's other variants, run apart
    split = ablation_table({"vines_all": [run(0, 0.30, 0.20, 0.10), rest, run(1, 0.34, 0.27, 0.12)]})
    assert "2 training seeds [0, 1]" in split and "| No left/right flips | 25.0 |" in split
    uneven = ablation_table(
        {"vines_all": [run(0, 0.30, 0.20, 0.10), {**run(1, 0.34, 0, 0), "results": {"full": {"test_ap": 0.34}}}]}
    )
    assert "full beats no_action beyond the seed spread (2 seeds against 1)" in uneven
    assert "| SRPNet (full) | 32.0 ± 2.8 |" in split
    single = ablation_table({"dracaena": run(0, 0.4, 0.3, 0.2)})
    assert "| SRPNet (full) | 40.0 |" in single and "training seeds" not in single
    # beside the paper's figures, with the test positive rate and each AP's multiple of it
    rated = ablation_table(
        {"dracaena": {**run(0, 0.4, 0.3, 0.2), "rule": "dracaena", "test_positive_rate": 0.008}}, True
    )
    assert "| Method | dracaena | paper |" in rated and "| SRPNet (full) | 40.0 (50x) | 44.2 |" in rated
    assert "| Test positive rate | 0.80 | not given |" in rated and "| No height map | — | 40.6 |" in rated
