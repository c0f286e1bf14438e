"""Checksums of a labelled dataset's files: damage that still decodes (a flipped byte in a parquet
column, in a PNG's pixels) would otherwise train or score silently wrong. ``ppg-label`` writes them
(SHA-256 and size per file); the preflight ``ppg-check-dataset``, ``ppg-srpnet-ap`` and
``ppg-srpnet-ablation`` check every byte, and SRPNet under ``lerobot-train`` checks that every file is
there at its size (``full=False``: no file is read, so building the policy stays instant)."""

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
    sums = {p.relative_to(root).as_posix(): {"sha256": _digest(p), "bytes": p.stat().st_size} for p in files}
    path = root / CHECKSUMS_FILE
    path.write_text(json.dumps(sums, indent=0))
    return path


def _differs(path: Path, recorded: str | dict, full: bool) -> bool:
    """Whether ``path`` differs from what was recorded of it: a SHA-256 (earlier versions) or a dict of
    SHA-256 and size; ``full=False`` compares presence and size only."""
    if not path.is_file():
        return True
    digest, size = (recorded, None) if isinstance(recorded, str) else (recorded["sha256"], recorded["bytes"])
    if size is not None and path.stat().st_size != size:
        return True
    return full and _digest(path) != digest


def verify_checksums(root: Path, full: bool = True) -> bool:
    """Raise DamagedDatasetError naming the files that differ from their checksums (``full=False``: from
    their sizes only); False where the dataset has none (a raw recording, or labelled by an earlier
    version), True when all match."""
    root = Path(root)
    path = root / CHECKSUMS_FILE
    if not path.is_file():
        return False
    try:
        sums = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise DamagedDatasetError(f"The checksums {path} cannot be read ({err}); label the recording again") from None
    damaged = [name for name, recorded in sums.items() if _differs(root / name, recorded, full)]
    if damaged:
        shown = ", ".join(damaged[:3]) + (f" and {len(damaged) - 3} more" if len(damaged) > 3 else "")
        raise DamagedDatasetError(
            f"The dataset at {root} is damaged: {shown} {'differs' if len(damaged) == 1 else 'differ'} from what "
            f"ppg-label wrote{'' if full else ' (size)'}. Label the recording "
            f"again (or copy the dataset again); if you changed them on purpose, delete {CHECKSUMS_FILE}"
        )
    return True
