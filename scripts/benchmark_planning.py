#!/usr/bin/env python
"""Per-step planning time of the PPG planner on this machine, next to the naive algorithm in the same
process with the same network: crop and run the UNet once per candidate (batch 1, no de-duplication, no
shared encoder), on as many candidates. Reports a markdown table. That the fast path scores exactly
like the naive one is a test (tests/test_planner.py).

    python scripts/benchmark_planning.py [--checkpoint outputs/ablation/vines_all/full] [--repeats 2]

Without a checkpoint, each plant gets the CPU network (widths 16..128 at 100 px) with random weights:
timing does not depend on what the network learnt.
"""

import argparse
import time

import numpy as np
import torch
from lerobot.configs.types import FeatureType, PolicyFeature
from lerobot_policy_srpnet import SRPNetConfig, SRPNetPolicy

from ppg_lerobot.planner import CEMSettings, CropModel, MapState, PushScorer, cem, exhaustive
from ppg_lerobot.plants import PLANTS
from ppg_lerobot.sim import PlantSim, SimConfig

CPU_NETWORK = {"widths": [16, 16, 32, 64, 128], "network_size": 100, "action_channels": 32}


def cpu_policy(plant: str) -> SRPNetPolicy:
    rows, cols = PLANTS[plant].workspace_map.shape
    config = SRPNetConfig(plant=plant, device="cpu", **CPU_NETWORK)
    config.input_features = {
        "observation.images.map_rgb": PolicyFeature(FeatureType.VISUAL, (3, rows, cols)),
        "observation.images.map_depth": PolicyFeature(FeatureType.VISUAL, (1, rows, cols)),
    }
    config.output_features = {"action": PolicyFeature(FeatureType.ACTION, (5,))}
    torch.manual_seed(0)
    return SRPNetPolicy(config).eval()


def observation(plant: str) -> tuple[MapState, np.ndarray]:
    sim = PlantSim(SimConfig(plant=plant, seed=0))
    maps = sim.observe().maps
    sim.close()
    state = MapState(
        torch.from_numpy(maps.rgb).permute(2, 0, 1).float() / 255,
        torch.from_numpy(maps.height)[None],
        torch.from_numpy(maps.valid),
    )
    return state, np.zeros(maps.valid.shape, dtype=bool)


def naive_scores(policy, setup, state, pushes, revealed) -> np.ndarray:
    crop_size = policy.config.crop_size
    one = PushScorer(
        setup, CropModel(setup, policy.predict_revealed, crop_size, policy.config.reveal_threshold), crop_size, 1
    )
    return np.array([one(state, p[None], revealed)[0] for p in pushes])


def timed(fn):
    start = time.perf_counter()
    result = fn()
    return result, time.perf_counter() - start


def benchmark(policy: SRPNetPolicy, repeats: int, naive_exhaustive: bool) -> list[tuple]:
    setup = policy.config.setup
    space = setup.action_space
    state, revealed = observation(setup.name)
    scorer = PushScorer(setup, policy.reveal_model(), policy.config.crop_size)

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
    parser.add_argument("--checkpoint", action="append", default=[], help="an SRPNet checkpoint (repeatable)")
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--naive-exhaustive", action="store_true", help="also time naive exhaustive (slow)")
    args = parser.parse_args()
    policies = [SRPNetPolicy.from_pretrained(p).eval() for p in args.checkpoint] or [cpu_policy(p) for p in PLANTS]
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
