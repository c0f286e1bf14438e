"""From preprocessed LeRobot batches (``processor_srpnet``: float RGB, depth in metres) to SRPNet's inputs:
the crops around each push (with their labels, when the batch has them), heights from map depth, and one
observation's maps for planning. Shared by the policy and by the commands that decode a labelled split
once (``labelled_crops``)."""

from __future__ import annotations

import numpy as np
import torch

from ppg_lerobot.features import HEIGHT_DROP, MAP_DEPTH_KEY, MAP_RGB_KEY, REVEALED
from ppg_lerobot.geometry import NO_DEPTH_BELOW_M, MapImages
from ppg_lerobot.label_storage import batch_labels, has_labels
from ppg_lerobot.model import Crops, crop_at_pushes, median_blur

from .configuration_srpnet import SRPNetConfig
from .processor_srpnet import MAP_INPUTS_STEP


def observation_maps(batch: dict[str, torch.Tensor], config: SRPNetConfig) -> MapImages:
    """One observation's workspace maps, as the planner and the label rule take them."""
    for key in (MAP_RGB_KEY, MAP_DEPTH_KEY):
        if key not in batch:
            raise KeyError(f"SRPNet plans from the workspace maps; the observation has no {key!r}")
    rgb, depth = batch[MAP_RGB_KEY], batch[MAP_DEPTH_KEY]
    if rgb.ndim == 3:
        rgb, depth = rgb[None], depth[None]
    if len(rgb) != 1:
        raise ValueError(
            f"SRPNet plans one trial at a time; got a batch of {len(rgb)} observations "
            "(run lerobot-eval with --eval.batch_size=1)"
        )
    height, valid = map_height(depth.reshape(1, 1, *depth.shape[-2:]), config.setup.workspace_map.depth_plane)
    rgb = float_rgb(rgb)
    return MapImages(
        rgb=(rgb[0].permute(1, 2, 0).cpu().numpy() * 255).round().astype(np.uint8),
        height=height[0, 0].cpu().numpy(),
        valid=valid[0].cpu().numpy(),
    )


def check_labelled(features: dict, config: SRPNetConfig) -> None:
    """Raise a ValueError naming the missing label streams of a dataset SRPNet is to train on."""
    needed = [REVEALED] + ([HEIGHT_DROP] if config.predicts_height_drop else [])
    missing = [k for k in needed if k not in features]
    if missing:
        raise ValueError(
            f"The dataset lacks the label streams {missing}; SRPNet trains on datasets labelled by ppg-label "
            "(a height-decrease head needs a rule that regresses it, such as the Dracaena's)"
        )


def float_rgb(rgb: torch.Tensor) -> torch.Tensor:
    if not rgb.is_floating_point():
        raise TypeError(f"{MAP_RGB_KEY} arrived as {rgb.dtype}: {PREPROCESSED}")
    return rgb.float()


def map_height(depth_m: torch.Tensor, depth_plane: float) -> tuple[torch.Tensor, torch.Tensor]:
    """Map depth (B, 1, H, W) in metres -> height above the surface (m) and where it is valid."""
    if depth_m.max() > 2 * depth_plane:
        raise ValueError(
            f"{MAP_DEPTH_KEY} reaches {float(depth_m.max()):.1f} m from a plane {depth_plane} m above the surface: "
            f"{PREPROCESSED}"
        )
    valid = depth_m >= NO_DEPTH_BELOW_M
    return torch.where(valid, depth_plane - depth_m, 0.0), valid[:, 0]


PREPROCESSED = (
    f"SRPNet takes batches through its preprocessor (the {MAP_INPUTS_STEP!r} step: RGB in [0, 1], depth in "
    "metres); build it with lerobot.policies.make_pre_post_processors"
)


def crops_from_batch(batch: dict[str, torch.Tensor], config: SRPNetConfig) -> Crops:
    """Crop each stream at the pushes first, then convert it: a batch of full maps is large, its crops
    are a quarter of it."""
    for key in (MAP_RGB_KEY, MAP_DEPTH_KEY, "action"):
        if key not in batch:
            raise KeyError(f"SRPNet needs {key!r} in its batch (a ppg workspace map and the push)")
    wmap, size = config.setup.workspace_map, config.crop_size
    actions = batch["action"].float()

    def crop(maps: torch.Tensor) -> torch.Tensor:
        return crop_at_pushes(wmap, maps, actions, size)

    blur = config.model_inputs.height_scaling.median_blur
    depth = batch[MAP_DEPTH_KEY]
    if blur:  # the median sees the whole map, as at planning time
        height, depth_valid = map_height(depth, wmap.depth_plane)
        height, depth_valid = crop(median_blur(height, blur)), crop(depth_valid[:, None])[:, 0]
    else:
        height, depth_valid = map_height(crop(depth), wmap.depth_plane)
    rgb = float_rgb(crop(batch[MAP_RGB_KEY]))
    crops = Crops(rgb=rgb, height=height, depth_valid=depth_valid, actions=actions)
    if not has_labels(batch):
        return crops
    labels = batch_labels(batch)  # the height decrease in metres, as preprocessed

    def crop_plane(plane: torch.Tensor | None) -> torch.Tensor | None:
        return None if plane is None else crop(plane[:, None])[:, 0]

    return crops.labelled(crop_plane(labels.revealed), crop_plane(labels.valid), crop_plane(labels.height_drop))
