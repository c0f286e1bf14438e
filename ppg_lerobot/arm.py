"""A push on a real arm, without the driver: the workspace calibration, the safety envelope and the
tool-tip targets of the 4-waypoint primitive in the robot's base frame.

The calibration file (JSON) of one set-up holds:
- ``plant``: ``vines`` (the workspace frame on the board) or ``dracaena`` (on the ground);
- ``base_from_workspace``: 4x4 rigid transform, workspace frame -> robot base frame (m);
- ``envelope``: ``{"min": [x, y, z], "max": [x, y, z]}``, the box in the workspace frame that every
  commanded tool-tip position must lie in (a convex box, so straight moves between its points stay in it);
- ``home``: the tool-tip position (workspace frame) where the arm waits, clear of the plant and camera;
- ``tip_in_ee``: the tool tip in franky's end-effector frame (m), ``[0, 0, 0]`` if the EE frame set in
  Desk already ends at the tip;
- ``tool_yaw``: rotation of the tool about its axis (rad), 0 keeps the EE x axis along workspace x;
- ``workspace_from_camera``: the RGB-D camera's pose in the workspace frame (4x4), intrinsics come from
  the camera itself;
- ``contact_limits``: the collision behaviour sent to the arm at connect (``ContactLimits``:
  ``{"joint_torque_nm": [7], "cartesian_force": [fx, fy, fz (N), tx, ty, tz (Nm)]}``); the plant's
  default (``DEFAULT_CONTACT_LIMITS``) where the file has none. Past a threshold the arm stops in a
  reflex, and the push fails with recovery.
The tool always points along workspace -z: into the board for vines, down for the Dracaena.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from .actions import Push, Rect, push_waypoints
from .geometry import transform_points
from .plants import PlantSetup

ROTATION_TOLERANCE = 1e-6  # how far from orthonormal a calibrated rotation may be


class UnsafeMotion(ValueError):
    """A commanded tool-tip target lies outside the safety envelope; nothing was sent to the arm."""


@dataclass(frozen=True)
class Envelope:
    """An axis-aligned box in the workspace frame; every commanded tool-tip position must lie in it."""

    low: np.ndarray
    high: np.ndarray

    def __post_init__(self):
        low, high = (np.asarray(v, dtype=np.float64).reshape(-1) for v in (self.low, self.high))
        if low.shape != (3,) or high.shape != (3,) or not (np.all(np.isfinite(low)) and np.all(np.isfinite(high))):
            raise ValueError(f"The envelope needs finite min and max [x, y, z], got {low} and {high}")
        if np.any(low >= high):
            raise ValueError(f"The envelope is empty: min {low.tolist()} is not below max {high.tolist()}")
        object.__setattr__(self, "low", low)
        object.__setattr__(self, "high", high)

    def contains(self, points: np.ndarray, tol: float = 0.0) -> np.ndarray:
        points = np.atleast_2d(np.asarray(points, dtype=np.float64))
        finite = np.all(np.isfinite(points), axis=1)
        inside = np.all((points >= self.low - tol) & (points <= self.high + tol), axis=1)
        return finite & inside

    def check(self, points: np.ndarray, what: str = "tool tip target") -> None:
        """Raise ``UnsafeMotion`` naming the first point outside the box (NaN counts as outside)."""
        points = np.atleast_2d(np.asarray(points, dtype=np.float64))
        outside = np.flatnonzero(~self.contains(points))
        if outside.size:
            i = int(outside[0])
            raise UnsafeMotion(
                f"{what} {i} at {np.round(points[i], 4).tolist()} m (workspace frame) is outside the safety "
                f"envelope [{self.low.tolist()}, {self.high.tolist()}]; nothing was sent to the arm"
            )

    def to_dict(self) -> dict:
        return {"min": self.low.tolist(), "max": self.high.tolist()}


@dataclass(frozen=True)
class ContactLimits:
    """franky's collision behaviour (``Robot.set_collision_behavior``): the external joint torques (Nm)
    and the external Cartesian force and torque at the end effector, in the base frame (N, Nm), past
    which the arm stops in a reflex."""

    joint_torque_nm: tuple[float, ...]
    cartesian_force: tuple[float, ...]  # fx, fy, fz (N), tx, ty, tz (Nm)

    def __post_init__(self):
        for name, size in (("joint_torque_nm", 7), ("cartesian_force", 6)):
            values = tuple(float(v) for v in np.asarray(getattr(self, name), dtype=np.float64).reshape(-1))
            if len(values) != size or not all(math.isfinite(v) and v > 0 for v in values):
                raise ValueError(f"contact_limits.{name} needs {size} positive numbers, got {list(values)}")
            object.__setattr__(self, name, values)

    def to_dict(self) -> dict:
        return {"joint_torque_nm": list(self.joint_torque_nm), "cartesian_force": list(self.cartesian_force)}

    def describe(self) -> str:
        force, torque = list(self.cartesian_force[:3]), list(self.cartesian_force[3:])
        return f"joint torques {list(self.joint_torque_nm)} Nm, Cartesian force {force} N and torque {torque} Nm"

    @classmethod
    def from_dict(cls, data: dict) -> ContactLimits:
        if not isinstance(data, dict) or not {"joint_torque_nm", "cartesian_force"} <= set(data):
            raise ValueError(
                'contact_limits must be {"joint_torque_nm": [7 numbers], "cartesian_force": [6 numbers]}, '
                f"got {data!r}"
            )
        return cls(data["joint_torque_nm"], data["cartesian_force"])


# Per plant, below libfranka's example thresholds (20 Nm, 20-25 N) where a rigid thing stands behind the
# foliage, and above what foliage alone pushes back with: the simulated tool's peak contact force was 1.4 N
# at the median push (vines; 0.8 N on the Dracaena), its 95th percentile 31 N where it pins stems to the
# board. The vines' board stands 12 mm behind the insertion depth; the Dracaena's pot and ground below it.
DEFAULT_CONTACT_LIMITS = {
    "vines": ContactLimits((20.0, 20.0, 18.0, 18.0, 16.0, 14.0, 12.0), (30.0, 30.0, 30.0, 10.0, 10.0, 10.0)),
    "dracaena": ContactLimits((20.0, 20.0, 18.0, 18.0, 16.0, 14.0, 12.0), (25.0, 25.0, 20.0, 10.0, 10.0, 10.0)),
}


@dataclass(frozen=True)
class ArmCalibration:
    """How the arm, the workspace and the camera of one set-up relate (see the module docstring)."""

    plant: str
    base_from_workspace: np.ndarray = field(repr=False)
    envelope: Envelope
    home: np.ndarray
    tip_in_ee: np.ndarray = field(default_factory=lambda: np.zeros(3))
    tool_yaw: float = 0.0
    workspace_from_camera: np.ndarray | None = field(default=None, repr=False)
    contact_limits: ContactLimits | None = None  # None: the plant's DEFAULT_CONTACT_LIMITS

    def __post_init__(self):
        object.__setattr__(self, "base_from_workspace", _rigid(self.base_from_workspace, "base_from_workspace"))
        if self.workspace_from_camera is not None:
            pose = _rigid(self.workspace_from_camera, "workspace_from_camera")
            object.__setattr__(self, "workspace_from_camera", pose)
        for name in ("home", "tip_in_ee"):
            value = np.asarray(getattr(self, name), dtype=np.float64).reshape(-1)
            if value.shape != (3,) or not np.all(np.isfinite(value)):
                raise ValueError(f"Calibration {name} must be 3 finite numbers, got {value.tolist()}")
            object.__setattr__(self, name, value)
        if not math.isfinite(self.tool_yaw):
            raise ValueError(f"Calibration tool_yaw must be finite, got {self.tool_yaw}")
        self.envelope.check(self.home, "home position")
        if self.contact_limits is None:
            if self.plant not in DEFAULT_CONTACT_LIMITS:
                raise ValueError(f"No default contact_limits for plant {self.plant!r}; give them in the calibration")
            object.__setattr__(self, "contact_limits", DEFAULT_CONTACT_LIMITS[self.plant])

    # ---- frames ------------------------------------------------------------------------------------
    @property
    def workspace_from_base(self) -> np.ndarray:
        return np.linalg.inv(self.base_from_workspace)

    @property
    def ee_rotation(self) -> np.ndarray:
        """The EE orientation in the base frame: EE z along workspace -z, EE x along workspace x turned
        by ``tool_yaw`` (in the workspace plane)."""
        c, s = math.cos(self.tool_yaw), math.sin(self.tool_yaw)
        workspace_from_ee = np.array([[c, s, 0.0], [s, -c, 0.0], [0.0, 0.0, -1.0]])  # R_z(yaw) @ R_x(pi)
        return self.base_from_workspace[:3, :3] @ workspace_from_ee

    def ee_targets(self, tip_points: np.ndarray) -> np.ndarray:
        """Tool-tip positions (N, 3) in the workspace frame -> (N, 4, 4) EE poses in the base frame."""
        tips = np.atleast_2d(np.asarray(tip_points, dtype=np.float64))
        rotation = self.ee_rotation
        tips_base = transform_points(self.base_from_workspace, tips)
        poses = np.tile(np.eye(4), (len(tips), 1, 1))
        poses[:, :3, :3] = rotation
        poses[:, :3, 3] = tips_base - rotation @ self.tip_in_ee
        return poses

    def tip_of(self, base_from_ee: np.ndarray) -> np.ndarray:
        """The tool tip (workspace frame) of EE poses (4, 4) or (N, 4, 4) in the base frame."""
        poses = np.asarray(base_from_ee, dtype=np.float64).reshape(-1, 4, 4)
        tips_base = poses[:, :3, :3] @ self.tip_in_ee + poses[:, :3, 3]
        tips = transform_points(self.workspace_from_base, tips_base)
        return tips[0] if np.ndim(base_from_ee) == 2 else tips

    # ---- the action space the envelope allows ------------------------------------------------------
    def restrict(self, setup: PlantSetup) -> PlantSetup:
        """The plant set-up with its push region shrunk to whole grid cells inside the envelope, so that
        clipping a push to the action space always gives a primitive the envelope allows."""
        if setup.name != self.plant:
            raise ValueError(f"The calibration is for {self.plant!r}, the robot is configured for {setup.name!r}")
        env, space = self.envelope, setup.action_space
        if not env.low[2] <= space.z_levels[0] or not setup.clearance_z <= env.high[2]:
            raise ValueError(
                f"The envelope's z range [{env.low[2]}, {env.high[2]}] m must hold the insertion heights "
                f"{list(space.z_levels)} and the clearance height {setup.clearance_z} m of {setup.name}"
            )
        if self.home[2] < setup.clearance_z:
            raise ValueError(
                f"home z {self.home[2]} m is below the clearance height {setup.clearance_z} m of {setup.name}: "
                "the way home would sweep through the plant"
            )
        region = _shrink_to_cells(space.region, env, space.cell)
        if region is None:
            raise ValueError(f"The envelope {env.to_dict()} leaves no whole {space.cell} m push cell of {space.region}")
        return replace(setup, action_space=replace(space, region=region))

    def primitive(self, push: Push, setup: PlantSetup) -> np.ndarray:
        """The 4 tool-tip waypoints (workspace frame) of a push, checked against the envelope."""
        waypoints = push_waypoints(push, setup.clearance_z)
        self.envelope.check(waypoints, "push waypoint")
        return waypoints

    # ---- files -------------------------------------------------------------------------------------
    def to_dict(self) -> dict:
        data = {
            "plant": self.plant,
            "base_from_workspace": self.base_from_workspace.tolist(),
            "envelope": self.envelope.to_dict(),
            "home": self.home.tolist(),
            "tip_in_ee": self.tip_in_ee.tolist(),
            "tool_yaw": self.tool_yaw,
        }
        if self.workspace_from_camera is not None:
            data["workspace_from_camera"] = self.workspace_from_camera.tolist()
        data["contact_limits"] = self.contact_limits.to_dict()
        return data

    @classmethod
    def from_dict(cls, data: dict) -> ArmCalibration:
        missing = [k for k in ("plant", "base_from_workspace", "envelope", "home") if k not in data]
        if missing:
            raise ValueError(f"Arm calibration is missing {missing}")
        envelope = data["envelope"]
        if not isinstance(envelope, dict) or not {"min", "max"} <= set(envelope):
            raise ValueError(f'Calibration envelope must be {{"min": [x, y, z], "max": [x, y, z]}}, got {envelope!r}')
        camera = data.get("workspace_from_camera")
        limits = data.get("contact_limits")
        return cls(
            plant=str(data["plant"]),
            base_from_workspace=np.asarray(data["base_from_workspace"], dtype=np.float64),
            envelope=Envelope(envelope["min"], envelope["max"]),
            home=np.asarray(data["home"], dtype=np.float64),
            tip_in_ee=np.asarray(data.get("tip_in_ee", [0.0, 0.0, 0.0]), dtype=np.float64),
            tool_yaw=float(data.get("tool_yaw", 0.0)),
            workspace_from_camera=None if camera is None else np.asarray(camera, dtype=np.float64),
            contact_limits=None if limits is None else ContactLimits.from_dict(limits),
        )

    def save(self, path: str | Path) -> None:
        Path(path).write_text(json.dumps(self.to_dict(), indent=2) + "\n")

    @classmethod
    def load(cls, path: str | Path) -> ArmCalibration:
        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"Arm calibration file {path} does not exist; see docs/franka.md")
        try:
            return cls.from_dict(json.loads(path.read_text()))
        except json.JSONDecodeError as err:
            raise ValueError(f"Arm calibration {path} is not valid JSON: {err}") from err
        except (TypeError, ValueError) as err:
            raise ValueError(f"Arm calibration {path}: {err}") from err


def fit_rigid_transform(source: np.ndarray, target: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The rigid transform T (4x4) minimising |T source - target| (Kabsch), and each point's residual
    distance |T source_i - target_i| (m).

    ``source`` and ``target`` are matching (N, 3) points, N >= 3 and not all on one line.
    """
    src, dst = (np.asarray(p, dtype=np.float64) for p in (source, target))
    if src.shape != dst.shape or src.ndim != 2 or src.shape[1] != 3 or len(src) < 3:
        raise ValueError(f"Need matching (N >= 3, 3) point sets, got {src.shape} and {dst.shape}")
    if not (np.all(np.isfinite(src)) and np.all(np.isfinite(dst))):
        raise ValueError("Calibration points must be finite")
    src_c, dst_c = src - src.mean(0), dst - dst.mean(0)
    for which, centred in (("source", src_c), ("target", dst_c)):
        singular = np.linalg.svd(centred, compute_uv=False)
        if singular[0] < 1e-3 or singular[1] < 1e-3 * singular[0]:
            raise ValueError(f"The {which} points are (nearly) collinear or coincide; use at least 3 spread-out points")
    u, _, vt = np.linalg.svd(dst_c.T @ src_c)
    d = np.sign(np.linalg.det(u @ vt))
    rotation = u @ np.diag([1.0, 1.0, d]) @ vt
    transform = np.eye(4)
    transform[:3, :3] = rotation
    transform[:3, 3] = dst.mean(0) - rotation @ src.mean(0)
    return transform, np.linalg.norm(transform_points(transform, src) - dst, axis=1)


