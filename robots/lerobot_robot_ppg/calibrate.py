"""Calibration commands of the Franka set-up (see docs/franka.md for the procedure).

- ``ppg-franka-calibrate``: workspace frame <-> robot base, from the tool tip touching marks of known
  workspace coordinates on the board (vines) or the ground (Dracaena); writes the calibration file.
- ``ppg-camera-capture``: records RGB-D frames of a camera in the replay format.
- ``ppg-camera-calibrate``: the camera's pose in the workspace frame, from the pixels of the same marks
  in a captured frame (planar PnP); updates ``workspace_from_camera`` in the calibration file.
"""

import logging
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import draccus
import numpy as np
from lerobot.cameras import CameraConfig

from ppg_lerobot.arm import ArmCalibration, Envelope, fit_rigid_transform, rms
from ppg_lerobot.cli import user_errors_exit_cleanly

from .config_rgbd_camera import RealSenseRGBDCameraConfig
from .franka_arm import Dynamics, FrankaArm
from .rgbd_camera import make_rgbd_camera, open_recording, save_recording

logger = logging.getLogger(__name__)
MAX_RMS_M = 0.003  # a fit worse than this means a mis-touched mark or wrong coordinates


@dataclass
class ArmCalibrationConfig:
    output: str = ""  # the calibration file to write (its camera pose is kept if it exists)
    plant: str = "vines"
    points: list[list[float]] = field(default_factory=list)  # the marks' workspace [x, y] (on the surface, m)
    # The tip positions in the base frame, measured elsewhere; empty: touch each mark with the arm now
    base_points: list[list[float]] = field(default_factory=list)
    robot_ip: str = "172.16.0.2"
    realtime: bool = True
    tip_in_ee: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    envelope_min: list[float] = field(default_factory=list)
    envelope_max: list[float] = field(default_factory=list)
    home: list[float] = field(default_factory=list)
    tool_yaw: float = 0.0
    max_rms_m: float = MAX_RMS_M


def touch_marks(cfg: ArmCalibrationConfig, workspace_points: np.ndarray) -> np.ndarray:
    """The tool tip (base frame) at each mark, read from the arm after the user guides it there."""
    # a provisional calibration (identity frame) only to read the tip through tip_in_ee
    probe = ArmCalibration(cfg.plant, np.eye(4), Envelope([-10, -10, -10], [10, 10, 10]), [0, 0, 0], cfg.tip_in_ee)
    arm = FrankaArm(cfg.robot_ip, probe, Dynamics(), cfg.realtime, tolerance_m=1.0)
    arm.connect(check_envelope=False)  # reading only: nothing is commanded
    touched = []
    for x, y, _ in workspace_points:
        input(f"Guide the tool tip onto the mark at workspace ({x:.3f}, {y:.3f}) m, then press Enter ")
        touched.append(arm.tip())
        logger.info("  tip at %s m (base frame)", np.round(touched[-1], 4).tolist())
    arm.disconnect()
    return np.array(touched)


@user_errors_exit_cleanly
@draccus.wrap()
def calibrate_arm(cfg: ArmCalibrationConfig) -> None:
    logging.basicConfig(level=logging.INFO, format="%(message)s", force=True)
    if not cfg.output or not cfg.envelope_min or not cfg.envelope_max or not cfg.home:
        raise ValueError("--output, --envelope_min, --envelope_max and --home are required")
    surface = np.array([[*p, 0.0] for p in cfg.points], dtype=np.float64).reshape(-1, 3)
    if len(surface) < 3 or np.asarray(cfg.points).shape[-1] != 2:
        raise ValueError(f"--points needs at least 3 marks [x, y] on the surface, got {cfg.points}")
    envelope = Envelope(cfg.envelope_min, cfg.envelope_max)
    envelope.check(np.asarray(cfg.home), "--home")  # before the user touches any mark
    base = np.asarray(cfg.base_points, dtype=np.float64) if cfg.base_points else touch_marks(cfg, surface)
    if base.shape != surface.shape:
        raise ValueError(f"--base_points needs one [x, y, z] per mark ({len(surface)}), got shape {base.shape}")
    base_from_workspace, residuals = fit_rigid_transform(surface, base)
    error = rms(residuals)
    logger.info("Fit RMS %.2f mm; per mark %s mm", error * 1000, np.round(residuals * 1000, 2).tolist())
    if error > cfg.max_rms_m:
        raise ValueError(
            f"The fit's RMS {error * 1000:.1f} mm exceeds {cfg.max_rms_m * 1000:.1f} mm: re-touch the marks"
        )
    output = Path(cfg.output)
    earlier = ArmCalibration.load(output) if output.is_file() else None  # its camera pose and contact limits stay
    calibration = ArmCalibration(
        cfg.plant,
        base_from_workspace,
        envelope,
        np.asarray(cfg.home),
        np.asarray(cfg.tip_in_ee),
        cfg.tool_yaw,
        None if earlier is None else earlier.workspace_from_camera,
        None if earlier is None or earlier.plant != cfg.plant else earlier.contact_limits,
    )
    output.parent.mkdir(parents=True, exist_ok=True)
    calibration.save(output)
    logger.info(
        "Contact limits, sent to the arm at connect (contact_limits in the file): %s",
        calibration.contact_limits.describe(),
    )
    logger.info("Wrote %s", output)


