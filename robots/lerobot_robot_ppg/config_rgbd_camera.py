from __future__ import annotations

from dataclasses import dataclass

from lerobot.cameras import CameraConfig


@CameraConfig.register_subclass("ppg_realsense")
@dataclass
class RealSenseRGBDCameraConfig(CameraConfig):
    """An Intel RealSense RGB-D camera (pyrealsense2: ``pip install 'lerobot_robot_ppg[realsense]'``),
    depth aligned to colour by the SDK, intrinsics read from the colour stream."""

    serial_number: str | None = None  # None: the only connected camera
    width: int = 640
    height: int = 480
    fps: int = 30
    warmup_frames: int = 30  # frames dropped at connect while auto-exposure settles
    timeout_ms: int = 5000

    def __post_init__(self):
        if self.width <= 0 or self.height <= 0 or self.fps <= 0:
            raise ValueError(
                f"Camera width, height and fps must be positive, got {self.width}x{self.height}@{self.fps}"
            )


@CameraConfig.register_subclass("ppg_replay")
@dataclass
class ReplayRGBDCameraConfig(CameraConfig):
    """Replays RGB-D frames recorded by ``ppg_lerobot``'s recording format (see ``rgbd_camera``): for
    tests, offline debugging of a calibration, and demos without hardware."""

    path: str = ""  # the recording directory
    loop: bool = True  # start again after the last frame; false: reading past the end is an error

    def __post_init__(self):
        if not self.path:
            raise ValueError("The replay camera needs --robot.camera.path=<recording directory>")
