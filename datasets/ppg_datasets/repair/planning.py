"""What the repair will do, computed without writing anything, and the checks before it (a recording still being written)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import psutil
import pyarrow as pa

from ..parquet_recovery import has_footer
from ..reading import killed_mid_write
from .metadata import episodes_file, metadata_table, rebuilt_rows, reconciled_info, stats_json
from .survey import DataFile, Episode, RepairError, Survey, check_root, load_info, parquet_files, survey
from .videos import held_by_videos

if TYPE_CHECKING:
    from lerobot.datasets.utils import DatasetInfo


@dataclass
class Plan:
    """What the repair writes and moves, and what it reports."""

    episodes: list[Episode]  # kept
    data_schema: pa.Schema
    data_files: list[DataFile]  # to rewrite with the kept episodes they hold
    metadata_path: Path | None  # the episode metadata file to write (relative), None when none is needed
    metadata: pa.Table | None
    replaced_metadata: list[Path]  # footer-less metadata files, moved out
    info: DatasetInfo | None  # to write, None to keep meta/info.json
    stats: dict | None  # the stats to write, None to keep meta/stats.json
    leftovers: list[Path]  # staged frames and temporary videos of unfinished episodes (relative)
    report: dict = field(default_factory=dict)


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
    footerless = [
        p for folder in ("data", "meta/episodes") for p in parquet_files(root, folder) if not has_footer(root / p)
    ]
    pid = process_writing([root / p for p in footerless])
    if pid is not None:
        raise ValueError(
            f"{root} is still being written (process {pid} has {footerless[0]} open); "
            "let lerobot-record finish or stop it, then repair"
        )


def plan_repair(root: Path) -> Plan:
    """Everything the repair would do to ``root``, computed without writing anything."""
    check_root(root)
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
    stats, stats_note = stats_json(root, found.saved_rows + new_rows, frames)
    info = reconciled_info(root, found.info, len(kept), frames)
    rewrite = [f for f in found.data_files if f.cut_bytes is not None or _holds_other_rows(f, kept)]
    metadata_path = episodes_file(new_rows[0]) if new_rows else None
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
    info = load_info(root)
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
