"""SRPNet's outputs and loss on a fixed batch, pinned in safetensors (as LeRobot pins its policies'):
a change to the network, its inputs or its loss shows up here, and is either a bug or a deliberate change
that regenerates the artifacts:

    PPG_REGENERATE_ARTIFACTS=1 .venv/bin/python -m pytest tests/test_lerobot_policy_srpnet/test_srpnet_regression.py
"""

import os
from pathlib import Path

import numpy as np
import pytest
import torch
from lerobot.configs import FeatureType, PolicyFeature
from lerobot_policy_srpnet import SRPNetConfig, SRPNetPolicy
from safetensors.torch import load_file, save_file

from ppg_lerobot.features import ACTION_KEY, MAP_DEPTH_KEY, MAP_RGB_KEY
from ppg_lerobot.model import Crops
from ppg_lerobot.plants import plant_setup

ARTIFACTS = Path(__file__).resolve().parents[1] / "artifacts"
TINY = {"widths": [8, 8, 16, 16, 32], "network_size": 50, "action_channels": 16, "crop_size": 100}
BATCH = 3


def fixed_crops(plant: str) -> Crops:
    """A batch of crops drawn from a seeded numpy generator (its streams are stable across versions)."""
    rng = np.random.default_rng(1234)
    space = plant_setup(plant).action_space
    size = TINY["crop_size"]

    def tensor(a):
        return torch.from_numpy(np.ascontiguousarray(a, dtype=np.float32))

    starts = space.grid_starts()[rng.integers(len(space.grid_starts()), size=BATCH)]
    actions = np.stack(
        [
            [x, y, space.z_levels[i % len(space.z_levels)], space.angles[i % len(space.angles)], 0.1]
            for i, (x, y) in enumerate(starts)
        ]
    )
    return Crops(
        rgb=tensor(rng.random((BATCH, 3, size, size))),
        height=tensor(rng.random((BATCH, 1, size, size)) * 0.3),
        depth_valid=torch.from_numpy(rng.random((BATCH, size, size)) > 0.05),
        actions=tensor(actions),
        revealed=torch.from_numpy(rng.random((BATCH, size, size)) > 0.7),
        valid=torch.from_numpy(rng.random((BATCH, size, size)) > 0.1),
        height_drop=tensor(rng.random((BATCH, size, size)) * 0.1),
    )


def policy_and_outputs(plant: str, weights: dict | None) -> tuple[SRPNetPolicy, dict]:
    rows, cols = plant_setup(plant).workspace_map.shape
    config = SRPNetConfig(plant=plant, device="cpu", precision="float32", **TINY)
    config.input_features = {
        MAP_RGB_KEY: PolicyFeature(FeatureType.VISUAL, (3, rows, cols)),
        MAP_DEPTH_KEY: PolicyFeature(FeatureType.VISUAL, (1, rows, cols)),
    }
    config.output_features = {ACTION_KEY: PolicyFeature(FeatureType.ACTION, (5,))}
    config.validate_features()
    torch.manual_seed(0)
    policy = SRPNetPolicy(config)
    if weights is not None:
        policy.load_state_dict(weights)
    policy.eval()
    crops = fixed_crops(plant)
    with torch.no_grad():
        loss, parts = policy.loss_on_crops(crops)
        out = policy.model(crops)
    return policy, {"output": out, "loss": loss.reshape(1), **{k: torch.tensor([v]) for k, v in parts.items()}}


@pytest.mark.parametrize("plant", ["vines", "dracaena"])
def test_srpnet_outputs_and_loss_match_the_pinned_artifact(plant):
    path = ARTIFACTS / f"srpnet_{plant}.safetensors"
    if os.environ.get("PPG_REGENERATE_ARTIFACTS"):
        policy, outputs = policy_and_outputs(plant, None)
        ARTIFACTS.mkdir(exist_ok=True)
        weights = {f"weights.{k}": v.contiguous() for k, v in policy.state_dict().items()}
        save_file({**weights, **{f"outputs.{k}": v.contiguous() for k, v in outputs.items()}}, path)
        pytest.skip(f"regenerated {path.name}: nothing was checked (rerun without PPG_REGENERATE_ARTIFACTS)")
    pinned = load_file(path)
    weights = {k.removeprefix("weights."): v for k, v in pinned.items() if k.startswith("weights.")}
    _, outputs = policy_and_outputs(plant, weights)
    expected = {k.removeprefix("outputs."): v for k, v in pinned.items() if k.startswith("outputs.")}
    assert set(outputs) == set(expected)
    for name, value in expected.items():
        torch.testing.assert_close(
            outputs[name], value, rtol=1e-4, atol=1e-5, msg=f"SRPNet's {name} changed for {plant}"
        )
