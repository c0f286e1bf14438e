"""What each camera's video holds of the episodes: segments and durations."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

from ..episode_stats import VideoSegment
from .metadata import next_position, session_start
from .survey import RepairError, Survey

if TYPE_CHECKING:
    from lerobot.datasets.utils import DatasetInfo


def video_duration(path: Path) -> float | None:
    from lerobot.datasets.video_utils import get_video_duration_in_s

    if not path.is_file():
        return None
    try:
        return get_video_duration_in_s(path)
    except Exception as err:  # PyAV's errors about a cut or corrupt file
        raise RepairError(f"Cannot read the video {path}: {type(err).__name__}: {err}") from err


def video_segments(
    root: Path, info: DatasetInfo, key: str, start: tuple[int, int], lengths: list[int]
) -> tuple[list[VideoSegment], float]:
    """Where consecutive episodes of ``lengths`` frames are in ``key``'s videos, LeRobot's way: from the
    start of file ``start`` on, each after the last, in the next file once one is full. Stops at the first
    episode a video does not hold; returns the segments and the seconds of video after the last."""
    fps, half_frame = info.fps, 0.5 / info.fps
    position, start_s = start, 0.0

    def path_of(at: tuple[int, int]) -> Path:
        return root / info.video_path.format(video_key=key, chunk_index=at[0], file_index=at[1])

    duration = video_duration(path_of(position))
    segments: list[VideoSegment] = []
    for length in lengths:
        following = next_position(position, info.chunks_size)
        if duration is not None and start_s >= duration - half_frame and path_of(following).is_file():
            position, start_s, duration = following, 0.0, video_duration(path_of(following))
        if duration is None or start_s + length / fps > duration + half_frame:
            break
        segments.append(VideoSegment(path_of(position), position, start_s, start_s + length / fps))
        start_s += length / fps
    return segments, (duration - start_s if duration is not None else 0.0)


def _video_keys(info: DatasetInfo) -> list[str]:
    return [key for key, ft in info.features.items() if ft["dtype"] == "video"]


def held_by_videos(found: Survey) -> tuple[dict[str, list[VideoSegment]], int, dict[str, float]]:
    """Per camera, the video segments of the episodes without metadata; how many of those episodes every
    camera's video holds; and per camera the seconds of video after the last of them."""
    pending = found.episodes[len(found.saved_rows) :]
    segments, unused = {}, {}
    for key in _video_keys(found.info):
        start = session_start(found.saved_rows, f"videos/{key}", found.info.chunks_size)
        segments[key], unused[key] = video_segments(found.root, found.info, key, start, [e.length for e in pending])
    held = min((len(s) for s in segments.values()), default=len(pending))
    return segments, held, unused
