#!/usr/bin/env python
"""Per-push wall time of the simulator (push + settle + render), next to a baseline run without island
sleeping in the same process.

    python scripts/speed_sim.py --pushes 20 [--baseline-pushes 5] [--profile]
"""

from __future__ import annotations

import argparse
import cProfile
import io
import pstats
from dataclasses import replace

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


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--pushes", type=int, default=20)
    parser.add_argument("--baseline-pushes", type=int, default=5, help="0 skips the no-sleep baseline")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--profile", action="store_true", help="print where the time of the first scene's run goes")
    args = parser.parse_args(argv)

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
