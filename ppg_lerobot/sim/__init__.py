"""The simulated plant test-bed (MuJoCo). The plants' scenes live with the plants (ppg_lerobot.plants);
``scene`` holds what a scene builder hands the simulator."""

from .simulator import GroundTruth, PlantSim, PushResult, PushTimeline, SceneObservation, SimConfig

__all__ = ["GroundTruth", "PlantSim", "PushResult", "PushTimeline", "SceneObservation", "SimConfig"]
