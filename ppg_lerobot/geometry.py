"""Camera models and the workspace map: the one frame in which all pushes, images and labels meet.

A *workspace map* is a regular grid over the workspace plane (the board for vines, the ground for the
Dracaena). Map pixel (row, col) covers workspace x = x_min + (col + 0.5) * res and
y = y_max - (row + 0.5) * res, so image "up" is workspace +y. Every camera image is resampled onto it:
- ``board`` maps rectify the image by the plane homography of the board (the paper's fronto-parallel
  view for vines);
- ``top_down`` maps splat the point cloud orthographically, keeping the highest point per cell (the
  Dracaena seen from above).
Both produce, per map pixel, the index of the camera pixel that lands there, so any per-pixel camera
channel (colour, height, ground-truth segmentation) is resampled by the same lookup.

Cameras follow the OpenCV convention: x right, y down, z forward, pixel centres at integer coordinates.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import cv2
import numpy as np

# LeRobot depth codecs clip at 0.01 m, so a stored 0 ("no reading") decodes as 0.01 m.
NO_DEPTH_BELOW_M = 0.02
NEAR_PLANE_M = 0.01  # robot parts closer to the camera's lens plane are not drawn into its mask


INTRINSIC_KEYS = ("width", "height", "fx", "fy", "cx", "cy")


def _require_keys(data: dict, keys: tuple[str, ...], what: str) -> None:
    missing = [k for k in keys if k not in data]
    if missing:
        raise ValueError(f"{what} missing {missing}")


@dataclass(frozen=True)
class Intrinsics:
    """A pinhole camera's image size and projection (OpenCV convention)."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float

    @property
    def matrix(self) -> np.ndarray:
        return np.array([[self.fx, 0, self.cx], [0, self.fy, self.cy], [0, 0, 1.0]])

    @property
    def pinhole(self) -> Intrinsics:
        """These intrinsics alone (of a CameraModel: without its pose)."""
        return Intrinsics(**Intrinsics.to_dict(self))

    def camera_model(self, workspace_from_camera: np.ndarray) -> CameraModel:
        return CameraModel(**Intrinsics.to_dict(self), workspace_from_camera=workspace_from_camera)

    def to_dict(self) -> dict:
        return {k: getattr(self, k) for k in INTRINSIC_KEYS}

    @classmethod
    def from_dict(cls, data: dict) -> Intrinsics:
        _require_keys(data, INTRINSIC_KEYS, "Camera intrinsics are")
        return Intrinsics(int(data["width"]), int(data["height"]), *(float(data[k]) for k in INTRINSIC_KEYS[2:]))


