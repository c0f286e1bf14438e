"""SRPNet as a LeRobot policy (``--policy.type=srpnet``), and the project's own checkpoints.

LeRobot imports this package in every CLI; it registers the config only. The policy and its processors
load when LeRobot (or you) first asks for them."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

from ppg_lerobot.lazy import lazy_exports

from .configuration_srpnet import SRPNetConfig

if TYPE_CHECKING:
    from .modeling_srpnet import SRPNetPolicy
    from .processor_srpnet import make_srpnet_pre_post_processors

PRETRAINED_DIR = Path(__file__).parent / "pretrained"  # see pretrained/README.md

__all__ = ["PRETRAINED_DIR", "SRPNetConfig", "SRPNetPolicy", "make_srpnet_pre_post_processors"]

__getattr__ = lazy_exports(
    __name__, {"SRPNetPolicy": ".modeling_srpnet", "make_srpnet_pre_post_processors": ".processor_srpnet"}
)
