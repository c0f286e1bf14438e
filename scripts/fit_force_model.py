#!/usr/bin/env python
"""Fit the force model a gentle planner keeps under its budget (``ppg_lerobot.force_model``): seeded
random grid pushes on training plants (seeds below 10000, as the datasets), each push's peak tool-plant
contact force measured by the simulator, then a quantile per insertion level and band of closest approach
to the plant's stem. Writes the model where the planner finds it by default.

    python scripts/fit_force_model.py --plant dracaena --scenes 60 --pushes-per-scene 10

Prints the table and the measured forces' spread per cell; about 4 min for the Dracaena on 2 cores (AMD EPYC family 25).
"""

import argparse
from pathlib import Path

import numpy as np
from tqdm import tqdm

from ppg_lerobot.actions import sample_grid_pushes
from ppg_lerobot.force_model import default_force_model_path, fit_force_model
from ppg_lerobot.plants import plant_setup
from ppg_lerobot.sim import PlantSim, SimConfig


def measure(plant: str, scenes: int, per_scene: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """(pushes (N, 5), peak forces (N,)) of random grid pushes, ``per_scene`` in sequence per plant."""
    rng = np.random.default_rng(seed)
    sim = PlantSim(SimConfig(plant=plant, seed=seed))
    pushes, forces = [], []
    try:
        with tqdm(total=scenes * per_scene, desc=f"{plant} pushes", unit="push") as bar:
            for k in range(scenes):
                sim.reset(seed + k)
                for push in sample_grid_pushes(sim.setup.action_space, rng, per_scene):
                    result = sim.push(push)
                    pushes.append(result.executed.to_array())
                    forces.append(result.load.peak_force_n)
                    bar.update()
    finally:
        sim.close()
    return np.array(pushes), np.array(forces)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--plant", default="dracaena")
    parser.add_argument("--scenes", type=int, default=60)
    parser.add_argument("--pushes-per-scene", type=int, default=10)
    parser.add_argument("--seed", type=int, default=5000, help="first plant seed (training seeds: below 10000)")
    parser.add_argument("--quantile", type=float, default=0.75)
    parser.add_argument("--output", type=Path, default=None, help="default: the model the planner loads")
    args = parser.parse_args()
    if args.seed + args.scenes > 10000:
        parser.error("the plants must be training plants: --seed plus --scenes at most 10000")
    pushes, forces = measure(args.plant, args.scenes, args.pushes_per_scene, args.seed)
    model = fit_force_model(plant_setup(args.plant), pushes, forces, quantile=args.quantile)
    output = args.output or default_force_model_path(args.plant)
    model.save(output)
    print(f"{args.plant}: {len(forces)} pushes on plants {args.seed}-{args.seed + args.scenes - 1}; wrote {output}")
    print(f"peak contact force (N), quantile {args.quantile} per insertion level and closest approach to the stem:")
    bands = [f"from {edge * 100:.0f} cm" for edge in model.radius_edges_m]
    print("| level (m) | " + " | ".join(bands) + " |\n|---|" + "---|" * len(bands))
    for z, row in zip(model.z_levels, model.force_n, strict=True):
        print(f"| {z:.3f} | " + " | ".join(f"{v:.1f}" for v in row) + " |")


if __name__ == "__main__":
    main()
