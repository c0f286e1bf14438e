"""The push action space: push parameters, grids, feasibility, clipping and the 4-waypoint primitive.

All quantities are in the workspace frame (metres, radians). For vines the workspace frame lies on the
board (x right, y up, z out of the board towards the camera); for the Dracaena it lies on the ground
(z up). In both, the tool points along -z, and "clear of the plant" means a large z.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

ACTION_NAMES = ("push_x.pos", "push_y.pos", "push_z.pos", "push_theta.pos", "push_length.pos")

# A push length below zero is not a motion: it ends the current trial. The robot parks the tool and a
# simulated plant is replaced before the next observation. It lets a recording's last frame carry the
# after-image of the last push without moving anything.
END_OF_TRIAL_LENGTH = -1.0

TWO_PI = 2.0 * math.pi


@dataclass(frozen=True)
class Push:
    """One planar push: start (x, y) at insertion height z, direction theta, length."""

    x: float
    y: float
    z: float
    theta: float
    length: float

    @property
    def is_end_of_trial(self) -> bool:
        return self.length < 0

    @property
    def start(self) -> np.ndarray:
        return np.array([self.x, self.y])

    @property
    def end(self) -> np.ndarray:
        return self.start + max(self.length, 0.0) * np.array([math.cos(self.theta), math.sin(self.theta)])

    def to_array(self) -> np.ndarray:
        return np.array([self.x, self.y, self.z, self.theta, self.length], dtype=np.float64)

    def to_action(self) -> dict[str, float]:
        return dict(zip(ACTION_NAMES, (float(v) for v in self.to_array()), strict=True))

    @classmethod
    def from_array(cls, values) -> Push:
        values = np.asarray(values, dtype=np.float64).reshape(-1)
        if values.shape != (len(ACTION_NAMES),):
            raise ValueError(f"A push has {len(ACTION_NAMES)} values {ACTION_NAMES}, got shape {values.shape}")
        bad = [name for name, v in zip(ACTION_NAMES, values, strict=True) if not math.isfinite(v)]
        if bad:
            raise ValueError(f"Push values must be finite numbers; not finite: {', '.join(bad)}")
        return cls(*(float(v) for v in values))

    @classmethod
    def from_action(cls, action: Mapping[str, object]) -> Push:
        """Parse a LeRobot action dict, naming any missing or non-numeric key."""
        missing = [name for name in ACTION_NAMES if name not in action]
        if missing:
            raise ValueError(f"Push action is missing keys {missing}; expected {list(ACTION_NAMES)}")
        values = []
        for name in ACTION_NAMES:
            try:
                values.append(float(action[name]))  # accepts python, numpy and 0-d torch scalars
            except (TypeError, ValueError) as err:
                raise ValueError(f"Push action key {name!r} is not a number: {action[name]!r}") from err
        return cls.from_array(values)

    @classmethod
    def end_of_trial(cls) -> Push:
        return cls(0.0, 0.0, 0.0, 0.0, END_OF_TRIAL_LENGTH)


@dataclass(frozen=True)
class Rect:
    """An axis-aligned rectangle in the workspace plane."""

    x_min: float
    x_max: float
    y_min: float
    y_max: float

    def __post_init__(self):
        if not (self.x_min < self.x_max and self.y_min < self.y_max):
            raise ValueError(f"Empty rectangle {self}")

    def contains(self, x, y, tol: float = 0.0):
        return (x >= self.x_min - tol) & (x <= self.x_max + tol) & (y >= self.y_min - tol) & (y <= self.y_max + tol)

    def clip(self, x: float, y: float) -> tuple[float, float]:
        return min(max(x, self.x_min), self.x_max), min(max(y, self.y_min), self.y_max)

    def nearest_outside(self, x: float, y: float) -> tuple[float, float]:
        """The nearest point on this rectangle's boundary, for a point inside it."""
        moves = [
            (x - self.x_min, (self.x_min, y)),
            (self.x_max - x, (self.x_max, y)),
            (y - self.y_min, (x, self.y_min)),
            (self.y_max - y, (x, self.y_max)),
        ]
        return min(moves, key=lambda m: m[0])[1]

    def distance_along(self, x: float, y: float, theta: float) -> float:
        """Distance from an inside point to the boundary along direction theta."""
        c, s = math.cos(theta), math.sin(theta)
        limits = []
        for d, lo, hi, p in ((c, self.x_min, self.x_max, x), (s, self.y_min, self.y_max, y)):
            if d > 1e-12:
                limits.append((hi - p) / d)
            elif d < -1e-12:
                limits.append((lo - p) / d)
        return max(0.0, min(limits)) if limits else math.inf


