"""A curtain of hanging vines with leaves in front of a coloured board (the paper's vines set-up).

Each vine is a chain of capsules joined by pairs of hinges with elasto-plastic springs (MuJoCo 4's
``springyield``), so pushed vines partly spring back and partly stay displaced. Leaves are flat
ellipsoids for the camera with a hidden thin box for contacts; the box catches on the stems of other
vines, never on its own. Everything varies with the seed: where the vines hang (clusters and gaps),
their length, leafiness, stiffness, yield, friction and colours, the light and the camera pose.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ...sim.scene import (
    ALL_STEM_BITS,
    BIT_LEAF,
    BIT_STATIC,
    BIT_TOOL,
    PLANT_PREFIX,
    STEM_GROUP_BITS,
    SceneModel,
    fmt,
    look_at_xyaxes,
    quat_from_matrix,
    sample_hsv,
    scene_document,
    tool_body_xml,
)

BOARD_CENTRE_HEIGHT = 0.6  # world height of the workspace origin
# workspace (x right, y up, z towards the camera) -> world (z up); the board is the plane world y = 0
WORLD_FROM_WORKSPACE = np.array([[1.0, 0, 0, 0], [0, 0, -1.0, 0], [0, 1.0, 0, BOARD_CENTRE_HEIGHT], [0, 0, 0, 1.0]])


@dataclass(frozen=True)
class VinesParams:
    n_vines: int = 40
    layout: str = "clustered"  # "clustered": clusters and gaps in a curtain; "separated": distinct groups
    span: float = 0.36  # vines hang within |x| <= span
    n_clusters: tuple[int, int] = (2, 5)
    cluster_fraction: float = 0.6
    cluster_sigma: tuple[float, float] = (0.03, 0.07)
    n_groups: int = 3  # for the separated layout
    group_halfwidth: float = 0.06
    rail_height: float = 0.46  # workspace y where the vines hang from
    depth: tuple[float, float] = (0.02, 0.07)  # rail distance from the board
    min_separation: float = 0.012  # between rail points, so stems never start interpenetrating
    length: tuple[float, float] = (0.55, 0.9)
    n_segments: int = 14
    stem_radius: tuple[float, float] = (0.002, 0.003)
    leaves_per_segment: tuple[float, float] = (1.5, 3.5)
    leaf_size: tuple[float, float] = (0.018, 0.032)  # semi-length
    bending_rigidity: tuple[float, float] = (2.5e-4, 9e-4)  # N m^2; joint stiffness = EI / segment length
    yield_deg: tuple[float, float] = (4.0, 12.0)
    joint_damping: float = 0.003
    friction: tuple[float, float] = (0.4, 0.9)
    curvature_deg: float = 1.0  # std of each joint's rest angle: natural waviness
    board_hue: tuple[float, float] = (205.0, 228.0)
    board_sat: tuple[float, float] = (0.55, 0.85)
    board_val: tuple[float, float] = (0.5, 0.8)
    leaf_hue: tuple[float, float] = (80.0, 135.0)
    leaf_sat: tuple[float, float] = (0.45, 0.85)
    leaf_val: tuple[float, float] = (0.35, 0.8)
    tool_radius: float = 0.008
    tool_length: float = 0.3


def _rail_positions(p: VinesParams, rng: np.random.Generator) -> list[tuple[float, float]]:
    """(x, depth) of every vine's top, with a minimum separation between them."""
    if p.layout == "separated":
        centres = np.linspace(-0.24, 0.24, p.n_groups) + rng.uniform(-0.02, 0.02, p.n_groups)

        def draw_x():
            c = rng.choice(centres)
            return float(np.clip(rng.normal(c, p.group_halfwidth / 2), c - p.group_halfwidth, c + p.group_halfwidth))

    elif p.layout == "clustered":
        centres = rng.uniform(-p.span, p.span, rng.integers(p.n_clusters[0], p.n_clusters[1] + 1))
        sigmas = rng.uniform(*p.cluster_sigma, len(centres))

        def draw_x():
            if rng.uniform() < p.cluster_fraction:
                k = rng.integers(len(centres))
                return float(np.clip(rng.normal(centres[k], sigmas[k]), -p.span, p.span))
            return float(rng.uniform(-p.span, p.span))

    else:
        raise ValueError(f"Unknown vines layout {p.layout!r}; use 'clustered' or 'separated'")

    points: list[tuple[float, float]] = []
    for _ in range(200 * p.n_vines):
        if len(points) == p.n_vines:
            break
        candidate = (draw_x(), float(rng.uniform(*p.depth)))
        if all(np.hypot(candidate[0] - q[0], candidate[1] - q[1]) > p.min_separation for q in points):
            points.append(candidate)
    if len(points) < p.n_vines:
        raise ValueError(f"Cannot place {p.n_vines} vines {p.min_separation} m apart in this layout")
    return sorted(points)


