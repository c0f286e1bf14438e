#!/usr/bin/env python
"""Pair two ppg-benchmark runs on their common seeds: for each experiment, setting and method both ran,
the candidate's final revealed area minus the baseline's (cm^2, mean [95% bootstrap CI]). Either run is
a results.json or, for a run still going or stopped, its trials.jsonl. How a planner option is chosen on
validation seeds:

    python scripts/compare_benchmark_runs.py --candidate=outputs/a/results.json --baseline=outputs/b/results.json
"""

import argparse
import sys
from pathlib import Path

from ppg_experiments.run_comparison import comparison_table, load_run, paired_across_runs


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--candidate", type=Path, required=True, help="results.json (or trials.jsonl) with the change")
    parser.add_argument("--baseline", type=Path, required=True, help="results.json (or trials.jsonl) without it")
    args = parser.parse_args(argv)
    for path in (args.candidate, args.baseline):
        if not path.is_file():
            parser.exit(2, f"error: {path} does not exist (give a ppg-benchmark results.json or trials.jsonl)\n")
    try:
        runs = [load_run(path) for path in (args.candidate, args.baseline)]
        lines = comparison_table(paired_across_runs(*runs), "candidate", "baseline")
    except ValueError as err:
        parser.exit(2, f"error: {err}\n")
    print(f"candidate: {args.candidate}\nbaseline: {args.baseline}\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
