#!/usr/bin/env python
"""Write the README's benchmark tables from ppg-benchmark results.json files: areas per setting and
method, and the paired differences on the same seeds. By default every block from its committed run
(policies/lerobot_policy_srpnet/pretrained/: benchmark_results.json for the main block,
benchmark_dracaena_revisit.json for the block "dracaena-revisit"); --results and --block write one.
--check only compares, and fails when the README is out of date.

    python scripts/benchmark_tables.py [--results=<results.json> [--block=<name>]] [--readme=README.md] [--check]
"""

import argparse
import json
import sys
from pathlib import Path

from lerobot_policy_srpnet import PRETRAINED_DIR
from ppg_experiments.benchmark_tables import COMMITTED_RUNS, update_readme


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--results", type=Path, help="one run's results.json (default: every committed run)")
    parser.add_argument("--block", default="", help="the README block it fills (default: the main one)")
    parser.add_argument("--readme", type=Path, default=Path(__file__).resolve().parents[1] / "README.md")
    parser.add_argument("--check", action="store_true", help="compare only; exit 1 when the README differs")
    args = parser.parse_args(argv)
    runs = {args.block: args.results} if args.results else {b: PRETRAINED_DIR / f for b, f in COMMITTED_RUNS.items()}
    for path in (*runs.values(), args.readme):
        if not path.is_file():
            parser.exit(2, f"error: {path} does not exist\n")
    stale = []
    for block, results in runs.items():
        try:
            up_to_date = update_readme(args.readme, json.loads(results.read_text()), check=args.check, block=block)
        except ValueError as err:
            parser.exit(2, f"error: {err}\n")
        name = f"block {block!r}" if block else "main block"
        if args.check and not up_to_date:
            stale.append(name)
        print(f"{args.readme}: benchmark tables ({name}) {'up to date' if up_to_date else 'written'} from {results}")
    if stale:
        print(
            f"{args.readme}'s benchmark tables differ from their runs ({', '.join(stale)}): run scripts/benchmark_tables.py"
        )
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
