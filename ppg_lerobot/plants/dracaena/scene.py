"""A potted Dracaena seen from above: strap-like leaves radiating from a stem at several heights.

Each leaf is a chain of thin boxes joined by a bending and a sideways hinge with elasto-plastic springs,
arched by its springs' rest angles and stiff enough to carry its own weight. The whole plant hangs from
a kinematic base ("plant_base") that the simulator moves by a small random rigid motion during every
push: the whole-plant wobble that the paper's Dracaena labels must discount.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ...sim.scene import (
    BIT_LEAF,
    BIT_STATIC,
    BIT_TOOL,
    PLANT_BASE_BODY,
    PLANT_PREFIX,
    SceneModel,
    Wobble,
    fmt,
    look_at_xyaxes,
    quat_from_matrix,
    rotation_zyx,
    sample_hsv,
    scene_document,
    tool_body_xml,
)

WORLD_FROM_WORKSPACE = np.eye(4)
DEFAULT_WOBBLE = Wobble(
    max_yaw_deg=2.0, max_tilt_deg=0.8, max_shift=0.006
)  # the workspace frame is the ground frame, origin at the stem
GRAVITY = 9.81


@dataclass(frozen=True)
class DracaenaParams:
    n_leaves: int = 28
    leaf_length: tuple[float, float] = (0.26, 0.38)
    leaf_width: tuple[float, float] = (0.028, 0.045)
    n_segments: int = 8
    pot_radius: float = 0.085
    pot_height: float = 0.15
    stem_top: tuple[float, float] = (0.30, 0.34)
    elevation_deg: tuple[float, float] = (20.0, 60.0)  # leaf direction at the stem, above horizontal
    arch_deg: tuple[float, float] = (2.0, 6.0)  # rest bend per joint: the leaf arches outwards and down
    sag_rad: float = 0.04  # how far the weight of the leaf beyond a joint bends it
    stiffness: tuple[float, float] = (0.7, 1.5)  # relative to the stiffness that gives sag_rad
    yield_deg: tuple[float, float] = (1.5, 5.0)
    leaf_density: float = 600.0
    leaf_hue: tuple[float, float] = (90.0, 125.0)
    leaf_sat: tuple[float, float] = (0.5, 0.8)
    leaf_val: tuple[float, float] = (0.3, 0.6)
    wobble: Wobble = DEFAULT_WOBBLE
    tool_radius: float = 0.008
    tool_length: float = 0.3


def _leaf_xml(p: DracaenaParams, rng: np.random.Generator, j: int, azimuth: float, height: float) -> str:
    length = rng.uniform(*p.leaf_length)
    seg = length / p.n_segments
    width = rng.uniform(*p.leaf_width)
    # widest in the middle, narrow at the base and the tip
    widths = width * (0.45 + 0.55 * np.sin(np.pi * (np.arange(p.n_segments) + 0.5) / p.n_segments))
    thickness = 0.0015
    masses = p.leaf_density * seg * widths * 2 * thickness
    stiff = rng.uniform(*p.stiffness)
    yield_deg = rng.uniform(*p.yield_deg)
    arch = rng.uniform(*p.arch_deg)
    rgba = sample_hsv(rng, p.leaf_hue, p.leaf_sat, p.leaf_val)
    frame = rotation_zyx(azimuth, -math.radians(rng.uniform(*p.elevation_deg)), rng.normal(0, 0.15))
    attach = np.array([0.014 * math.cos(azimuth), 0.014 * math.sin(azimuth), height])
    parts = [f'<body name="{PLANT_PREFIX}_leaf{j}_0" pos="{fmt(attach)}" quat="{fmt(quat_from_matrix(frame))}">']
    for s in range(p.n_segments):
        if s:
            parts.append(f'<body name="{PLANT_PREFIX}_leaf{j}_{s}" pos="{seg:.5f} 0 0">')
        # stiffness that carries the rest of the leaf with a bend of sag_rad
        outboard = masses[s:].sum() * GRAVITY * (p.n_segments - s) * seg / 2.0
        k_bend = stiff * outboard / p.sag_rad
        k_side = k_bend * (0.6 if s == 0 else 1.5)  # leaves swing sideways about the stem most easily
        for axis, k, rest in (("0 1 0", k_bend, arch), ("0 0 1", k_side, rng.normal(0, 2.0))):
            parts.append(
                f'<joint type="hinge" axis="{axis}" stiffness="{k:.5g}" springref="{rest:.3f}" '
                f'springyield="{yield_deg:.3f}" damping="{0.05 * k + 1e-4:.5g}" armature="1e-6"/>'
            )
        parts.append(
            f'<geom type="box" pos="{seg / 2:.5f} 0 0" size="{seg / 2:.5f} {widths[s] / 2:.5f} {thickness}" '
            f'rgba="{rgba}" density="{p.leaf_density}" contype="{BIT_LEAF}" conaffinity="{BIT_TOOL}"/>'
        )
    parts.append("</body>" * p.n_segments)
    return "".join(parts)


def build_dracaena_scene(params: DracaenaParams, seed: int) -> SceneModel:
    p = params
    rng = np.random.default_rng(seed)
    stem_top = rng.uniform(*p.stem_top)
    golden = math.pi * (3 - math.sqrt(5))
    phase = rng.uniform(0, 2 * math.pi)
    leaves = []
    for j in range(p.n_leaves):
        # a spiral up the stem, denser near the top as on a real cane
        height = (
            p.pot_height + 0.02 + (stem_top - p.pot_height - 0.02) * math.sqrt((j + rng.uniform(0.2, 0.8)) / p.n_leaves)
        )
        leaves.append(_leaf_xml(p, rng, j, phase + j * golden + rng.normal(0, 0.2), height))
    ground_rgba = sample_hsv(rng, (20.0, 40.0), (0.08, 0.3), (0.35, 0.6))
    pot_rgba = sample_hsv(rng, (12.0, 24.0), (0.5, 0.7), (0.45, 0.7))
    camera_pos = np.array([rng.uniform(-0.03, 0.03), rng.uniform(-0.08, -0.02), 1.45])
    camera_target = np.array([0.0, 0.0, 0.15]) + rng.uniform(-0.01, 0.01, 3)
    light = rng.uniform(0.45, 0.75)
    park = np.array([0.75, 0.0, 1.0])  # beside the plant, above the camera's field
    camera = look_at_xyaxes(camera_pos, camera_target, np.array([0, 1.0, 0]))
    bodies = f"""
  <geom name="ground" type="plane" size="2 2 0.1" material="surface" contype="{BIT_STATIC}" conaffinity="0"/>
  <body name="{PLANT_BASE_BODY}" mocap="true" pos="0 0 0">
    <geom name="plant_pot" type="cylinder" pos="0 0 {p.pot_height / 2}" size="{p.pot_radius} {p.pot_height / 2}"
          rgba="{pot_rgba}" contype="0" conaffinity="0"/>
    <geom name="plant_soil" type="cylinder" pos="0 0 {p.pot_height - 0.005}" size="{p.pot_radius - 0.006} 0.006"
          rgba=".22 .15 .1 1" contype="0" conaffinity="0"/>
    <geom name="plant_stem" type="capsule" fromto="0 0 {p.pot_height - 0.01} 0 0 {stem_top}" size="0.014"
          rgba=".45 .35 .22 1" contype="0" conaffinity="0"/>
    {"".join(leaves)}
  </body>"""
    xml = scene_document(
        "dracaena",
        ground_rgba,
        light_dir="-0.15 0.15 -1",
        light_level=light,
        camera=f'<camera name="top" pos="{fmt(camera_pos)}" xyaxes="{camera}" fovy="50"/>',
        tool=tool_body_xml(WORLD_FROM_WORKSPACE, p.tool_radius, p.tool_length, park),
        bodies=bodies,
    )
    return SceneModel(
        xml=xml,
        world_from_workspace=WORLD_FROM_WORKSPACE,
        camera_name="top",
        tool_radius=p.tool_radius,
        tool_length=p.tool_length,
        surface_geoms=("ground",),
        wobble=p.wobble,
        presettle_s=3.0,
    )
