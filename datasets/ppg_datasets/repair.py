"""Make a recording that ``lerobot-record`` was killed in (SIGKILL, a crash) load again.

    ppg-repair-recording --root=data/ppg_vines [--dry_run=true]

LeRobot 0.6.1 keeps the data parquet open across episodes and buffers the episode metadata, and writes
both only when it finalizes: a kill leaves the finished episodes' row groups without a parquet footer and
``meta/episodes/`` missing or footer-less, and the dataset then does not load and ``--resume=true`` fails.
``meta/info.json``, ``meta/stats.json``, ``meta/tasks.parquet`` and the videos are up to date for the
finished episodes. The repair keeps every episode that is complete on disk (its rows in the data, its
frames in every camera's video), drops the rest and says why:

- the data parquet gets its row groups back (``parquet_recovery``), every page decoded;
- ``meta/episodes/`` gets a row per episode, as LeRobot writes it: where its frames are (data file, video
  file and timestamps, from the frame counts and fps, checked against each video's length) and its
  statistics (recomputed with LeRobot's ``compute_episode_stats``; ``episode_stats``), or the row LeRobot
  had flushed before the kill;
- ``meta/info.json`` and ``meta/stats.json`` are rewritten only when they disagree with what is kept;
- the frames LeRobot staged for the episode in progress (``images/``) are moved out: a resumed recording
  would otherwise encode them into its first episode's video.

Nothing is deleted: every file replaced or moved out goes to ``<root>.damaged/`` (beside the dataset, so
that pushing it to the Hub leaves them out), with ``repair.json`` saying what was done.
"""

import copy
import itertools
import json
import logging
import re
import shutil
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import draccus
import numpy as np
import psutil
import pyarrow as pa
import pyarrow.parquet as pq
from lerobot.datasets.io_utils import write_table_one_row_group_per_episode

from ppg_lerobot.cli import user_errors_exit_cleanly

from .episode_stats import TOLERANCE_S, VideoSegment, episode_stats
from .parquet_recovery import ParquetRecoveryError, has_footer, recover_row_groups, write_row_groups
from .reading import killed_mid_write

if TYPE_CHECKING:
    from lerobot.datasets.utils import DatasetInfo

logger = logging.getLogger(__name__)
POSITION = re.compile(r"chunk-(\d+)/file-(\d+)\.\w+$")
REPORT_FILE = "repair.json"
FRAME_COLUMNS = ("episode_index", "frame_index", "index", "timestamp", "task_index")


@dataclass
class RepairConfig:
    root: str = ""  # the recording: lerobot-record's --dataset.root
    dry_run: bool = False  # say what would be repaired, change nothing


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
    info: "DatasetInfo"  # meta/info.json
    data_schema: pa.Schema  # the data parquet's
    data_files: list[DataFile]
    episodes: list[Episode]  # the consistent episodes in the data, in order
    data_problem: str | None  # what ends them before the data does
    saved_rows: list[dict]  # episode metadata in files with a footer (episodes 0..len-1)
    damaged_metadata: list[Path]  # footer-less episode metadata files


@dataclass
class Plan:
    """What the repair writes and moves, and what it reports."""

    episodes: list[Episode]  # kept
    data_schema: pa.Schema
    data_files: list[DataFile]  # to rewrite with the kept episodes they hold
    metadata_path: Path | None  # the episode metadata file to write (relative), None when none is needed
    metadata: pa.Table | None
    replaced_metadata: list[Path]  # footer-less metadata files, moved out
    info: "DatasetInfo | None"  # to write, None to keep meta/info.json
    stats: dict | None  # the stats to write, None to keep meta/stats.json
    leftovers: list[Path]  # staged frames and temporary videos of unfinished episodes (relative)
    report: dict = field(default_factory=dict)


def _position(path: Path) -> tuple[int, int]:
    match = POSITION.search(path.as_posix())
    if match is None:
        raise RepairError(f"unexpected file name {path}")
    return int(match.group(1)), int(match.group(2))


def _files(root: Path, folder: str) -> list[Path]:
    """``folder/chunk-*/file-*.parquet`` under the root, in chunk and file order (relative paths)."""
    return sorted((p.relative_to(root) for p in (root / folder).glob("chunk-*/file-*.parquet")), key=_position)


