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
from dataclasses import asdict
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from ppg_lerobot.evaluation import mean_ci  # noqa: E402
from ppg_lerobot.plants import plant_setup  # noqa: E402
from ppg_lerobot.sim import SimConfig  # noqa: E402
from ppg_lerobot.sim.studies import drift_study, mean_by_angle, random_push_study  # noqa: E402


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--variant", default="base")
    parser.add_argument("--drift-scenes", type=int, default=20)
    parser.add_argument("--scenes", type=int, default=24)
    parser.add_argument("--pushes-per-scene", type=int, default=10)
    parser.add_argument("--n-vines", type=int, default=None)
    parser.add_argument("--seed", type=int, default=1000, help="first scene seed")
    parser.add_argument("--output", type=Path, default=Path("outputs/sim_statistics"))
    args = parser.parse_args(argv)
    config = SimConfig(plant="vines", variant=args.variant, seed=args.seed, n_vines=args.n_vines)
    setup = plant_setup("vines")

    drift = drift_study(config, args.drift_scenes, seed=args.seed)
    null, poke, push = (mean_ci([getattr(r, k) for r in drift]) for k in ("null_cm2", "poke_cm2", "push_cm2"))
    pushes = random_push_study(
        SimConfig(plant="vines", variant=args.variant, seed=args.seed + 10_000, n_vines=args.n_vines),
        args.scenes,
        args.pushes_per_scene,
        seed=args.seed,
    )
    by_angle = {angle: mean_ci(v) for angle, v in mean_by_angle(pushes, setup.action_space.angles).items() if v}
    random_mean = mean_ci([r.revealed_cm2 for r in pushes])

    lines = [
        f"# Simulated vines ({args.variant}): drift and revealed area",
        "",
        f"Drift over {len(drift)} scenes (cm^2 revealed inside the region of interest, mean [95% CI]):",
        "",
        "| rollout | revealed cm^2 | share of a full push |",
        "|---|---|---|",
        f"| null: tool clear, every vine awake | {null} | {null.mean / push.mean:.1%} |",
        f"| zero-length push (poke) | {poke} | {poke.mean / push.mean:.1%} |",
        f"| full push from the same start | {push} | 100% |",
        "",
        f"Largest body displacement during a null rollout: median {np.median([r.max_drift_mm for r in drift]):.2f} mm, "
        f"max {max(r.max_drift_mm for r in drift):.2f} mm.",
        "",
        f"Random pushes ({len(pushes)} over {args.scenes} scenes): mean revealed {random_mean} cm^2; "
        f"null drift is {null.mean / random_mean.mean:.1%} of it, a poke {poke.mean / random_mean.mean:.1%}.",
        "",
        "| push angle (deg) | pushes | mean revealed cm^2 [95% CI] |",
        "|---|---|---|",
        *(f"| {angle:.0f} | {ci.n} | {ci.mean:.1f} [{ci.low:.1f}, {ci.high:.1f}] |" for angle, ci in by_angle.items()),
    ]
    args.output.mkdir(parents=True, exist_ok=True)
    (args.output / "statistics.md").write_text("\n".join(lines) + "\n")
    summary = {
        "drift": [asdict(r) for r in drift],
        "null_share_of_random_push": null.mean / random_mean.mean,
        "poke_share_of_random_push": poke.mean / random_mean.mean,
        "by_angle": {str(a): asdict(ci) for a, ci in by_angle.items()},
        "random_push_mean_cm2": random_mean.mean,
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
