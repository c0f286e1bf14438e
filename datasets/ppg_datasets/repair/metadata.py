"""``meta/episodes/`` rows rebuilt as LeRobot writes them, and ``meta/info.json`` / ``meta/stats.json`` brought in line."""

from __future__ import annotations

import copy
import logging
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pyarrow as pa

from ..episode_stats import TOLERANCE_S, VideoSegment, episode_stats
from ..parquet_recovery import ParquetRecoveryError, recover_row_groups
from .survey import Episode, RepairError, Survey, file_position

if TYPE_CHECKING:
    from lerobot.datasets.utils import DatasetInfo


def next_position(position: tuple[int, int], chunks_size: int) -> tuple[int, int]:
    from lerobot.datasets.utils import update_chunk_file_indices

    return update_chunk_file_indices(position[0], position[1], chunks_size)


def session_start(rows: list[dict], column: str, chunks_size: int) -> tuple[int, int]:
    """Where LeRobot put the first episode without metadata: file 0, or (resuming) the file after the
    last episode's."""
    if not rows:
        return 0, 0
    last = rows[-1]
    return next_position((last[f"{column}/chunk_index"], last[f"{column}/file_index"]), chunks_size)


def _tasks_by_index(root: Path) -> dict[int, str]:
    from lerobot.datasets.io_utils import load_tasks

    try:
        tasks = load_tasks(root)
    except (OSError, pa.ArrowException) as err:
        raise RepairError(f"Cannot repair {root}: meta/tasks.parquet is unreadable ({err})") from err
    return {int(row.task_index): str(task) for task, row in tasks.iterrows()}


def episode_row(
    episode: Episode, tasks: dict[int, str], segments: dict[str, VideoSegment], stats: dict, at: tuple[int, int]
) -> dict:
    """One row of meta/episodes, with LeRobot's columns in its order (DatasetWriter and
    LeRobotDatasetMetadata.save_episode)."""
    from lerobot.utils.utils import flatten_dict

    task_indices = episode.frames.column("task_index").to_pylist()
    row = {
        "episode_index": episode.index,
        "tasks": [tasks[i] for i in dict.fromkeys(task_indices)],
        "length": episode.length,
        "data/chunk_index": episode.data_position[0],
        "data/file_index": episode.data_position[1],
        "dataset_from_index": episode.first_frame,
        "dataset_to_index": episode.first_frame + episode.length,
    }
    for key, segment in segments.items():
        row[f"videos/{key}/chunk_index"] = segment.position[0]
        row[f"videos/{key}/file_index"] = segment.position[1]
        row[f"videos/{key}/from_timestamp"] = segment.start_s
        row[f"videos/{key}/to_timestamp"] = segment.end_s
    row.update(flatten_dict({"stats": stats}))
    row["meta/episodes/chunk_index"], row["meta/episodes/file_index"] = at
    return row


def metadata_table(rows: list[dict]) -> pa.Table:
    """The rows as LeRobot's metadata buffer turns them into a table (numpy arrays become lists)."""
    columns = {
        key: [row[key].tolist() if isinstance(row[key], np.ndarray) else row[key] for row in rows] for key in rows[0]
    }
    return pa.Table.from_pydict(columns)


def _agrees(saved, rebuilt) -> bool:
    if isinstance(rebuilt, float) and isinstance(saved, float):
        return abs(saved - rebuilt) <= TOLERANCE_S
    return saved == rebuilt


def _same_place(saved: dict | None, rebuilt: dict) -> bool:
    """Whether a metadata row LeRobot flushed says what the rebuilt one says, statistics aside."""
    if saved is None or saved.keys() != rebuilt.keys():
        return False
    return all(_agrees(saved[k], rebuilt[k]) for k in rebuilt if not k.startswith("stats/"))


