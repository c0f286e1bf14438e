#!/usr/bin/env python
"""SRPNet training throughput on this machine, in samples per second, measured side by side:

- ``lerobot-train``'s data path: LeRobot's DataLoader decodes the map videos of every sample, then the
  policy's ``forward`` crops, augments and runs the network (what ``lerobot-train`` does each step);
- the in-memory path of ``ppg-srpnet-ablation`` / ``ppg_lerobot.training``: crops decoded once, then the
  same ``loss_on_crops``;

each for the paper's network (widths 64..512 at 200 px) and the CPU network used for the reported
tables (widths 16..128 at 100 px). Prints a markdown table with the ratio to the lerobot-train path.

    python scripts/benchmark_training.py --dataset-root data/ppg_vines_vines_all --steps 10
"""

import argparse
import time
from pathlib import Path

import torch
from lerobot.datasets import LeRobotDataset
from lerobot_policy_srpnet import SRPNetPolicy
from lerobot_policy_srpnet.experiment import DatasetArgs, LabelledDataset
from lerobot_policy_srpnet.labelled_crops import expand, load_crops

NETWORKS = {
    "paper (64-512, 200 px)": {},
    "CPU (16-128, 100 px)": {"widths": [16, 16, 32, 64, 128], "network_size": 100, "action_channels": 32},
}


def step(policy, optimizer, crops) -> None:
    loss, _ = policy.loss_on_crops(crops)
    optimizer.zero_grad()
    loss.backward()
    optimizer.step()


def time_lerobot_path(policy, data, batch_size: int, steps: int, workers: int) -> float:
    dataset = LeRobotDataset(data.repo_id, root=data.root, episodes=data.episodes["train"])
    loader = torch.utils.data.DataLoader(
        dataset, batch_size=batch_size, shuffle=True, num_workers=workers, generator=torch.Generator().manual_seed(0)
    )
    optimizer = torch.optim.Adam(policy.parameters())
    batches = iter(loader)
    step(policy, optimizer, policy.crops(next(batches)))  # warm-up
    start = time.perf_counter()
    for _ in range(steps):
        step(policy, optimizer, policy.crops(next(batches)))
    return steps * batch_size / (time.perf_counter() - start)


def time_memory_path(policy, crops, batch_size: int, steps: int) -> float:
    optimizer = torch.optim.Adam(policy.parameters())
    generator = torch.Generator().manual_seed(0)
    index = lambda: torch.randint(0, len(crops.actions), (batch_size,), generator=generator)  # noqa: E731
    step(policy, optimizer, expand(crops.select(index())))
    start = time.perf_counter()
    for _ in range(steps):
        step(policy, optimizer, expand(crops.select(index())))
    return steps * batch_size / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--dataset-root", required=True)
    parser.add_argument("--dataset-repo-id", default=None)
    parser.add_argument("--batch-size", type=int, default=32)
    parser.add_argument("--steps", type=int, default=10)
    parser.add_argument("--workers", type=int, default=2, help="DataLoader workers of the lerobot-train path")
    parser.add_argument("--cache-pushes", type=int, default=256, help="train crops decoded for the in-memory path")
    args = parser.parse_args()
    root = Path(args.dataset_root)
    data = LabelledDataset.open(DatasetArgs(args.dataset_repo_id or root.name, str(root)))
    torch.manual_seed(0)
    rows = []
    for name, overrides in NETWORKS.items():
        config = data.policy_config(**overrides)
        policy = SRPNetPolicy(config).train()
        lerobot = time_lerobot_path(policy, data, args.batch_size, args.steps, args.workers)
        start = time.perf_counter()
        episodes = data.episodes["train"][: max(1, args.cache_pushes // 10)]
        crops = load_crops(data.repo_id, data.root, config, episodes, desc="decoding once")
        decode = len(crops.actions) / (time.perf_counter() - start)
        memory = time_memory_path(policy, crops, args.batch_size, args.steps)
        rows.append((name, lerobot, memory, decode))
    print(f"\nbatch {args.batch_size}, {args.steps} timed steps, {torch.get_num_threads()} torch threads\n")
    print(
        "| network | lerobot-train path (samples/s) | in-memory path (samples/s) | ratio | one-off decode (pushes/s) |"
    )
    print("|---|---|---|---|---|")
    for name, lerobot, memory, decode in rows:
        print(f"| {name} | {lerobot:.1f} | {memory:.1f} | {memory / lerobot:.1f}x | {decode:.1f} |")


if __name__ == "__main__":
    main()
