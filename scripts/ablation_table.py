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
import sys
from pathlib import Path

from lerobot_policy_srpnet import PRETRAINED_DIR
from ppg_experiments.ablation import ABLATIONS, ablation_table, by_column
from ppg_experiments.generated_blocks import update_page
from ppg_experiments.table1_campaign import RESULTS_DIR as CAMPAIGN_RUNS
from ppg_experiments.table1_campaign import TAG, campaign_block

COMMITTED_RUNS = PRETRAINED_DIR / "table1"  # the runs behind pretrained/README.md's Table 1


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


def campaign(parser, cells: list[dict], page: Path | None, check: bool) -> int:
    """The campaign's Table 1, printed or in ``page``'s generated block."""
    block = campaign_block(cells)
    if not page:
        print(block)
        return 0
    try:
        up_to_date = update_page(page, block, TAG, check=check)
    except (ValueError, FileNotFoundError) as err:
        parser.exit(2, f"error: {err}\n")
    print(f"{page}: Table 1 ({len(cells)} cells) {'up to date' if up_to_date else 'written'}")
    if check and not up_to_date:
        print(
            f"{page}'s Table 1 differs from the committed cells: run scripts/ablation_table.py --campaign --page={page}"
        )
        return 1
    return 0


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument(
        "runs",
        nargs="*",
        type=Path,
        help="ppg-srpnet-ablation output directories or their results.json files (default: the committed ones)",
    )
    parser.add_argument(
        "--campaign", action="store_true", help="the cells of ppg-table1-campaign (committed ones by default)"
    )
    parser.add_argument("--page", type=Path, help="with --campaign: write the table into this page's block")
    parser.add_argument("--check", action="store_true", help="with --page: only compare; exit 1 when it differs")
    args = parser.parse_args()
    default = sorted((CAMPAIGN_RUNS if args.campaign else COMMITTED_RUNS).glob("*.json"))
    runs = args.runs or default
    paths = [run / "results.json" if run.is_dir() else run for run in runs]
    for path in paths:
        if not path.is_file():
            parser.exit(2, f"error: {path} does not exist (give ppg-srpnet-ablation output directories)\n")
    if args.campaign:
        return campaign(parser, [json.loads(path.read_text()) for path in paths], args.page, args.check)
    summaries = by_column([json.loads(path.read_text()) for path in paths])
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
    return 0


if __name__ == "__main__":
    sys.exit(main())
