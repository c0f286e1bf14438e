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


def print_per_run_table(summaries: dict[str, list[dict]], heading: str, has: str, cell) -> None:
    """A row per variant, a column per rule: ``cell`` of each run's result that holds the key ``has``,
    the runs of a column joined by " ; "."""
    print("| Method | " + " | ".join(f"{rule} {heading}" for rule in summaries) + " |")
    print("|---|" + "---|" * len(summaries))
    for name, (label, _) in ABLATIONS.items():
        cells = []
        for runs in summaries.values():
            found = [s["results"][name] for s in runs if has in s["results"].get(name, {})]
            cells.append(" ; ".join(cell(r) for r in found) or "—")
        print(f"| {label} | " + " | ".join(cells) + " |")


def val_ap_cell(result: dict) -> str:
    return f"{100 * result['val_ap']:.1f} / {result['best_step']} / {result['train_seconds']:.0f}"


def paper_threshold_cell(result: dict) -> str:
    """Whether the model reaches the paper's 0.5: the F1-best threshold on val, and at 0.5 the F1 and the
    share of val pixels predicted revealed, with the highest val probability."""
    at_half = result["val_at_paper_threshold"]
    return (
        f"{result['val_f1_threshold']:.2f} / {at_half['f1']:.2f} / {100 * at_half['predicted_share']:.2f} % / "
        f"{at_half['max_score']:.2f}"
    )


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
    print_per_run_table(summaries, "val AP / best step / train s", "val_ap", val_ap_cell)
    print()
    print_per_run_table(
        summaries,
        "F1-best threshold / F1 at 0.5 / share >= 0.5 / max p",
        "val_at_paper_threshold",
        paper_threshold_cell,
    )
    print()
    for rule, runs in summaries.items():
        for summary in runs:
            print(f"{rule}: decoding the splits took {summary['decode_seconds']:.0f} s; settings {summary['settings']}")


if __name__ == "__main__":
    main()
