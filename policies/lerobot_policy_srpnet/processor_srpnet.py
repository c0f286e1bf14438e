"""SRPNet's processors: LeRobot's defaults (batching, device placement, an identity normalisation), and the
step that puts the workspace maps in the network's units, ``srpnet_map_inputs``: map RGB as float in
[0, 1], map depth and the height-decrease label in metres. The push reaches the policy, and leaves it,
in metres."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch
from lerobot.configs import PipelineFeatureType, PolicyFeature
from lerobot.processor import (
    AddBatchDimensionProcessorStep,
    ObservationProcessorStep,
    PolicyAction,
    PolicyProcessorPipeline,
    ProcessorStepRegistry,
    make_default_pre_post_processors,
)
from lerobot.processor.factory import load_pretrained_policy_processors

from ppg_lerobot.features import HEIGHT_DROP, MAP_DEPTH_KEY, MAP_RGB_KEY
from ppg_lerobot.geometry import NO_DEPTH_BELOW_M

from .configuration_srpnet import DEPTH_UNITS, SRPNetConfig, check_depth_unit

MAP_INPUTS_STEP = "srpnet_map_inputs"
FARTHEST_PLAUSIBLE_DEPTH_M = 20.0  # a tabletop RGB-D camera; millimetres read as metres land far beyond


def depth_in_metres(depth: torch.Tensor, depth_unit: str) -> torch.Tensor:
    """Map depth in ``depth_unit`` as float32 metres, refusing values no camera over a plant gives."""
    depth_m = depth.float() * DEPTH_UNITS[depth_unit]
    if not torch.isfinite(depth_m).all():
        raise ValueError(f"{MAP_DEPTH_KEY} contains non-finite values")
    readings = depth_m > 0
    if readings.any() and not (depth_m >= NO_DEPTH_BELOW_M).any():  # metres read as mm
        raise ValueError(
            f"{MAP_DEPTH_KEY} has readings but none reaches {NO_DEPTH_BELOW_M} m read as {depth_unit!r}: is the "
            "depth in metres (a robot's or the env's observation, not a decoded dataset)? Pass --policy.depth_unit=m"
        )
    if readings.any() and depth_m.max() > FARTHEST_PLAUSIBLE_DEPTH_M:  # mm read as metres
        raise ValueError(
            f"{MAP_DEPTH_KEY} reaches {float(depth_m.max()):.0f} m read as {depth_unit!r}: is the depth in mm (a "
            "decoded dataset)? Set --policy.depth_unit to match --dataset.depth_output_unit (default mm)"
        )
    return depth_m


@ProcessorStepRegistry.register(name=MAP_INPUTS_STEP)
@dataclass
class SRPNetMapInputsStep(ObservationProcessorStep):
    """Map RGB to float in [0, 1] (uint8 frames / 255), map depth and the height-decrease label image from
    ``depth_unit`` (a decoded dataset's mm, or the robots' and the env's m) to metres."""

    depth_unit: str = "mm"

    def __post_init__(self):
        check_depth_unit(self.depth_unit)

    def observation(self, observation: dict) -> dict:
        observation = dict(observation)
        rgb = observation.get(MAP_RGB_KEY)
        if rgb is not None and not rgb.is_floating_point():
            observation[MAP_RGB_KEY] = rgb.float() / 255
        if MAP_DEPTH_KEY in observation:
            observation[MAP_DEPTH_KEY] = depth_in_metres(observation[MAP_DEPTH_KEY], self.depth_unit)
        drop = observation.get(HEIGHT_DROP)
        if drop is not None and drop.ndim == 4:  # a depth image, decoded in the dataset's unit (older: metres)
            observation[HEIGHT_DROP] = drop.float() * DEPTH_UNITS[self.depth_unit]
        return observation

    def get_config(self) -> dict[str, Any]:
        return {"depth_unit": self.depth_unit}

    def transform_features(
        self, features: dict[PipelineFeatureType, dict[str, PolicyFeature]]
    ) -> dict[PipelineFeatureType, dict[str, PolicyFeature]]:
        return features  # the same keys and shapes, in other units


def make_srpnet_pre_post_processors(
    config: SRPNetConfig, dataset_stats: dict[str, dict[str, torch.Tensor]] | None = None
) -> tuple[
    PolicyProcessorPipeline[dict[str, Any], dict[str, Any]], PolicyProcessorPipeline[PolicyAction, PolicyAction]
]:
    preprocessor, postprocessor = make_default_pre_post_processors(
        config, dataset_stats, normalizer_device=config.device
    )
    set_map_inputs_step(preprocessor, config.depth_unit)
    return preprocessor, postprocessor


def make_srpnet_pre_post_processors_from_pretrained(
    config: SRPNetConfig, pretrained_path: str | Path, **kwargs
) -> tuple[
    PolicyProcessorPipeline[dict[str, Any], dict[str, Any]], PolicyProcessorPipeline[PolicyAction, PolicyAction]
]:
    """A checkpoint's saved pipelines, with the map-inputs step in ``config.depth_unit`` (so that
    ``--policy.depth_unit`` decides it), added to pipelines saved before the step existed."""
    names = ("revision", "preprocessor_overrides", "postprocessor_overrides")
    preprocessor, postprocessor = load_pretrained_policy_processors(
        pretrained_path,
        **{name: kwargs.get(name) for name in names},
        preprocessor_config_filename=kwargs["preprocessor_config_filename"],
        postprocessor_config_filename=kwargs["postprocessor_config_filename"],
        trust_remote_code=config.trust_remote_code,
    )
    set_map_inputs_step(preprocessor, config.depth_unit)
    return preprocessor, postprocessor


def set_map_inputs_step(preprocessor: PolicyProcessorPipeline, depth_unit: str) -> None:
    """Put one map-inputs step in ``depth_unit`` right after batching, in place."""
    steps = [s for s in preprocessor.steps if not isinstance(s, SRPNetMapInputsStep)]
    batching = next(i for i, s in enumerate(steps) if isinstance(s, AddBatchDimensionProcessorStep))
    steps.insert(batching + 1, SRPNetMapInputsStep(depth_unit))
    preprocessor.steps = steps
