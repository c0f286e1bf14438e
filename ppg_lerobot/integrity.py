"""Checksums of a labelled dataset's files: damage that still decodes (a flipped byte in a parquet
column, in a PNG's pixels) would otherwise train or score silently wrong. ``ppg-label`` writes them;
``ppg-srpnet-ap``, ``ppg-srpnet-ablation`` and SRPNet under ``lerobot-train`` check them first."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

CHECKSUMS_FILE = "meta/ppg_checksums.json"


class DamagedDatasetError(ValueError):
    """A dataset file that differs from what was written."""


def _digest(path: Path) -> str:
    with path.open("rb") as f:
        return hashlib.file_digest(f, "sha256").hexdigest()


def write_checksums(root: Path) -> Path:
    """Record the SHA-256 of every file under ``root`` (paths relative to it)."""
    root = Path(root)
    files = sorted(p for p in root.rglob("*") if p.is_file() and p.relative_to(root).as_posix() != CHECKSUMS_FILE)
    sums = {p.relative_to(root).as_posix(): _digest(p) for p in files}
    path = root / CHECKSUMS_FILE
    path.write_text(json.dumps(sums, indent=0))
    return path


def verify_checksums(root: Path) -> bool:
    """Raise DamagedDatasetError naming the files that differ from their checksums; False where the
    dataset has none (a raw recording, or labelled by an earlier version), True when all match."""
    root = Path(root)
    path = root / CHECKSUMS_FILE
    if not path.is_file():
        return False
    try:
        sums = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise DamagedDatasetError(f"The checksums {path} cannot be read ({err}); label the recording again") from None
    damaged = [name for name, digest in sums.items() if not (root / name).is_file() or _digest(root / name) != digest]
    if damaged:
        shown = ", ".join(damaged[:3]) + (f" and {len(damaged) - 3} more" if len(damaged) > 3 else "")
        raise DamagedDatasetError(
            f"The dataset at {root} is damaged: {shown} {'differs' if len(damaged) == 1 else 'differ'} from what "
            "ppg-label wrote. Label the recording "
            f"again (or copy the dataset again); if you changed them on purpose, delete {CHECKSUMS_FILE}"
        )
    return True
