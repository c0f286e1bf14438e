"""RGB-D cameras for the real robot: colour and depth aligned to the colour image, with intrinsics.

Every camera here returns ``RGBDFrame`` s (uint8 RGB, float32 depth in metres, 0 = no reading) from
``read_rgbd()``; LeRobot's ``read()`` returns the colour image. A *recording* is a directory with
``intrinsics.json`` and, per frame, ``NNNNNN_rgb.png`` and ``NNNNNN_depth.png`` (uint16 millimetres).
"""

from __future__ import annotations

import json
import logging
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
from lerobot.cameras import Camera

from ppg_lerobot.geometry import Intrinsics

from .config_rgbd_camera import RealSenseRGBDCameraConfig, ReplayRGBDCameraConfig

logger = logging.getLogger(__name__)


@dataclass
class RGBDFrame:
    rgb: np.ndarray  # (H, W, 3) uint8
    depth: np.ndarray  # (H, W) float32 metres, 0 = no reading


class RGBDCamera(Camera):
    """What the robot needs of an RGB-D camera; subclasses open a device and grab aligned frames."""

    def __init__(self, config):
        super().__init__(config)
        self.config = config
        self.intrinsics: Intrinsics | None = None

    @property
    def is_connected(self) -> bool:
        return self.intrinsics is not None

    def read_rgbd(self) -> RGBDFrame:
        if not self.is_connected:
            raise ConnectionError(f"{type(self).__name__} is not connected")
        frame = self._grab()
        expected = (self.intrinsics.height, self.intrinsics.width)
        if frame.rgb.shape != (*expected, 3) or frame.depth.shape != expected:
            raise RuntimeError(
                f"{type(self).__name__} returned RGB {frame.rgb.shape} and depth {frame.depth.shape}, "
                f"expected {expected} for both (is depth aligned to colour?)"
            )
        return frame

    def read(self) -> np.ndarray:
        return self.read_rgbd().rgb

    def async_read(self, timeout_ms: float = 200) -> np.ndarray:
        return self.read()

    def _grab(self) -> RGBDFrame:
        raise NotImplementedError


class RealSenseRGBDCamera(RGBDCamera):
    """pyrealsense2 with ``rs.align(rs.stream.color)``: depth resampled into the colour camera."""

    config_class = RealSenseRGBDCameraConfig

    def __init__(self, config: RealSenseRGBDCameraConfig):
        super().__init__(config)
        self._pipeline = None
        self._align = None
        self._depth_scale = 0.0

    @staticmethod
    def _sdk():
        try:
            import pyrealsense2 as rs
        except ImportError as err:
            raise ImportError(
                "The RealSense camera needs pyrealsense2: pip install 'lerobot_robot_ppg[realsense]'"
            ) from err
        return rs

    @staticmethod
    def find_cameras() -> list[dict]:
        rs = RealSenseRGBDCamera._sdk()
        return [
            {
                "type": "ppg_realsense",
                "id": d.get_info(rs.camera_info.serial_number),
                "name": d.get_info(rs.camera_info.name),
            }
            for d in rs.context().query_devices()
        ]

    def connect(self, warmup: bool = True) -> None:
        rs, c = self._sdk(), self.config
        rs_config = rs.config()
        if c.serial_number:
            rs_config.enable_device(c.serial_number)
        rs_config.enable_stream(rs.stream.color, c.width, c.height, rs.format.rgb8, c.fps)
        rs_config.enable_stream(rs.stream.depth, c.width, c.height, rs.format.z16, c.fps)
        pipeline = rs.pipeline()
        try:
            profile = pipeline.start(rs_config)
        except RuntimeError as err:
            which = f"serial {c.serial_number}" if c.serial_number else "any serial"
            raise ConnectionError(
                f"Could not start the RealSense ({which}) at {c.width}x{c.height}@{c.fps}: {err}"
            ) from err
        self._pipeline, self._align = pipeline, rs.align(rs.stream.color)
        self._depth_scale = float(profile.get_device().first_depth_sensor().get_depth_scale())
        color = profile.get_stream(rs.stream.color).as_video_stream_profile().get_intrinsics()
        self.intrinsics = Intrinsics(color.width, color.height, color.fx, color.fy, color.ppx, color.ppy)
        for _ in range(c.warmup_frames if warmup else 0):
            self._grab()
        logger.info("RealSense connected: %s, depth scale %.6f m", self.intrinsics, self._depth_scale)

    def _grab(self) -> RGBDFrame:
        frames = self._align.process(self._pipeline.wait_for_frames(self.config.timeout_ms))
        color, depth = frames.get_color_frame(), frames.get_depth_frame()
        if not color or not depth:
            raise RuntimeError("The RealSense delivered a frame set without colour or depth")
        rgb = np.array(color.get_data(), dtype=np.uint8, copy=True)
        metres = np.asarray(depth.get_data(), dtype=np.float32) * self._depth_scale
        return RGBDFrame(rgb=rgb, depth=metres)

    def disconnect(self) -> None:
        if self._pipeline is not None:
            self._pipeline.stop()
        self._pipeline, self._align, self.intrinsics = None, None, None


