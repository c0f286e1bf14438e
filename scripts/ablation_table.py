#!/usr/bin/env python
"""Join the results of several ``ppg-srpnet-ablation`` runs into the paper's Table 1: one column per label
rule (and --model.preset, where given); runs of the same rule (other --train.seed) give mean ± standard
deviation over the seeds.

python scripts/ablation_table.py outputs/ablation/vines_all outputs/ablation/vines_5cm outputs/ablation/dracaena
python scripts/ablation_table.py outputs/paper/*/   # scripts/train_paper_models.sh's runs
python scripts/ablation_table.py                   # the committed ones: pretrained/table1/*.json
"""

import argparse
import json
from pathlib import Path

from lerobot_policy_srpnet import PRETRAINED_DIR
from ppg_experiments.ablation import ABLATIONS, ablation_table

RULE_ORDER = ("vines_all", "vines_5cm", "dracaena")
COMMITTED_RUNS = PRETRAINED_DIR / "table1"  # the runs behind pretrained/README.md's Table 1


def column_order(summary: dict) -> tuple:
    """The paper's column order (vines_all, vines_5cm, Dracaena), each rule's network sizes by name."""
    rule, preset = summary["rule"], summary["settings"]["model"].get("preset") or ""
    return (RULE_ORDER.index(rule) if rule in RULE_ORDER else len(RULE_ORDER), rule, preset)


def print_threshold_table(summaries: dict[str, list[dict]]) -> None:
    """Whether the models reach the paper's 0.5: per variant and run, the F1-best threshold on val, and at
    0.5 the F1 and the share of val pixels predicted revealed, with the highest val probability."""
    print(
        "| Method | "
        + " | ".join(f"{rule} F1-best threshold / F1 at 0.5 / share >= 0.5 / max p" for rule in summaries)
        + " |"
    )
    print("|---|" + "---|" * len(summaries))
    for name, (label, _) in ABLATIONS.items():
        cells = []
        for runs in summaries.values():
            found = [s["results"][name] for s in runs if "val_at_paper_threshold" in s["results"].get(name, {})]
            cells.append(
                " ; ".join(
                    f"{r['val_f1_threshold']:.2f} / {a['f1']:.2f} / {100 * a['predicted_share']:.2f} % / {a['max_score']:.2f}"
                    for r in found
                    for a in [r["val_at_paper_threshold"]]
                )
                or "—"
            )
        print(f"| {label} | " + " | ".join(cells) + " |")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument(
        "runs",
        nargs="*",
        type=Path,
        help="ppg-srpnet-ablation output directories or their results.json files (default: the committed ones)",
    )
    args = parser.parse_args()
    runs = args.runs or sorted(COMMITTED_RUNS.glob("*.json"))
    summaries: dict[str, list[dict]] = {}
    for run in runs:
        path = run / "results.json" if run.is_dir() else run
        if not path.is_file():
            parser.exit(2, f"error: {path} does not exist (give ppg-srpnet-ablation output directories)\n")
        summary = json.loads(path.read_text())
        preset = summary["settings"]["model"].get("preset")
        column = f"{summary['rule']} ({preset})" if preset else summary["rule"]  # one column per rule and size
        summaries.setdefault(column, []).append(summary)
    summaries = dict(sorted(summaries.items(), key=lambda item: column_order(item[1][0])))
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
    print_threshold_table(summaries)
    print()
    for rule, runs in summaries.items():
        for summary in runs:
            print(f"{rule}: decoding the splits took {summary['decode_seconds']:.0f} s; settings {summary['settings']}")


if __name__ == "__main__":
    main()
