"""The pyrealsense2 SDK boundary, replaying a recording: what RealSenseRGBDCamera calls, nothing more.

Depth comes in device units of DEPTH_SCALE metres (as a D400's z16 stream), colour as rgb8, and frames
only come out of ``align.process``: the camera must ask the SDK to align depth to colour.
"""

import numpy as np
from lerobot_robot_ppg.rgbd_camera import open_recording, read_recorded_frame

DEPTH_SCALE = 0.0005  # half-millimetre units: a camera that ignores the scale reads depth 2x too far
RECORDING = None  # set by the test: the directory replayed
calls = {"aligned": 0, "unaligned_reads": 0, "started": None}


class stream:
    color = "color"
    depth = "depth"


class format:
    rgb8 = "rgb8"
    z16 = "z16"


class camera_info:
    serial_number = "serial_number"
    name = "name"


class _Data:
    def __init__(self, array):
        self.array = array

    def get_data(self):
        return self.array

    def __bool__(self):
        return self.array is not None


class _Intrinsics:
    def __init__(self, i):
        self.width, self.height, self.fx, self.fy, self.ppx, self.ppy = i.width, i.height, i.fx, i.fy, i.cx, i.cy


class _Profile:
    def __init__(self, intrinsics):
        self._intrinsics = intrinsics

    def get_device(self):
        return self

    def first_depth_sensor(self):
        return self

    def get_depth_scale(self):
        return DEPTH_SCALE

    def get_stream(self, which):
        assert which == stream.color, "intrinsics must come from the colour stream (depth is aligned to it)"
        return self

    def as_video_stream_profile(self):
        return self

    def get_intrinsics(self):
        return _Intrinsics(self._intrinsics)


class _FrameSet:
    def __init__(self, frame, aligned):
        self.frame, self.aligned = frame, aligned

    def get_color_frame(self):
        return _Data(self.frame.rgb)

    def get_depth_frame(self):
        if not self.aligned:
            calls["unaligned_reads"] += 1
            return _Data(np.zeros((3, 3), np.uint16))  # the raw depth stream has another geometry
        return _Data(np.rint(self.frame.depth / DEPTH_SCALE).astype(np.uint16))


class config:
    def __init__(self):
        self.streams, self.serial = [], None

    def enable_device(self, serial):
        self.serial = serial

    def enable_stream(self, which, width, height, fmt, fps):
        self.streams.append((which, width, height, fmt, fps))


class pipeline:
    def start(self, cfg):
        intrinsics, self.stems = open_recording(RECORDING)
        for which, width, height, _, _ in cfg.streams:
            if (width, height) != (intrinsics.width, intrinsics.height):
                raise RuntimeError(f"Couldn't resolve requests: {which} {width}x{height}")
        calls["started"] = cfg.streams
        self.next = 0
        return _Profile(intrinsics)

    def wait_for_frames(self, timeout_ms=5000):
        frame = read_recorded_frame(self.stems[self.next % len(self.stems)])
        self.next += 1
        return _FrameSet(frame, aligned=False)

    def stop(self):
        calls["started"] = None


class align:
    def __init__(self, to):
        assert to == stream.color
        self.to = to

    def process(self, frames):
        calls["aligned"] += 1
        return _FrameSet(frames.frame, aligned=True)


class context:
    def query_devices(self):
        return []
