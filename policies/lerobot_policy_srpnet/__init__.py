"""SRPNet as a LeRobot policy (``--policy.type=srpnet``), and the project's own checkpoints.

LeRobot imports this package in every CLI; it registers the config only. The policy and its processors
load when LeRobot (or you) first asks for them."""

from __future__ import annotations

import importlib
from pathlib import Path
from typing import TYPE_CHECKING

from .configuration_srpnet import SRPNetConfig

if TYPE_CHECKING:
    from .modeling_srpnet import SRPNetPolicy
    from .processor_srpnet import make_srpnet_pre_post_processors

PRETRAINED_DIR = Path(__file__).parent / "pretrained"  # see pretrained/README.md
_LAZY = {"SRPNetPolicy": ".modeling_srpnet", "make_srpnet_pre_post_processors": ".processor_srpnet"}

__all__ = ["PRETRAINED_DIR", "SRPNetConfig", "SRPNetPolicy", "make_srpnet_pre_post_processors"]


def __getattr__(name: str):
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name], __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
