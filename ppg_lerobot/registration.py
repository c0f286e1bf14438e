"""Rigid alignment of the plant before and after a push (open3d: FPFH + RANSAC, then point-to-point ICP).

The Dracaena wobbles as a whole when pushed (paper Sec. S2.3): without discounting that motion, every
leaf edge would look like revealed space. The clouds are the plant's points of the workspace height maps
(the ground is left out: it does not wobble, and would pull the alignment to the identity).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .geometry import MapImages, WorkspaceMap


@dataclass(frozen=True)
class RegistrationParams:
    min_plant_height: float = 0.03  # m above the ground: lower points are ground
    voxel: float = 0.01  # m, for features and RANSAC
    fine_voxel: float = 0.004  # m, for ICP
    feature_radius: float = 0.05
    ransac_distance: float = 0.015
    icp_distance: float = 0.01
    seed: int = 0  # RANSAC is random; a fixed seed makes labels reproducible


DEFAULT_REGISTRATION = RegistrationParams()


@dataclass
class Registration:
    transform: np.ndarray  # 4x4, maps the before cloud onto the after cloud (workspace frame)
    fitness: float  # fraction of before points with an after point within icp_distance
    rmse: float


def plant_points(maps: MapImages, wmap: WorkspaceMap, min_height: float) -> np.ndarray:
    """(N, 3) workspace points of the valid map cells higher than ``min_height``."""
    x, y = wmap.pixel_grid_xy()
    keep = maps.valid & (maps.height > min_height)
    return np.stack([x[keep], y[keep], maps.height[keep]], axis=1)


def _cloud(points: np.ndarray):
    import open3d as o3d

    cloud = o3d.geometry.PointCloud()
    cloud.points = o3d.utility.Vector3dVector(points.astype(np.float64))
    return cloud


def _features(cloud, params: RegistrationParams):
    import open3d as o3d

    reg = o3d.pipelines.registration
    cloud.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=2.5 * params.voxel, max_nn=30))
    return reg.compute_fpfh_feature(
        cloud, o3d.geometry.KDTreeSearchParamHybrid(radius=params.feature_radius, max_nn=100)
    )


def register(before: np.ndarray, after: np.ndarray, params: RegistrationParams = DEFAULT_REGISTRATION) -> Registration:
    """Align two plant clouds: global FPFH + RANSAC, refined by point-to-point ICP.

    ICP is also started from the identity, and the better of the two refinements kept: the wobble is
    small, so the identity is a good start whenever RANSAC's global guess is poor.
    """
    import open3d as o3d

    reg = o3d.pipelines.registration
    if len(before) < 30 or len(after) < 30:
        raise ValueError(f"Too few plant points to align ({len(before)} before, {len(after)} after)")
    o3d.utility.random.seed(params.seed)
    src, dst = _cloud(before), _cloud(after)
    src_coarse, dst_coarse = src.voxel_down_sample(params.voxel), dst.voxel_down_sample(params.voxel)
    ransac = reg.registration_ransac_based_on_feature_matching(
        src_coarse,
        dst_coarse,
        _features(src_coarse, params),
        _features(dst_coarse, params),
        True,  # mutual filter
        params.ransac_distance,
        reg.TransformationEstimationPointToPoint(False),
        3,
        [reg.CorrespondenceCheckerBasedOnDistance(params.ransac_distance)],
        reg.RANSACConvergenceCriteria(100_000, 0.999),
    )
    src_fine, dst_fine = src.voxel_down_sample(params.fine_voxel), dst.voxel_down_sample(params.fine_voxel)
    criteria = reg.ICPConvergenceCriteria(relative_fitness=1e-7, relative_rmse=1e-7, max_iteration=60)
    best = None
    for start in (ransac.transformation, np.eye(4)):
        icp = reg.registration_icp(
            src_fine, dst_fine, params.icp_distance, start, reg.TransformationEstimationPointToPoint(), criteria
        )
        if best is None or (icp.fitness, -icp.inlier_rmse) > (best.fitness, -best.inlier_rmse):
            best = icp
    return Registration(np.asarray(best.transformation).copy(), float(best.fitness), float(best.inlier_rmse))


def rigid_error(estimate: np.ndarray, truth: np.ndarray, at: np.ndarray) -> tuple[float, float]:
    """(translation error at point ``at`` in m, rotation error in degrees) between two transforms."""
    rotation = estimate[:3, :3] @ truth[:3, :3].T
    angle = np.degrees(np.arccos(np.clip((np.trace(rotation) - 1.0) / 2.0, -1.0, 1.0)))
    moved = lambda t: t[:3, :3] @ at + t[:3, 3]  # noqa: E731
    return float(np.linalg.norm(moved(estimate) - moved(truth))), float(angle)
