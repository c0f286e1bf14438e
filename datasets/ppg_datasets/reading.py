"""Opening a local LeRobot dataset, with errors that name the file that could not be read."""

import json
from pathlib import Path

from .parquet_recovery import has_footer

LABELS_FILE = "meta/ppg_labels.json"  # what ppg-label writes beside a labelled dataset's metadata
# How open_dataset reads frames: depth in metres, colour as uint8 (frame_reader reads them alike)
DEPTH_UNIT = "m"
RETURN_UINT8 = True
REPAIR_COMMAND = "ppg-repair-recording"


class DatasetReadError(ValueError):
    """A dataset file that cannot be read (missing, truncated, corrupt)."""


def _counted_episodes(root: Path) -> int:
    try:
        return int(json.loads((root / "meta" / "info.json").read_text())["total_episodes"])
    except (OSError, ValueError, KeyError, TypeError):
        return 0  # LeRobot's own error names an unreadable info.json better


def killed_mid_write(root: Path) -> str | None:
    """What shows that the recording at ``root`` was killed while LeRobot was writing it (SIGKILL, a
    crash), or None. LeRobot 0.6.1 writes the data parquet's footer and the episode metadata only when it
    finalizes; checking for them reads a few bytes per file."""
    for folder in ("data", "meta/episodes"):
        for path in sorted((root / folder).glob("chunk-*/file-*.parquet")):
            if not has_footer(path):
                return f"{path.relative_to(root)} has no parquet footer"
    counted = _counted_episodes(root)
    if counted and not any((root / "meta" / "episodes").glob("chunk-*/file-*.parquet")):
        return f"meta/episodes is missing though meta/info.json counts {counted} episodes"
    return None


def open_dataset(repo_id: str, root: Path):
    """A local LeRobot dataset, or an error that names the file that could not be read."""
    from lerobot.datasets import LeRobotDataset

    if not (root / "meta" / "info.json").is_file():
        raise FileNotFoundError(f"No LeRobot dataset at {root} (meta/info.json is missing)")
    damage = killed_mid_write(root)
    if damage is not None:  # LeRobot would look for the dataset on the Hub instead and fail there
        raise DatasetReadError(
            f"Cannot read the dataset at {root}: it looks killed mid-write ({damage}); "
            f"run {REPAIR_COMMAND} --root={root}"
        )
    try:
        return LeRobotDataset(repo_id, root=root, depth_output_unit=DEPTH_UNIT, return_uint8=RETURN_UINT8)
    except Exception as err:
        raise DatasetReadError(f"Cannot read the dataset at {root}: {type(err).__name__}: {err}") from err
