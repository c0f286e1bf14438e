"""What a regenerated dataset must be: its facts (pushes, trials, splits, label statistics, file
checksums), the machine that made them, and the check of a new regeneration against them.

Counts and splits follow from the seeds alone and must match exactly, as must the recipe (the plan's
settings that made the dataset, ``dataset_plans.Job.recipe``). The files are identical on a
machine like the one that made the manifest: videos bitwise, parquet tables and JSON files in content
(Hugging Face datasets writes a random fingerprint into a parquet's metadata, LeRobot its statistics in
thread order). Elsewhere MuJoCo's float paths differ between instruction sets, a chaotic plant diverges,
and only the label statistics can agree: within ``Z_TOLERANCE`` standard errors of the difference of the
two means, from the spread of each dataset's trial means."""

from __future__ import annotations

import hashlib
import json
import math
import os
import platform
from dataclasses import dataclass
from importlib.metadata import version
from pathlib import Path

import numpy as np

from ppg_lerobot.features import ACTION_KEY, STATE
from ppg_lerobot.integrity import CHECKSUMS_FILE, first_few

from .dataset_plans import RECIPE_FILE
from .reading import LABELS_FILE, open_dataset
from .recorded_trials import trials
from .schema import check_interaction_log

MANIFEST_VERSION = 1
Z_TOLERANCE = 3.0  # standard errors of the difference; a mean off by more is a different dataset
COUNT_FIELDS = ("episodes", "frames", "trials", "trials_ended", "pushes", "splits")
EXACT_FIELDS = (*COUNT_FIELDS, "recipe")
# Each mean, the spread of its trials' means (trials are independent; a trial's pushes share a plant),
# and the spread over pushes (from ppg-label before it wrote the first; it understates the noise).
STATISTICS = (
    ("mean_revealed_cm2", "sd_trial_mean_revealed_cm2", "sd_revealed_cm2"),
    ("positive_rate", "sd_trial_positive_rate", "sd_positive_rate"),
)
CPU_FLAGS_OF_NOTE = ("avx2", "fma", "avx512f", "avx512_bf16", "amx_tile", "amx_bf16")


def machine_description() -> dict:
    """The CPU (``lscpu``'s model name and the flags that change float paths) and the versions that
    shape the data."""
    model, flags = platform.processor() or "unknown", set()
    cpuinfo = Path("/proc/cpuinfo")
    if cpuinfo.is_file():
        for line in cpuinfo.read_text().splitlines():
            key, _, value = line.partition(":")
            if key.strip() == "model name":
                model = value.strip()
            elif key.strip() == "flags":
                flags = set(value.split())
    return {
        "cpu": model,
        "cpu_flags": [f for f in CPU_FLAGS_OF_NOTE if f in flags],
        "cores": os.cpu_count(),
        "versions": {name: version(name) for name in ("mujoco", "numpy", "lerobot", "open3d")},
    }


def file_checksums(root: Path) -> dict[str, str]:
    """SHA-256 per file but the recipe, as ``meta/ppg_checksums.json`` records them (verify them first);
    for a JSON file, of its content with sorted keys (LeRobot writes ``stats.json``'s features in whatever
    order its threads finish)."""
    sums = json.loads((root / CHECKSUMS_FILE).read_text())
    found = {}
    for name, entry in sorted(sums.items()):
        if name == RECIPE_FILE:  # a fact of its own ("recipe")
            continue
        if name.endswith(".json"):
            canonical = json.dumps(json.loads((root / name).read_text()), sort_keys=True)
            found[name] = "json:" + hashlib.sha256(canonical.encode()).hexdigest()
        elif name.endswith(".parquet"):
            found[name] = "parquet:" + _parquet_content_digest(root / name)
        else:
            found[name] = entry["sha256"] if isinstance(entry, dict) else entry
    return found


class _HashingFile:
    """A write-only file that only hashes what it is given."""

    def __init__(self):
        self.hash, self.closed = hashlib.sha256(), False

    def write(self, data) -> int:
        self.hash.update(data)
        return len(data)

    def flush(self) -> None:
        pass

    def close(self) -> None:
        self.closed = True