@dataclass(frozen=True)
class CameraModel(Intrinsics):
    """A pinhole camera with its pose in the workspace frame."""

    workspace_from_camera: np.ndarray = field(repr=False)

    def __post_init__(self):
        pose = np.asarray(self.workspace_from_camera, dtype=np.float64)
        if pose.shape != (4, 4) or not np.allclose(pose[3], [0, 0, 0, 1]):
            raise ValueError("workspace_from_camera must be a 4x4 homogeneous transform")
        object.__setattr__(self, "workspace_from_camera", pose)

    @property
    def camera_from_workspace(self) -> np.ndarray:
        return np.linalg.inv(self.workspace_from_camera)

    def project(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Workspace points (N, 3) -> pixel coordinates (N, 2) and depth along the optical axis (N,)."""
        cam = transform_points(self.camera_from_workspace, points)
        z = cam[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            uv = np.stack([self.fx * cam[:, 0] / z + self.cx, self.fy * cam[:, 1] / z + self.cy], axis=1)
        return uv, z

    def backproject(self, depth: np.ndarray) -> np.ndarray:
        """Depth image (H, W) in metres -> workspace points (H, W, 3); depth 0 gives meaningless points."""
        v, u = np.mgrid[0 : self.height, 0 : self.width].astype(np.float64)
        z = depth.astype(np.float64)
        cam = np.stack([(u - self.cx) / self.fx * z, (v - self.cy) / self.fy * z, z], axis=-1)
        return transform_points(self.workspace_from_camera, cam.reshape(-1, 3)).reshape(self.height, self.width, 3)

    def to_dict(self) -> dict:
        return {**Intrinsics.to_dict(self), "workspace_from_camera": self.workspace_from_camera.tolist()}

    @classmethod
    def from_dict(cls, data: dict) -> CameraModel:
        _require_keys(data, (*INTRINSIC_KEYS, "workspace_from_camera"), "Camera calibration is")
        return Intrinsics.from_dict(data).camera_model(np.asarray(data["workspace_from_camera"], dtype=np.float64))

    def save(self, path: str | Path) -> None:
        Path(path).write_text(json.dumps(self.to_dict(), indent=2))

    @classmethod
    def load(cls, path: str | Path) -> CameraModel:
        try:
            return cls.from_dict(json.loads(Path(path).read_text()))
        except json.JSONDecodeError as err:
            raise ValueError(f"Camera calibration {path} is not valid JSON: {err}") from err


def transform_points(transform: np.ndarray, points: np.ndarray) -> np.ndarray:
    return points @ transform[:3, :3].T + transform[:3, 3]


@dataclass(frozen=True)
class WorkspaceMap:
    """The grid of the workspace map and how camera images are resampled onto it.

    ``depth_plane`` is the height of a virtual plane above the workspace surface: heights are published
    as positive depths from it (LeRobot depth features must be positive distances).
    """

    x_min: float
    y_min: float
    cols: int
    rows: int
    resolution: float
    projection: Literal["board", "top_down"]
    depth_plane: float = 1.0

    def __post_init__(self):
        if self.projection not in ("board", "top_down"):
            raise ValueError(f"Unknown map projection {self.projection!r}; use 'board' or 'top_down'")

    @property
    def x_max(self) -> float:
        return self.x_min + self.cols * self.resolution

    @property
    def y_max(self) -> float:
        return self.y_min + self.rows * self.resolution

    @property
    def shape(self) -> tuple[int, int]:
        return self.rows, self.cols

    @property
    def pixel_area_cm2(self) -> float:
        return (self.resolution * 100.0) ** 2

    def pixel_of(self, x, y) -> tuple[np.ndarray, np.ndarray]:
        """Continuous (row, col) of workspace points; pixel centres are integers."""
        col = (np.asarray(x) - self.x_min) / self.resolution - 0.5
        row = (self.y_max - np.asarray(y)) / self.resolution - 0.5
        return row, col

    def xy_of(self, row, col) -> tuple[np.ndarray, np.ndarray]:
        x = self.x_min + (np.asarray(col) + 0.5) * self.resolution
        y = self.y_max - (np.asarray(row) + 0.5) * self.resolution
        return x, y

    def cells_of(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Integer (row, col) of the cells that workspace points fall in, and which fall inside the map."""
        col = np.floor((np.asarray(x) - self.x_min) / self.resolution).astype(np.int64)
        row = np.floor((self.y_max - np.asarray(y)) / self.resolution).astype(np.int64)
        inside = (col >= 0) & (col < self.cols) & (row >= 0) & (row < self.rows)
        return row, col, inside

    def pixel_grid_xy(self) -> tuple[np.ndarray, np.ndarray]:
        rows, cols = np.mgrid[0 : self.rows, 0 : self.cols]
        return self.xy_of(rows, cols)

    def rect_mask(self, x_min: float, x_max: float, y_min: float, y_max: float) -> np.ndarray:
        """Map pixels whose centres lie in a workspace rectangle."""
        x, y = self.pixel_grid_xy()
        return (x >= x_min) & (x <= x_max) & (y >= y_min) & (y <= y_max)

    def height_to_depth(self, height: np.ndarray, valid: np.ndarray) -> np.ndarray:
        """Height above the surface (m) -> float32 depth from the virtual plane; 0 where invalid."""
        depth = np.where(valid, self.depth_plane - height, 0.0).astype(np.float32)
        if np.any(valid & (depth < NO_DEPTH_BELOW_M)):
            raise ValueError(f"Heights reach above the virtual depth plane at {self.depth_plane} m; raise depth_plane")
        return depth

    def depth_to_height(self, depth: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Inverse of height_to_depth: returns (height, valid)."""
        depth = np.asarray(depth, dtype=np.float32)
        if depth.ndim == 3 and 1 in (depth.shape[0], depth.shape[-1]):  # (H, W, 1) or (1, H, W)
            depth = depth[..., 0] if depth.shape[-1] == 1 else depth[0]
        if not np.all(np.isfinite(depth)):
            raise ValueError(f"Map depth contains {int((~np.isfinite(depth)).sum())} non-finite values")
        valid = depth >= NO_DEPTH_BELOW_M
        return np.where(valid, self.depth_plane - depth, 0.0).astype(np.float32), valid


@dataclass
class MapImages:
    """One observation as images on the workspace map (``WorkspaceMap``, the grid they share): colour,
    height and which pixels are valid."""

    rgb: np.ndarray  # (rows, cols, 3) uint8
    height: np.ndarray  # (rows, cols) float32 metres above the surface, 0 where invalid
    valid: np.ndarray  # (rows, cols) bool: a depth reading, not occluded by the robot


@dataclass
class MapLookup:
    """For each map pixel, the camera pixel that lands on it (flat index) and whether one does."""

    source: np.ndarray  # (rows, cols) int64
    hit: np.ndarray  # (rows, cols) bool

    def resample(self, channel: np.ndarray, fill=0) -> np.ndarray:
        flat = channel.reshape(-1, *channel.shape[2:])
        out = flat[self.source]
        out[~self.hit] = fill
        return out


def validate_camera_frames(camera: CameraModel, rgb: np.ndarray, depth: np.ndarray) -> np.ndarray:
    """Check an RGB-D pair against its camera; return depth as (H, W) float32 metres."""
    expected = (camera.height, camera.width)
    if rgb is None or depth is None:
        raise ValueError("An observation needs both an RGB and a depth image; one of them is missing")
    if rgb.shape != (*expected, 3) or rgb.dtype != np.uint8:
        raise ValueError(f"RGB image must be uint8 {(*expected, 3)}, got {rgb.dtype} {rgb.shape}")
    depth = np.asarray(depth)
    if depth.ndim == 3 and depth.shape[-1] == 1:
        depth = depth[..., 0]
    if depth.shape != expected:
        raise ValueError(f"Depth image must be {expected}, got {depth.shape}")
    if np.issubdtype(depth.dtype, np.integer):
        depth = depth.astype(np.float32) / 1000.0  # integer depth is millimetres
    depth = depth.astype(np.float32)
    n_nan = int(np.isnan(depth).sum())
    if n_nan:
        raise ValueError(f"Depth image contains NaN at {n_nan} pixels; use 0 for missing readings")
    if np.any(depth < 0) or np.any(np.isinf(depth)):
        raise ValueError("Depth image contains negative or infinite values; use 0 for missing readings")
    return depth


def board_lookup(camera: CameraModel, wmap: WorkspaceMap) -> MapLookup:
    """Rectification by the plane homography of the workspace surface (z = 0)."""
    x, y = wmap.pixel_grid_xy()
    points = np.stack([x.ravel(), y.ravel(), np.zeros(x.size)], axis=1)
    uv, z = camera.project(points)
    u = np.rint(uv[:, 0])
    v = np.rint(uv[:, 1])
    hit = (z > 0) & (u >= 0) & (u < camera.width) & (v >= 0) & (v < camera.height)
    source = np.where(hit, v * camera.width + u, 0).astype(np.int64)
    return MapLookup(source.reshape(wmap.shape), hit.reshape(wmap.shape))


def top_down_lookup(points: np.ndarray, usable: np.ndarray, wmap: WorkspaceMap) -> MapLookup:
    """Orthographic splat: each map cell takes the highest usable point that falls in it (of equally high
    ones, the last in the image). Two scatter-max passes, not a sort: 15 times faster on a camera frame."""
    flat = points.reshape(-1, 3)
    idx = np.flatnonzero(usable.ravel())
    x, y, z = flat[idx, 0], flat[idx, 1], flat[idx, 2]
    row, col, inside = wmap.cells_of(x, y)
    idx, z, cell = idx[inside], z[inside], (row * wmap.cols + col)[inside]
    highest = np.full(wmap.rows * wmap.cols, -np.inf)
    np.maximum.at(highest, cell, z)
    top = z == highest[cell]
    source = np.full(wmap.rows * wmap.cols, -1, dtype=np.int64)
    np.maximum.at(source, cell[top], idx[top])
    hit = source >= 0
    source[~hit] = 0
    return MapLookup(source.reshape(wmap.shape), hit.reshape(wmap.shape))


def make_workspace_maps(
    rgb: np.ndarray,
    depth: np.ndarray,
    camera: CameraModel,
    wmap: WorkspaceMap,
    occluded: np.ndarray | None = None,
    board: MapLookup | None = None,
) -> tuple[MapImages, MapLookup]:
    """Resample an RGB-D frame onto the workspace map.

    ``occluded`` marks camera pixels covered by the robot; they and pixels without depth are invalid.
    ``board`` is a precomputed ``board_lookup`` (it depends only on the camera and the map).
    Returns the maps and the lookup, so that other camera channels can follow the same resampling.
    """
    depth = validate_camera_frames(camera, rgb, depth)
    usable = depth > 0
    if occluded is not None:
        usable &= ~occluded
    points = camera.backproject(depth)
    height_cam = points[..., 2].astype(np.float32)
    if wmap.projection == "board":
        lookup = board if board is not None else board_lookup(camera, wmap)
    else:
        lookup = top_down_lookup(points, usable, wmap)
    valid = lookup.resample(usable, fill=False)
    rgb_map = lookup.resample(rgb)
    height_map = np.where(valid, lookup.resample(height_cam), 0.0).astype(np.float32)
    return MapImages(rgb=rgb_map, height=height_map, valid=valid), lookup


def capsule_footprint(
    camera: CameraModel, start: np.ndarray, end: np.ndarray, radius: float, margin_px: int = 3
) -> np.ndarray:
    """Camera pixels covered by a capsule (workspace endpoints, radius) with a safety margin.

    The robot knows its own pose and shape, so this is how it masks itself out of an image.
    """
    mask = np.zeros((camera.height, camera.width), dtype=np.uint8)
    # Parts nearer than 1 cm to the lens plane are left out: their projection runs off to infinity (and
    # OpenCV refuses such brushes). A robot that close to the lens hides the whole image anyway.
    max_px = int(np.hypot(camera.width, camera.height))
    n = max(2, int(np.linalg.norm(np.asarray(end) - np.asarray(start)) / max(radius, 1e-3)) + 1)
    axis = np.linspace(start, end, n)
    uv, z = camera.project(axis)
    for (u, v), depth in zip(uv, z, strict=True):
        if depth < NEAR_PLANE_M:
            continue
        r_px = min(int(np.ceil(camera.fx * radius / depth)) + margin_px, max_px)
        cv2.circle(mask, (int(round(u)), int(round(v))), r_px, 1, thickness=-1)
    for (u0, v0), (u1, v1), depth in zip(uv[:-1], uv[1:], z[1:], strict=True):
        if depth < NEAR_PLANE_M:
            continue
        width = min(2 * (int(np.ceil(camera.fx * radius / depth)) + margin_px), max_px)
        cv2.line(mask, (int(round(u0)), int(round(v0))), (int(round(u1)), int(round(v1))), 1, thickness=width)
    return mask.astype(bool)


def fill_polygons(wmap: WorkspaceMap, polygons: list[list[tuple[float, float]]]) -> np.ndarray:
    """The map pixels inside any of ``polygons`` (workspace x, y in metres)."""
    mask = np.zeros(wmap.shape, dtype=np.uint8)
    for polygon in polygons:
        xy = np.asarray(polygon, dtype=np.float64)
        row, col = wmap.pixel_of(xy[:, 0], xy[:, 1])
        cv2.fillPoly(mask, [np.round(np.stack([col, row], 1)).astype(np.int32)], 1)
    return mask.astype(bool)
