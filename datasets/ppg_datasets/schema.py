"""What a recorded ppg interaction log must contain, checked before anything is read or written."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ppg_lerobot.actions import ACTION_NAMES, Push
from ppg_lerobot.features import (
    MAP_DEPTH_KEY,
    MAP_RGB_KEY,
    PUSH_LOAD_KEYS,
    SCENE_PLANT,
    SCENE_VARIANT,
    STATE,
    STATE_KEYS,
)
from ppg_lerobot.plants import Plant, PlantSetup, plant_with_code


class SchemaError(ValueError):
    """A dataset that is not a ppg interaction log, with what is wrong about it."""


@dataclass(frozen=True)
class InteractionLog:
    """Where the ppg fields live in a LeRobot dataset's features."""

    features: dict
    state_index: dict[str, int]

    def value(self, state, key: str) -> float:
        return float(state[self.state_index[key]])

    @property
    def has_push_load(self) -> bool:
        """Whether the robot recorded each push's load (its ``record_push_load``)."""
        return all(k in self.state_index for k in PUSH_LOAD_KEYS)

    def last_push_load(self, state) -> np.ndarray:
        """What the push before ``state`` did to the plant: peak force (N), work (mJ), peak bend (deg)."""
        return np.array([self.value(state, k) for k in PUSH_LOAD_KEYS], dtype=np.float32)

    def push(self, action) -> Push:
        return Push.from_array(np.asarray(action, dtype=np.float64))


def check_interaction_log(features: dict, what: str = "dataset") -> InteractionLog:
    """Raise SchemaError naming every problem that keeps ``features`` from being a ppg interaction log."""
    problems = []
    action = features.get("action")
    if action is None or list(action.get("names") or []) != list(ACTION_NAMES):
        found = None if action is None else action.get("names")
        problems.append(f"its action must be the push {list(ACTION_NAMES)}, found {found}")
    state = features.get(STATE)
    names = list((state or {}).get("names") or [])
    missing_state = [k for k in STATE_KEYS if k not in names]
    if missing_state:
        problems.append(f"{STATE} lacks {missing_state} (recorded by another robot?)")
    if MAP_RGB_KEY not in features:
        problems.append(f"it has no workspace map colour stream {MAP_RGB_KEY!r}")
    depth = features.get(MAP_DEPTH_KEY)
    if depth is None:
        problems.append(f"it has no depth stream {MAP_DEPTH_KEY!r}")
    elif not (depth.get("info") or {}).get("is_depth_map", False):
        problems.append(f"{MAP_DEPTH_KEY!r} is not flagged as a depth map (is_depth_map)")
    if problems:
        raise SchemaError(f"The {what} is not a ppg interaction log: " + "; ".join(problems))
    return InteractionLog(features, {k: names.index(k) for k in (*STATE_KEYS, *PUSH_LOAD_KEYS) if k in names})


def plant_of(log: InteractionLog, first_state) -> PlantSetup:
    """The plant a log was recorded on (its fixed code in ``scene_plant.pos``), checked against its map
    shape."""
    try:
        plant = plant_with_code(int(round(log.value(first_state, SCENE_PLANT))))
    except ValueError as err:
        raise SchemaError(f"{SCENE_PLANT}: {err}") from None
    shape = tuple(log.features[MAP_RGB_KEY]["shape"][:2])
    if shape != plant.setup.workspace_map.shape:
        raise SchemaError(f"Map is {shape} but the {plant.name} workspace map is {plant.setup.workspace_map.shape}")
    return plant.setup


def scenes_of(log: InteractionLog, states) -> set[tuple[Plant, str]]:
    """The plants and variant names that recorded ``states`` hold (each distinct code pair resolved once)."""
    codes = {(int(round(log.value(s, SCENE_PLANT))), int(round(log.value(s, SCENE_VARIANT)))) for s in states}
    return {(plant_with_code(p), plant_with_code(p).variant_with_code(v)) for p, v in codes}
