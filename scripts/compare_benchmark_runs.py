#!/usr/bin/env python
"""Pair two ppg-benchmark runs on their common seeds: for each experiment, setting and method both ran,
the candidate's final revealed area minus the baseline's (cm^2, mean [95% bootstrap CI]). Either run is
a results.json or, for a run still going or stopped, its trials.jsonl. How a planner option is chosen on
validation seeds:

    python scripts/compare_benchmark_runs.py --candidate=outputs/a/results.json --baseline=outputs/b/results.json

--candidate_method=srpnet --baseline_method=tiling pairs one method of the candidate run with another of
the baseline run instead.
"""

import argparse
import sys
from pathlib import Path

from ppg_experiments.run_comparison import comparison_table, load_run, paired_across_runs


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--candidate", type=Path, required=True, help="results.json (or trials.jsonl) with the change")
    parser.add_argument("--baseline", type=Path, required=True, help="results.json (or trials.jsonl) without it")
    parser.add_argument("--candidate_method", help="pair this method of the candidate run ...")
    parser.add_argument("--baseline_method", help="... with this one of the baseline run (default: each with itself)")
    args = parser.parse_args(argv)
    if (args.candidate_method is None) != (args.baseline_method is None):
        parser.exit(2, "error: give --candidate_method and --baseline_method together, or neither\n")
    methods = None if args.candidate_method is None else (args.candidate_method, args.baseline_method)
    for path in (args.candidate, args.baseline):
        if not path.is_file():
            parser.exit(2, f"error: {path} does not exist (give a ppg-benchmark results.json or trials.jsonl)\n")
    try:
        runs = [load_run(path) for path in (args.candidate, args.baseline)]
        lines = comparison_table(paired_across_runs(*runs, methods), "candidate", "baseline")
    except ValueError as err:
        parser.exit(2, f"error: {err}\n")
    print(f"candidate: {args.candidate}\nbaseline: {args.baseline}\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