def data_schema(features: dict) -> pa.Schema:
    """The arrow schema LeRobot writes the data parquet with for ``features``."""
    from lerobot.datasets.feature_utils import get_hf_features_from_features

    return get_hf_features_from_features(features).arrow_schema


def read_data_files(root: Path, schema: pa.Schema) -> list[DataFile]:
    files = []
    for path in _files(root, "data"):
        if has_footer(root / path):
            parquet = pq.ParquetFile(root / path)
            tables = [parquet.read_row_group(i) for i in range(parquet.num_row_groups)]
            files.append(DataFile(path, _position(path), tables))
            continue
        try:
            recovered = recover_row_groups(root / path, schema)
        except ParquetRecoveryError as err:
            raise RepairError(f"Cannot repair {root}: {err}") from err
        files.append(DataFile(path, _position(path), recovered.row_groups, recovered.cut_bytes))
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
    for path in _files(root, "meta/episodes"):
        if has_footer(root / path):
            rows += pq.read_table(root / path).to_pylist()
        else:
            damaged.append(path)
    return rows, damaged


def video_duration(path: Path) -> float | None:
    from lerobot.datasets.video_utils import get_video_duration_in_s

    if not path.is_file():
        return None
    try:
        return get_video_duration_in_s(path)
    except Exception as err:  # PyAV's errors about a cut or corrupt file
        raise RepairError(f"Cannot read the video {path}: {type(err).__name__}: {err}") from err


