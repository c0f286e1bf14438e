#!/usr/bin/env python
"""Random pushes on the simulated vines, driven through LeRobot's robot API.

Writes ``pushes.png`` (per push: before, after, revealed overlay) and ``revealed.json`` (the revealed
area per push, cm^2 inside the region of interest) to the output folder.

    python scripts/demo.py --num-pushes 6 --output outputs/demo
"""

from __future__ import annotations

import argparse
import json
import logging
import math
from pathlib import Path

import numpy as np
from lerobot.robots.utils import make_robot_from_config
from lerobot_robot_ppg import PPGSimRobotConfig
from tqdm import tqdm

from ppg_lerobot.actions import Push, sample_grid_pushes
from ppg_lerobot.features import maps_from_observation
from ppg_lerobot.labels import reveal
from ppg_lerobot.plants import plant_setup
from ppg_lerobot.visualize import draw_push, labelled, revealed_overlay, write_grid


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--num-pushes", type=int, default=6)
    parser.add_argument("--plant", default="vines", choices=["vines", "dracaena"])
    parser.add_argument("--variant", default="base")
    parser.add_argument("--seed", type=int, default=0, help="seed of the plant and of the pushes")
    parser.add_argument("--n-vines", type=int, default=None, help="override the variant's number of vines")
    parser.add_argument("--output", type=Path, default=Path("outputs/demo"))
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(message)s")

    setup = plant_setup(args.plant)
    wmap = setup.workspace_map
    robot = make_robot_from_config(
        PPGSimRobotConfig(plant=args.plant, variant=args.variant, seed=args.seed, n_vines=args.n_vines)
    )
    pushes = sample_grid_pushes(setup.action_space, np.random.default_rng(args.seed), args.num_pushes)
    rows, records = [], []
    robot.connect()
    try:
        before = robot.get_observation()
        for i, push in enumerate(tqdm(pushes, desc="pushing", unit="push")):
            executed = Push.from_action(robot.send_action(push.to_action()))
            after = robot.get_observation()
            maps_before, maps_after = maps_from_observation(before, wmap), maps_from_observation(after, wmap)
            label = reveal(setup.label_rule, maps_before, maps_after, wmap)
            area = setup.area_cm2(label.revealed)
            records.append({"push": i, **executed.to_action(), "revealed_cm2": round(area, 2)})
            arrow = (wmap.pixel_of(*executed.start), wmap.pixel_of(*executed.end))
            caption = f"#{i} theta={math.degrees(executed.theta):.0f} d={executed.length * 100:.0f}cm"
            rows.append(
                [
                    labelled(draw_push(maps_before.rgb, *arrow), f"before {caption}"),
                    labelled(maps_after.rgb, "after"),
                    labelled(revealed_overlay(maps_after.rgb, label.revealed, label.valid), f"revealed {area:.0f} cm2"),
                ]
            )
            before = after
    finally:
        robot.disconnect()

    args.output.mkdir(parents=True, exist_ok=True)
    strip = write_grid(rows, args.output / "pushes.png")
    summary = {
        "plant": args.plant,
        "variant": args.variant,
        "seed": args.seed,
        "label_rule": setup.label_rule,
        "pushes": records,
        "mean_revealed_cm2": round(float(np.mean([r["revealed_cm2"] for r in records])), 2),
    }
    (args.output / "revealed.json").write_text(json.dumps(summary, indent=2))
    for r in records:
        print(
            f"push {r['push']}: theta {math.degrees(r['push_theta.pos']):5.0f} deg, revealed {r['revealed_cm2']:7.1f} cm2"
        )
    print(f"mean revealed {summary['mean_revealed_cm2']} cm2 per push; strip: {strip}")
    return summary


if __name__ == "__main__":
    main()