def wrap_angle(theta: float) -> float:
    """Wrap to [0, 2*pi)."""
    wrapped = math.fmod(theta, TWO_PI)
    wrapped = wrapped + TWO_PI if wrapped < 0 else wrapped
    return 0.0 if wrapped >= TWO_PI else wrapped


def angular_distance(a: float, b: float) -> float:
    d = abs(wrap_angle(a) - wrap_angle(b))
    return min(d, TWO_PI - d)


@functools.cache
def _grid(space: ActionSpace) -> np.ndarray:
    rows = [
        (x, y, z, theta, space.length_limit(x, y, theta))
        for x, y in space.grid_starts()
        for theta in space.angles
        for z in space.z_levels
    ]
    grid = np.asarray(rows, dtype=np.float64)
    grid.setflags(write=False)
    return grid


@dataclass(frozen=True)
class ActionSpace:
    """The pushes a plant set-up allows (paper Sec. S1.1, S2.1).

    ``region`` bounds the whole push path: starts lie on the centres of ``cell``-sized grid cells inside
    it, and a push's length is at most ``max_length`` and never leaves it. ``excluded`` is a rectangle
    in which no push may start (the Dracaena stem). ``theta_range`` restricts continuous angles (vines
    never push downwards); ``None`` allows the full circle.
    """

    region: Rect
    angles: tuple[float, ...]
    z_levels: tuple[float, ...]
    cell: float = 0.02
    max_length: float = 0.15
    theta_range: tuple[float, float] | None = None
    excluded: Rect | None = None

    def __post_init__(self):
        if not self.angles or not self.z_levels:
            raise ValueError("An action space needs at least one angle and one insertion height")
        if tuple(sorted(self.z_levels)) != tuple(self.z_levels):
            raise ValueError(f"z_levels must be increasing, got {self.z_levels}")

    # ---- the discrete grid -------------------------------------------------------------------------
    @property
    def grid_x(self) -> np.ndarray:
        return _cell_centres(self.region.x_min, self.region.x_max, self.cell)

    @property
    def grid_y(self) -> np.ndarray:
        return _cell_centres(self.region.y_min, self.region.y_max, self.cell)

    def grid_starts(self) -> np.ndarray:
        """(N, 2) allowed start positions: cell centres outside the excluded rectangle."""
        xx, yy = np.meshgrid(self.grid_x, self.grid_y, indexing="xy")
        starts = np.stack([xx.ravel(), yy.ravel()], axis=1)
        if self.excluded is not None:
            starts = starts[~self.excluded.contains(starts[:, 0], starts[:, 1], -1e-9)]  # its edge is allowed
        return starts

    def grid(self) -> np.ndarray:
        """(N, 5) every discrete push (x, y, z, theta, length) with length = the feasible maximum; built
        once per space (planning asks for it every step), read-only."""
        return _grid(self)

    def angle_index(self, theta: float) -> int:
        return int(np.argmin([angular_distance(theta, a) for a in self.angles]))

    def z_index(self, z: float) -> int:
        return int(np.argmin(np.abs(np.asarray(self.z_levels) - z)))

    # ---- feasibility -------------------------------------------------------------------------------
    def length_limit(self, x: float, y: float, theta: float) -> float:
        return min(self.max_length, self.region.distance_along(x, y, theta))

    def theta_allowed(self, theta: float, tol: float = 1e-9) -> bool:
        if self.theta_range is None:
            return True
        lo, hi = self.theta_range
        t = wrap_angle(theta)
        return lo - tol <= t <= hi + tol or (hi >= TWO_PI - tol and t <= tol)

    def violations(self, push: Push, tol: float = 1e-6) -> list[str]:
        """What makes a push infeasible, in words; empty if it is feasible."""
        problems = []
        if not self.region.contains(push.x, push.y, tol):
            problems.append(f"start ({push.x:.3f}, {push.y:.3f}) m is outside the reachable region {self.region}")
        elif self.excluded is not None and self.excluded.contains(push.x, push.y, -tol):
            problems.append(f"start ({push.x:.3f}, {push.y:.3f}) m is inside the excluded region {self.excluded}")
        if not self.z_levels[0] - tol <= push.z <= self.z_levels[-1] + tol:
            problems.append(f"insertion z {push.z:.3f} m is outside [{self.z_levels[0]}, {self.z_levels[-1]}]")
        if not self.theta_allowed(push.theta, tol):
            problems.append(f"angle {push.theta:.3f} rad is outside {self.theta_range}")
        if push.length < 0:
            problems.append(f"length {push.length:.3f} m is negative")
        elif self.region.contains(push.x, push.y, tol):
            limit = self.length_limit(*self.region.clip(push.x, push.y), push.theta)
            if push.length > limit + tol:
                problems.append(f"length {push.length:.3f} m exceeds the feasible {limit:.3f} m")
        return problems

    def is_feasible(self, push: Push, tol: float = 1e-6) -> bool:
        return not self.violations(push, tol)

    def clip(self, push: Push) -> Push:
        """The nearest feasible push: start into the region and out of the excluded rectangle, z into
        the insertion range, theta into the allowed angles, length into [0, feasible limit]."""
        x, y = self.region.clip(push.x, push.y)
        if self.excluded is not None and self.excluded.contains(x, y, -1e-9):
            x, y = self.region.clip(*self.excluded.nearest_outside(x, y))
        z = min(max(push.z, self.z_levels[0]), self.z_levels[-1])
        theta = wrap_angle(push.theta)
        if not self.theta_allowed(theta):
            lo, hi = self.theta_range
            theta = lo if angular_distance(theta, lo) <= angular_distance(theta, hi) else hi
        length = min(max(push.length, 0.0), self.length_limit(x, y, theta))
        return Push(x, y, z, theta, length)


