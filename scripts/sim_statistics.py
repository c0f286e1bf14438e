#!/usr/bin/env python
"""Statistics of the simulated vines that decide whether labels mean anything:

- drift: what the push timeline reveals when the tool stays clear and every vine is awake (null), what a
  zero-length push (insert and retract in place, a "poke") reveals, against a full push from the same
  start, over many scenes;
- revealed area per push angle, like the paper's Table S1 (horizontal pushes should reveal the most).

Writes ``statistics.md``, ``statistics.json`` and ``revealed_by_angle.png`` to the output folder.

    python scripts/sim_statistics.py --drift-scenes 20 --scenes 24 --pushes-per-scene 10
"""

from __future__ import annotations

import argparse
import json
from dataclasses import asdict, replace
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from ppg_lerobot.evaluation import mean_ci
from ppg_lerobot.plants import plant_setup
from ppg_lerobot.sim import SimConfig
from ppg_lerobot.sim.studies import add_integrator_option, drift_study, mean_by_angle, random_push_study


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--variant", default="base")
    parser.add_argument("--drift-scenes", type=int, default=20)
    parser.add_argument("--warmup-pushes", type=int, default=5, help="random pushes before the second drift study")
    parser.add_argument("--scenes", type=int, default=24)
    parser.add_argument("--pushes-per-scene", type=int, default=10)
    parser.add_argument("--n-vines", type=int, default=None)
    parser.add_argument("--seed", type=int, default=1000, help="first scene seed")
    parser.add_argument("--output", type=Path, default=Path("outputs/sim_statistics"))
    add_integrator_option(parser)
    args = parser.parse_args(argv)
    config = SimConfig(
        plant="vines", variant=args.variant, seed=args.seed, size=args.n_vines, integrator=args.integrator
    )
    setup = plant_setup("vines")

    pushes = random_push_study(
        replace(config, seed=args.seed + 10_000),
        args.scenes,
        args.pushes_per_scene,
        seed=args.seed,
    )
    by_angle = {angle: mean_ci(v) for angle, v in mean_by_angle(pushes, setup.action_space.angles).items() if v}
    random_mean = mean_ci([r.revealed_cm2 for r in pushes])
    drift = {
        w: drift_study(config, args.drift_scenes, warmup_pushes=w, seed=args.seed) for w in (0, args.warmup_pushes)
    }
    keys = ("null_cm2", "poke_cm2", "push_cm2")
    cis = {w: {k: mean_ci([getattr(r, k) for r in rs]) for k in keys} for w, rs in drift.items()}

    lines = [
        f"# Simulated vines ({args.variant}, integrator {args.integrator or 'the scene default'}): drift and revealed area",
        "",
        f"Drift over {args.drift_scenes} scenes (cm^2 revealed inside the region of interest, mean [95% CI]), "
        f"from a freshly settled scene and from the scene after {args.warmup_pushes} random pushes. The null "
        "rollout wakes every vine, so sleeping cannot hide drift or strain left by earlier pushes.",
        "",
        "| state | null: tool clear, all awake | zero-length push (poke) | full push, same start | null / random push | poke / random push |",
        "|---|---|---|---|---|---|",
    ]
    for w, ci in cis.items():
        lines.append(
            f"| after {w} pushes | {ci['null_cm2']} | {ci['poke_cm2']} | {ci['push_cm2']} | "
            f"{ci['null_cm2'].mean / random_mean.mean:.1%} | {ci['poke_cm2'].mean / random_mean.mean:.1%} |"
        )
    every = [r for rs in drift.values() for r in rs]
    lines += [
        "",
        f"Largest body displacement during a null rollout: median {np.median([r.max_drift_mm for r in every]):.2f} mm, "
        f"max {max(r.max_drift_mm for r in every):.2f} mm.",
        "",
        f"Random pushes ({len(pushes)} over {args.scenes} scenes, {args.pushes_per_scene} in a row per scene): "
        f"mean revealed {random_mean} cm^2.",
        "",
        "| push angle (deg) | pushes | mean revealed cm^2 [95% CI] |",
        "|---|---|---|",
        *(f"| {angle:.0f} | {ci.n} | {ci.mean:.1f} [{ci.low:.1f}, {ci.high:.1f}] |" for angle, ci in by_angle.items()),
    ]
    args.output.mkdir(parents=True, exist_ok=True)
    (args.output / "statistics.md").write_text("\n".join(lines) + "\n")
    summary = {
        "drift": [asdict(r) for r in every],
        "null_share_of_random_push": {w: ci["null_cm2"].mean / random_mean.mean for w, ci in cis.items()},
        "poke_share_of_random_push": {w: ci["poke_cm2"].mean / random_mean.mean for w, ci in cis.items()},
        "by_angle": {str(a): asdict(ci) for a, ci in by_angle.items()},
        "random_push_mean_cm2": random_mean.mean,
        "integrator": args.integrator,
    }
    (args.output / "statistics.json").write_text(json.dumps(summary, indent=2))

    fig, ax = plt.subplots(figsize=(6, 3.2))
    angles = list(by_angle)
    means = [by_angle[a].mean for a in angles]
    err = np.array([[by_angle[a].mean - by_angle[a].low, by_angle[a].high - by_angle[a].mean] for a in angles]).T
    ax.bar([f"{a:.0f}" for a in angles], means, yerr=err, color="#3a7d44", capsize=3)
    ax.set_xlabel("push angle (deg)")
    ax.set_ylabel("revealed per push (cm$^2$)")
    ax.set_title(f"Simulated vines ({args.variant}), {len(pushes)} random pushes, 95% CI")
    fig.tight_layout()
    fig.savefig(args.output / "revealed_by_angle.png", dpi=120)
    print("\n".join(lines))
    return summary


if __name__ == "__main__":
    main()
