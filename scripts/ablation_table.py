#!/usr/bin/env python
"""Join the results of several ``ppg-srpnet-ablation`` runs into the paper's Table 1: one column per label
rule; runs of the same rule (other --train.seed) give mean ± standard deviation over the seeds.

python scripts/ablation_table.py outputs/ablation/vines_all outputs/ablation/vines_5cm outputs/ablation/dracaena
python scripts/ablation_table.py outputs/ablation/vines_all_seed{0,1,2} ...
"""

import argparse
import json
from pathlib import Path

from ppg_experiments.ablation import ABLATIONS, ablation_table


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("runs", nargs="+", type=Path, help="output directories of ppg-srpnet-ablation")
    args = parser.parse_args()
    summaries: dict[str, list[dict]] = {}
    for run in args.runs:
        summary = json.loads((run / "results.json").read_text())
        summaries.setdefault(summary["rule"], []).append(summary)
    print(ablation_table(summaries))
    print("| Method | " + " | ".join(f"{rule} val AP / best step / train s" for rule in summaries) + " |")
    print("|---|" + "---|" * len(summaries))
    for name, (label, _) in ABLATIONS.items():
        cells = []
        for runs in summaries.values():
            found = [s["results"][name] for s in runs if name in s["results"]]
            cells.append(
                " ; ".join(f"{100 * r['val_ap']:.1f} / {r['best_step']} / {r['train_seconds']:.0f}" for r in found)
                or "—"
            )
        print(f"| {label} | " + " | ".join(cells) + " |")
    print()
    for rule, runs in summaries.items():
        for summary in runs:
            print(f"{rule}: decoding the splits took {summary['decode_seconds']:.0f} s; settings {summary['settings']}")


if __name__ == "__main__":
    main()
