#!/usr/bin/env python
"""SRPNet training throughput on this machine, in samples per second, every precision in one run:

- ``lerobot-train``'s data path, for each labelled dataset given (ppg-label's ``--map_storage`` image or
  video layout): LeRobot's DataLoader decodes the maps and labels of every sample, then the policy's
  ``forward`` crops, augments and runs the network (what ``lerobot-train`` does each step); and that data
  path alone, without the network;
- the in-memory path of ``ppg-srpnet-ablation`` / ``ppg_lerobot.training``: crops decoded once, then the
  same ``loss_on_crops``;

each for the paper's network (widths 64..512 at 200 px) and the CPU network of the project's checkpoints
(widths 16..128 at 100 px), in float32 (as shipped before: NCHW), bfloat16 (``--policy.precision``: autocast,
channels_last activations) and bfloat16 with ``--policy.compile_model=true``. Prints a markdown table
(speed-ups against the first precision on the same path), each lerobot-train path's slow-down against
the in-memory one, and each dataset's size on disk.

    python scripts/speed_training.py --dataset-root data/vines_image data/vines_video --steps 10
"""

import argparse
import time
from pathlib import Path

import torch
from lerobot.datasets import LeRobotDataset, LeRobotDatasetMetadata
from lerobot_policy_srpnet import SRPNetPolicy, make_srpnet_pre_post_processors
from lerobot_policy_srpnet.labelled_crops import expand, load_crops
from ppg_experiments.experiment import DatasetArgs, LabelledDataset

from ppg_lerobot.features import MAP_RGB_KEY

NETWORKS = {  # name: (table label, SRPNet config)
    "paper": ("paper (64-512, 200 px)", {}),
    "cpu": ("CPU (16-128, 100 px)", {"widths": [16, 16, 32, 64, 128], "network_size": 100, "action_channels": 128}),
}
PRECISIONS = {
    "float32": {"precision": "float32"},
    "bfloat16": {"precision": "bfloat16"},
    "bfloat16 + compile": {"precision": "bfloat16", "compile_model": True},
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
    preprocessor, _ = make_srpnet_pre_post_processors(policy.config)
    loader = torch.utils.data.DataLoader(
        dataset, batch_size=batch_size, shuffle=True, num_workers=workers, generator=torch.Generator().manual_seed(0)
    )
    while True:
        for batch in loader:
            yield policy.crops(preprocessor(batch))


def memory_batches(crops, batch_size: int):
    generator = torch.Generator().manual_seed(0)
    while True:
        yield expand(crops.select(torch.randint(0, len(crops.actions), (batch_size,), generator=generator)))


def data_only_samples_per_second(policy, data, batch_size: int, workers: int, steps: int) -> float:
    """What lerobot-train's data path alone delivers: decoding and cropping, no network."""
    batches = lerobot_batches(policy, data, batch_size, workers)
    next(batches)
    start = time.perf_counter()
    for _ in range(steps):
        next(batches)
    return steps * batch_size / (time.perf_counter() - start)


def layout(data) -> str:
    return data.features[MAP_RGB_KEY]["dtype"]


def disk_mb(root: Path) -> float:
    return sum(p.stat().st_size for p in root.rglob("*") if p.is_file()) / 1e6


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--dataset-root", nargs="+", required=True, help="labelled datasets (one per map layout)")
    parser.add_argument("--batch-size", type=int, default=16)
    parser.add_argument("--steps", type=int, default=10)
    parser.add_argument("--threads", type=int, default=2, help="torch threads (default 2, this machine's cores)")
    parser.add_argument("--workers", type=int, default=0, help="DataLoader workers of the lerobot-train path")
    parser.add_argument("--cache-pushes", type=int, default=256, help="train crops decoded for the in-memory path")
    parser.add_argument("--skip-lerobot", action="store_true", help="only the in-memory path")
    parser.add_argument("--networks", nargs="+", choices=list(NETWORKS), default=list(NETWORKS))
    parser.add_argument("--precisions", nargs="+", choices=list(PRECISIONS), default=list(PRECISIONS))
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    datasets = [LabelledDataset.open(DatasetArgs(Path(r).name, r)) for r in args.dataset_root]
    rows, data_only = [], {}
    for name in args.networks:
        network, size = NETWORKS[name]
        first = datasets[0]
        crops = load_crops(
            first.repo_id,
            first.root,
            first.policy_config(**size, precision="float32"),
            first.episodes["train"][: max(1, args.cache_pushes // 10)],
        )
        paths = [("in-memory", first)] + (
            [] if args.skip_lerobot else [(f"lerobot-train, {layout(d)} maps", d) for d in datasets]
        )
        for path, data in paths:
            speeds = {}
            for precision in args.precisions:
                overrides = PRECISIONS[precision]
                if path != "in-memory" and overrides.get("compile_model"):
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
            if path != "in-memory" and path not in data_only:
                data_only[path] = data_only_samples_per_second(policy, data, args.batch_size, args.workers, args.steps)
    print(
        f"\nbatch {args.batch_size}, {args.steps} timed steps, {torch.get_num_threads()} torch threads, "
        f"{args.workers} DataLoader workers\n"
    )
    print("| network | path | " + " | ".join(args.precisions) + " |")
    print("|---|---|" + "---|" * len(args.precisions))
    for network, path, speeds in rows:
        cells = [
            f"{speeds[p]:.1f} ({speeds[p] / speeds[args.precisions[0]]:.1f}x)" if p in speeds else "-"
            for p in args.precisions
        ]
        print(f"| {network} | {path} | " + " | ".join(cells) + " |")
    memory = {network: speeds for network, path, speeds in rows if path == "in-memory"}
    print("\nlerobot-train against the in-memory path (slow-down, same network and precision):")
    for network, path, speeds in rows:
        if path != "in-memory":
            print(f"- {network}, {path}: " + ", ".join(f"{p} {memory[network][p] / v:.2f}x" for p, v in speeds.items()))
    print("\nthe data path alone (decode + crop, no network) and the datasets on disk:")
    for data, (path, speed) in zip(datasets, data_only.items(), strict=False):
        pushes = LeRobotDatasetMetadata(data.repo_id, root=data.root).total_frames
        print(
            f"- {path}: {speed:.1f} samples/s; {disk_mb(data.root):.1f} MB for {pushes} pushes "
            f"({disk_mb(data.root) * 1000 / pushes:.0f} kB per push)"
        )


if __name__ == "__main__":
    main()
