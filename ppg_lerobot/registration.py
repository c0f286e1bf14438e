"""Rigid alignment of the plant before and after a push (open3d): point-to-point ICP from the identity,
coarse to fine, and the global search (FPFH + RANSAC, then ICP) only where that local fit is poor.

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
    fine_voxel: float = 0.006  # m, for the fine ICP (0.004 before: 2.2x the time, the same errors)
    feature_radius: float = 0.05
    ransac_distance: float = 0.015
    icp_distance: float = 0.01
    coarse_icp_distance: float = 0.03  # m: the first, coarse ICP pass from the identity
    icp_iterations: int = 30  # at most, each pass; it stops earlier once fitness and RMSE change by less
    icp_relative_change: float = 1e-6  # than this
    seed: int = 0  # RANSAC is random; a fixed seed makes labels reproducible
    # The local fit from the identity is kept when it fits this share of the points and moves the plant
    # less than a push can (the simulated Dracaena: at most 2.3 deg and 8.5 mm a push); otherwise the
    # global search runs. ``local_first=False`` always runs it (the labels of earlier versions). On
    # scene seeds 2100-2109 (60 pushes, sensor model on) every local fit was within 5 mm and 1 deg of the
    # true wobble, at fitness 0.54 to 1; a pushed leaf lowers the fitness, not the fit. The fine voxel and
    # the ICP's stopping were set on the same seeds: 0.09 s a push against 0.20, median error 0.69 mm
    # either way (AMD EPYC, 2 cores, beside another job).
    local_first: bool = True
    min_local_fitness: float = 0.5
    max_rotation_deg: float = 5.0
    max_shift_m: float = 0.03


DEFAULT_REGISTRATION = RegistrationParams()


@dataclass
class Registration:
    transform: np.ndarray  # 4x4, maps the before cloud onto the after cloud (workspace frame)
    fitness: float  # fraction of before points with an after point within icp_distance
    rmse: float
    search: str = "global"  # "local": ICP from the identity sufficed; "global": FPFH + RANSAC ran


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
    """Align two plant clouds. The wobble is small, so ICP from the identity (coarse, then fine) usually
    finds it; where that fit is poor or implausible, the global search (FPFH + RANSAC) runs and ICP
    refines its guess and the identity, keeping the better."""
    import open3d as o3d

    if len(before) < 30 or len(after) < 30:
        raise ValueError(f"Too few plant points to align ({len(before)} before, {len(after)} after)")
    src, dst = _cloud(before), _cloud(after)
    src_coarse, dst_coarse = src.voxel_down_sample(params.voxel), dst.voxel_down_sample(params.voxel)
    src_fine, dst_fine = src.voxel_down_sample(params.fine_voxel), dst.voxel_down_sample(params.fine_voxel)
    if params.local_first:
        coarse = _icp(src_coarse, dst_coarse, np.eye(4), params.coarse_icp_distance, params)
        local = _icp(src_fine, dst_fine, np.asarray(coarse.transformation), params.icp_distance, params)
        if local.fitness >= params.min_local_fitness and _plausible(np.asarray(local.transformation), params):
            return _result(local, "local")
    reg = o3d.pipelines.registration
    o3d.utility.random.seed(params.seed)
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
    starts = (ransac.transformation, np.eye(4))
    refined = [_icp(src_fine, dst_fine, start, params.icp_distance, params) for start in starts]
    return _result(max(refined, key=lambda icp: (icp.fitness, -icp.inlier_rmse)), "global")


def _icp(src, dst, start: np.ndarray, distance: float, params: RegistrationParams):
    import open3d as o3d

    reg = o3d.pipelines.registration
    change, iterations = params.icp_relative_change, params.icp_iterations
    criteria = reg.ICPConvergenceCriteria(relative_fitness=change, relative_rmse=change, max_iteration=iterations)
    return reg.registration_icp(src, dst, distance, start, reg.TransformationEstimationPointToPoint(), criteria)


def _plausible(transform: np.ndarray, params: RegistrationParams) -> bool:
    turned = rotation_angle_deg(transform[:3, :3])
    return turned <= params.max_rotation_deg and np.linalg.norm(transform[:3, 3]) <= params.max_shift_m


def rotation_angle_deg(rotation: np.ndarray) -> float:
    return float(np.degrees(np.arccos(np.clip((np.trace(rotation) - 1.0) / 2.0, -1.0, 1.0))))


def _result(icp, search: str) -> Registration:
    return Registration(np.asarray(icp.transformation).copy(), float(icp.fitness), float(icp.inlier_rmse), search)


def rigid_error(estimate: np.ndarray, truth: np.ndarray, at: np.ndarray) -> tuple[float, float]:
    """(translation error at point ``at`` in m, rotation error in degrees) between two transforms."""
    angle = rotation_angle_deg(estimate[:3, :3] @ truth[:3, :3].T)
    moved = lambda t: t[:3, :3] @ at + t[:3, 3]  # noqa: E731
    return float(np.linalg.norm(moved(estimate) - moved(truth))), float(angle)