def _leaf_frame(radial: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """A leaf's rotation (world axes): x along the leaf, z its normal, facing roughly the camera."""
    x = radial / np.linalg.norm(radial)
    normal = np.array([rng.normal(0, 0.35), -1.0, rng.normal(0, 0.35)])
    z = normal - normal.dot(x) * x
    if np.linalg.norm(z) < 0.2:
        z = np.array([0.0, 0.0, 1.0]) - x[2] * x
    z /= np.linalg.norm(z)
    return np.stack([x, np.cross(z, x), z], axis=1)


def build_vines_scene(params: VinesParams, seed: int) -> SceneModel:
    p = params
    rng = np.random.default_rng(seed)
    rails = _rail_positions(p, rng)
    stems_xy = np.array(rails)  # (x, depth) of the vertical stems, for keeping leaves off them
    board_rgba = sample_hsv(rng, p.board_hue, p.board_sat, p.board_val)
    rail_world_z = BOARD_CENTRE_HEIGHT + p.rail_height

    vines = []
    for i, (x, depth) in enumerate(rails):
        group_bit = STEM_GROUP_BITS[i % len(STEM_GROUP_BITS)]
        length = rng.uniform(*p.length)
        seg = length / p.n_segments
        radius = rng.uniform(*p.stem_radius)
        stiffness = rng.uniform(*p.bending_rigidity) / seg
        yield_deg = rng.uniform(*p.yield_deg)
        friction = rng.uniform(*p.friction)
        leaf_rate = rng.uniform(*p.leaves_per_segment)
        leaf_hue = rng.uniform(*p.leaf_hue)
        stem_rgba = sample_hsv(rng, (leaf_hue - 10, leaf_hue), (0.5, 0.8), (0.25, 0.45))
        parts = [f'<body name="{PLANT_PREFIX}_v{i}_0" pos="{fmt([x, -depth, rail_world_z])}">']
        for s in range(p.n_segments):
            if s:
                parts.append(f'<body name="{PLANT_PREFIX}_v{i}_{s}" pos="0 0 {-seg:.5f}">')
            for axis, rest in zip(("1 0 0", "0 1 0"), rng.normal(0, p.curvature_deg, 2), strict=True):
                parts.append(
                    f'<joint type="hinge" axis="{axis}" stiffness="{stiffness:.5g}" springref="{rest:.3f}" '
                    f'springyield="{yield_deg:.3f}" damping="{p.joint_damping}" armature="1e-6"/>'
                )
            parts.append(
                f'<geom type="capsule" fromto="0 0 0 0 0 {-seg:.5f}" size="{radius:.4f}" rgba="{stem_rgba}" '
                f'contype="{group_bit}" conaffinity="{BIT_STATIC | BIT_TOOL | ALL_STEM_BITS}" density="1000" '
                f'friction="{friction:.3f}"/>'
            )
            for _ in range(min(5, rng.poisson(leaf_rate))):
                parts.extend(_leaf_geoms(p, rng, i, x, depth, seg, radius, stems_xy, group_bit, leaf_hue, friction))
        parts.append("</body>" * p.n_segments)
        vines.append("".join(parts))

    camera_pos = np.array([rng.uniform(-0.03, 0.05), -0.95 + rng.uniform(-0.02, 0.02), BOARD_CENTRE_HEIGHT + 0.12])
    camera_target = np.array([0.0, 0.0, BOARD_CENTRE_HEIGHT]) + rng.uniform(-0.01, 0.01, 3)
    light = rng.uniform(0.45, 0.75)
    park = np.array([0.7, 0.3, 0.6])  # workspace: in front of the curtain, outside the camera view
    camera = look_at_xyaxes(camera_pos, camera_target, np.array([0, 0, 1.0]))
    bodies = f"""
  <geom name="board" type="box" pos="0 0.01 {BOARD_CENTRE_HEIGHT}" size="0.7 0.01 0.62" material="surface"
        contype="{BIT_STATIC}" conaffinity="0"/>
  <geom name="rail" type="capsule" fromto="-0.6 -0.045 {rail_world_z + 0.005} 0.6 -0.045 {rail_world_z + 0.005}"
        size="0.006" rgba=".35 .25 .2 1" contype="0" conaffinity="0"/>
  {"".join(vines)}"""
    xml = scene_document(
        "vines",
        board_rgba,
        light_dir="0 1 -0.6",
        light_level=light,
        camera=f'<camera name="front" pos="{fmt(camera_pos)}" xyaxes="{camera}" fovy="55"/>',
        tool=tool_body_xml(WORLD_FROM_WORKSPACE, p.tool_radius, p.tool_length, park),
        bodies=bodies,
    )
    return SceneModel(
        xml=xml,
        world_from_workspace=WORLD_FROM_WORKSPACE,
        camera_name="front",
        tool_radius=p.tool_radius,
        tool_length=p.tool_length,
        surface_geoms=("board",),
    )


def _leaf_geoms(p, rng, i, x, depth, seg, stem_radius, stems_xy, group_bit, hue, friction) -> list[str]:
    """A leaf on segment of vine i, placed so that it starts clear of every other stem and the board."""
    a = rng.uniform(*p.leaf_size)
    b = a * rng.uniform(0.55, 0.8)
    along = -rng.uniform(0, seg)
    for _ in range(10):
        azimuth = rng.uniform(-np.pi, np.pi)
        radial = np.array([np.cos(azimuth), np.sin(azimuth), rng.uniform(-0.4, 0.1)])
        centre = (a + stem_radius) * radial / np.linalg.norm(radial)
        leaf_x, leaf_depth = x + centre[0], depth - centre[1]
        if leaf_depth - a < 0.004:
            continue  # would start inside the board
        others = np.delete(stems_xy, i, axis=0)
        if np.all(np.hypot(others[:, 0] - leaf_x, others[:, 1] - leaf_depth) > a + 0.006):
            break
    else:
        return []
    rot = _leaf_frame(radial, rng)
    quat = quat_from_matrix(rot)
    pos = fmt(centre + np.array([0, 0, along]))
    rgba = sample_hsv(rng, (hue - 8, hue + 8), p.leaf_sat, p.leaf_val)
    return [
        f'<geom type="ellipsoid" pos="{pos}" quat="{fmt(quat)}" size="{a:.4f} {b:.4f} 0.0015" rgba="{rgba}" '
        f'contype="0" conaffinity="0" density="0" group="1"/>',
        f'<geom type="box" pos="{pos}" quat="{fmt(quat)}" size="{0.85 * a:.4f} {0.85 * b:.4f} 0.001" '
        f'rgba="0 0 0 0" contype="{BIT_LEAF}" conaffinity="{BIT_TOOL | (ALL_STEM_BITS & ~group_bit)}" '
        f'density="300" friction="{friction:.3f}" group="3"/>',
    ]
