#!/usr/bin/env python
"""Write the README's benchmark tables from a ppg-benchmark results.json (by default the committed
policies/lerobot_policy_srpnet/pretrained/benchmark_results.json): areas per setting and method, and the
paired differences on the same seeds. --check only compares, and fails when the README is out of date.

    python scripts/benchmark_tables.py [--results=<results.json>] [--readme=README.md] [--check]
"""

import argparse
import json
import sys
from pathlib import Path

from lerobot_policy_srpnet import PRETRAINED_DIR
from ppg_experiments.benchmark_tables import update_readme


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--results", type=Path, default=PRETRAINED_DIR / "benchmark_results.json")
    parser.add_argument("--readme", type=Path, default=Path(__file__).resolve().parents[1] / "README.md")
    parser.add_argument("--check", action="store_true", help="compare only; exit 1 when the README differs")
    args = parser.parse_args(argv)
    for path in (args.results, args.readme):
        if not path.is_file():
            parser.exit(2, f"error: {path} does not exist\n")
    try:
        up_to_date = update_readme(args.readme, json.loads(args.results.read_text()), check=args.check)
    except ValueError as err:
        parser.exit(2, f"error: {err}\n")
    if args.check and not up_to_date:
        print(f"{args.readme}'s benchmark tables differ from {args.results}: run scripts/benchmark_tables.py")
        return 1
    print(f"{args.readme}: benchmark tables {'up to date' if up_to_date else 'written'} from {args.results}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
