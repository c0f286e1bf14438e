#!/usr/bin/env python
"""What glibc's malloc costs SRPNet, in one process: steps of a checkpoint's network (one thread), first
with glibc's default settings, then after ``keep_freed_memory()`` (ppg_lerobot.allocator) in the same
process; wall, user and system CPU time and page faults per step. ``--what train``: training steps on
random crops; ``--what plan``: the planner's CEM steps (3 x 300, float32) on a fresh simulated plant.

    python scripts/speed_memory_reuse.py --checkpoint policies/lerobot_policy_srpnet/pretrained/vines --steps 5
    python scripts/speed_memory_reuse.py --what plan --steps 3
"""

import argparse
import resource
import time
from pathlib import Path

import numpy as np
import torch

from ppg_lerobot.allocator import keep_freed_memory
from ppg_lerobot.model import Crops
from ppg_lerobot.scorers import NetworkScorer, PushScorer
from ppg_lerobot.search import CEMSettings, cem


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


def training_step(checkpoint: Path, batch_size: int):
    from speed_planning import load  # scripts/ beside this one: the checkpoint in float32

    policy = load(checkpoint).train()  # trained on further: a step's time does not depend on the weights
    config = policy.config
    optimizer = torch.optim.Adam(policy.parameters(), lr=1e-3)
    generator = torch.Generator().manual_seed(0)
    crops = random_crops(config.crop_size, batch_size, generator)

    def step():
        loss, _ = policy.loss_on_crops(crops, generator)
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()

    return step, f"training, {config.crop_size} px crops, batch {batch_size}"


def planning_step(checkpoint: Path):
    from speed_planning import load, observation  # scripts/ beside this one

    policy = load(checkpoint)
    setup, space = policy.config.setup, policy.config.setup.action_space
    state, revealed = observation(policy)
    config = policy.config
    model = NetworkScorer(setup, policy.model, config.reveal_threshold, torch.float32, config.planner_batch_size)

    def step():
        scorer = PushScorer(setup, model)  # nothing carried over from an earlier step, as in PPG.choose
        cem(lambda pushes: scorer(state, pushes, revealed), space, np.random.default_rng(0), CEMSettings())

    return step, f"planning, CEM 3 x 300 at {config.crop_size} px, float32"


def timed_steps(step, steps: int) -> dict:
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
    parser.add_argument("--what", choices=("train", "plan"), default="train")
    parser.add_argument("--steps", type=int, default=5)
    parser.add_argument("--batch-size", type=int, default=32)
    args = parser.parse_args()
    torch.set_num_threads(1)  # as each Table 1 cell trains, and each benchmark worker plans
    if args.what == "train":
        step, what = training_step(args.checkpoint, args.batch_size)
    else:
        step, what = planning_step(args.checkpoint)
    rows = {"glibc's defaults": timed_steps(step, args.steps)}
    if not keep_freed_memory():
        raise SystemExit("keep_freed_memory() changed nothing here (not glibc, or MALLOC_*/GLIBC_TUNABLES set)")
    rows["freed memory kept"] = timed_steps(step, args.steps)
    print(f"{args.checkpoint.name}: {what}, {args.steps} steps each, 1 thread")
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
