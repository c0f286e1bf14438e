"""The simulated plant test-bed (MuJoCo). The plants' scenes live with the plants (ppg_lerobot.plants);
``scene`` holds what a scene builder hands the simulator, ``config`` the scene's config. The simulator
itself (and MuJoCo) loads when first used."""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING

from .config import PushTimeline, SimConfig

if TYPE_CHECKING:
    from .simulator import GroundTruth, PlantSim, PushResult, SceneObservation

_SIMULATOR = ("GroundTruth", "PlantSim", "PushResult", "SceneObservation")
__all__ = ["GroundTruth", "PlantSim", "PushResult", "PushTimeline", "SceneObservation", "SimConfig"]


def __getattr__(name: str):
    if name in _SIMULATOR:
        return getattr(importlib.import_module(".simulator", __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