def rms(values: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(values))))


def _rigid(matrix, name: str) -> np.ndarray:
    m = np.asarray(matrix, dtype=np.float64)
    if m.shape != (4, 4) or not np.all(np.isfinite(m)) or not np.allclose(m[3], [0, 0, 0, 1]):
        raise ValueError(f"Calibration {name} must be a finite 4x4 homogeneous transform")
    r = m[:3, :3]
    if not np.allclose(r.T @ r, np.eye(3), atol=ROTATION_TOLERANCE) or np.linalg.det(r) < 0:
        raise ValueError(f"Calibration {name} must be a rigid transform (its rotation is not orthonormal)")
    return m


def _shrink_to_cells(region: Rect, env: Envelope, cell: float) -> Rect | None:
    """The largest sub-rectangle of ``region`` made of its whole cells and inside the envelope's x, y."""
    eps = 1e-9
    x0 = region.x_min + cell * max(0, math.ceil((env.low[0] - region.x_min) / cell - eps))
    x1 = region.x_max - cell * max(0, math.ceil((region.x_max - env.high[0]) / cell - eps))
    y0 = region.y_min + cell * max(0, math.ceil((env.low[1] - region.y_min) / cell - eps))
    y1 = region.y_max - cell * max(0, math.ceil((region.y_max - env.high[1]) / cell - eps))
    if x1 - x0 < cell - eps or y1 - y0 < cell - eps:
        return None
    return Rect(round(x0, 9), round(x1, 9), round(y0, 9), round(y1, 9))