def video_segments(
    root: Path, info: "DatasetInfo", key: str, start: tuple[int, int], lengths: list[int]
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
        following = _next_position(position, info.chunks_size)
        if duration is not None and start_s >= duration - half_frame and path_of(following).is_file():
            position, start_s, duration = following, 0.0, video_duration(path_of(following))
        if duration is None or start_s + length / fps > duration + half_frame:
            break
        segments.append(VideoSegment(path_of(position), position, start_s, start_s + length / fps))
        start_s += length / fps
    return segments, (duration - start_s if duration is not None else 0.0)


def _next_position(position: tuple[int, int], chunks_size: int) -> tuple[int, int]:
    from lerobot.datasets.utils import update_chunk_file_indices

    return update_chunk_file_indices(position[0], position[1], chunks_size)


def _session_start(rows: list[dict], column: str, chunks_size: int) -> tuple[int, int]:
    """Where LeRobot put the first episode without metadata: file 0, or (resuming) the file after the
    last episode's."""
    if not rows:
        return 0, 0
    last = rows[-1]
    return _next_position((last[f"{column}/chunk_index"], last[f"{column}/file_index"]), chunks_size)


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


def _stats_json(root: Path, all_rows: list[dict], frames: int) -> tuple[dict | None, str]:
    """stats.json's contents to write, or None when the file already covers exactly the kept frames."""
    from lerobot.datasets.compute_stats import aggregate_stats
    from lerobot.datasets.io_utils import load_stats

    saved = load_stats(root)
    if saved is not None and "index" in saved and int(saved["index"]["count"][0]) == frames:
        return None, "kept"
    return aggregate_stats([_stats_of_row(row) for row in all_rows]), "recomputed from the kept episodes"


def leftover_frames(root: Path, kept: int) -> list[Path]:
    """Frames LeRobot staged for episodes past the kept ones (images/<key>/episode-N), and its
    temporary episode videos (tmp*/ in the root)."""
    staged = [
        p.relative_to(root)
        for p in sorted((root / "images").glob("*/episode-*"))
        if p.is_dir() and int(p.name.removeprefix("episode-")) >= kept
    ]
    temporary = [
        p.relative_to(root)
        for p in sorted(root.glob("tmp*"))
        if p.is_dir() and all(f.suffix == ".mp4" for f in p.iterdir())
    ]
    return staged + temporary


def _check_root(root: Path) -> None:
    if not str(root) or str(root) == ".":
        raise ValueError("--root is required: the recording's folder (lerobot-record's --dataset.root)")
    if not root.is_dir():
        raise FileNotFoundError(f"No recording at {root}; pass the folder lerobot-record wrote (--dataset.root)")
    if not (root / "meta" / "info.json").is_file():
        raise FileNotFoundError(f"No LeRobot dataset at {root} (meta/info.json is missing); nothing to repair")


def _load_info(root: Path) -> "DatasetInfo":
    from lerobot.datasets.io_utils import load_info

    try:
        return load_info(root)
    except (json.JSONDecodeError, KeyError, TypeError) as err:
        raise RepairError(f"Cannot repair {root}: meta/info.json is unreadable ({err}); it cannot be rebuilt") from err


def survey(root: Path, damage: str) -> Survey:
    """Read what the killed recording at ``root`` holds (``damage``: what shows it was killed)."""
    info = _load_info(root)
    schema = data_schema(info.features)
    data_files = read_data_files(root, schema)
    episodes, data_problem = split_episodes(data_files, info.fps)
    saved_rows, damaged_metadata = intact_metadata(root)
    if len(saved_rows) > len(episodes) or any(r["episode_index"] != i for i, r in enumerate(saved_rows)):
        raise RepairError(f"Cannot repair {root}: meta/episodes lists episodes whose data is missing or out of order")
    return Survey(root, damage, info, schema, data_files, episodes, data_problem, saved_rows, damaged_metadata)


def _video_keys(info: "DatasetInfo") -> list[str]:
    return [key for key, ft in info.features.items() if ft["dtype"] == "video"]


def held_by_videos(found: Survey) -> tuple[dict[str, list[VideoSegment]], int, dict[str, float]]:
    """Per camera, the video segments of the episodes without metadata; how many of those episodes every
    camera's video holds; and per camera the seconds of video after the last of them."""
    pending = found.episodes[len(found.saved_rows) :]
    segments, unused = {}, {}
    for key in _video_keys(found.info):
        start = _session_start(found.saved_rows, f"videos/{key}", found.info.chunks_size)
        segments[key], unused[key] = video_segments(found.root, found.info, key, start, [e.length for e in pending])
    held = min((len(s) for s in segments.values()), default=len(pending))
    return segments, held, unused


def _metadata_position(found: Survey) -> tuple[int, int]:
    """Where the rebuilt metadata goes: the footer-less file's place, or the file LeRobot would have opened."""
    if found.damaged_metadata:
        return _position(found.damaged_metadata[0])
    return _session_start(found.saved_rows, "meta/episodes", found.info.chunks_size)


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


def _dropped(found: Survey, kept: int) -> list[str]:
    """Why each recorded episode that is not kept was dropped, and the cut row groups."""
    dropped = [
        f"{f.path}: {f.cut_bytes} bytes of a row group the kill cut short" for f in found.data_files if f.cut_bytes
    ]
    if found.data_problem:
        dropped.append(f"the data after episode {len(found.episodes) - 1}: {found.data_problem}")
    dropped += [
        f"episode {e.index} ({e.length} frames): its frames are not in every camera's video"
        for e in found.episodes[kept:]
    ]
    if found.info.total_episodes > kept:
        dropped.append(f"meta/info.json counted {found.info.total_episodes} episodes, complete on disk: {kept}")
    return dropped


def _holds_other_rows(data_file: DataFile, kept: list[Episode]) -> bool:
    """Whether a data file holds rows of episodes that are not kept."""
    kept_rows = sum(e.length for e in kept if e.data_position == data_file.position)
    return sum(t.num_rows for t in data_file.row_groups) != kept_rows


def _nothing_finished(root: Path) -> RepairError:
    return RepairError(
        f"Cannot repair {root}: its data holds no finished episode (the recording stopped in its first episode, "
        "or the data is not LeRobot's); record again"
    )


def process_writing(paths: list[Path]) -> int | None:
    """A process that has one of ``paths`` open, or None: a recording still running looks killed too, and
    moving its files would lose what it writes next."""
    targets = {str(p.resolve()) for p in paths}
    for process in psutil.process_iter():
        try:
            if any(f.path in targets for f in process.open_files()):
                return process.pid
        except (psutil.NoSuchProcess, psutil.AccessDenied, psutil.ZombieProcess):  # ended, or not ours to look at
            continue
    return None


def _check_not_recording(root: Path) -> None:
    footerless = [p for folder in ("data", "meta/episodes") for p in _files(root, folder) if not has_footer(root / p)]
    pid = process_writing([root / p for p in footerless])
    if pid is not None:
        raise ValueError(
            f"{root} is still being written (process {pid} has {footerless[0]} open); "
            "let lerobot-record finish or stop it, then repair"
        )


def plan_repair(root: Path) -> Plan:
    """Everything the repair would do to ``root``, computed without writing anything."""
    _check_root(root)
    damage = killed_mid_write(root)
    if damage is None:
        return _leftovers_plan(root)
    _check_not_recording(root)
    found = survey(root, damage)
    segments, held, unused = held_by_videos(found)
    kept = found.episodes[: len(found.saved_rows) + held]
    if not kept:
        raise _nothing_finished(root)
    new_rows, as_flushed = rebuilt_rows(found, kept[len(found.saved_rows) :], segments)
    frames = sum(e.length for e in kept)
    stats, stats_note = _stats_json(root, found.saved_rows + new_rows, frames)
    info = _reconciled_info(root, found.info, len(kept), frames)
    rewrite = [f for f in found.data_files if f.cut_bytes is not None or _holds_other_rows(f, kept)]
    metadata_path = _episodes_file(new_rows[0]) if new_rows else None
    leftovers = leftover_frames(root, len(kept))
    report = {
        "root": str(root),
        "damage": found.damage,
        "episodes": len(kept),
        "frames": frames,
        "info_json_said": {"episodes": found.info.total_episodes, "frames": found.info.total_frames},
        "data_files_rebuilt": [str(f.path) for f in rewrite],
        "episode_metadata_rebuilt": str(metadata_path) if metadata_path else None,
        "episode_rows_lerobot_had_flushed": as_flushed,
        "dropped": _dropped(found, len(kept)),
        "moved_out": [str(p) for p in leftovers],
        "unused_video_seconds": {k: round(v, 3) for k, v in unused.items() if v > 0.5 / found.info.fps},
        "stats_json": stats_note,
        "info_json": "kept" if info is None else "rewritten with the kept episodes",
    }
    metadata = metadata_table(new_rows) if new_rows else None
    return Plan(
        kept,
        found.data_schema,
        rewrite,
        metadata_path,
        metadata,
        found.damaged_metadata,
        info,
        stats,
        leftovers,
        report,
    )


def _leftovers_plan(root: Path) -> Plan:
    """A recording whose parquet files are whole: only the frames staged for an episode that a kill
    interrupted (LeRobot removes them on Ctrl-C) are left to move out."""
    info = _load_info(root)
    leftovers = leftover_frames(root, info.total_episodes)
    if not leftovers:
        raise ValueError(
            f"Nothing to repair: every parquet file of {root} has its footer and meta/episodes lists its episodes"
        )
    if info.total_episodes == 0:
        raise _nothing_finished(root)
    report = {
        "root": str(root),
        "damage": f"{leftovers[0].parent} holds frames of an episode that was never saved",
        "episodes": info.total_episodes,
        "frames": info.total_frames,
        "moved_out": [str(p) for p in leftovers],
    }
    return Plan([], pa.schema([]), [], None, None, [], None, None, leftovers, report)


def _episodes_file(row: dict) -> Path:
    from lerobot.datasets.utils import DEFAULT_EPISODES_PATH

    at = {"chunk_index": row["meta/episodes/chunk_index"], "file_index": row["meta/episodes/file_index"]}
    return Path(DEFAULT_EPISODES_PATH.format(**at))


def _reconciled_info(root: Path, info: "DatasetInfo", episodes: int, frames: int) -> "DatasetInfo | None":
    """info.json with the kept episodes, or None when it already says so."""
    from lerobot.datasets.io_utils import load_tasks

    if info.total_episodes == episodes and info.total_frames == frames:
        return None
    info = copy.deepcopy(info)
    info.total_episodes, info.total_frames = episodes, frames
    info.total_tasks = len(load_tasks(root))
    info.splits = {"train": f"0:{episodes}"}  # as LeRobot's save_episode sets it
    return info


# ---- writing -------------------------------------------------------------------------------------------


def _free_sibling(root: Path, suffix: str) -> Path:
    """``<root><suffix>``, or with -2, -3... when an earlier repair left one."""
    candidate = root.with_name(root.name + suffix)
    n = 2
    while candidate.exists():
        candidate = root.with_name(f"{root.name}{suffix}-{n}")
        n += 1
    return candidate


def stage(plan: Plan, staged: Path) -> list[Path]:
    """Write the repaired files under ``staged`` (laid out like the root); returns their relative paths."""
    from lerobot.datasets.io_utils import write_info, write_stats
    from lerobot.datasets.utils import INFO_PATH, STATS_PATH

    written = []
    for data_file in plan.data_files:
        episodes = [e for e in plan.episodes if e.data_position == data_file.position]
        if episodes:  # a file with no kept episode is only moved out
            (staged / data_file.path).parent.mkdir(parents=True, exist_ok=True)
            frames = pa.concat_tables([e.frames for e in episodes]).cast(plan.data_schema)
            write_table_one_row_group_per_episode(frames, staged / data_file.path)  # as LeRobot writes it
            written.append(data_file.path)
    if plan.metadata is not None:
        (staged / plan.metadata_path).parent.mkdir(parents=True, exist_ok=True)
        write_row_groups(staged / plan.metadata_path, plan.metadata.schema, [plan.metadata])
        written.append(plan.metadata_path)
    if plan.info is not None:
        write_info(plan.info, staged)
        written.append(Path(INFO_PATH))
    if plan.stats is not None:
        write_stats(plan.stats, staged)
        written.append(Path(STATS_PATH))
    return written


def _move(source: Path, target: Path) -> None:
    target.parent.mkdir(parents=True, exist_ok=True)
    shutil.move(str(source), str(target))


def _remove_empty_folders(folder: Path) -> None:
    """The folders under ``folder`` (and itself) that the moves emptied, as LeRobot removes an empty images/."""
    if not folder.is_dir():
        return
    for sub in sorted(folder.rglob("*"), key=lambda p: len(p.parts), reverse=True):
        if sub.is_dir() and not any(sub.iterdir()):
            sub.rmdir()
    if not any(folder.iterdir()):
        folder.rmdir()


def apply_repair(plan: Plan, root: Path) -> Path:
    """Write the plan: each replaced file moves to ``<root>.damaged/`` just before its repaired version
    takes its place, so a kill here too leaves every byte somewhere. Returns that folder."""
    kept_aside = _free_sibling(root, ".damaged")
    staged = kept_aside / ".staged"
    written = stage(plan, staged)
    replaced = [f.path for f in plan.data_files] + plan.replaced_metadata + [p for p in written if p.parts[0] == "meta"]
    for path in dict.fromkeys(replaced):
        if (root / path).exists():
            _move(root / path, kept_aside / path)
    for path in written:
        _move(staged / path, root / path)
    for path in plan.leftovers:
        _move(root / path, kept_aside / path)
    _remove_empty_folders(root / "images")
    _remove_empty_folders(staged)
    (kept_aside / REPORT_FILE).write_text(json.dumps(plan.report, indent=2))
    return kept_aside


def check_loads(root: Path, episodes: int, frames: int, kept_aside: Path) -> None:
    """The repaired recording loads with LeRobot, with the kept episodes and frames."""
    from lerobot.datasets import LeRobotDataset

    try:
        dataset = LeRobotDataset(f"local/{root.name}", root=root)
        loaded = (dataset.num_episodes, len(dataset))
    except Exception as err:
        raise RepairError(
            f"The repaired {root} does not load ({type(err).__name__}: {err}); the originals are in {kept_aside}"
        ) from err
    if loaded != (episodes, frames):
        raise RepairError(
            f"The repaired {root} loads {loaded[0]} episodes and {loaded[1]} frames, not {episodes} and {frames}; "
            f"the originals are in {kept_aside}"
        )


def repair_recording(cfg: RepairConfig) -> dict:
    """Repair the recording at ``cfg.root`` (or, with ``dry_run``, only say how); returns the report."""
    root = Path(cfg.root)
    plan = plan_repair(root)
    if cfg.dry_run:
        return {**plan.report, "dry_run": True}
    kept_aside = apply_repair(plan, root)
    check_loads(root, plan.report["episodes"], plan.report["frames"], kept_aside)
    logger.info("Repaired %s: %d episodes, %d frames", root, plan.report["episodes"], plan.report["frames"])
    return {**plan.report, "originals_moved_to": str(kept_aside)}


@user_errors_exit_cleanly
@draccus.wrap()
def main(cfg: RepairConfig) -> None:
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    print(json.dumps(repair_recording(cfg), indent=2))


if __name__ == "__main__":
    main()
