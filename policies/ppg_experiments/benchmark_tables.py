"""The docs' benchmark tables, generated from a ``ppg-benchmark`` results.json (the committed one is
``policies/lerobot_policy_srpnet/pretrained/benchmark_results.json``), so that the tables and the run
behind them cannot drift apart.

    python scripts/benchmark_tables.py --results=<results.json> --page=docs/benchmark.md [--check]
"""

from __future__ import annotations

from pathlib import Path

from ppg_lerobot.evaluation import mean_ci

from .benchmark_methods import (
    COMPARED_WITH,
    RANDOM,
    SPAGHETTI,
    SRPNET_ENSEMBLE,
    SRPNET_EXPECTED,
    SRPNET_FEEDBACK,
    SRPNET_GENTLE,
    SRPNET_ONLINE,
    SRPNET_PRIOR,
    TILING,
)
from .benchmark_stats import final_areas, paired_differences
from .checkpoints import SRPNET, SRPNET_NO_IMAGE
from .generated_blocks import update_page
from .results_markdown import differences_table

# The generated blocks of tables by name: the committed run behind each (in the policy's pretrained/), the
# page it sits in (from the repository root), and whether it gives the paired differences too
BLOCKS: dict[str, tuple[str, str, bool]] = {
    "": ("benchmark_results.json", "docs/benchmark.md", True),
    "standard-amx": ("benchmark_standard_amx.json", "docs/benchmark.md", True),
    "second-seeds": ("benchmark_seeds500000.json", "docs/benchmark.md", True),
    "dracaena-revisit": ("benchmark_dracaena_revisit.json", "docs/benchmark.md", True),
    "headline": ("benchmark_results.json", "README.md", False),  # the areas alone
}


TAG = "benchmark-tables"
COLUMNS = {
    SRPNET: "PPG w/ SRPNet",
    SRPNET_EXPECTED: "PPG w/ SRPNet, expected area",
    SRPNET_PRIOR: "PPG w/ SRPNet and image-blind prior",
    SRPNET_FEEDBACK: "PPG w/ SRPNet, revisits learned from the trial",
    SRPNET_GENTLE: "PPG w/ SRPNet, force budget",
    SRPNET_ENSEMBLE: "PPG w/ SRPNet, ensemble lower bound",
    SRPNET_ONLINE: "PPG w/ SRPNet, learning online",
    SRPNET_NO_IMAGE: "PPG w/ SRPNet, no image",
    SPAGHETTI: "PPG w/ spaghetti",
    TILING: "Tiling",
    RANDOM: "Random",
}
ROWS = (("exploration", "{setting}"), ("single_step", "single push, {setting}"), ("targeted", "targeted, {setting}"))


def areas_table(summary: dict) -> list[str]:
    """One row per experiment and setting, one column per method: mean [95% CI], the best in bold."""
    trials = summary["trials"]
    keys = [k for k in COLUMNS if any(t["key"] == k for records in trials.values() for t in records)]
    lines = ["| setting | " + " | ".join(COLUMNS[k] for k in keys) + " |", "|---|" + "---|" * len(keys)]
    for experiment, row_name in ROWS:
        areas = final_areas(trials[experiment])
        for setting in dict.fromkeys(t["setting"] for t in trials[experiment]):
            cis = {k: mean_ci(areas[(setting, k)]) for k in keys if (setting, k) in areas}
            best = max(cis, key=lambda k: cis[k].mean)
            cells = []
            for k in keys:
                if k not in cis:
                    cells.append("-")
                    continue
                text = f"{cis[k].mean:.1f} [{cis[k].low:.1f}, {cis[k].high:.1f}]"
                cells.append(f"**{text}**" if k == best else text)
            lines.append(f"| {row_name.format(setting=setting)} | " + " | ".join(cells) + " |")
    return lines


def run_description(summary: dict) -> str:
    config, trials = summary["config"], summary["trials"]
    counts = {e: len({t["seed"] for t in records}) for e, records in trials.items()}
    sensor = "on" if config["sim"].get("sensor", {}).get("enabled") else "off"
    steps = {len(t["revealed_cm2"]) - 1 for t in trials["exploration"]}
    revisit = "revisit_discount" in config and config["revisit_discount"] != 1.0  # runs before it had none
    planner = config["planner"] + (
        ""
        if not revisit
        else ", each checkpoint's revisit discount"
        if config["revisit_discount"] is None
        else f", revisit discount {config['revisit_discount']:g}"
    )
    if "fast_networks" in summary:  # runs that record them: which SRPNets, and the precision they planned in
        planner += f", {'fast' if summary['fast_networks'] else 'standard'} SRPNets"
    if "planning_precision" in summary:
        planner += f" in {summary['planning_precision']}"
    return (
        f"cm^2 after the last push, mean [95% bootstrap CI]; {counts['exploration']} trials of "
        f"{'/'.join(map(str, sorted(steps))) or '-'} pushes per setting, {counts['single_step']} single pushes "
        f"per plant, {counts['targeted']} targeted trials; scene seeds from {config['seed']}, planner "
        f"{planner}, sensor model {sensor} (methods see it, the area is measured on exact frames)."
    )


def readme_block(summary: dict, with_differences: bool = True) -> str:
    lines = [run_description(summary), "", *areas_table(summary)]
    if with_differences:
        differences = summary.get("paired_differences") or paired_differences(summary["trials"], COMPARED_WITH)
        lines += ["", *differences_table(differences)]
    return "\n".join(lines)


def update_readme(readme_path: Path, summary: dict, check: bool = False, block: str = "") -> bool:
    """Write the tables into the page's ``block`` (or, with ``check``, only compare); True when it was
    up to date."""
    with_differences = BLOCKS[block][2] if block in BLOCKS else True
    return update_page(readme_path, readme_block(summary, with_differences), TAG, block, check)
