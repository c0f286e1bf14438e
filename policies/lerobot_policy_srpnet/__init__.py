"""SRPNet as a LeRobot policy (``--policy.type=srpnet``), and the project's own checkpoints."""

from pathlib import Path

from .configuration_srpnet import SRPNetConfig
from .modeling_srpnet import SRPNetPolicy
from .processor_srpnet import make_srpnet_pre_post_processors

PRETRAINED_DIR = Path(__file__).parent / "pretrained"  # see pretrained/README.md

__all__ = ["PRETRAINED_DIR", "SRPNetConfig", "SRPNetPolicy", "make_srpnet_pre_post_processors"]
