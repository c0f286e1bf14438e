"""Opening a local LeRobot dataset, with errors that name the file that could not be read."""

from pathlib import Path

LABELS_FILE = "meta/ppg_labels.json"  # what ppg-label writes beside a labelled dataset's metadata


class DatasetReadError(ValueError):
    """A dataset file that cannot be read (missing, truncated, corrupt)."""


def open_dataset(repo_id: str, root: Path):
    """A local LeRobot dataset, or an error that names the file that could not be read."""
    from lerobot.datasets import LeRobotDataset

    if not (root / "meta" / "info.json").is_file():
        raise FileNotFoundError(f"No LeRobot dataset at {root} (meta/info.json is missing)")
    try:
        return LeRobotDataset(repo_id, root=root, depth_output_unit="m", return_uint8=True)
    except Exception as err:
        raise DatasetReadError(f"Cannot read the dataset at {root}: {type(err).__name__}: {err}") from err
