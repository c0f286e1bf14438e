#!/usr/bin/env python
"""Throughput of the label rules on simulated push pairs, and of the whole label command on a dataset.

    python scripts/speed_labels.py --pairs 40 [--dataset-root data/ppg_vines --dataset-repo-id me/ppg_vines]

Rule timings exclude simulating and decoding: they time ``ppg_lerobot.labels.reveal`` on maps already in
memory. The optional dataset run times ``ppg-label`` end to end (decoding, labelling, encoding, writing). The
Dracaena's alignment alone is timed as today and as earlier versions made it, on the same clouds.
"""

import argparse
import shutil
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from ppg_lerobot.actions import sample_grid_pushes
from ppg_lerobot.labels import reveal
from ppg_lerobot.registration import DEFAULT_REGISTRATION, plant_points, register
from ppg_lerobot.sim import PlantSim, SimConfig

# The alignment of earlier versions: FPFH + RANSAC on every push, ICP at 4 mm voxels, 60 iterations
EARLIER = replace(
    DEFAULT_REGISTRATION, local_first=False, fine_voxel=0.004, icp_iterations=60, icp_relative_change=1e-7
)


def push_pairs(plant: str, n: int, seed: int):
    sim = PlantSim(SimConfig(plant=plant, seed=seed))
    before = sim.observe()
    pairs = []
    for push in sample_grid_pushes(sim.setup.action_space, np.random.default_rng(seed), n):
        sim.push(push)
        after = sim.observe()
        pairs.append((before.maps, after.maps))
        before = after
    return sim.setup, pairs


def time_rule(rule: str, setup, pairs) -> float:
    t0 = time.perf_counter()
    for before, after in pairs:
        reveal(rule, before, after, setup.workspace_map)
    return (time.perf_counter() - t0) / len(pairs)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--pairs", type=int, default=40)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--dataset-root", type=Path, default=None)
    parser.add_argument("--dataset-repo-id", default="local/ppg")
    args = parser.parse_args(argv)

    print("| rule | pairs | seconds per push | pushes per second | target |")
    print("|---|---|---|---|---|")
    vines, vine_pairs = push_pairs("vines", args.pairs, args.seed)
    for rule in ("vines_all", "vines_5cm"):
        s = time_rule(rule, vines, vine_pairs)
        print(f"| {rule} | {len(vine_pairs)} | {s:.4f} | {1 / s:.0f} | >= 20 pushes/s |")
    dracaena, dracaena_pairs = push_pairs("dracaena", args.pairs, args.seed)
    s = time_rule("dracaena", dracaena, dracaena_pairs)
    print(f"| dracaena | {len(dracaena_pairs)} | {s:.3f} | {1 / s:.1f} | >= 8 pushes/s |")
    clouds = [
        [plant_points(maps, dracaena.workspace_map, DEFAULT_REGISTRATION.min_plant_height) for maps in pair]
        for pair in dracaena_pairs
    ]
    print("\n| Dracaena alignment alone | seconds per push | global searches |\n|---|---|---|")
    for label, params in (("local first (today)", DEFAULT_REGISTRATION), ("global every push (before)", EARLIER)):
        t0 = time.perf_counter()
        searches = [register(before, after, params).search for before, after in clouds]
        elapsed = (time.perf_counter() - t0) / len(clouds)
        print(f"| {label} | {elapsed:.3f} | {searches.count('global')} of {len(clouds)} |")

    if args.dataset_root is not None:
        from ppg_datasets.label import LabelConfig, label_dataset

        target = Path(tempfile.mkdtemp()) / "labelled"
        t0 = time.perf_counter()
        summary = label_dataset(LabelConfig(args.dataset_repo_id, str(args.dataset_root), str(target)))
        elapsed = time.perf_counter() - t0
        print(
            f"\nppg-label end to end on {args.dataset_root}: {summary['pushes']} pushes ({summary['rule']}) in "
            f"{elapsed:.1f} s = {summary['pushes'] / elapsed:.1f} pushes/s"
        )
        shutil.rmtree(target.parent, ignore_errors=True)


if __name__ == "__main__":
    main()
