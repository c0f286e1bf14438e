"""A plant added by the tests alone (tests/toy_plant.py) runs through recording, labelling, training and
planning: the project's code asks the plant, never its name."""

import math

import numpy as np
import pytest
import torch
import toy_plant
from conftest import DEPTH_ENCODER_OPTION, preprocessed_frames
from lerobot.configs.dataset import DatasetRecordConfig
from lerobot.configs.video import DepthEncoderConfig
from lerobot.datasets import LeRobotDataset
from lerobot.scripts.lerobot_record import RecordConfig, record
from lerobot_policy_srpnet import SRPNetPolicy, make_srpnet_pre_post_processors
from lerobot_robot_ppg import PPGSimRobotConfig, RandomPushTeleopConfig
from ppg_datasets.label import LabelConfig, label_dataset
from ppg_experiments.experiment import DatasetArgs, LabelledDataset

from ppg_lerobot.actions import Push
from ppg_lerobot.plants import get_plant, plant_with_code
from ppg_lerobot.sim import SimConfig

TOY = toy_plant.TOY_IVY
X265_PARAMS = DEPTH_ENCODER_OPTION.split('"x265-params": "')[1].rstrip('"}')


@pytest.fixture(scope="module")
def labelled_toy(tmp_path_factory):
    """Three trials of two random pushes recorded with LeRobot's record loop on the toy plant's
    simulated robot, then labelled by its own rule."""
    root = tmp_path_factory.mktemp("toy")
    sim = SimConfig(plant="toy_ivy", variant="long", seed=11, camera_width=64, camera_height=64)
    record(
        RecordConfig(
            robot=PPGSimRobotConfig(sim=sim),
            teleop=RandomPushTeleopConfig(plant="toy_ivy", pushes_per_trial=2),
            dataset=DatasetRecordConfig(
                repo_id="local/toy_ivy",
                single_task="reveal the wall behind the ivy",
                root=root / "raw",
                fps=1,
                episode_time_s=3,
                reset_time_s=0,
                num_episodes=3,
                push_to_hub=False,
                no_stamp=True,
                depth_encoder=DepthEncoderConfig(extra_options={"x265-params": X265_PARAMS}),
            ),
            play_sounds=False,
        )
    )
    summary = label_dataset(LabelConfig("local/toy_ivy", str(root / "raw"), str(root / "labelled")))
    return root, summary


def test_the_toy_plant_is_found_by_name_and_by_its_code():
    assert get_plant("toy_ivy").setup is TOY and plant_with_code(100).name == "toy_ivy"
    assert get_plant("toy_ivy").variant_with_code(1) == "long"


def test_the_toy_plant_is_recorded_and_labelled_by_its_own_rule(labelled_toy):
    root, summary = labelled_toy
    raw = LeRobotDataset("local/toy_ivy", root=root / "raw")
    states = np.asarray(raw.hf_dataset.with_format("numpy")["observation.state"])
    names = raw.meta.features["observation.state"]["names"]
    assert set(states[:, names.index("scene_plant.pos")]) == {100.0}  # the toy's code
    assert set(states[:, names.index("scene_variant.pos")]) == {1.0}  # "long"
    assert raw.meta.features["observation.images.map_rgb"]["shape"][:2] == TOY.workspace_map.shape
    assert summary["plant"] == "toy_ivy" and summary["rule"] == "toy_ivy_board_or_drop"
    assert summary["pushes"] >= 4 and set(summary["statistics"]["by_angle_deg"]) == {"0", "180"}


def toy_policy(root, **overrides) -> SRPNetPolicy:
    args = DatasetArgs("local/toy_labelled", str(root / "labelled"))
    tiny = {"widths": [8, 8, 16, 16, 32], "network_size": 50, "action_channels": 16, "crop_size": 100}
    return SRPNetPolicy(LabelledDataset.open(args).policy_config(**tiny, precision="float32", **overrides))


def test_srpnet_trains_a_step_and_plans_on_the_toy_plant(labelled_toy):
    root, _ = labelled_toy
    policy = toy_policy(root)
    assert policy.config.plant == "toy_ivy"  # inferred from the map's shape
    labelled = LeRobotDataset("local/toy_labelled", root=root / "labelled")
    batch = next(iter(torch.utils.data.DataLoader(labelled, batch_size=2)))
    before = [p.detach().clone() for p in policy.parameters()]
    optimizer = torch.optim.Adam(policy.parameters(), lr=1e-3)
    preprocessor, _ = make_srpnet_pre_post_processors(policy.config)
    loss, _ = policy.forward(preprocessor(batch))
    loss.backward()
    optimizer.step()
    assert torch.isfinite(loss) and any(not torch.equal(a, b) for a, b in zip(before, policy.parameters(), strict=True))

    [frame] = preprocessed_frames(policy.config, labelled, [0])
    policy.eval()
    push = Push.from_array(policy.select_action(frame)[0].numpy())
    assert TOY.action_space.is_feasible(push) and push.theta in (0.0, pytest.approx(math.pi))
    tiling = toy_policy(root, method="tiling")
    tiled = tiling.select_action(frame)[0].numpy()
    tiles = np.stack([p.to_array() for p in get_plant("toy_ivy").tiling_pushes(TOY)])
    assert np.isclose(tiles, tiled, atol=1e-6).all(axis=1).any()
