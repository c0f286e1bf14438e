#!/usr/bin/env python
"""Soak: many pushes and planning steps in one process, watching memory and file descriptors.

``lerobot-record``'s loop without the dataset writer (the ``ppg_sim`` robot, the random-push
teleoperator: observe, act, a fresh plant every trial), then SRPNet's ``select_action`` on fresh trials.
Samples the resident set size (VmRSS) and open file descriptors every ``--every`` pushes and every
``--every-plans`` planning steps; prints a table and the growth after the warm-up sample.

    python scripts/soak.py --pushes 2000 --planning-steps 200
"""

import argparse
import gc
import os
import time

import torch
from lerobot_policy_srpnet import PRETRAINED_DIR, SRPNetPolicy
from lerobot_robot_ppg import PPGSimRobot, PPGSimRobotConfig, RandomPushTeleop, RandomPushTeleopConfig

from ppg_lerobot.features import MAP_DEPTH, MAP_DEPTH_KEY, MAP_RGB, MAP_RGB_KEY
from ppg_lerobot.sim import SimConfig


def rss_mb() -> float:
    with open("/proc/self/status") as status:
        for line in status:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    raise RuntimeError("No VmRSS in /proc/self/status")


def open_fds() -> int:
    return len(os.listdir("/proc/self/fd"))


def sample(rows: list, phase: str, count: int, start: float) -> None:
    gc.collect()
    rows.append((phase, count, rss_mb(), open_fds(), time.perf_counter() - start))
    print(f"{phase:9s} {count:6d}  RSS {rows[-1][2]:8.1f} MB  fds {rows[-1][3]:4d}  {rows[-1][4]:7.1f} s", flush=True)


def pushes(robot, teleop, n: int, every: int, rows: list, start: float) -> None:
    for i in range(1, n + 1):
        robot.get_observation()
        robot.send_action(teleop.get_action())
        if i % every == 0:
            sample(rows, "pushes", i, start)


def plans(robot, policy, n: int, every: int, steps_per_trial: int, rows: list, start: float) -> None:
    for i in range(1, n + 1):
        if (i - 1) % steps_per_trial == 0:
            robot.new_plant()
            policy.reset()
        obs = robot.get_observation()
        batch = {  # in the network's units, as its preprocessor gives them
            MAP_RGB_KEY: torch.from_numpy(obs[MAP_RGB]).permute(2, 0, 1)[None].float() / 255,
            MAP_DEPTH_KEY: torch.from_numpy(obs[MAP_DEPTH]).permute(2, 0, 1)[None].float(),
        }
        action = policy.select_action(batch)[0].numpy()
        robot.send_action(dict(zip(robot.action_features, action.tolist(), strict=True)))
        if i % every == 0:
            sample(rows, "planning", i, start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--pushes", type=int, default=2000)
    parser.add_argument("--planning-steps", type=int, default=200)
    parser.add_argument("--every", type=int, default=500, help="pushes between samples")
    parser.add_argument("--every-plans", type=int, default=50, help="planning steps between samples")
    parser.add_argument("--plant", default="vines")
    parser.add_argument("--size", type=int, default=None, help="vines or leaves (default: the plant's)")
    args = parser.parse_args()
    torch.set_num_threads(2)
    robot = PPGSimRobot(PPGSimRobotConfig(sim=SimConfig(plant=args.plant, size=args.size, seed=50000)))
    teleop = RandomPushTeleop(RandomPushTeleopConfig(plant=args.plant, seed=50000, pushes_per_trial=10))
    policy = SRPNetPolicy.from_pretrained(PRETRAINED_DIR / args.plant, config=None)
    robot.connect()
    teleop.connect()
    rows: list = []
    start = time.perf_counter()
    try:
        sample(rows, "start", 0, start)
        pushes(robot, teleop, args.pushes, args.every, rows, start)
        plans(robot, policy, args.planning_steps, args.every_plans, 10, rows, start)
    finally:
        teleop.disconnect()
        robot.disconnect()
    print("\n| phase | count | RSS (MB) | open fds | elapsed (s) |\n|---|---|---|---|---|")
    for phase, count, rss, fds, elapsed in rows:
        print(f"| {phase} | {count} | {rss:.1f} | {fds} | {elapsed:.0f} |")
    warm = rows[1] if len(rows) > 1 else rows[0]  # after the first block: caches and the renderer are up
    print(
        f"\ngrowth after the first sample: RSS {rows[-1][2] - warm[2]:+.1f} MB, fds {rows[-1][3] - warm[3]:+d} "
        f"over {args.pushes - warm[1] if warm[0] == 'pushes' else args.pushes} pushes and {args.planning_steps} plans"
    )


if __name__ == "__main__":
    main()