def _parquet_content_digest(path: Path) -> str:
    """SHA-256 of a parquet file's table, without the random ``fingerprint`` that Hugging Face datasets
    writes into its metadata when it embeds images."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    table = pq.read_table(path)
    metadata = dict(table.schema.metadata or {})
    if b"huggingface" in metadata:
        hf = json.loads(metadata[b"huggingface"])
        hf.pop("fingerprint", None)
        metadata[b"huggingface"] = json.dumps(hf, sort_keys=True).encode()
    table = table.replace_schema_metadata(metadata).combine_chunks()
    sink = _HashingFile()
    with pa.ipc.new_stream(pa.PythonFile(sink, mode="w"), table.schema) as writer:
        writer.write_table(table)
    return sink.hash.hexdigest()


def recording_facts(repo_id: str, root: Path) -> dict:
    """Episodes, frames, trials (and those with an end-of-trial frame) and executed pushes of a recording."""
    source = open_dataset(repo_id, root)
    log = check_interaction_log(source.meta.features, f"dataset at {root}")
    columns = source.hf_dataset.with_format("numpy")
    found, _ = trials(log, np.asarray(columns[STATE]), np.asarray(columns[ACTION_KEY]))
    return {
        "episodes": source.num_episodes,
        "frames": source.num_frames,
        "trials": sum(1 for t in found if t.pushes),
        "trials_ended": sum(1 for t in found if t.pushes and t.ended),
        "pushes": sum(len(t.pushes) for t in found),
    }


def labelled_facts(root: Path) -> dict:
    """Pushes, episodes, splits and label statistics of a dataset ppg-label wrote."""
    summary = json.loads((root / LABELS_FILE).read_text())
    info = json.loads((root / "meta" / "info.json").read_text())
    stats = summary["statistics"]
    return {
        "episodes": info["total_episodes"],
        "pushes": summary["pushes"],
        "trials": sum(len(v) for v in summary["split_trials"].values()),
        "splits": info.get("splits", {}),
        "rule": summary["rule"],
        "statistics": {name: stats.get(name) for names in STATISTICS for name in names},
    }


@dataclass
class Finding:
    """One compared fact: ``equal``, ``within tolerance``, ``differs``; files ``identical`` or not; ``missing``."""

    dataset: str
    what: str
    verdict: str
    detail: str = ""

    @property
    def ok(self) -> bool:
        return self.verdict != "differs"

    def __str__(self) -> str:
        return f"{self.dataset}: {self.what} {self.verdict}" + (f" ({self.detail})" if self.detail else "")


def _standard_error(entry: dict, by_trial: str, by_push: str) -> float | None:
    stats = entry["statistics"]
    if stats.get(by_trial) is not None and entry.get("trials"):
        return stats[by_trial] / math.sqrt(entry["trials"])
    if stats.get(by_push) is not None and entry.get("pushes"):
        return stats[by_push] / math.sqrt(entry["pushes"])
    return None


def _statistic_findings(name: str, expected: dict, found: dict) -> list[Finding]:
    findings = []
    for mean, by_trial, by_push in STATISTICS:
        a, b = expected["statistics"].get(mean), found["statistics"].get(mean)
        if a is None:
            continue
        errors = [_standard_error(entry, by_trial, by_push) for entry in (expected, found)]
        if b is None or None in errors:
            findings.append(Finding(name, mean, "differs", "missing from the new dataset"))
            continue
        allowed = Z_TOLERANCE * math.hypot(*errors)
        verdict = "equal" if a == b else "within tolerance" if abs(a - b) <= allowed else "differs"
        findings.append(Finding(name, mean, verdict, f"{b:g} against {a:g}, allowed +-{allowed:.3g}"))
    return findings


def compare(name: str, expected: dict, found: dict, same_machine: bool = False) -> list[Finding]:
    """Every fact of ``found`` against the manifest's ``expected`` entry for dataset ``name``. On the kind
    of machine that made the entry (``same_machine``) the files must be identical too."""
    findings = []
    for field in EXACT_FIELDS:
        if field in expected:
            same = expected[field] == found.get(field)
            detail = "" if same else f"{found.get(field)} against {expected[field]}"
            findings.append(Finding(name, field, "equal" if same else "differs", detail))
    if "statistics" in expected:
        findings += _statistic_findings(name, expected, found)
    differing = sorted(
        f for f in set(expected["files"]) | set(found["files"]) if expected["files"].get(f) != found["files"].get(f)
    )
    if not differing:
        findings.append(Finding(name, "files", "identical", f"{len(expected['files'])} files"))
    else:
        # Data from another CPU differs in its bytes; the statistics above decide then.
        verdict = "differs" if same_machine else "not identical"
        findings.append(Finding(name, "files", verdict, f"{first_few(differing)} differ"))
    return findings


def load_manifest(path: Path) -> dict:
    if not path.is_file():
        return {"version": MANIFEST_VERSION, "datasets": {}}
    manifest = json.loads(path.read_text())
    if manifest.get("version") != MANIFEST_VERSION:
        raise ValueError(
            f"{path} is a version {manifest.get('version')} manifest; this code reads version {MANIFEST_VERSION}"
        )
    return manifest


def save_manifest(path: Path, manifest: dict) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(manifest, indent=1, sort_keys=True) + "\n")


def summary_lines(findings: list[Finding]) -> list[str]:
    """One line per dataset: its counts together, then each other fact."""
    lines, by_dataset = [], {}
    for finding in findings:
        by_dataset.setdefault(finding.dataset, []).append(finding)
    for name, found in by_dataset.items():
        counts = [f for f in found if f.what in COUNT_FIELDS]
        parts = [f"{f.what} {f.verdict}" + (f" ({f.detail})" if f.detail else "") for f in found if f not in counts]
        if counts:
            wrong = [f"{f.what} {f.detail}" for f in counts if not f.ok]
            parts.insert(0, f"counts differ: {', '.join(wrong)}" if wrong else f"{len(counts)} counts equal")
        lines.append(f"{name}: {'; '.join(parts)}")
    return lines


def made_alike(entry: dict, machine: dict) -> bool:
    """Whether ``entry`` was made on this kind of machine: the CPU, its float-path flags, the versions."""
    made_on = entry.get("made_on") or {}
    return all(made_on.get(key) == machine[key] for key in ("cpu", "cpu_flags", "versions"))