class ReplayRGBDCamera(RGBDCamera):
    """Replays a recording (see the module docstring), frame after frame."""

    config_class = ReplayRGBDCameraConfig

    def __init__(self, config: ReplayRGBDCameraConfig):
        super().__init__(config)
        recorded, _ = open_recording(config.path)  # fail at start-up on a bad recording
        self.width, self.height = recorded.width, recorded.height
        self._frames: list[Path] = []
        self._next = 0

    @staticmethod
    def find_cameras() -> list[dict]:
        return []

    def connect(self, warmup: bool = True) -> None:
        self.intrinsics, self._frames = open_recording(self.config.path)
        self._next = 0
        logger.info("Replaying %d RGB-D frames from %s", len(self._frames), self.config.path)

    def _grab(self) -> RGBDFrame:
        if self._next >= len(self._frames):
            if not self.config.loop:
                raise RuntimeError(f"The recording {self.config.path} has no frames left ({len(self._frames)} read)")
            self._next = 0
        frame = read_recorded_frame(self._frames[self._next])
        self._next += 1
        return frame

    def disconnect(self) -> None:
        self.intrinsics, self._frames = None, []


RGBD_CAMERAS = {"ppg_realsense": RealSenseRGBDCamera, "ppg_replay": ReplayRGBDCamera}


def make_rgbd_camera(config, option: str = "--robot.camera.type") -> RGBDCamera:
    """The RGB-D camera of a camera config; ``option`` names the flag in the error for other types."""
    camera_class = RGBD_CAMERAS.get(config.type)
    if camera_class is None:
        raise ValueError(f"{option} must be one of {sorted(RGBD_CAMERAS)}, got {config.type!r}")
    return camera_class(config)


def save_recording(path: str | Path, intrinsics: Intrinsics, frames: list[RGBDFrame]) -> None:
    path = Path(path)
    path.mkdir(parents=True, exist_ok=True)
    (path / "intrinsics.json").write_text(json.dumps(intrinsics.to_dict(), indent=2) + "\n")
    for i, frame in enumerate(frames):
        millimetres = np.clip(np.rint(np.asarray(frame.depth, dtype=np.float64) * 1000.0), 0, 65535).astype(np.uint16)
        cv2.imwrite(str(path / f"{i:06d}_rgb.png"), cv2.cvtColor(frame.rgb, cv2.COLOR_RGB2BGR))
        cv2.imwrite(str(path / f"{i:06d}_depth.png"), millimetres)


def open_recording(path: str | Path) -> tuple[Intrinsics, list[Path]]:
    """The intrinsics of a recording and its frames' stems, refusing an incomplete recording."""
    path = Path(path)
    meta = path / "intrinsics.json"
    if not meta.is_file():
        raise FileNotFoundError(f"{path} is not an RGB-D recording: it has no intrinsics.json")
    try:
        intrinsics = Intrinsics.from_dict(json.loads(meta.read_text()))
    except json.JSONDecodeError as err:
        raise ValueError(f"{meta} is not valid JSON: {err}") from err
    stems = sorted(path.glob("*_rgb.png"))
    if not stems:
        raise ValueError(f"The recording {path} has no frames (*_rgb.png)")
    frames = [p.with_name(p.name[: -len("_rgb.png")]) for p in stems]
    lacking = [f.name for f in frames if not f.with_name(f.name + "_depth.png").is_file()]
    if lacking:
        raise ValueError(f"The recording {path} lacks the depth image of frames {lacking}")
    return intrinsics, frames


def read_recorded_frame(stem: Path) -> RGBDFrame:
    bgr = cv2.imread(str(stem) + "_rgb.png", cv2.IMREAD_COLOR)
    millimetres = cv2.imread(str(stem) + "_depth.png", cv2.IMREAD_UNCHANGED)
    if bgr is None or millimetres is None:
        raise ValueError(f"Recorded frame {stem} is unreadable (truncated or not PNG)")
    if millimetres.dtype != np.uint16 or millimetres.ndim != 2:
        raise ValueError(f"Recorded depth {stem}_depth.png must be 16-bit single-channel millimetres")
    return RGBDFrame(rgb=cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB), depth=millimetres.astype(np.float32) / 1000.0)
