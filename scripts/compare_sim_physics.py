#!/usr/bin/env python
"""What a change of MuJoCo's solver options, or of a scene's settling, does to the simulated pushes: the
same seeded random grid pushes (several per plant, as a recording does), run with today's options and
with ``--set``, paired push by push. Prints the revealed area per push of each (the plant's label rule,
exact frames), the paired difference with its 95 % CI, and the seconds per push of each, the two
alternating in one process.

    python scripts/compare_sim_physics.py --plant vines --set integrator=Euler --pushes 200
    python scripts/compare_sim_physics.py --plant vines --set scene.presettle_s=6

``option=value`` sets ``MjModel.opt``; ``scene.field=value`` a field of the scene (``SceneModel``);
``timeline.field=value`` a field of the push timeline (``PushTimeline``, e.g. ``timeline.calm_s=0.6``).

The settled-scene cache is off here: each side builds and settles its own scenes under its own options.
"""

import argparse
import dataclasses
import json
import os
import time
from pathlib import Path

import mujoco
import numpy as np

from ppg_lerobot.evaluation import mean_ci
from ppg_lerobot.plants import plant_setup
from ppg_lerobot.sim import SimConfig, simulator
from ppg_lerobot.sim.scene_cache import CACHE_ENV
from ppg_lerobot.sim.studies import PushRecord, mean_by_angle, random_push_study

COMPILE = mujoco.MjModel.from_xml_string
BUILD_SCENE = simulator.build_scene


def options_set(changes: dict[str, str]):
    """``mujoco.MjModel.from_xml_string`` that also sets ``changes`` on every model's ``opt``."""

    def compile_with(xml: str, *args, **kwargs):
        model = COMPILE(xml, *args, **kwargs)
        for name, value in changes.items():
            current = getattr(model.opt, name)
            if name == "integrator":
                value = simulator.integrator_code(value)
            setattr(model.opt, name, type(current)(value))
        return model

    return compile_with


def scene_set(changes: dict[str, str]):
    """``simulator.build_scene`` that also sets ``changes`` on every scene it builds."""

    def build_with(config, seed):
        scene = BUILD_SCENE(config, seed)
        values = {}
        for name, value in changes.items():
            current = getattr(scene, name)
            values[name] = value.lower() == "true" if isinstance(current, bool) else type(current)(value)
        return dataclasses.replace(scene, **values)

    return build_with


def run(config: SimConfig, scenes: int, per_scene: int, changes: dict[str, str]) -> tuple[list[PushRecord], float]:
    scene_changes = {k.removeprefix("scene."): v for k, v in changes.items() if k.startswith("scene.")}
    timeline = {k.removeprefix("timeline."): float(v) for k, v in changes.items() if k.startswith("timeline.")}
    options = {k: v for k, v in changes.items() if not k.startswith(("scene.", "timeline."))}
    config = dataclasses.replace(config, timeline=dataclasses.replace(config.timeline, **timeline))
    mujoco.MjModel.from_xml_string = options_set(options) if options else COMPILE
    simulator.build_scene = scene_set(scene_changes) if scene_changes else BUILD_SCENE
    try:
        start = time.perf_counter()
        records = random_push_study(config, scenes, per_scene, seed=7, progress=False)
        return records, time.perf_counter() - start
    finally:
        mujoco.MjModel.from_xml_string = COMPILE
        simulator.build_scene = BUILD_SCENE


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--plant", default="vines")
    parser.add_argument(
        "--set",
        action="append",
        default=[],
        help="option=value (MjModel.opt), scene.field=value or timeline.field=value, e.g. integrator=Euler",
    )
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
    records: dict[str, list[PushRecord]] = {"today": [], "new": []}
    seconds = {"today": 0.0, "new": 0.0}
    for k in range(scenes):  # alternating scene by scene, so that both see the same machine load
        scene = SimConfig(plant=args.plant, seed=args.seed + k)
        for side, side_changes in (("today", {}), ("new", changes)):
            found, s = run(scene, 1, args.pushes_per_plant, side_changes)
            records[side] += found
            seconds[side] += s
        means = [np.mean([r.revealed_cm2 for r in records[side]]) for side in records]
        print(f"plant {k + 1}/{scenes}: {means[0]:.1f} / {means[1]:.1f} cm^2 a push so far", flush=True)
    today, new = ([r.revealed_cm2 for r in records[side]] for side in ("today", "new"))
    n = len(today)
    diff = mean_ci(list(np.array(new) - np.array(today)))
    print(f"\n{args.plant}, {n} pushes on {scenes} plants (seeds {args.seed}-{args.seed + scenes - 1}), {changes}:")
    for label, areas in (("today", today), ("with the change", new)):
        ci = mean_ci(areas)
        print(f"revealed a push, {label}: {ci.mean:.1f} [{ci.low:.1f}, {ci.high:.1f}] cm^2")
    print(f"paired difference (change minus today): {diff.mean:+.1f} [{diff.low:+.1f}, {diff.high:+.1f}] cm^2")
    angles = plant_setup(args.plant).action_space.angles
    by_angle = {side: mean_by_angle(records[side], angles) for side in records}
    print("revealed a push by angle (Table S1's shape), today | with the change, mean [95% CI] cm^2:")
    for angle in by_angle["today"]:
        if not by_angle["today"][angle]:  # an angle no seeded push drew
            continue
        cells = [mean_ci(by_angle[side][angle]) for side in ("today", "new")]
        shown = " | ".join(f"{c.mean:.1f} [{c.low:.1f}, {c.high:.1f}]" for c in cells)
        print(f"  {angle:5.0f} deg ({len(by_angle['today'][angle])} pushes): {shown}")
    print(
        f"seconds a push (scene build included): today {seconds['today'] / n:.2f}, with the change {seconds['new'] / n:.2f}"
    )
    if args.output:
        angles_deg = [round(float(np.degrees(r.push.theta)), 1) for r in records["today"]]
        record = {"plant": args.plant, "changes": changes, "seed": args.seed, "today": today, "new": new}
        record["theta_deg"] = angles_deg
        args.output.write_text(json.dumps({**record, "seconds": seconds}))


if __name__ == "__main__":
    main()
