#!/usr/bin/env python
"""SRPNet training throughput on this machine, in samples per second, every precision in one run:

- ``lerobot-train``'s data path: LeRobot's DataLoader decodes the map videos of every sample, then the
  policy's ``forward`` crops, augments and runs the network (what ``lerobot-train`` does each step);
- the in-memory path of ``ppg-srpnet-ablation`` / ``ppg_lerobot.training``: crops decoded once, then the
  same ``loss_on_crops``;

each for the paper's network (widths 64..512 at 200 px) and the CPU network of the project's checkpoints
(widths 16..128 at 100 px), in float32 (as shipped before: NCHW), bfloat16 (``--policy.dtype``: autocast,
channels_last activations) and bfloat16 with ``--policy.compile_model=true``. Prints a markdown table;
speed-ups are against float32 on the same path in this run.

    python scripts/speed_training.py --dataset-root data/ppg_vines_vines_all --steps 10
"""

import argparse
import time
from pathlib import Path

import torch
from lerobot.datasets import LeRobotDataset
from lerobot_policy_srpnet import SRPNetPolicy
from ppg_experiments.experiment import DatasetArgs, LabelledDataset
from ppg_experiments.labelled_crops import expand, load_crops

NETWORKS = {
    "paper (64-512, 200 px)": {},
    "CPU (16-128, 100 px)": {"widths": [16, 16, 32, 64, 128], "network_size": 100, "action_channels": 32},
}
PRECISIONS = {
    "float32": {"dtype": "float32"},
    "bfloat16": {"dtype": "bfloat16"},
    "bfloat16 + compile": {"dtype": "bfloat16", "compile_model": True},
}


def step(policy, optimizer, crops) -> None:
    loss, _ = policy.loss_on_crops(crops)
    optimizer.zero_grad()
    loss.backward()
    optimizer.step()


def samples_per_second(policy, batches, batch_size: int, steps: int) -> float:
    optimizer = torch.optim.Adam(policy.parameters())
    for _ in range(2):  # warm-up: oneDNN primitives, and the compile where asked
        step(policy, optimizer, next(batches))
    start = time.perf_counter()
    for _ in range(steps):
        step(policy, optimizer, next(batches))
    return steps * batch_size / (time.perf_counter() - start)


def lerobot_batches(policy, data, batch_size: int, workers: int):
    dataset = LeRobotDataset(data.repo_id, root=data.root, episodes=data.episodes["train"])
    loader = torch.utils.data.DataLoader(
        dataset, batch_size=batch_size, shuffle=True, num_workers=workers, generator=torch.Generator().manual_seed(0)
    )
    while True:
        for batch in loader:
            yield policy.crops(batch)


def memory_batches(crops, batch_size: int):
    generator = torch.Generator().manual_seed(0)
    while True:
        yield expand(crops.select(torch.randint(0, len(crops.actions), (batch_size,), generator=generator)))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--dataset-root", required=True)
    parser.add_argument("--dataset-repo-id", default=None)
    parser.add_argument("--batch-size", type=int, default=16)
    parser.add_argument("--steps", type=int, default=10)
    parser.add_argument("--threads", type=int, default=2, help="torch threads (default 2, this machine's cores)")
    parser.add_argument("--workers", type=int, default=2, help="DataLoader workers of the lerobot-train path")
    parser.add_argument("--cache-pushes", type=int, default=256, help="train crops decoded for the in-memory path")
    parser.add_argument("--skip-lerobot", action="store_true", help="only the in-memory path")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    root = Path(args.dataset_root)
    data = LabelledDataset.open(DatasetArgs(args.dataset_repo_id or root.name, str(root)))
    rows = []
    for network, size in NETWORKS.items():
        base = data.policy_config(**size, dtype="float32")
        crops = load_crops(data.repo_id, data.root, base, data.episodes["train"][: max(1, args.cache_pushes // 10)])
        for path in ("in-memory", "lerobot-train"):
            if path == "lerobot-train" and args.skip_lerobot:
                continue
            speeds = {}
            for precision, overrides in PRECISIONS.items():
                if path == "lerobot-train" and overrides.get("compile_model"):
                    continue  # the data path, not the network, bounds it
                torch.manual_seed(0)
                policy = SRPNetPolicy(data.policy_config(**size, **overrides)).train()
                batches = (
                    memory_batches(crops, args.batch_size)
                    if path == "in-memory"
                    else lerobot_batches(policy, data, args.batch_size, args.workers)
                )
                speeds[precision] = samples_per_second(policy, batches, args.batch_size, args.steps)
                print(f"{network}, {path}, {precision}: {speeds[precision]:.1f} samples/s", flush=True)
            rows.append((network, path, speeds))
    print(f"\nbatch {args.batch_size}, {args.steps} timed steps, {torch.get_num_threads()} torch threads\n")
    print("| network | path | " + " | ".join(PRECISIONS) + " |")
    print("|---|---|" + "---|" * len(PRECISIONS))
    for network, path, speeds in rows:
        cells = [
            f"{speeds[p]:.1f} ({speeds[p] / speeds['float32']:.1f}x)" if p in speeds else "-" for p in PRECISIONS
        ]
        print(f"| {network} | {path} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
