#!/usr/bin/env python
"""What glibc's malloc costs a training step, in one process: training steps of a checkpoint's network on
random crops (one thread), first with glibc's default settings, then after ``keep_freed_memory()``
(ppg_lerobot.allocator) in the same process; wall, user and system CPU time and page faults per step.

    python scripts/speed_memory_reuse.py --checkpoint policies/lerobot_policy_srpnet/pretrained/vines --steps 5
"""

import argparse
import resource
import time
from pathlib import Path

import torch
from lerobot.configs.policies import PreTrainedConfig
from lerobot_policy_srpnet import SRPNetPolicy

from ppg_lerobot.allocator import keep_freed_memory
from ppg_lerobot.model import Crops


def random_crops(size: int, batch: int, generator: torch.Generator) -> Crops:
    def uniform(*shape):
        return torch.rand(*shape, generator=generator)

    return Crops(
        rgb=uniform(batch, 3, size, size),
        height=uniform(batch, 1, size, size) * 0.2,
        depth_valid=torch.ones(batch, size, size, dtype=torch.bool),
        actions=uniform(batch, 5),
        revealed=uniform(batch, size, size) > 0.98,
        valid=torch.ones(batch, size, size, dtype=torch.bool),
        height_drop=uniform(batch, size, size) * 0.01,
    )


def timed_steps(policy, optimizer, crops, generator, steps: int) -> dict:
    def step():
        loss, _ = policy.loss_on_crops(crops, generator)
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()

    step()  # warm up: the first step allocates what the others reuse
    before, start = resource.getrusage(resource.RUSAGE_SELF), time.perf_counter()
    for _ in range(steps):
        step()
    after, wall = resource.getrusage(resource.RUSAGE_SELF), time.perf_counter() - start
    return {
        "wall": wall / steps,
        "user": (after.ru_utime - before.ru_utime) / steps,
        "system": (after.ru_stime - before.ru_stime) / steps,
        "faults": (after.ru_minflt - before.ru_minflt) / steps,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--checkpoint", type=Path, default=Path("policies/lerobot_policy_srpnet/pretrained/vines"))
    parser.add_argument("--steps", type=int, default=5)
    parser.add_argument("--batch-size", type=int, default=32)
    args = parser.parse_args()
    torch.set_num_threads(1)  # as each Table 1 cell trains
    config = PreTrainedConfig.from_pretrained(args.checkpoint)
    config.precision = "float32"
    torch.manual_seed(0)
    policy = SRPNetPolicy(config).train()  # the checkpoint's network, freshly initialised
    optimizer = torch.optim.Adam(policy.parameters(), lr=1e-3)
    generator = torch.Generator().manual_seed(0)
    crops = random_crops(config.crop_size, args.batch_size, generator)
    rows = {"glibc's defaults": timed_steps(policy, optimizer, crops, generator, args.steps)}
    if not keep_freed_memory():
        raise SystemExit("keep_freed_memory() changed nothing here (not glibc, or MALLOC_*/GLIBC_TUNABLES set)")
    rows["freed memory kept"] = timed_steps(policy, optimizer, crops, generator, args.steps)
    print(
        f"{args.checkpoint.name}: {config.crop_size} px crops, batch {args.batch_size}, {args.steps} steps each, 1 thread"
    )
    print("| malloc | wall s/step | user s | system s | page faults | CPU s against the defaults |")
    print("|---|---|---|---|---|---|")
    base = rows["glibc's defaults"]
    for name, row in rows.items():
        ratio = (base["user"] + base["system"]) / (row["user"] + row["system"])
        print(
            f"| {name} | {row['wall']:.2f} | {row['user']:.2f} | {row['system']:.2f} | {row['faults']:,.0f} | "
            f"{ratio:.2f}x |"
        )


if __name__ == "__main__":
    main()
