#!/usr/bin/env python
"""Write the benchmark tables of the docs from ppg-benchmark results.json files: areas per setting and
method, and the paired differences on the same seeds. By default every block from its committed run
(policies/lerobot_policy_srpnet/pretrained/) into its page: the main block, "second-seeds", "standard-amx" and "dracaena-revisit"
in docs/benchmark.md, "headline" (the areas alone) in README.md; --results, --block and --page write one.
--check only compares, and fails when a page is out of date. --figures=<dir> also draws the run's curves
and calibration there (the committed main run's, or --results').

    python scripts/benchmark_tables.py [--results=<results.json> [--block=<name>] --page=<page>] [--check]
    python scripts/benchmark_tables.py --figures=policies/lerobot_policy_srpnet/pretrained/benchmark_figures
"""

import argparse
import json
import sys
from pathlib import Path

from lerobot_policy_srpnet import PRETRAINED_DIR
from ppg_experiments.benchmark_figures import write_figures
from ppg_experiments.benchmark_tables import BLOCKS, update_readme


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--results", type=Path, help="one run's results.json (default: every committed run)")
    parser.add_argument("--block", default="", help="with --results: the block it fills (default: the main one)")
    parser.add_argument("--page", type=Path, help="with --results: the page it is in")
    parser.add_argument("--check", action="store_true", help="compare only; exit 1 when a page differs")
    parser.add_argument(
        "--figures", type=Path, help="draw the run's exploration, targeted and calibration figures here"
    )
    args = parser.parse_args(argv)
    if args.figures:
        results = args.results or PRETRAINED_DIR / BLOCKS[""][0]
        if not results.is_file():
            parser.exit(2, f"error: {results} does not exist\n")
        args.figures.mkdir(parents=True, exist_ok=True)
        for figure in write_figures(args.figures, json.loads(results.read_text())["trials"]):
            print(f"{figure}: drawn from {results}")
        return 0
    if args.results and not args.page:
        parser.exit(2, "error: --results needs --page, the page whose block it writes\n")
    root = Path(__file__).resolve().parents[1]
    if args.results:
        runs = {args.block: (args.results, args.page)}
    else:
        runs = {block: (PRETRAINED_DIR / run, root / page) for block, (run, page, _) in BLOCKS.items()}
    stale = []
    for block, (results, page) in runs.items():
        for path in (results, page):
            if not path.is_file():
                parser.exit(2, f"error: {path} does not exist\n")
        try:
            up_to_date = update_readme(page, json.loads(results.read_text()), check=args.check, block=block)
        except ValueError as err:
            parser.exit(2, f"error: {err}\n")
        name = f"block {block!r}" if block else "main block"
        if args.check and not up_to_date:
            stale.append(f"{page.name} {name}")
        print(f"{page}: benchmark tables ({name}) {'up to date' if up_to_date else 'written'} from {results}")
    if stale:
        print(f"Benchmark tables differ from their runs ({', '.join(stale)}): run scripts/benchmark_tables.py")
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
