#!/usr/bin/env python
"""The gentle planner's trade-off: the area PPG with SRPNet reveals under each force budget, against the
same planner without one, and the contact force its pushes press with (``ppg-benchmark``'s srpnet_gentle
and srpnet on the same seeds; Dracaena base by default).

    python scripts/gentle_tradeoff.py --seed 80000 --trials 10 --budgets 80 150 300 500 1000 \
        --output policies/lerobot_policy_srpnet/pretrained/gentle_tradeoff_val.json

Writes the table (JSON, small, to commit) and a plot beside it; ``--plot-only`` redraws the plot from the
JSON. Each budget's trials run in their own folder under ``--work-dir`` and are kept, so a rerun resumes.
About 1.5 min per budget of 10 trials on 2 cores (AMD EPYC family 25, float32 planning).
"""

import argparse
import json
import sys
from pathlib import Path

from ppg_datasets.manifest import machine_description
from ppg_experiments.benchmark import SRPNET, BenchmarkConfig, run_benchmark
from ppg_experiments.benchmark_methods import SRPNET_GENTLE
from ppg_experiments.benchmark_stats import force_tradeoff

from ppg_lerobot.visualize import plot_force_tradeoff


def trials_of(work: Path, method: str, args, budget: float | None = None) -> list[dict]:
    name = f"budget_{budget:g}" if budget is not None else method
    cfg = BenchmarkConfig(
        output_dir=str(work / name),
        methods=[method],
        settings=[args.setting],
        single_step_plants=[],
        targeted_trials=0,
        trials=args.trials,
        seed=args.seed,
        force_budget_n=budget if budget is not None else BenchmarkConfig.force_budget_n,
        trial_strip=False,
        workers=args.workers,
    )
    print(f"{name}: {args.trials} trials from seed {args.seed}", file=sys.stderr)
    return run_benchmark(cfg)["trials"]["exploration"]


def by_budget(trial: dict, budget: float) -> dict:
    return {**trial, "key": f"{SRPNET_GENTLE}_{budget:g}"}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--setting", default="dracaena/base")
    parser.add_argument("--seed", type=int, default=80000, help="first scene seed (validation: 80000)")
    parser.add_argument("--trials", type=int, default=10)
    parser.add_argument("--budgets", type=float, nargs="+", default=[80, 150, 300, 500, 1000])
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--work-dir", type=Path, default=Path("outputs/gentle_tradeoff"))
    parser.add_argument("--output", type=Path, required=True, help="the table (JSON); the plot goes beside it")
    parser.add_argument("--plot-only", action="store_true", help="redraw the plot from --output")
    args = parser.parse_args()
    if args.plot_only:
        if not args.output.is_file():
            parser.error(f"--plot-only redraws {args.output}, which does not exist: run without --plot-only first")
        result = json.loads(args.output.read_text())
    else:
        work = args.work_dir / f"seed{args.seed}_trials{args.trials}"
        reference = trials_of(work, SRPNET, args)
        gentle = {b: trials_of(work, SRPNET_GENTLE, args, b) for b in args.budgets}
        result = {
            "setting": args.setting,
            "seeds": [args.seed, args.seed + args.trials - 1],
            "machine": machine_description(),
            "budgets": force_tradeoff(reference, gentle),
            # the trials, as a ppg-benchmark run holds them (each budget its own method key), so that
            # every figure above can be derived again
            "config": {"setting": args.setting, "seed": args.seed, "trials": args.trials, "budgets": args.budgets},
            "trials": {"exploration": reference + [by_budget(t, b) for b, ts in gentle.items() for t in ts]},
        }
        args.output.parent.mkdir(parents=True, exist_ok=True)
        args.output.write_text(json.dumps(result, indent=1) + "\n")
    plot = plot_force_tradeoff(args.output.with_suffix(".png"), result)
    print("| budget (N) | area (cm^2) | kept | minus SRPNet [95% CI] | p95 force (N) | p95 lowered by |")
    print("|---|---|---|---|---|---|")
    for row in result["budgets"]:
        low, high = row["ci95_cm2"]
        print(
            f"| {row['budget_n']:g} | {row['ours_cm2']:.1f} | {row['area_kept']:.0%} | {row['mean_cm2']:+.1f} "
            f"[{low:+.1f}, {high:+.1f}] | {row['peak_force_n']['p95']:.0f} | {row['p95_lowered_by']:.0%} |"
        )
    first = result["budgets"][0]
    print(
        f"PPG w/ SRPNet without a budget: {first['theirs_cm2']:.1f} cm^2, p95 force "
        f"{first['reference_peak_force_n']['p95']:.0f} N; wrote {args.output} and {plot}"
    )


if __name__ == "__main__":
    main()
