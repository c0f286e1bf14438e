#!/usr/bin/env python
"""Join the results of several ``ppg-srpnet-ablation`` runs (one per label rule) into the paper's Table 1.

python scripts/ablation_table.py outputs/ablation/vines_all outputs/ablation/vines_5cm outputs/ablation/dracaena
"""

import argparse
import json
from pathlib import Path

from ppg_experiments.ablation import ABLATIONS, ablation_table


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("runs", nargs="+", type=Path, help="output directories of ppg-srpnet-ablation")
    args = parser.parse_args()
    summaries = {}
    for run in args.runs:
        summary = json.loads((run / "results.json").read_text())
        summaries[summary["rule"]] = summary
    print(ablation_table(summaries))
    print("| Method | " + " | ".join(f"{rule} val AP / best step / train s" for rule in summaries) + " |")
    print("|---|" + "---|" * len(summaries))
    for name, (label, _) in ABLATIONS.items():
        cells = []
        for summary in summaries.values():
            r = summary["results"].get(name)
            cells.append("—" if r is None else f"{100 * r['val_ap']:.1f} / {r['best_step']} / {r['train_seconds']:.0f}")
        print(f"| {label} | " + " | ".join(cells) + " |")
    print()
    for rule, summary in summaries.items():
        print(
            f"{rule}: decoding the splits once took {summary['decode_seconds']:.0f} s; settings {summary['settings']}"
        )


if __name__ == "__main__":
    main()
