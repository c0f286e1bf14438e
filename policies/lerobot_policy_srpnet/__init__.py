"""SRPNet as a LeRobot policy (``--policy.type=srpnet``)."""

from .configuration_srpnet import SRPNetConfig
from .modeling_srpnet import SRPNetPolicy
from .processor_srpnet import make_srpnet_pre_post_processors

__all__ = ["SRPNetConfig", "SRPNetPolicy", "make_srpnet_pre_post_processors"]
