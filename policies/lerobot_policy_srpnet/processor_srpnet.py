"""SRPNet's processors: LeRobot's defaults, batching and device placement. SRPNet scales its own inputs,
so its normalisation mapping is the identity and the push reaches it, and leaves it, in metres."""

from __future__ import annotations

from typing import Any

import torch
from lerobot.processor import PolicyAction, PolicyProcessorPipeline, make_default_pre_post_processors

from .configuration_srpnet import SRPNetConfig


def make_srpnet_pre_post_processors(
    config: SRPNetConfig, dataset_stats: dict[str, dict[str, torch.Tensor]] | None = None
) -> tuple[
    PolicyProcessorPipeline[dict[str, Any], dict[str, Any]], PolicyProcessorPipeline[PolicyAction, PolicyAction]
]:
    return make_default_pre_post_processors(config, dataset_stats, normalizer_device=config.device)
