"""Checksums of a labelled dataset's files: damage that still decodes (a flipped byte in a parquet
column, in a PNG's pixels) would otherwise train or score silently wrong. ``ppg-label`` writes them
(SHA-256 and size per file); the preflight ``ppg-check-dataset``, ``ppg-srpnet-ap`` and
``ppg-srpnet-ablation`` check every byte, and SRPNet under ``lerobot-train`` checks that every file is
there at its size (``full=False``: no file is read, so building the policy stays instant). And files
written whole: a kill leaves the one before or the one after, never half of one."""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
from collections.abc import Iterator
from pathlib import Path

CHECKSUMS_FILE = "meta/ppg_checksums.json"


@contextlib.contextmanager
def written_whole(path: Path) -> Iterator[Path]:
    """The caller writes the yielded file beside ``path``; once it has, the file is renamed into place."""
    partial = path.with_name(f".{path.name}.partial")
    yield partial
    os.replace(partial, path)


class DamagedDatasetError(ValueError):
    """A dataset file that differs from what was written."""


def _digest(path: Path) -> str:
    with path.open("rb") as f:
        return hashlib.file_digest(f, "sha256").hexdigest()


def _dataset_files(root: Path) -> list[str]:
    """Every file under ``root`` but the checksums themselves, relative to it."""
    names = (p.relative_to(root).as_posix() for p in root.rglob("*") if p.is_file())
    return sorted(name for name in names if name != CHECKSUMS_FILE)


def write_checksums(root: Path) -> Path:
    """Record the SHA-256 of every file under ``root`` (paths relative to it)."""
    root = Path(root)
    sums = {
        name: {"sha256": _digest(root / name), "bytes": (root / name).stat().st_size} for name in _dataset_files(root)
    }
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


def first_few(names: list[str]) -> str:
    """The first three names, and how many more."""
    return ", ".join(names[:3]) + (f" and {len(names) - 3} more" if len(names) > 3 else "")


def verify_checksums(root: Path, full: bool = True) -> bool:
    """Raise DamagedDatasetError naming the files that differ from their checksums (``full=False``: from
    their sizes only), or that are there without one (LeRobot reads every parquet file under data/, so an
    extra one would join the dataset); False where the dataset has none (a raw recording, or labelled by
    an earlier version), True when all match."""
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
        raise DamagedDatasetError(
            f"The dataset at {root} is damaged: {first_few(damaged)} {'differs' if len(damaged) == 1 else 'differ'} "
            f"from what ppg-label wrote{'' if full else ' (size)'}. Label the recording "
            f"again (or copy the dataset again); if you changed them on purpose, delete {CHECKSUMS_FILE}"
        )
    unlisted = [name for name in _dataset_files(root) if name not in sums]
    if unlisted:
        raise DamagedDatasetError(
            f"The dataset at {root} has files that were not written with it: {first_few(unlisted)} (LeRobot "
            f"would read them as part of the dataset). Remove them; if you added them on purpose, delete {CHECKSUMS_FILE}"
        )
    return True
