"""What a plant scene builder hands the simulator: MJCF text plus the names and frames it needs."""

from __future__ import annotations

import colorsys
import math
from dataclasses import dataclass

import numpy as np

# Collision bits. Plant parts are split into groups so that a leaf never touches its own stem (MuJoCo
# filters only parent-child contacts) while it can still catch on the stems of other groups.
BIT_STATIC = 1
BIT_TOOL = 2
STEM_GROUP_BITS = (4, 8, 16, 32)
ALL_STEM_BITS = sum(STEM_GROUP_BITS)
BIT_LEAF = 64

# Ground-truth classes of the segmentation pass.
CLASS_OTHER, CLASS_SURFACE, CLASS_PLANT, CLASS_ROBOT = 0, 1, 2, 3


@dataclass(frozen=True)
class Wobble:
    """Bounds of the random rigid motion the whole plant makes during a push."""

    max_yaw_deg: float
    max_tilt_deg: float
    max_shift: float


@dataclass
class SceneModel:
    xml: str
    world_from_workspace: np.ndarray
    camera_name: str
    tool_radius: float
    tool_length: float
    surface_geoms: tuple[str, ...]  # the board or the ground: what "revealed" means
    wobble: Wobble | None = None  # for scenes whose plant hangs from the mocap body "plant_base"
    presettle_s: float = 12.0
    presettle_damping: float = 3.0


# Bodies and geoms the simulator looks up by name.
TOOL_BODY = "tool"
PLANT_BASE_BODY = "plant_base"
PLANT_PREFIX = "plant"


def rgba_from_hsv(hue_deg: float, sat: float, val: float) -> str:
    r, g, b = colorsys.hsv_to_rgb((hue_deg % 360.0) / 360.0, sat, val)
    return f"{r:.3f} {g:.3f} {b:.3f} 1"


def sample_hsv(rng: np.random.Generator, hue: tuple, sat: tuple, val: tuple) -> str:
    return rgba_from_hsv(rng.uniform(*hue), rng.uniform(*sat), rng.uniform(*val))


def fmt(values) -> str:
    return " ".join(f"{v:.5g}" for v in np.ravel(values))


def look_at_xyaxes(position: np.ndarray, target: np.ndarray, up: np.ndarray) -> str:
    """MJCF camera ``xyaxes`` for a camera at ``position`` looking at ``target``."""
    forward = target - position
    forward /= np.linalg.norm(forward)
    z_cam = -forward  # MuJoCo cameras look along their -z
    x_cam = np.cross(up, z_cam)
    x_cam /= np.linalg.norm(x_cam)
    y_cam = np.cross(z_cam, x_cam)
    return fmt(np.concatenate([x_cam, y_cam]))


def quat_from_matrix(rot: np.ndarray) -> np.ndarray:
    """(w, x, y, z) of a rotation matrix, as MuJoCo converts it."""
    import mujoco  # scene builders stay importable without it; they run inside the simulator

    quat = np.empty(4)
    mujoco.mju_mat2Quat(quat, np.ascontiguousarray(rot, dtype=np.float64).reshape(9))
    return quat


def rotation_zyx(yaw: float, pitch: float = 0.0, roll: float = 0.0) -> np.ndarray:
    cz, sz, cy, sy, cx, sx = (
        math.cos(yaw),
        math.sin(yaw),
        math.cos(pitch),
        math.sin(pitch),
        math.cos(roll),
        math.sin(roll),
    )
    rz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    ry = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    rx = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    return rz @ ry @ rx


def common_header(timestep: float = 0.008, iterations: int = 15) -> str:
    """Solver settings measured to keep 40 vines under a second per push (see sim-notes).

    The no-slip pass makes static friction static: without it, resting contacts creep and a woken
    curtain slowly slides. The air's viscosity damps the pendulum swing of a released vine, which its
    joint damping barely touches; a swinging vine would fall asleep at a turning point.
    """
    return f"""
<compiler angle="degree" autolimits="true"/>
<option timestep="{timestep}" solver="PGS" iterations="{iterations}" tolerance="1e-4" noslip_iterations="5"
        integrator="implicitfast" viscosity="0.02" sleep_tolerance="0.003"/>
<visual>
  <quality shadowsize="0" offsamples="0" numslices="8" numstacks="4"/>
  <global offwidth="1280" offheight="1280"/>
  <map znear="0.02" zfar="6"/>
</visual>"""


def tool_body_xml(world_from_workspace: np.ndarray, radius: float, length: float, park: np.ndarray) -> str:
    """The grabber: a kinematic (mocap) stick whose tip is the body origin, extending along workspace +z."""
    quat = quat_from_matrix(world_from_workspace[:3, :3])
    pos = world_from_workspace[:3, :3] @ park + world_from_workspace[:3, 3]
    return f"""
<body name="{TOOL_BODY}" mocap="true" pos="{fmt(pos)}" quat="{fmt(quat)}">
  <geom name="tool_stick" type="capsule" fromto="0 0 0 0 0 {length}" size="{radius}" rgba=".75 .75 .78 1"
        priority="1" friction="0.15"
        contype="{BIT_TOOL}" conaffinity="0" group="2"/>
</body>"""


def scene_document(
    model: str, surface_rgba: str, light_dir: str, light_level: float, camera: str, tool: str, bodies: str
) -> str:
    """An MJCF scene: solver settings, a matte surface material, one directional light and the bodies."""
    return f"""<mujoco model="{model}">
{common_header()}
<visual><headlight ambient=".3 .3 .3" diffuse=".3 .3 .3" specular="0 0 0"/></visual>
<asset><material name="surface" rgba="{surface_rgba}" specular="0" shininess="0"/></asset>
<worldbody>
  <light directional="true" dir="{light_dir}" diffuse="{light_level:.3f} {light_level:.3f} {light_level:.3f}" specular="0 0 0"/>
  {camera}
  {tool}
  {bodies}
</worldbody>
</mujoco>"""