def sample_grid_pushes(
    space: ActionSpace, rng: np.random.Generator, n: int, angles: tuple[float, ...] | None = None
) -> list[Push]:
    """Uniform samples of the discrete action grid (the paper's self-supervised data collection),
    optionally restricted to some of the plant's angles (e.g. horizontal pushes only)."""
    grid = space.grid()
    if angles is not None:
        unknown = [a for a in angles if min(angular_distance(a, b) for b in space.angles) > 1e-6]
        if unknown:
            raise ValueError(f"Angles {unknown} are not among the plant's push angles {space.angles}")
        keep = np.array([min(angular_distance(t, a) for a in angles) < 1e-6 for t in grid[:, 3]])
        grid = grid[keep]
    return [Push.from_array(grid[i]) for i in rng.integers(len(grid), size=n)]


def _cell_centres(lo: float, hi: float, cell: float) -> np.ndarray:
    n = int(round((hi - lo) / cell))
    if n < 1 or abs(n * cell - (hi - lo)) > 1e-9:
        raise ValueError(f"Region [{lo}, {hi}] is not a whole number of {cell} m cells")
    return lo + cell * (np.arange(n) + 0.5)


def push_waypoints(push: Push, clearance_z: float) -> np.ndarray:
    """The paper's 4-waypoint primitive (Fig. S1 c.2-c.5): above the start, inserted at the start,
    pushed to the end, retracted above the end. Returns (4, 3) tool-tip positions."""
    (xs, ys), (xe, ye) = push.start, push.end
    return np.array(
        [
            [xs, ys, clearance_z],
            [xs, ys, push.z],
            [xe, ye, push.z],
            [xe, ye, clearance_z],
        ]
    )
