#!/usr/bin/env python
"""Per-step planning time of the PPG planner on this machine, next to the naive algorithm in the same
process with the same network: crop and run the UNet once per candidate (batch 1, no de-duplication, no
shared encoder), on as many candidates. Reports a markdown table. That the fast path scores exactly
like the naive one is a test (tests/test_planner.py).

    python scripts/benchmark_planning.py [--checkpoint outputs/ablation/vines_all/full] [--repeats 2]

By default it times the project's SRPNet checkpoints, on a fresh full-size plant with C_0 (the space
visible at the start) already revealed, as in a trial's first step.
"""

import argparse
import time
from pathlib import Path

import lerobot_policy_srpnet
import numpy as np
import torch
from lerobot_policy_srpnet import SRPNetPolicy

from ppg_lerobot.model import Crops, crop_maps
from ppg_lerobot.planner import CEMSettings, MapState, PushScorer, RevealedSpace, cem, exhaustive
from ppg_lerobot.sim import PlantSim, SimConfig

PRETRAINED = Path(lerobot_policy_srpnet.__file__).parent / "pretrained"


def observation(policy: SRPNetPolicy) -> tuple[MapState, np.ndarray]:
    """A fresh simulated plant (seed 0, full size) and C_0, the space visible on it."""
    setup = policy.config.setup
    sim = PlantSim(SimConfig(plant=setup.name, seed=0))
    maps = sim.observe().maps
    sim.close()
    start = RevealedSpace(setup, policy.config.rule)
    start.observe(maps)
    return MapState.from_maps(maps, policy.config.model_inputs.height_scaling.median_blur), start.revealed


def naive_scores(policy, setup, state, pushes, revealed) -> np.ndarray:
    """The naive algorithm: for every candidate, cut its crop and run the whole UNet on it alone."""
    countable = torch.from_numpy(~revealed & setup.roi_mask) & state.depth_valid
    maps = torch.cat([state.rgb, state.height, state.depth_valid[None].float(), countable[None].float()])[None]
    scores = []
    for push in torch.from_numpy(np.asarray(pushes)).float():
        cut = crop_maps(setup.workspace_map, maps, push[None], policy.config.crop_size)
        probability = policy.predict_revealed(Crops(cut[:, :3], cut[:, 3:4], cut[:, 4] > 0.5, push[None]))
        scores.append(int(((probability >= policy.config.reveal_threshold) & (cut[:, 5] > 0.5)).sum()))
    return np.array(scores)


def timed(fn):
    start = time.perf_counter()
    result = fn()
    return result, time.perf_counter() - start


def benchmark(policy: SRPNetPolicy, repeats: int, naive_exhaustive: bool) -> list[tuple]:
    setup = policy.config.setup
    space = setup.action_space
    state, revealed = observation(policy)
    scorer = PushScorer(setup, policy.reveal_model())

    def score(pushes):
        return scorer(state, pushes, revealed)

    settings = CEMSettings()
    searches = {
        "exhaustive": (lambda: exhaustive(score, space), space.grid()),
        f"CEM {settings.iterations} x {settings.samples}": (
            lambda: cem(score, space, np.random.default_rng(0), settings),
            space.grid()[
                np.random.default_rng(0).integers(0, len(space.grid()), settings.iterations * settings.samples)
            ],
        ),
    }
    rows = []
    for name, (plan, candidates) in searches.items():
        times = []
        for _ in range(repeats):
            result, seconds = timed(plan)
            times.append(seconds)
        step = float(np.median(times))
        naive = "-"
        if name != "exhaustive" or naive_exhaustive:
            _, naive_seconds = timed(
                lambda candidates=candidates: naive_scores(policy, setup, state, candidates, revealed)
            )
            naive = f"{naive_seconds:.2f} s ({naive_seconds / step:.1f}x)"
        rows.append((setup.name, name, len(space.grid()), step, result.evaluated, naive))
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--checkpoint", action="append", default=[], help="SRPNet checkpoints (default: the project's)")
    parser.add_argument("--threads", type=int, default=None, help="torch threads (default: torch's)")
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--naive-exhaustive", action="store_true", help="also time naive exhaustive (slow)")
    args = parser.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)
    paths = args.checkpoint or [PRETRAINED / "vines", PRETRAINED / "dracaena"]
    policies = [SRPNetPolicy.from_pretrained(p).eval() for p in paths]
    rows = [row for policy in policies for row in benchmark(policy, args.repeats, args.naive_exhaustive)]
    print(
        f"\n{torch.get_num_threads()} torch threads; network widths {list(policies[0].config.widths)} at "
        f"{policies[0].config.network_size} px\n"
    )
    print(
        "| plant | search | grid pushes | median step | distinct pushes scored | naive, as many candidates (slower by) |"
    )
    print("|---|---|---|---|---|---|")
    for plant, name, grid, seconds, evaluated, naive in rows:
        print(f"| {plant} | {name} | {grid} | {seconds:.2f} s | {evaluated} | {naive} |")


if __name__ == "__main__":
    main()
