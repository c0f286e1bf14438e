"""The paper's baselines (Sec. 5.2): push sequences that ignore the scene, and hand-crafted "spaghetti"
models of where a push reveals space, which the PPG planner can use in SRPNet's place.

A baseline is a ``Baseline`` registered by name; what is particular to a plant (its tiling pattern,
random push and hand-crafted model) comes from the plant (``ppg_lerobot.plants.base.Plant``).
"""

from __future__ import annotations

import functools
from collections.abc import Iterator

import draccus
import numpy as np
import torch

from .actions import Push
from .model import Crops, crop_at_pushes
from .planner import PPG, PushChooser
from .plants import PlantSetup
from .registry import registered
from .scorers import CropScorer

SPAGHETTI_CROP = 200  # map px scored around each push start (the masks reach no further)


def tiling_sequence(setup: PlantSetup, rng: np.random.Generator) -> Iterator[Push]:
    """The tiling baseline: the plant's tiling pushes shuffled, then cycled."""
    pushes = setup.plant.tiling_pushes(setup)
    while True:
        for i in rng.permutation(len(pushes)):
            yield pushes[i]


class SpaghettiPredictor:
    """The hand-crafted model as a drop-in for SRPNet's ``predict_revealed``: certainty 1 inside its mask."""

    def __init__(self, setup: PlantSetup, crop_size: int):
        self.setup, self.crop_size = setup, crop_size

    def __call__(self, crops: Crops) -> torch.Tensor:
        plant = self.setup.plant
        masks = np.stack([plant.spaghetti_mask(self.setup, Push.from_array(a)) for a in crops.actions.double().numpy()])
        full = torch.from_numpy(masks).float()[:, None]
        return crop_at_pushes(self.setup.workspace_map, full, crops.actions, self.crop_size)[:, 0]


class Tiling(PushChooser):
    """The tiling baseline: its pushes in a random order, whatever the scene."""

    name = "Tiling"

    def __init__(self, setup: PlantSetup):
        self.setup = setup

    def reset(self, rng: np.random.Generator) -> None:
        self.sequence = tiling_sequence(self.setup, rng)

    def choose(self, maps, revealed) -> Push:
        return next(self.sequence)


class RandomPushes(PushChooser):
    """The plant's random pushes (horizontal on the vines, tangential on the Dracaena)."""

    def __init__(self, setup: PlantSetup):
        self.setup = setup
        self.name = setup.plant.random_baseline_name

    def choose(self, maps, revealed) -> Push:
        return self.setup.plant.random_push(self.setup, self.rng)


class Baseline(draccus.ChoiceRegistry):
    """A way of choosing pushes without SRPNet; ``planner`` holds PPG's search settings for those that
    plan with a hand-crafted model."""

    def chooser(self, setup: PlantSetup, **planner) -> PushChooser:
        raise NotImplementedError


@Baseline.register_subclass("spaghetti")
class SpaghettiBaseline(Baseline):
    """PPG with the plant's hand-crafted model in SRPNet's place."""

    def chooser(self, setup: PlantSetup, **planner) -> PushChooser:
        model = CropScorer(setup, SpaghettiPredictor(setup, SPAGHETTI_CROP), SPAGHETTI_CROP)
        return PPG(setup.plant.spaghetti_baseline_name, setup, model, **planner)


@Baseline.register_subclass("tiling")
class TilingBaseline(Baseline):
    def chooser(self, setup: PlantSetup, **planner) -> PushChooser:
        return Tiling(setup)


@Baseline.register_subclass("random")
class RandomBaseline(Baseline):
    def chooser(self, setup: PlantSetup, **planner) -> PushChooser:
        return RandomPushes(setup)


def baseline_names() -> tuple[str, ...]:
    return tuple(Baseline.get_known_choices())


@functools.cache
def get_baseline(name: str) -> Baseline:
    return registered(Baseline, name, "baseline")


def baseline_chooser(name: str, setup: PlantSetup, **planner) -> PushChooser:
    """A baseline's push chooser by name (``planner``: PPG's search settings)."""
    return get_baseline(name).chooser(setup, **planner)
