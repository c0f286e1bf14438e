"""SRPNet's inputs: the action vector, left/right flips and crops around the push start."""

import math

import pytest
import torch
from lerobot_policy_srpnet import SRPNetConfig

from ppg_lerobot.augmentation import Augmentation, flip_crops
from ppg_lerobot.model import ActionEncoder, Crops, check_crop_fits, crop_at_pushes
from ppg_lerobot.plants.dracaena import DRACAENA
from ppg_lerobot.plants.vines import VINES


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
