"""What LeRobot 0.6.1 wrote still works under 0.7: a recording, a labelled dataset and a training run
(``tests/data/lerobot061/``, made by the project's code on LeRobot 0.6.1; see tests/data/README.md)."""

import json
import logging
import shutil
from pathlib import Path

import pytest
import torch
from conftest import PROJECT, lerobot_train
from lerobot.configs.policies import PreTrainedConfig
from lerobot.datasets import LeRobotDataset
from lerobot.policies.factory import make_pre_post_processors
from lerobot_policy_srpnet import SRPNetPolicy
from lerobot_policy_srpnet.processor_srpnet import SRPNetMapInputsStep

from ppg_lerobot.actions import Push
from ppg_lerobot.features import MAP_RGB_KEY, REVEALED
from ppg_lerobot.plants.vines import VINES

FIXTURES = PROJECT / "tests" / "data" / "lerobot061"
CHECKPOINT = FIXTURES / "checkpoint" / "pretrained_model"


def copied(name: str, tmp_path: Path) -> Path:
    """A writable copy of a fixture (LeRobot may write beside a dataset it reads)."""
    return Path(shutil.copytree(FIXTURES / name, tmp_path / name))


def first_frame(root: Path) -> dict:
    sample = LeRobotDataset("local/lerobot061_vines_all", root=root)[0]
    return {k: v[None] for k, v in sample.items() if isinstance(v, torch.Tensor)}


@pytest.mark.slow
def test_a_lerobot061_recording_labels_under_lerobot07(tmp_path):
    from ppg_datasets.label import LabelConfig, label_dataset

    recording = copied("vines_recording", tmp_path)
    pushes = LeRobotDataset("local/lerobot061_vines", root=recording).num_frames
    label_dataset(LabelConfig("local/lerobot061_vines", str(recording), str(tmp_path / "labelled")))
    labelled = LeRobotDataset("local/labelled", root=tmp_path / "labelled")
    assert REVEALED in labelled.meta.features and labelled[0][REVEALED].shape[-2:] == (400, 400)
    # every push with an after-image is labelled: the 0.6.1 labelling of the same recording agrees
    assert labelled.num_frames == LeRobotDataset("local/x", root=FIXTURES / "vines_labelled").num_frames
    assert 0 < labelled.num_frames < pushes  # the end-of-trial frames carry after-images, not pushes


def test_a_lerobot061_checkpoint_loads_with_its_precision_migrated(caplog):
    with caplog.at_level(logging.WARNING):
        config = PreTrainedConfig.from_pretrained(CHECKPOINT)
    assert json.loads((CHECKPOINT / "config.json").read_text())["dtype"] == "float32"  # 0.6.1's resolved answer
    assert config.dtype is None and config.precision == "auto"  # LeRobot 0.7's dtype: float32 weights
    assert "dtype='float32' is LeRobot 0.6's precision setting" in caplog.text
    forced = PreTrainedConfig.from_pretrained(CHECKPOINT, cli_overrides=["--precision=float32"])
    assert forced.compute_dtype == torch.float32


def test_a_lerobot061_checkpoint_plans_on_a_lerobot061_dataset_with_its_processors():
    config = PreTrainedConfig.from_pretrained(CHECKPOINT)
    policy = SRPNetPolicy.from_pretrained(CHECKPOINT, config=config)
    preprocessor, postprocessor = make_pre_post_processors(config, pretrained_path=str(CHECKPOINT))
    assert [s.depth_unit for s in preprocessor.steps if isinstance(s, SRPNetMapInputsStep)] == ["mm"]  # added
    frame = first_frame(FIXTURES / "vines_labelled")
    assert frame[MAP_RGB_KEY].dtype == torch.float32
    action = postprocessor(policy.select_action(preprocessor(frame)))
    assert VINES.action_space.is_feasible(Push.from_array(action[0].numpy()))


@pytest.mark.slow
def test_a_lerobot061_labelled_dataset_trains_and_a_lerobot061_run_resumes(tmp_path):
    dataset = copied("vines_labelled", tmp_path)
    fresh = lerobot_train(dataset, tmp_path / "fresh", "--policy.type=srpnet", "--policy.preset=cpu", steps=2)
    assert fresh.returncode == 0, fresh.stderr[-3000:]
    # resume the 0.6.1 run (its train_config.json has a wandb section) for two more steps
    run = tmp_path / "run" / "checkpoints"
    shutil.copytree(FIXTURES / "checkpoint", run / "000002")
    (run / "last").symlink_to("000002")
    resumed = lerobot_train(
        dataset,
        tmp_path / "run",
        f"--config_path={run / 'last' / 'pretrained_model' / 'train_config.json'}",
        "--resume=true",
        steps=4,
    )
    assert resumed.returncode == 0, resumed.stderr[-3000:]
    assert "legacy `wandb` section" in resumed.stderr
    saved = json.loads((run / "000004" / "pretrained_model" / "config.json").read_text())
    assert saved["dtype"] is None and saved["precision"] == "auto"
    assert json.loads((run / "000004" / "training_state" / "training_step.json").read_text())["step"] == 4
