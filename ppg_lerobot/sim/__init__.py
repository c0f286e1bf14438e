"""The simulated plant test-bed (MuJoCo): vines on a board and a Dracaena seen from above."""

from .dracaena import DRACAENA_VARIANTS
from .simulator import GroundTruth, PlantSim, PushResult, PushTimeline, SceneObservation, SimConfig
from .vines import VINES_VARIANTS

VARIANTS = {"vines": tuple(VINES_VARIANTS), "dracaena": tuple(DRACAENA_VARIANTS)}

__all__ = [
    "VARIANTS",
    "GroundTruth",
    "PlantSim",
    "PushResult",
    "PushTimeline",
    "SceneObservation",
    "SimConfig",
]
