"""The simulated plant test-bed (MuJoCo). The plants' scenes live with the plants (ppg_lerobot.plants);
``scene`` holds what a scene builder hands the simulator, ``config`` the scene's config. The simulator
itself (and MuJoCo) loads when first used."""

from __future__ import annotations

from typing import TYPE_CHECKING

from ..lazy import lazy_exports
from .config import PushTimeline, SimConfig

if TYPE_CHECKING:
    from .records import GroundTruth, PushResult, SceneObservation
    from .simulator import PlantSim

__all__ = ["GroundTruth", "PlantSim", "PushResult", "PushTimeline", "SceneObservation", "SimConfig"]

__getattr__ = lazy_exports(
    __name__, {"PlantSim": ".simulator", **dict.fromkeys(("GroundTruth", "PushResult", "SceneObservation"), ".records")}
)
