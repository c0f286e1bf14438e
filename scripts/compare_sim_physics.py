#!/usr/bin/env python
"""What a change of MuJoCo's solver options does to the simulated pushes: the same seeded random grid
pushes (several per plant, as a recording does), run with today's options and with ``--set``, paired push
by push. Prints the revealed area per push of each (the plant's label rule, exact frames), the paired
difference with its 95 % CI, and the seconds per push of each, the two alternating in one process.

    python scripts/compare_sim_physics.py --plant vines --set integrator=Euler --pushes 200

The settled-scene cache is off here: each side builds and settles its own scenes under its own options.
"""

import argparse
import json
import os
import time
from pathlib import Path

import mujoco
import numpy as np

from ppg_lerobot.evaluation import mean_ci
from ppg_lerobot.sim import SimConfig
from ppg_lerobot.sim.scene_cache import CACHE_ENV
from ppg_lerobot.sim.studies import random_push_study

COMPILE = mujoco.MjModel.from_xml_string


def options_set(changes: dict[str, str]):
    """``mujoco.MjModel.from_xml_string`` that also sets ``changes`` on every model's ``opt``."""

    def compile_with(xml: str, *args, **kwargs):
        model = COMPILE(xml, *args, **kwargs)
        for name, value in changes.items():
            current = getattr(model.opt, name)
            if name == "integrator":
                value = getattr(mujoco.mjtIntegrator, f"mjINT_{value.upper()}")
            setattr(model.opt, name, type(current)(value))
        return model

    return compile_with


def run(config: SimConfig, scenes: int, per_scene: int, changes: dict[str, str]) -> tuple[list[float], float]:
    mujoco.MjModel.from_xml_string = options_set(changes) if changes else COMPILE
    try:
        start = time.perf_counter()
        records = random_push_study(config, scenes, per_scene, seed=7, progress=False)
        return [r.revealed_cm2 for r in records], time.perf_counter() - start
    finally:
        mujoco.MjModel.from_xml_string = COMPILE


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--plant", default="vines")
    parser.add_argument("--set", action="append", default=[], help="option=value, e.g. integrator=Euler")
    parser.add_argument("--pushes", type=int, default=200)
    parser.add_argument("--pushes-per-plant", type=int, default=10)
    parser.add_argument("--seed", type=int, default=63000)
    parser.add_argument("--output", type=Path, default=None, help="write the per-push areas here (json)")
    args = parser.parse_args()
    changes = dict(item.split("=", 1) for item in args.set)
    if not changes:
        parser.error("give at least one --set option=value")
    os.environ[CACHE_ENV] = "off"
    scenes = -(-args.pushes // args.pushes_per_plant)
    today, new = [], []
    seconds = {"today": 0.0, "new": 0.0}
    for k in range(scenes):  # alternating scene by scene, so that both see the same machine load
        scene = SimConfig(plant=args.plant, seed=args.seed + k)
        areas, s = run(scene, 1, args.pushes_per_plant, {})
        today += areas
        seconds["today"] += s
        areas, s = run(scene, 1, args.pushes_per_plant, changes)
        new += areas
        seconds["new"] += s
        print(f"plant {k + 1}/{scenes}: {np.mean(today):.1f} / {np.mean(new):.1f} cm^2 a push so far", flush=True)
    n = len(today)
    diff = mean_ci(list(np.array(new) - np.array(today)))
    print(f"\n{args.plant}, {n} pushes on {scenes} plants (seeds {args.seed}-{args.seed + scenes - 1}), {changes}:")
    for label, areas in (("today", today), ("with the change", new)):
        ci = mean_ci(areas)
        print(f"revealed a push, {label}: {ci.mean:.1f} [{ci.low:.1f}, {ci.high:.1f}] cm^2")
    print(f"paired difference (change minus today): {diff.mean:+.1f} [{diff.low:+.1f}, {diff.high:+.1f}] cm^2")
    print(
        f"seconds a push (scene build included): today {seconds['today'] / n:.2f}, with the change {seconds['new'] / n:.2f}"
    )
    if args.output:
        record = {"plant": args.plant, "changes": changes, "seed": args.seed, "today": today, "new": new}
        args.output.write_text(json.dumps({**record, "seconds": seconds}))


if __name__ == "__main__":
    main()
