"""What a killed recording holds: its data files, the episodes complete in them, and its intact metadata."""

from __future__ import annotations

import itertools
import json
import re
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from ..parquet_recovery import ParquetRecoveryError, has_footer, recover_row_groups

if TYPE_CHECKING:
    from lerobot.datasets.utils import DatasetInfo

POSITION = re.compile(r"chunk-(\d+)/file-(\d+)\.\w+$")


FRAME_COLUMNS = ("episode_index", "frame_index", "index", "timestamp", "task_index")


class RepairError(ValueError):
    """A recording that cannot be repaired."""


@dataclass
class DataFile:
    """One data parquet file and its row groups (recovered when it had no footer)."""

    path: Path  # relative to the root
    position: tuple[int, int]  # chunk, file
    row_groups: list[pa.Table]
    cut_bytes: int | None = None  # None: it had its footer; else the bytes of a cut row group dropped


@dataclass
class Episode:
    """A finished episode's frames, as the data holds them."""

    index: int
    frames: pa.Table
    data_position: tuple[int, int]
    first_frame: int  # global index (dataset_from_index)

    @property
    def length(self) -> int:
        return self.frames.num_rows


@dataclass
class Survey:
    """What a killed recording holds on disk."""

    root: Path
    damage: str  # what shows it was killed mid-write
    info: DatasetInfo  # meta/info.json
    data_schema: pa.Schema  # the data parquet's
    data_files: list[DataFile]
    episodes: list[Episode]  # the consistent episodes in the data, in order
    data_problem: str | None  # what ends them before the data does
    saved_rows: list[dict]  # episode metadata in files with a footer (episodes 0..len-1)
    damaged_metadata: list[Path]  # footer-less episode metadata files


def file_position(path: Path) -> tuple[int, int]:
    match = POSITION.search(path.as_posix())
    if match is None:
        raise RepairError(f"unexpected file name {path}")
    return int(match.group(1)), int(match.group(2))


def parquet_files(root: Path, folder: str) -> list[Path]:
    """``folder/chunk-*/file-*.parquet`` under the root, in chunk and file order (relative paths)."""
    return sorted((p.relative_to(root) for p in (root / folder).glob("chunk-*/file-*.parquet")), key=file_position)


def data_schema(features: dict) -> pa.Schema:
    """The arrow schema LeRobot writes the data parquet with for ``features``."""
    from lerobot.datasets.feature_utils import get_hf_features_from_features

    return get_hf_features_from_features(features).arrow_schema


def read_data_files(root: Path, schema: pa.Schema) -> list[DataFile]:
    files = []
    for path in parquet_files(root, "data"):
        if has_footer(root / path):
            parquet = pq.ParquetFile(root / path)
            tables = [parquet.read_row_group(i) for i in range(parquet.num_row_groups)]
            files.append(DataFile(path, file_position(path), tables))
            continue
        try:
            recovered = recover_row_groups(root / path, schema)
        except ParquetRecoveryError as err:
            raise RepairError(f"Cannot repair {root}: {err}") from err
        files.append(DataFile(path, file_position(path), recovered.row_groups, recovered.cut_bytes))
    return files


def _episode_problem(frames: pa.Table, expected_index: int, first_frame: int, fps: int) -> str | None:
    """What is wrong with one episode's rows, or None: the columns LeRobot numbers them by must agree."""
    columns = {key: frames.column(key).to_numpy() for key in FRAME_COLUMNS}
    count = frames.num_rows
    if columns["episode_index"][0] != expected_index:
        return f"episode {columns['episode_index'][0]} follows episode {expected_index - 1}"
    if not np.array_equal(columns["frame_index"], np.arange(count)):
        return f"episode {expected_index}'s frame_index does not run 0..{count - 1}"
    if not np.array_equal(columns["index"], np.arange(first_frame, first_frame + count)):
        return f"episode {expected_index}'s index does not run {first_frame}..{first_frame + count - 1}"
    if not np.array_equal(columns["timestamp"], (columns["frame_index"] / fps).astype(np.float32)):
        return f"episode {expected_index}'s timestamps are not frame_index / fps"
    return None


def _runs(table: pa.Table) -> list[pa.Table]:
    """``table`` split where episode_index changes (LeRobot writes each episode's rows together)."""
    episodes = table.column("episode_index").to_numpy()
    starts = [0, *np.flatnonzero(np.diff(episodes)) + 1, len(episodes)]
    return [table.slice(a, b - a) for a, b in itertools.pairwise(starts) if b > a]


def split_episodes(data_files: list[DataFile], fps: int) -> tuple[list[Episode], str | None]:
    """The episodes in the data, up to the first that is inconsistent, and what is wrong with that one."""
    episodes: list[Episode] = []
    first_frame = 0
    for data_file in data_files:
        if not data_file.row_groups:
            continue
        for frames in _runs(pa.concat_tables(data_file.row_groups)):
            problem = _episode_problem(frames, len(episodes), first_frame, fps)
            if problem is not None:
                return episodes, f"{data_file.path}: {problem}"
            episodes.append(Episode(len(episodes), frames, data_file.position, first_frame))
            first_frame += frames.num_rows
    return episodes, None


def intact_metadata(root: Path) -> tuple[list[dict], list[Path]]:
    """The episode metadata rows of the files that have their footer, and the files that do not."""
    rows, damaged = [], []
    for path in parquet_files(root, "meta/episodes"):
        if has_footer(root / path):
            rows += pq.read_table(root / path).to_pylist()
        else:
            damaged.append(path)
    return rows, damaged


def check_root(root: Path) -> None:
    if not str(root) or str(root) == ".":
        raise ValueError("--root is required: the recording's folder (lerobot-record's --dataset.root)")
    if not root.is_dir():
        raise FileNotFoundError(f"No recording at {root}; pass the folder lerobot-record wrote (--dataset.root)")
    if not (root / "meta" / "info.json").is_file():
        raise FileNotFoundError(f"No LeRobot dataset at {root} (meta/info.json is missing); nothing to repair")


def load_info(root: Path) -> DatasetInfo:
    from lerobot.datasets.io_utils import load_info

    try:
        return load_info(root)
    except (json.JSONDecodeError, KeyError, TypeError) as err:
        raise RepairError(f"Cannot repair {root}: meta/info.json is unreadable ({err}); it cannot be rebuilt") from err


def survey(root: Path, damage: str) -> Survey:
    """Read what the killed recording at ``root`` holds (``damage``: what shows it was killed)."""
    info = load_info(root)
    schema = data_schema(info.features)
    data_files = read_data_files(root, schema)
    episodes, data_problem = split_episodes(data_files, info.fps)
    saved_rows, damaged_metadata = intact_metadata(root)
    if len(saved_rows) > len(episodes) or any(r["episode_index"] != i for i, r in enumerate(saved_rows)):
        raise RepairError(f"Cannot repair {root}: meta/episodes lists episodes whose data is missing or out of order")
    return Survey(root, damage, info, schema, data_files, episodes, data_problem, saved_rows, damaged_metadata)