def flushed_rows(root: Path, damaged: list[Path], schema: pa.Schema) -> dict[int, dict]:
    """The metadata rows LeRobot had flushed (every 10 episodes) into a footer-less file, by episode."""
    rows = {}
    for path in damaged:
        try:
            recovered = recover_row_groups(root / path, schema)
        except ParquetRecoveryError as err:
            logger.warning("Not using the episode metadata in %s: %s", path, err)
            continue
        for table in recovered.row_groups:
            rows |= {row["episode_index"]: row for row in table.to_pylist()}
    return rows


def _stats_of_row(row: dict) -> dict:
    from lerobot.datasets.io_utils import cast_stats_to_numpy
    from lerobot.utils.utils import unflatten_dict

    stats = {k.removeprefix("stats/"): v for k, v in row.items() if k.startswith("stats/")}
    return cast_stats_to_numpy(unflatten_dict(stats))


def stats_json(root: Path, all_rows: list[dict], frames: int) -> tuple[dict | None, str]:
    """stats.json's contents to write, or None when the file already covers exactly the kept frames."""
    from lerobot.datasets.compute_stats import aggregate_stats
    from lerobot.datasets.io_utils import load_stats

    saved = load_stats(root)
    if saved is not None and "index" in saved and int(saved["index"]["count"][0]) == frames:
        return None, "kept"
    return aggregate_stats([_stats_of_row(row) for row in all_rows]), "recomputed from the kept episodes"


def _metadata_position(found: Survey) -> tuple[int, int]:
    """Where the rebuilt metadata goes: the footer-less file's place, or the file LeRobot would have opened."""
    if found.damaged_metadata:
        return file_position(found.damaged_metadata[0])
    return session_start(found.saved_rows, "meta/episodes", found.info.chunks_size)


def rebuilt_rows(
    found: Survey, pending: list[Episode], segments: dict[str, list[VideoSegment]]
) -> tuple[list[dict], int]:
    """Metadata rows for the kept episodes without any (the row LeRobot flushed where it agrees, else the
    rebuilt one), and how many are LeRobot's."""
    if not pending:
        return [], 0
    tasks = _tasks_by_index(found.root)
    at = _metadata_position(found)
    rows = []
    for k, episode in enumerate(pending):
        logger.info("Episode %d: %d frames; recomputing its statistics", episode.index, episode.length)
        where = {key: found_segments[k] for key, found_segments in segments.items()}
        try:
            stats = episode_stats(episode.frames, found.info.features, found.info.fps, where)
        except ValueError as err:  # LeRobot's FrameTimestampError: a frame the video does not hold
            raise RepairError(f"Cannot repair {found.root}: episode {episode.index}'s video frames: {err}") from err
        rows.append(episode_row(episode, tasks, where, stats, at))
    flushed = flushed_rows(found.root, found.damaged_metadata, metadata_table(rows).schema)
    as_flushed = [
        flushed.get(row["episode_index"]) if _same_place(flushed.get(row["episode_index"]), row) else None
        for row in rows
    ]
    return [saved or row for saved, row in zip(as_flushed, rows, strict=True)], sum(r is not None for r in as_flushed)


logger = logging.getLogger("ppg_datasets.repair")


def episodes_file(row: dict) -> Path:
    from lerobot.datasets.utils import DEFAULT_EPISODES_PATH

    at = {"chunk_index": row["meta/episodes/chunk_index"], "file_index": row["meta/episodes/file_index"]}
    return Path(DEFAULT_EPISODES_PATH.format(**at))


def reconciled_info(root: Path, info: DatasetInfo, episodes: int, frames: int) -> DatasetInfo | None:
    """info.json with the kept episodes, or None when it already says so."""
    from lerobot.datasets.io_utils import load_tasks

    if info.total_episodes == episodes and info.total_frames == frames:
        return None
    info = copy.deepcopy(info)
    info.total_episodes, info.total_frames = episodes, frames
    info.total_tasks = len(load_tasks(root))
    info.splits = {"train": f"0:{episodes}"}  # as LeRobot's save_episode sets it
    return info