@dataclass
class CaptureConfig:
    camera: CameraConfig = field(default_factory=RealSenseRGBDCameraConfig)
    output_dir: str = ""
    frames: int = 1


@user_errors_exit_cleanly
@draccus.wrap()
def capture(cfg: CaptureConfig) -> None:
    logging.basicConfig(level=logging.INFO, format="%(message)s", force=True)
    if not cfg.output_dir:
        raise ValueError("--output_dir is required")
    camera = make_rgbd_camera(cfg.camera, "--camera.type")
    camera.connect()
    try:
        save_recording(cfg.output_dir, camera.intrinsics, [camera.read_rgbd() for _ in range(cfg.frames)])
    finally:
        camera.disconnect()
    logger.info("Wrote %d frames to %s", cfg.frames, cfg.output_dir)


@dataclass
class CameraCalibrationConfig:
    calibration: str = ""  # the calibration file whose workspace_from_camera is set
    recording: str = ""  # frames of the camera (ppg-camera-capture); only its intrinsics are used
    points: list[list[float]] = field(default_factory=list)  # marks' workspace [x, y] on the surface (m)
    pixels: list[list[float]] = field(default_factory=list)  # the same marks' [u, v] in the colour image
    max_rms_px: float = 2.0


def camera_pose(points: np.ndarray, pixels: np.ndarray, intrinsics) -> tuple[np.ndarray, float]:
    """workspace_from_camera from >= 4 marks on the surface plane, and the reprojection RMS (px)."""
    points = np.array([[*p, 0.0] for p in points], dtype=np.float64)
    pixels = np.asarray(pixels, dtype=np.float64)
    if len(points) < 4 or pixels.shape != (len(points), 2):
        raise ValueError(
            f"Need at least 4 marks with one [u, v] pixel each, got {len(points)} marks, pixels {pixels.shape}"
        )
    k = intrinsics.matrix
    ok, rvec, tvec = cv2.solvePnP(points, pixels, k, None, flags=cv2.SOLVEPNP_IPPE)
    if not ok:
        raise ValueError("PnP found no camera pose for these marks")
    projected, _ = cv2.projectPoints(points, rvec, tvec, k, None)
    reprojection = rms(np.linalg.norm(projected[:, 0] - pixels, axis=1))
    camera_from_workspace = np.eye(4)
    camera_from_workspace[:3, :3] = cv2.Rodrigues(rvec)[0]
    camera_from_workspace[:3, 3] = tvec[:, 0]
    return np.linalg.inv(camera_from_workspace), reprojection


@user_errors_exit_cleanly
@draccus.wrap()
def calibrate_camera(cfg: CameraCalibrationConfig) -> None:
    logging.basicConfig(level=logging.INFO, format="%(message)s", force=True)
    if not cfg.calibration or not cfg.recording:
        raise ValueError("--calibration and --recording are required")
    intrinsics, _ = open_recording(cfg.recording)
    pose, error = camera_pose(np.asarray(cfg.points), np.asarray(cfg.pixels), intrinsics)
    logger.info("Camera at %s m (workspace frame), reprojection RMS %.2f px", np.round(pose[:3, 3], 4).tolist(), error)
    if error > cfg.max_rms_px:
        raise ValueError(f"Reprojection RMS {error:.1f} px exceeds {cfg.max_rms_px} px: check the marks' pixels")
    calibration = ArmCalibration.load(cfg.calibration)
    ArmCalibration.from_dict({**calibration.to_dict(), "workspace_from_camera": pose.tolist()}).save(cfg.calibration)
    logger.info("Updated workspace_from_camera in %s", cfg.calibration)
