#!/usr/bin/env python
"""Where the simulator's time goes, per push: MuJoCo's stepping, the Python work around each step (tool
interpolation, wake and calm bookkeeping), settling, rendering, the sensor model and map resampling.

Seeded random grid pushes on one plant, each followed by an observation (as a recording does), under
cProfile; every function's own time is put into one of the categories below and reported per push, and
MuJoCo's own timers split the stepping into its stages. A new plant's build and presettle are timed apart.

    python scripts/profile_sim.py --plant vines --pushes 10 [--integrator euler]
"""

import argparse
import cProfile
import os
import pstats
import tempfile
import time

import mujoco
import numpy as np

from ppg_lerobot.actions import sample_grid_pushes
from ppg_lerobot.sim import PlantSim, SimConfig
from ppg_lerobot.sim.scene_cache import CACHE_ENV
from ppg_lerobot.sim.studies import add_integrator_option

# (category, predicate on (file, function name)); the first that matches takes a function's own time
CATEGORIES = [
    ("MuJoCo stepping (mj_step)", lambda f, n: "mujoco._functions.mj_step" in n),
    ("MuJoCo forward before rendering", lambda f, n: "mujoco._functions.mj_forward" in n),
    ("rendering (GL)", lambda f, n: "mujoco._render" in n or "mujoco/renderer" in f),
    ("sensor model", lambda f, n: f.endswith("sim/sensor.py")),
    ("map resampling", lambda f, n: f.endswith("geometry.py")),
    ("Python around each step (interpolation, wake and calm bookkeeping)", lambda f, n: f.endswith("simulator.py")),
]


def category(file: str, name: str) -> str:
    return next((label for label, match in CATEGORIES if match(file, name)), "numpy and the rest")


def scene_seconds(config: SimConfig) -> tuple[float, float]:
    """Seconds to make the plant of ``config``: built and settled, then from the settled-scene cache."""
    with tempfile.TemporaryDirectory() as cache:
        os.environ[CACHE_ENV] = cache
        times = []
        for _ in range(2):
            start = time.perf_counter()
            PlantSim(config).close()
            times.append(time.perf_counter() - start)
    del os.environ[CACHE_ENV]
    return times[0], times[1]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--plant", default="vines")
    parser.add_argument("--pushes", type=int, default=10)
    parser.add_argument("--seed", type=int, default=60000)
    add_integrator_option(parser)
    args = parser.parse_args()
    config = SimConfig(plant=args.plant, seed=args.seed, integrator=args.integrator)
    built, cached = scene_seconds(config)
    sim = PlantSim(config)
    pushes = sample_grid_pushes(sim.setup.action_space, np.random.default_rng(0), args.pushes)
    steps, timers = 0, mujoco_timers(sim)
    profiler = cProfile.Profile()
    start = time.perf_counter()
    profiler.enable()
    for push in pushes:
        steps += sim.push(push).physics_steps
        sim.observe()
    profiler.disable()
    wall = time.perf_counter() - start
    totals: dict[str, float] = {}
    for (file, _, name), (_, _, own, _, _) in pstats.Stats(profiler).stats.items():
        totals[category(file, name)] = totals.get(category(file, name), 0.0) + own
    profiled = sum(totals.values())
    print(f"{args.plant}: a new plant takes {built:.2f} s to build and settle, {cached:.2f} s from the scene cache")
    print(f"{len(pushes)} pushes on it: {steps / len(pushes):.0f} MuJoCo steps and {wall / len(pushes):.2f} s a push")
    print("| where | s a push | share |\n|---|---|---|")
    for label, seconds in sorted(totals.items(), key=lambda item: -item[1]):
        print(f"| {label} | {seconds / len(pushes):.3f} | {100 * seconds / profiled:.0f} % |")
    stages = {k: v - timers[k] for k, v in mujoco_timers(sim).items() if v - timers[k] > 0.0}
    print("MuJoCo's own timers, ms a step: " + ", ".join(f"{k} {1e3 * v / steps:.3f}" for k, v in stages.items()))
    sim.close()


def mujoco_timers(sim) -> dict[str, float]:
    names = [n for n in dir(mujoco.mjtTimer) if n.startswith("mjTIMER_") and n != "mjNTIMER"]
    return {n.removeprefix("mjTIMER_"): sim.data.timer[getattr(mujoco.mjtTimer, n)].duration for n in names}


if __name__ == "__main__":
    main()
