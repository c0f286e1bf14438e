"""An episode's statistics as LeRobot computes them when it saves the episode, recomputed afterwards from
what the recording holds: the episode's frames in the data parquet and its stretch of each video.

LeRobot computes them with ``compute_episode_stats`` from the episode buffer: numeric columns as arrays,
cameras as the paths of the frames it wrote before encoding them (of which it reads only the frames
``sample_indices`` picks). Here the numeric columns are rebuilt the way the buffer held them and the
sampled frames are decoded from the video and written as the same PNG (colour) or TIFF (depth) files, so
LeRobot's own code computes the numbers. Numeric statistics come out the same; video ones differ a little,
since the video is lossy and LeRobot read the frames before encoding.
"""

import tempfile
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow as pa

TOLERANCE_S = 1e-4  # LeRobotDataset's default: a decoded frame must be this close to its timestamp
DECODE_BATCH = 16  # timestamps per decode call: pyav holds every frame between the first and the last
SKIPPED_DTYPES = ("video", "image", "string", "language")  # not numeric columns


@dataclass(frozen=True)
class VideoSegment:
    """Where an episode's frames are in one camera's concatenated video."""

    path: Path
    position: tuple[int, int]  # chunk, file
    start_s: float
    end_s: float


class SampledFrames(Sequence[str]):
    """An episode's frame paths, of which only the frames LeRobot's ``sample_images`` reads exist."""

    def __init__(self, length: int, paths: dict[int, str]):
        self._length = length
        self._paths = paths

    def __len__(self) -> int:
        return self._length

    def __getitem__(self, index):
        if isinstance(index, slice):
            raise TypeError("SampledFrames holds single frames only")
        if index not in self._paths:
            raise LookupError(f"frame {index} was not sampled: LeRobot's sample_indices changed")
        return self._paths[index]


def numeric_columns(frames: pa.Table, features: dict, fps: int) -> dict[str, np.ndarray]:
    """The numeric columns as LeRobot's episode buffer holds them when it computes the statistics."""
    from datasets.table import InMemoryTable

    import datasets

    keys = [key for key, ft in features.items() if ft["dtype"] not in SKIPPED_DTYPES]
    table = frames.select(keys).replace_schema_metadata(None)  # the full schema's features name other columns
    arrays = datasets.Dataset(InMemoryTable(table)).with_format("numpy")[:]
    # the buffer holds frame_index / fps in float64; the parquet stores it as float32
    arrays["timestamp"] = arrays["frame_index"] / fps
    return {key: np.asarray(arrays[key]) for key in keys}


def _decoded(segment: VideoSegment, indices: list[int], fps: int, feature: dict, depth_encoder) -> np.ndarray:
    """Frames ``indices`` of the episode from its video segment, channels first: uint8 colour, or (with
    the recording's ``depth_encoder``) depth in the unit the recording stored (``info.depth_unit``)."""
    from lerobot.datasets.depth_utils import dequantize_depth
    from lerobot.datasets.video_utils import decode_video_frames

    timestamps = [segment.start_s + i / fps for i in indices]
    frames = decode_video_frames(
        segment.path, timestamps, TOLERANCE_S, backend="pyav", return_uint8=True, is_depth=depth_encoder is not None
    ).numpy()
    if depth_encoder is None:
        return frames
    return dequantize_depth(
        frames,
        depth_min=depth_encoder.depth_min,
        depth_max=depth_encoder.depth_max,
        shift=depth_encoder.shift,
        use_log=depth_encoder.use_log,
        output_unit=feature["info"].get("depth_unit", "m"),
        output_tensor=False,
    )


def video_frames(key: str, feature: dict, segment: VideoSegment, length: int, fps: int, scratch: Path):
    """The sampled frames of an episode's video segment, written as LeRobot writes frames to encode."""
    from lerobot.configs import DepthEncoderConfig
    from lerobot.datasets.compute_stats import sample_indices
    from lerobot.datasets.image_writer import write_image

    info = feature.get("info") or {}
    depth_encoder = DepthEncoderConfig.from_video_info(info) if info.get("is_depth_map") else None
    suffix = ".png" if depth_encoder is None else ".tiff"
    folder = scratch / key
    folder.mkdir(parents=True, exist_ok=True)
    paths = {}
    indices = sample_indices(length)
    for start in range(0, len(indices), DECODE_BATCH):
        batch = indices[start : start + DECODE_BATCH]
        for index, frame in zip(batch, _decoded(segment, batch, fps, feature, depth_encoder), strict=True):
            path = folder / f"frame-{index:06d}{suffix}"
            write_image(frame, path)
            paths[index] = str(path)
    return SampledFrames(length, paths)


def image_frames(key: str, column: pa.ChunkedArray, scratch: Path) -> SampledFrames:
    """The sampled frames of an image feature (stored in the parquet as encoded files), written back out."""
    from lerobot.datasets.compute_stats import sample_indices

    folder = scratch / key
    folder.mkdir(parents=True, exist_ok=True)
    paths = {}
    for index in sample_indices(len(column)):
        image = column[index].as_py()
        suffix = Path(image.get("path") or "frame.png").suffix or ".png"
        path = folder / f"frame-{index:06d}{suffix}"
        path.write_bytes(image["bytes"])
        paths[index] = str(path)
    return SampledFrames(len(column), paths)


def episode_stats(frames: pa.Table, features: dict, fps: int, segments: dict[str, VideoSegment]) -> dict:
    """``compute_episode_stats`` over one episode: ``frames`` its rows of the data parquet, ``segments``
    its stretch of each camera's video."""
    from lerobot.datasets.compute_stats import compute_episode_stats

    with tempfile.TemporaryDirectory(prefix="ppg-episode-stats-") as scratch:
        data: dict = {}
        numeric = numeric_columns(frames, features, fps)
        for key, feature in features.items():  # in feature order, as the buffer (and so the metadata) has them
            if feature["dtype"] == "video":
                data[key] = video_frames(key, feature, segments[key], len(frames), fps, Path(scratch))
            elif feature["dtype"] == "image":
                data[key] = image_frames(key, frames.column(key), Path(scratch))
            elif key in numeric:
                data[key] = numeric[key]
        return compute_episode_stats(data, features)
