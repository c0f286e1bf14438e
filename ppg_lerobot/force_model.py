"""How hard a push will press on the plant, predicted from where it goes: the force a gentle planner keeps
under its budget (``planner.ForceBudget``).

The simulator measures each push's peak tool-plant contact force (``sim.plant_load``). On the Dracaena it
depends mostly on how near the path comes to the stem and how low the tool is: a path through the leaf
bases at the lowest level presses hundreds of newtons (their hinges carry the whole leaf), one 10 cm away
a few. ``ForceModel`` holds, per insertion level and band of closest approach to the plant's anchor (the
centre of the rectangle no push may start in, the Dracaena's stem), a quantile of the forces that seeded
random pushes measured there on training seeds (``scripts/fit_force_model.py``). A plant without an
anchor (the vines) has one band per level.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from .plants import PlantSetup


def default_force_model_path(plant: str) -> Path:
    """Where a plant's fitted model lives: beside its module (``plants/<plant>/force_model.json``)."""
    return Path(__file__).resolve().parent / "plants" / plant / "force_model.json"


def plant_anchor(setup: PlantSetup) -> tuple[float, float] | None:
    """The point a push should keep away from: the centre of the plant's excluded rectangle, if any."""
    rect = setup.action_space.excluded
    return None if rect is None else ((rect.x_min + rect.x_max) / 2.0, (rect.y_min + rect.y_max) / 2.0)


def closest_approach(pushes: np.ndarray, anchor: tuple[float, float] | None) -> np.ndarray:
    """(N,) the closest distance (m) of each push's path (N, 5: x, y, z, theta, d) to ``anchor``; 0
    without one."""
    pushes = np.atleast_2d(np.asarray(pushes, dtype=np.float64))
    if anchor is None:
        return np.zeros(len(pushes))
    start = pushes[:, :2] - np.asarray(anchor)
    direction = np.stack([np.cos(pushes[:, 3]), np.sin(pushes[:, 3])], axis=1)
    along = np.clip(-np.sum(start * direction, axis=1), 0.0, pushes[:, 4])
    return np.linalg.norm(start + along[:, None] * direction, axis=1)


def cells_of(
    pushes: np.ndarray,
    z_levels: tuple[float, ...],
    radius_edges_m: tuple[float, ...],
    anchor: tuple[float, float] | None,
) -> tuple[np.ndarray, np.ndarray]:
    """(level, band) of each push (N, 5): its nearest insertion level and its band of closest approach."""
    pushes = np.atleast_2d(np.asarray(pushes, dtype=np.float64))
    level = np.abs(pushes[:, 2:3] - np.asarray(z_levels)[None]).argmin(axis=1)
    band = np.searchsorted(radius_edges_m, closest_approach(pushes, anchor), side="right") - 1
    return level, band


@dataclass(frozen=True)
class ForceModel:
    plant: str
    anchor: tuple[float, float] | None
    z_levels: tuple[float, ...]
    radius_edges_m: tuple[float, ...]  # the bands' inner edges, from 0; the last band is open
    quantile: float
    force_n: tuple[tuple[float, ...], ...]  # [level][band]: the quantile of the measured peak forces
    pushes: int  # how many measured pushes it was fitted on

    def predict(self, pushes: np.ndarray) -> np.ndarray:
        """(N,) predicted peak contact force (N) of pushes (N, 5)."""
        level, band = cells_of(pushes, self.z_levels, self.radius_edges_m, self.anchor)
        return np.asarray(self.force_n)[level, band]

    def save(self, path: str | Path) -> None:
        Path(path).write_text(json.dumps(asdict(self), indent=1) + "\n")

    @classmethod
    def load(cls, path: str | Path) -> ForceModel:
        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"Force model {path} does not exist; make one with scripts/fit_force_model.py")
        data = json.loads(path.read_text())
        anchor = data["anchor"]
        return cls(
            data["plant"],
            None if anchor is None else tuple(anchor),
            tuple(data["z_levels"]),
            tuple(data["radius_edges_m"]),
            float(data["quantile"]),
            tuple(tuple(row) for row in data["force_n"]),
            int(data["pushes"]),
        )


def fit_force_model(
    setup: PlantSetup,
    pushes: np.ndarray,
    forces: np.ndarray,
    radius_edges_m: tuple[float, ...] = (0.0, 0.02, 0.04, 0.06, 0.08, 0.1, 0.15),
    quantile: float = 0.75,
) -> ForceModel:
    """The ``quantile`` of measured peak forces per level and band of closest approach; an empty cell takes
    the nearest filled band of its level (inwards first: nearer the anchor counts as harder)."""
    pushes, forces = np.atleast_2d(np.asarray(pushes, dtype=np.float64)), np.asarray(forces, dtype=np.float64)
    anchor = plant_anchor(setup)
    edges = radius_edges_m if anchor is not None else (0.0,)
    levels = tuple(float(z) for z in setup.action_space.z_levels)
    level, band = cells_of(pushes, levels, edges, anchor)
    table = []
    for i in range(len(levels)):
        row = [
            float(np.quantile(forces[(level == i) & (band == j)], quantile))
            if np.any((level == i) & (band == j))
            else None
            for j in range(len(edges))
        ]
        filled = [j for j, v in enumerate(row) if v is not None]
        if not filled:
            raise ValueError(f"No measured push at insertion level {levels[i]} m: measure more pushes")
        table.append(
            tuple(
                row[j] if row[j] is not None else row[min(filled, key=lambda k: (abs(k - j), k > j))]
                for j in range(len(edges))
            )
        )
    return ForceModel(setup.name, anchor, levels, tuple(edges), quantile, tuple(table), len(forces))
