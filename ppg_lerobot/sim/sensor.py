"""A depth camera's errors, laid over the simulator's exact RGB-D frames.

The paper watches the plants with a Kinect (the vines from 0.95 m, the Dracaena from 1.45 m above). The
model follows published characterisations:

- Axial depth noise grows with range and with the surface's incidence angle: Kinect v2,
  sigma_z[mm] = 1.5 - 0.5 z + 0.3 z^2 + 0.1 z^1.5 theta^2 / (pi/2 - theta)^2 (Fankhauser et al.,
  "Kinect v2 for mobile robot navigation: evaluation and modeling", ICAR 2015); the RealSense D435's
  sigma_z[m] = 0.001063 + 0.0007278 z + 0.003949 z^2 (Ahn et al., "Analysis and noise modeling of the
  Intel RealSense D435 for mobile robots", UR 2019) is the alternative.
- No depth at depth discontinuities: a time-of-flight camera mixes foreground and background there
  ("flying pixels", Tolgyessy et al., Sensors 21(2):413, 2021; Microsoft's Azure Kinect depth camera
  documentation), and BlenderProc's Azure Kinect model drops a pixel whose 3x3 depth range is large.
- No depth on thin structures (stems, leaf edges): parts of the foreground a few pixels wide vanish,
  as users report for wires and thin tubes on the D4xx (librealsense issues #5477, #4390).
- Colour: per-pixel Gaussian noise, and per-frame exposure and white-balance gains (the ranges of
  LeRobot's and robosuite's colour randomisation; no sim-to-real paper gives per-pixel figures).

Each frame draws its errors from its own generator, so a recording stays reproducible from its seed.
"""

import math
from dataclasses import dataclass

import cv2
import numpy as np


def kinect_v2_sigma_m(z: np.ndarray, theta: np.ndarray) -> np.ndarray:
    angle = theta**2 / np.maximum(math.pi / 2 - theta, 1e-3) ** 2
    return (1.5 - 0.5 * z + 0.3 * z**2 + 0.1 * z**1.5 * angle) / 1000.0


def d435_sigma_m(z: np.ndarray, theta: np.ndarray) -> np.ndarray:
    return 0.001063 + 0.0007278 * z + 0.003949 * z**2


DEPTH_NOISE_MODELS = {"kinect_v2": kinect_v2_sigma_m, "d435": d435_sigma_m}


@dataclass
class SensorConfig:
    """The camera's errors (``--robot.sim.sensor.*``); ``enabled=false`` gives the exact frames. On by
    default in SensorConfig itself, not only in SimConfig's default: draccus builds a nested config that
    is partly set on the command line (``--robot.sim.plant=...``) from its class defaults."""

    enabled: bool = True
    depth_model: str = "kinect_v2"  # kinect_v2 | d435: axial noise against range and incidence angle
    edge_jump_m: float = 0.03  # a 3x3 depth range above this is a discontinuity
    edge_dropout: float = 0.5  # the share of discontinuity pixels without depth
    thin_px: int = 2  # foreground parts at most this wide (px) lose their depth
    rgb_sigma: float = 2.0  # per-pixel colour noise (of 255)
    exposure_jitter: float = 0.05  # per-frame brightness gain ~ N(1, this)
    white_balance_jitter: float = 0.03  # per-frame per-channel gain ~ N(1, this)

    def __post_init__(self):
        if self.depth_model not in DEPTH_NOISE_MODELS:
            raise ValueError(
                f"Unknown depth noise model {self.depth_model!r}; choose one of {sorted(DEPTH_NOISE_MODELS)}"
            )
        for name in ("edge_jump_m", "rgb_sigma", "exposure_jitter", "white_balance_jitter"):
            if getattr(self, name) < 0:
                raise ValueError(f"sensor.{name} must not be negative, got {getattr(self, name)}")
        if not 0.0 <= self.edge_dropout <= 1.0:
            raise ValueError(f"sensor.edge_dropout must be in [0, 1], got {self.edge_dropout}")
        if self.thin_px < 0:
            raise ValueError(f"sensor.thin_px must not be negative, got {self.thin_px}")


MAX_INCIDENCE_RAD = math.radians(80)  # the range the angle terms were fitted over; edges are dropped instead


def incidence_angle(depth: np.ndarray, focal_px: float) -> np.ndarray:
    """The angle between each pixel's surface normal and the viewing ray (rad), from depth gradients."""
    dz_du, dz_dv = np.gradient(depth.astype(np.float64))
    metres_per_px = np.maximum(depth, 1e-6) / focal_px
    slope = np.hypot(dz_du, dz_dv) / metres_per_px
    return np.minimum(np.arctan(slope), MAX_INCIDENCE_RAD)


def discontinuities(depth: np.ndarray, jump_m: float) -> np.ndarray:
    kernel = np.ones((3, 3), np.uint8)
    valid = depth > 0
    filled = np.where(valid, depth, 0).astype(np.float32)
    highest = cv2.dilate(filled, kernel)
    lowest = cv2.erode(np.where(valid, depth, np.float32(1e6)).astype(np.float32), kernel)
    return valid & (highest - lowest > jump_m)


def thin_foreground(depth: np.ndarray, jump_m: float, width_px: int) -> np.ndarray:
    """Pixels of structures standing in front of their surroundings and at most ``width_px`` wide."""
    if width_px == 0:
        return np.zeros(depth.shape, dtype=bool)
    size = 2 * width_px + 3
    background = cv2.dilate(depth.astype(np.float32), np.ones((size, size), np.uint8))
    foreground = ((depth > 0) & (background - depth > jump_m)).astype(np.uint8)
    opened = cv2.morphologyEx(foreground, cv2.MORPH_OPEN, np.ones((width_px + 1, width_px + 1), np.uint8))
    return (foreground > 0) & (opened == 0)


def apply_sensor(
    config: SensorConfig, rgb: np.ndarray, depth: np.ndarray, focal_px: float, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """The frame as the modelled camera delivers it: depth in metres (0: no depth), RGB uint8."""
    valid = depth > 0
    theta = incidence_angle(depth, focal_px)
    sigma = DEPTH_NOISE_MODELS[config.depth_model](depth, theta)
    noisy = depth + rng.normal(size=depth.shape) * sigma
    dropped = discontinuities(depth, config.edge_jump_m) & (rng.random(depth.shape) < config.edge_dropout)
    dropped |= thin_foreground(depth, config.edge_jump_m, config.thin_px)
    noisy = np.where(valid & ~dropped, noisy, 0.0).astype(np.float32)

    gains = rng.normal(1.0, config.exposure_jitter) * rng.normal(1.0, config.white_balance_jitter, size=3)
    colour = rgb.astype(np.float32) * gains + rng.normal(0.0, config.rgb_sigma, size=rgb.shape)
    return np.clip(np.rint(colour), 0, 255).astype(np.uint8), noisy
