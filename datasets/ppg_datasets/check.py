"""``ppg-check-dataset``: the preflight before training or scoring on a labelled dataset. It reads every file
and compares it with the SHA-256 that ``ppg-label`` recorded, and names the files that differ (damage that
still decodes would train or score silently wrong).

    ppg-check-dataset --root=data/ppg_vines_all
"""

import logging
from dataclasses import dataclass
from pathlib import Path

import draccus

from ppg_lerobot.cli import user_errors_exit_cleanly
from ppg_lerobot.integrity import CHECKSUMS_FILE, verify_checksums

logger = logging.getLogger(__name__)


@dataclass
class CheckDatasetConfig:
    root: str = ""  # a dataset labelled by ppg-label


def check_dataset(root: Path) -> str:
    """What the check found; raises DamagedDatasetError naming the damaged files."""
    if not (root / "meta" / "info.json").is_file():
        raise FileNotFoundError(f"No LeRobot dataset at {root} (meta/info.json is missing)")
    if not verify_checksums(root):
        return f"{root} has no {CHECKSUMS_FILE} (not labelled by ppg-label, or by an earlier version): nothing to check"
    files = sum(1 for p in root.rglob("*") if p.is_file()) - 1
    return f"{root}: all {files} files match the checksums ppg-label wrote"


@user_errors_exit_cleanly
@draccus.wrap()
def main(cfg: CheckDatasetConfig) -> None:
    logging.basicConfig(level=logging.INFO, format="%(message)s", force=True)
    if not cfg.root:
        raise SystemExit("Give the labelled dataset with --root=<dir>")
    logger.info(check_dataset(Path(cfg.root)))


if __name__ == "__main__":
    main()
