#!/usr/bin/env python
"""Damaged copies of a small labelled dataset, fed to the AP protocol and to lerobot-train: each must end
in a clear error or a correct result, never a silently wrong one.

Each copy flips 1-8 random bytes of, or truncates, one random file of the dataset (parquet, video,
image or metadata). ``ppg-srpnet-ap``'s evaluation runs in process on every copy with the project's
checkpoint; a result counts as correct only if it equals the undamaged dataset's AP. ``lerobot-train``
(two steps of a tiny SRPNet) runs on every ``--train-every``-th copy. Prints the tally.

    python scripts/fuzz_damaged_data.py --dataset-root data/labelled --copies 100
"""

import argparse
import json
import random
import shutil
import subprocess
import sys
import tempfile
from collections import Counter
from pathlib import Path

from lerobot_policy_srpnet import PRETRAINED_DIR
from ppg_experiments.average_precision import APConfig, evaluate
from ppg_experiments.experiment import DatasetArgs

from ppg_lerobot.cli import raised_by_project
from ppg_lerobot.integrity import CHECKSUMS_FILE

BIN = Path(sys.executable).parent
TINY = ["--policy.widths=[8,8,16,16,32]", "--policy.network_size=50", "--policy.action_channels=16"]


def damage(root: Path, rng: random.Random) -> str:
    """Flip bytes of, or truncate, one random file under ``root``; says what it did."""
    files = sorted(p for p in root.rglob("*") if p.is_file())
    target = rng.choice(files)
    data = bytearray(target.read_bytes())
    if rng.random() < 0.5 and len(data) > 1:
        size = rng.randrange(len(data))
        target.write_bytes(bytes(data[:size]))
        return f"truncated {target.relative_to(root)} to {size} of {len(data)} bytes"
    flips = rng.randint(1, 8)
    for _ in range(flips):
        data[rng.randrange(len(data))] ^= 1 << rng.randrange(8)
    target.write_bytes(bytes(data))
    return f"flipped {flips} bits of {target.relative_to(root)}"


def ap_outcome(policy: Path, root: Path, clean: dict | None) -> tuple[str, str]:
    try:
        result = evaluate(APConfig(str(policy), DatasetArgs("local/fuzz", str(root))))
    except Exception as err:  # sorted into clear and unclear below
        kind = "clear error" if raised_by_project(err) else f"unclear error ({type(err).__name__})"
        return kind, str(err).splitlines()[0][:160]
    if clean is None:
        return "correct", json.dumps(result)
    same = all(result[k] == clean[k] for k in ("val_ap", "test_ap"))
    return ("correct" if same else "SILENT WRONG"), f"test AP {result['test_ap']:.4f}"


def train_outcome(root: Path, out: Path) -> tuple[str, str]:
    run = subprocess.run(
        [
            str(BIN / "lerobot-train"),
            "--policy.type=srpnet",
            *TINY,
            f"--dataset.root={root}",
            "--dataset.repo_id=local/fuzz",
            "--steps=2",
            "--batch_size=2",
            "--save_freq=2",
            f"--output_dir={out}",
            "--policy.device=cpu",
            "--num_workers=0",
            "--trackio.enable=false",
        ],
        capture_output=True,
        text=True,
        timeout=600,
    )
    if run.returncode == 0:
        return "trained", ""
    named = "DamagedDatasetError" in run.stderr or "damaged" in run.stderr
    last = [line for line in run.stderr.splitlines() if line.strip()][-1][:160]
    return ("clear error" if named else "other error"), last


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--dataset-root", required=True, help="a small labelled vines dataset")
    parser.add_argument("--policy-path", default=str(PRETRAINED_DIR / "vines"))
    parser.add_argument("--copies", type=int, default=100)
    parser.add_argument("--train-every", type=int, default=10)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--drop-checksums",
        action="store_true",
        help="delete meta/ppg_checksums.json first: what the decoders alone catch",
    )
    args = parser.parse_args()
    rng = random.Random(args.seed)
    source, policy = Path(args.dataset_root), Path(args.policy_path)
    clean = evaluate(APConfig(str(policy), DatasetArgs("local/fuzz", str(source))))
    print(f"undamaged: val AP {clean['val_ap']:.4f}, test AP {clean['test_ap']:.4f}", flush=True)
    ap_tally, train_tally = Counter(), Counter()
    with tempfile.TemporaryDirectory() as tmp:
        for k in range(args.copies):
            copy = Path(tmp) / f"copy{k}"
            shutil.copytree(source, copy)
            if args.drop_checksums:
                (copy / CHECKSUMS_FILE).unlink()
            what = damage(copy, rng)
            kind, detail = ap_outcome(policy, copy, clean)
            ap_tally[kind] += 1
            line = f"{k:3d} {what}: AP {kind}: {detail}"
            if k % args.train_every == 0:
                outcome, message = train_outcome(copy, Path(tmp) / f"run{k}")
                train_tally[outcome] += 1
                line += f" | lerobot-train {outcome} {message}"
            print(line, flush=True)
            shutil.rmtree(copy, ignore_errors=True)
    print(f"\nAP on {args.copies} damaged copies: " + ", ".join(f"{v} {k}" for k, v in sorted(ap_tally.items())))
    print(
        f"lerobot-train on {sum(train_tally.values())} of them: "
        + ", ".join(f"{v} {k}" for k, v in sorted(train_tally.items()))
    )
    if ap_tally["SILENT WRONG"] and not args.drop_checksums:
        raise SystemExit(f"{ap_tally['SILENT WRONG']} silently wrong AP results")


if __name__ == "__main__":
    main()
