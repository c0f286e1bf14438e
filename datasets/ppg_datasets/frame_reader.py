"""A run of frames read from a LeRobot dataset as ``[source[i] for i in indices]`` reads them, with each
episode's video streams decoded in one call per stream instead of one per frame.

LeRobot 0.7.1 decodes an item's videos one item at a time (it opens the file, seeks to the keyframe and
decodes up to the frame, for every frame), so labelling a trial of 11 frames opened and sought each stream
11 times: most of ``ppg-label``'s time on the vines. The tabular columns come from one Arrow gather, as in
LeRobot; the frames are dequantized and named as LeRobot's reader does (``test_frame_reader`` compares
the two item for item)."""

from __future__ import annotations

from itertools import groupby

import torch
from lerobot.datasets.utils import shift_timestamps, task_name
from lerobot.datasets.video_utils import (
    convert_image_depth_units,
    decode_video_frames,
    depth_encoder_configs,
    dequantize_depth_frames,
    image_depth_units,
)
from lerobot.utils.import_utils import get_safe_default_video_backend

from .reading import DEPTH_UNIT, RETURN_UINT8


def read_frames(source, indices: list[int]) -> list[dict]:
    """The items at ``indices`` of ``source``: a LeRobotDataset as ``reading.open_dataset`` opens it
    (depth in metres, colour as uint8; no image transforms, delta timestamps or episode filter)."""
    meta = source.meta
    rows = source.hf_dataset[list(indices)]
    items = [{key: rows[key][i] for key in rows} for i in range(len(indices))]
    positions = range(len(items))
    for episode, group in groupby(positions, key=lambda j: int(items[j]["episode_index"])):
        group = list(group)
        timestamps = [float(items[j]["timestamp"]) for j in group]
        for key in meta.video_keys:
            for j, frame in zip(group, _decode(source, episode, key, timestamps), strict=True):
                items[j][key] = frame
    units = image_depth_units(meta)
    for item in items:
        convert_image_depth_units(item, units, DEPTH_UNIT)
        item["task"] = task_name(meta.tasks, item["task_index"])
    return items


def _decode(source, episode: int, key: str, timestamps: list[float]) -> torch.Tensor:
    """One stream's frames at ``timestamps`` of ``episode``, in one call: (N, C, H, W)."""
    meta = source.meta
    offset = meta.episodes[episode][f"videos/{key}/from_timestamp"]
    is_depth = key in meta.depth_keys
    frames = decode_video_frames(
        source.root / meta.get_video_file_path(episode, key),
        shift_timestamps(timestamps, offset),
        source.tolerance_s,
        get_safe_default_video_backend(),
        return_uint8=RETURN_UINT8,
        is_depth=is_depth,
    )
    if is_depth:
        frames = dequantize_depth_frames(frames, depth_encoder_configs(meta)[key], DEPTH_UNIT)
    return frames
