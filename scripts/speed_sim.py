#!/usr/bin/env python
"""Per-push wall time of the simulator (push + settle + render), next to a baseline run without island
sleeping in the same process.

    python scripts/speed_sim.py --pushes 20 [--baseline-pushes 5] [--profile]
    python scripts/speed_sim.py --against HEAD~3 --pushes 10 --rounds 3
    python scripts/speed_sim.py --integrator euler --pushes 10 --rounds 3

``--against REV`` times the same seeded pushes with the code of git revision ``REV`` (checked out into a
temporary worktree) and with the working tree, alternating in fresh processes round by round, so that both
see the same machine load; it reports each side's median and the ratio. ``--integrator NAME`` does the same
for today's MuJoCo integrator against NAME (``SimConfig.integrator``), in this process.
"""

from __future__ import annotations

import argparse
import cProfile
import io
import json
import os
import pstats
import subprocess
import sys
import tempfile
from dataclasses import replace
from pathlib import Path

import numpy as np

from ppg_lerobot.sim import SimConfig
from ppg_lerobot.sim.studies import time_pushes

SCENES = {"vines base (40 vines)": SimConfig(plant="vines"), "dracaena base": SimConfig(plant="dracaena")}
TARGET_S = 1.0


def summarize(name: str, timings, baseline=None) -> str:
    total = np.median([t.total_s for t in timings])
    row = (
        f"| {name} | {len(timings)} | {np.median([t.push_s for t in timings]):.3f} | "
        f"{np.median([t.observe_s for t in timings]):.3f} | {total:.3f} | {np.percentile([t.total_s for t in timings], 90):.3f} |"
    )
    if baseline:
        base = np.median([t.total_s for t in baseline])
        row += f" {base:.3f} | {base / total:.1f}x |"
    else:
        row += " - | - |"
    return row


REPO = Path(__file__).resolve().parents[1]
# Run in the tree being timed (its own ppg_lerobot first on the path): per-push seconds as JSON.
TIMING_SNIPPET = """
import json, sys
from ppg_lerobot.sim import SimConfig
from ppg_lerobot.sim.studies import time_pushes
plant, pushes, seed = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
timings = time_pushes(SimConfig(plant=plant, seed=seed), pushes, seed=seed, progress=False)
print(json.dumps([[t.push_s, t.observe_s] for t in timings]))
"""


def timed_in(tree: Path, plant: str, pushes: int, seed: int) -> list[list[float]]:
    env = {**os.environ, "PYTHONPATH": str(tree)}
    command = [sys.executable, "-c", TIMING_SNIPPET, plant, str(pushes), str(seed)]
    out = subprocess.run(command, cwd=tree, env=env, capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def comparison_row(name: str, before: list, after: list) -> str:
    """A table row of two sides' per-push [push, observe] seconds: each side's medians and the speed-up."""
    shown, totals = [], []
    for timings in (np.array(before), np.array(after)):
        push, observe = np.median(timings, axis=0)
        totals.append(float(np.median(np.sum(timings, axis=1))))
        shown.append(f"{push:.3f}, {observe:.3f}, {totals[-1]:.3f}")
    return f"| {name} | {shown[0]} | {shown[1]} | {totals[0] / totals[1]:.2f}x |"


def against(revision: str, pushes: int, rounds: int, seed: int) -> None:
    """The working tree against ``revision``, alternating round by round in fresh processes."""
    with tempfile.TemporaryDirectory() as scratch:
        old = Path(scratch) / "old"
        subprocess.run(["git", "-C", str(REPO), "worktree", "add", "--detach", str(old), revision], check=True)
        try:
            print(
                f"| scene | {revision}: push, observe, total (s) | working tree: push, observe, total (s) | speed-up |"
            )
            print("|---|---|---|---|")
            for plant in ("vines", "dracaena"):
                found: dict[str, list] = {"old": [], "new": []}
                for k in range(rounds):
                    for side, tree in (("old", old), ("new", REPO)):
                        found[side] += timed_in(tree, plant, pushes, seed + k)
                print(
                    comparison_row(f"{plant} ({rounds * pushes} pushes each)", found["old"], found["new"]), flush=True
                )
        finally:
            subprocess.run(["git", "-C", str(REPO), "worktree", "remove", "--force", str(old)], check=False)


def with_integrator(integrator: str, pushes: int, rounds: int, seed: int) -> None:
    """Today's integrator against ``integrator`` on the same seeded pushes, alternating round by round in
    this process, so that both see the same machine load."""
    print(f"| scene | today: push, observe, total (s) | {integrator}: push, observe, total (s) | speed-up |")
    print("|---|---|---|---|")
    for name, config in SCENES.items():
        found: dict[str | None, list] = {None: [], integrator: []}  # None: the scene's own
        for k in range(rounds):
            for side in found:
                side_config = replace(config, seed=seed + k, integrator=side)
                timings = time_pushes(side_config, pushes, seed=seed + k, progress=False)
                found[side] += [[t.push_s, t.observe_s] for t in timings]
        print(comparison_row(f"{name} ({rounds * pushes} pushes each)", found[None], found[integrator]), flush=True)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--pushes", type=int, default=20)
    parser.add_argument("--baseline-pushes", type=int, default=5, help="0 skips the no-sleep baseline")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--profile", action="store_true", help="print where the time of the first scene's run goes")
    parser.add_argument("--against", default=None, help="a git revision to time the working tree against")
    parser.add_argument("--integrator", default=None, help="a MuJoCo integrator to time today's against")
    parser.add_argument("--rounds", type=int, default=3, help="with --against or --integrator: rounds per plant")
    args = parser.parse_args(argv)
    if args.integrator:
        with_integrator(args.integrator, args.pushes, args.rounds, args.seed)
        return
    if args.against:
        against(args.against, args.pushes, args.rounds, args.seed)
        return

    rows = []
    for k, (name, config) in enumerate(SCENES.items()):
        profiler = cProfile.Profile() if args.profile and k == 0 else None
        if profiler:
            profiler.enable()
        timings = time_pushes(replace(config, seed=args.seed), args.pushes, seed=args.seed)
        if profiler:
            profiler.disable()
            out = io.StringIO()
            pstats.Stats(profiler, stream=out).sort_stats("cumulative").print_stats(18)
            print(out.getvalue())
        baseline = (
            time_pushes(replace(config, seed=args.seed, sleep=False), args.baseline_pushes, seed=args.seed)
            if args.baseline_pushes
            else None
        )
        rows.append(summarize(name, timings, baseline))
    print(f"\nPer-push wall time in seconds (median over pushes; target {TARGET_S:.1f} s for 40 vines)\n")
    print("| scene | pushes | push + settle | render | total | total p90 | no-sleep total | speed-up |")
    print("|---|---|---|---|---|---|---|---|")
    print("\n".join(rows))


if __name__ == "__main__":
    main()
