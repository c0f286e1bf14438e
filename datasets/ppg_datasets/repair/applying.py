"""Carrying a plan out: staged files, the originals moved to ``<root>.damaged/``, and a check that the result loads."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pyarrow as pa
from lerobot.datasets.io_utils import write_table_one_row_group_per_episode

from ..parquet_recovery import write_row_groups
from .planning import Plan
from .survey import RepairError

REPORT_FILE = "repair.json"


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
