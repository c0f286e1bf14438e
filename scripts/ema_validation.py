"""Whether an EMA of SRPNet's weights (LeRobot 0.7's ``--ema.type``) helps: the val AP of every checkpoint of
``lerobot-train`` runs, live weights (``pretrained_model``) and EMA weights (``pretrained_model_ema``) side by
side, on the labelled dataset's val split (decoded once). Writes a JSON of per-step val APs and prints a table.

    python scripts/ema_validation.py --dataset-root <labelled> --runs <run dir> [<run dir> ...] \
        --output policies/lerobot_policy_srpnet/pretrained/validation/ema.json
"""

from __future__ import annotations

import argparse
import json
import platform
from pathlib import Path

import torch
from lerobot_policy_srpnet.labelled_crops import expand, load_crops
from ppg_experiments.average_precision import checkpoint_dirs, load_policy
from ppg_experiments.experiment import DatasetArgs, LabelledDataset

from ppg_lerobot.training import predict_split, split_average_precision


def cpu_name() -> str:
    for line in Path("/proc/cpuinfo").read_text().splitlines() if Path("/proc/cpuinfo").is_file() else []:
        if line.startswith("model name"):
            return line.split(":", 1)[1].strip()
    return platform.processor()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dataset-root", required=True)
    parser.add_argument("--runs", nargs="+", required=True, help="lerobot-train output directories")
    parser.add_argument("--output", help="write the per-step val APs here (JSON)")
    args = parser.parse_args()
    data = LabelledDataset.open(DatasetArgs(Path(args.dataset_root).name, args.dataset_root))
    crops = None
    runs = {}
    for run in args.runs:
        per_step: dict[str, dict[str, float]] = {}
        for path in checkpoint_dirs(Path(run)):
            policy = load_policy(path)
            if crops is None:
                crops = load_crops(data.repo_id, data.root, policy.config, data.episodes["val"], "val split")
            with torch.inference_mode():
                ap = split_average_precision(predict_split(policy.predict_revealed, crops, expand), crops)
            kind = "ema" if path.name.endswith("_ema") else "live"
            per_step.setdefault(str(int(path.parent.name)), {})[kind] = ap
        runs[Path(run).name] = per_step
    print("| run | step | val AP, live weights | val AP, EMA weights |")
    print("|---|---|---|---|")
    for name, per_step in runs.items():
        for step, aps in sorted(per_step.items(), key=lambda item: int(item[0])):
            live, ema = aps.get("live"), aps.get("ema")
            print(f"| {name} | {step} | {live:.4f} | {'-' if ema is None else f'{ema:.4f}'} |")
    if args.output:
        result = {"dataset": str(data.root), "val_pushes": len(crops.actions), "cpu": cpu_name(), "runs": runs}
        Path(args.output).write_text(json.dumps(result, indent=2) + "\n")


if __name__ == "__main__":
    main()
