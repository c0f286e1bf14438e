"""The paper's baselines (Sec. 5.2): push sequences that ignore the scene, and hand-crafted "spaghetti"
models of where a push reveals space, which the PPG planner can use in SRPNet's place.
"""

from __future__ import annotations

import math
from collections.abc import Iterator

import cv2
import numpy as np
import torch

from .actions import Push
from .model import Crops, crop_maps
from .planner import PPG, CropModel, PushChooser
from .plants import PlantSetup

GRIPPER_HALF_WIDTH = 0.045  # m; the vines model shifts the push by it on its trailing side
PLANT_RADIUS = 0.35  # m; the Dracaena model's plant circle
MIN_TANGENTIAL_LENGTH = 0.10  # m; shorter tangential tiling pushes are dropped
SPAGHETTI_CROP = 200  # map px scored around each push start (the masks reach no further)


def tiling_pushes(setup: PlantSetup) -> list[Push]:
    """Vines: horizontal pushes on a tile grid (every 0.15 m in x from x_min + 0.03, plus one at
    x_max - 0.03, in 4 evenly spaced rows), all to the right except the last column, which pushes left.
    Dracaena: tangential pushes both ways on rings of 0.15 to 0.30 m around the stem, at the lowest z."""
    space = setup.action_space
    r = space.region
    if setup.name == "vines":
        xs = [*np.arange(r.x_min + 0.03, r.x_max - 0.03, 0.15), r.x_max - 0.03]
        ys = np.linspace(r.y_min, r.y_max, 6)[1:-1]
        pushes = []
        for i, x in enumerate(xs):
            theta = math.pi if i == len(xs) - 1 else 0.0
            pushes += [Push(x, y, space.z_levels[0], theta, space.length_limit(x, y, theta)) for y in ys]
        return pushes
    pushes = []
    for radius in (0.15, 0.20, 0.25, 0.30):
        n = max(4, round(2 * math.pi * radius / 0.1))  # starts about 10 cm apart on every ring
        for phi in np.arange(n) * 2 * math.pi / n:
            x, y = radius * math.cos(phi), radius * math.sin(phi)
            if not r.contains(x, y) or (space.excluded is not None and space.excluded.contains(x, y)):
                continue
            for theta in (phi + math.pi / 2, phi - math.pi / 2):
                push = space.clip(Push(x, y, min(space.z_levels), theta, space.max_length))
                if push.length >= MIN_TANGENTIAL_LENGTH:
                    pushes.append(push)
    return pushes


def tiling_sequence(setup: PlantSetup, rng: np.random.Generator) -> Iterator[Push]:
    """The tiling baseline: its pushes shuffled, then cycled."""
    pushes = tiling_pushes(setup)
    while True:
        for i in rng.permutation(len(pushes)):
            yield pushes[i]


def random_push(setup: PlantSetup, rng: np.random.Generator) -> Push:
    """Random horizontal (vines) or random tangential (Dracaena) push from a random grid start."""
    space = setup.action_space
    x, y = space.grid_starts()[rng.integers(len(space.grid_starts()))]
    if setup.name == "vines":
        theta = float(rng.choice([0.0, math.pi]))
    else:
        theta = math.atan2(y, x) + float(rng.choice([math.pi / 2, -math.pi / 2]))
    z = float(rng.choice(space.z_levels))
    return space.clip(Push(float(x), float(y), z, theta, space.max_length))


def spaghetti_mask(setup: PlantSetup, push: Push) -> np.ndarray:
    """The hand-crafted model's revealed space for one push, on the workspace map.

    Vines ("hanging spaghetti"): vines hang from the top, so a push drags everything above its path:
    the triangle (x_start, top of the region), (x_end, y_end), (x_start, y_end), and everything below y_end
    between x_start and x_end, with the start moved back by half the gripper width.
    Dracaena (radial): the sector of a 0.35 m plant circle between the push's start and end polar
    angles, if they span at most 90 degrees."""
    wmap = setup.workspace_map
    mask = np.zeros(wmap.shape, dtype=np.uint8)
    (x0, y0), (x1, y1) = push.start, push.end
    if setup.name == "vines":
        direction = 1.0 if x1 >= x0 else -1.0
        x0 = x0 - direction * GRIPPER_HALF_WIDTH
        top = setup.region_of_interest.y_max
        bottom = setup.region_of_interest.y_min
        polygons = [[(x0, top), (x1, y1), (x0, y1)], [(x0, y1), (x1, y1), (x1, bottom), (x0, bottom)]]
    else:
        a0, a1 = math.atan2(y0, x0), math.atan2(y1, x1)
        span = math.remainder(a1 - a0, 2 * math.pi)
        if not 1e-6 < abs(span) <= math.pi / 2:  # a radial push sweeps no sector
            return mask.astype(bool)
        arc = a0 + np.linspace(0.0, span, 32)
        polygons = [[(0.0, 0.0), *zip(PLANT_RADIUS * np.cos(arc), PLANT_RADIUS * np.sin(arc), strict=True)]]
    for polygon in polygons:
        xy = np.asarray(polygon, dtype=np.float64)
        row, col = wmap.pixel_of(xy[:, 0], xy[:, 1])
        cv2.fillPoly(mask, [np.round(np.stack([col, row], 1)).astype(np.int32)], 1)
    return mask.astype(bool)


class SpaghettiModel:
    """The hand-crafted model as a drop-in for SRPNet's ``predict_revealed``: certainty 1 inside its mask."""

    def __init__(self, setup: PlantSetup, crop_size: int):
        self.setup, self.crop_size = setup, crop_size

    def __call__(self, crops: Crops) -> torch.Tensor:
        masks = np.stack([spaghetti_mask(self.setup, Push.from_array(a)) for a in crops.actions.double().numpy()])
        full = torch.from_numpy(masks).float()[:, None]
        return crop_maps(self.setup.workspace_map, full, crops.actions, self.crop_size)[:, 0]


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
    """Random horizontal (vines) or tangential (Dracaena) pushes."""

    def __init__(self, setup: PlantSetup):
        self.setup = setup
        self.name = "Random horizontal" if setup.name == "vines" else "Random tangential"

    def choose(self, maps, revealed) -> Push:
        return random_push(self.setup, self.rng)


BASELINES = ("spaghetti", "tiling", "random")


def baseline_chooser(name: str, setup: PlantSetup, **planner) -> PushChooser:
    """A baseline by name: ``spaghetti`` (PPG with the hand-crafted model; ``planner``: PPG's search
    settings), ``tiling`` or ``random``."""
    if name == "tiling":
        return Tiling(setup)
    if name == "random":
        return RandomPushes(setup)
    if name == "spaghetti":
        return spaghetti_ppg(setup, **planner)
    raise ValueError(f"Unknown baseline {name!r}; choose one of {BASELINES}")


def spaghetti_ppg(setup: PlantSetup, **planner) -> PPG:
    """PPG with the hand-crafted model in SRPNet's place (``planner``: PPG's search settings)."""
    label = "PPG w/ hanging spaghetti" if setup.name == "vines" else "PPG w/ radial spaghetti"
    model = CropModel(setup, SpaghettiModel(setup, SPAGHETTI_CROP), SPAGHETTI_CROP)
    return PPG(label, setup, model, **planner)
