"""The figures that the docs' prose quotes come from committed results: every ``mean [low, high]`` in
README.md, docs/ or pretrained/README.md is one that the committed ppg-benchmark runs give: a method's final area, or a
paired difference within a run or between two runs on their common seeds (as
scripts/compare_benchmark_runs.py pairs them); or one that a committed simulator comparison
(scripts/compare_sim_physics.py --output) gives: either side's area a push, or their paired difference."""

import itertools
import json
import re

import pytest
from conftest import PROJECT
from lerobot_policy_srpnet import PRETRAINED_DIR
from ppg_experiments.benchmark_stats import final_by_seed, paired_difference
from ppg_experiments.run_comparison import load_run

from ppg_lerobot.evaluation import mean_ci

QUOTED = re.compile(r"([+-]?\d+\.\d)(?: cm\^2)? \[([+-]?\d+\.\d), ([+-]?\d+\.\d)\]")
GENERATED = re.compile(r"<!-- benchmark-tables[^>]*begin -->.*?<!-- benchmark-tables[^>]*end -->", re.S)


def committed_runs() -> dict[str, dict]:
    """The committed results.json files, and trials.jsonl logs, by name."""
    runs = {}
    for path in sorted([*PRETRAINED_DIR.glob("*.json"), *PRETRAINED_DIR.glob("validation/*.json*")]):
        if path.suffix == ".jsonl":
            runs[path.name] = load_run(path)
            continue
        summary = json.loads(path.read_text())
        if isinstance(summary, dict) and "trials" in summary and "config" in summary:
            runs[path.name] = summary
    return runs


def derivable_differences() -> set[tuple[float, float, float]]:
    """(mean, low, high), rounded to 0.1 cm^2, of every final area and paired difference the committed
    runs give."""
    finals = {name: final_by_seed(summary) for name, summary in committed_runs().items()}
    found = set()
    for by_method in finals.values():
        for areas in by_method.values():
            ci = mean_ci(list(areas.values()))
            found.add(tuple(round(v, 1) for v in (ci.mean, ci.low, ci.high)))
    for (_, ours), (_, theirs) in itertools.product(finals.items(), repeat=2):
        for (e1, s1, _), a in ours.items():
            for (e2, s2, _), b in theirs.items():
                if (e1, s1) != (e2, s2) or a is b:
                    continue
                row = paired_difference(a, b)
                if row is not None:
                    found.add(tuple(round(v, 1) for v in (row["mean_cm2"], *row["ci95_cm2"])))
    return found


def physics_comparisons() -> set[tuple[float, float, float]]:
    """(mean, low, high) of each side and of the paired difference of every committed simulator comparison."""
    found = set()
    for path in sorted(PRETRAINED_DIR.glob("validation/sim_*.json")):
        run = json.loads(path.read_text())
        today, new = run["today"], run["new"]
        for areas in (today, new, [b - a for a, b in zip(today, new, strict=True)]):
            ci = mean_ci(areas)
            found.add(tuple(round(v, 1) for v in (ci.mean, ci.low, ci.high)))
    return found


PAGES = ["README.md", *sorted(f"docs/{p.name}" for p in (PROJECT / "docs").glob("*.md"))]
PAGES.append("policies/lerobot_policy_srpnet/pretrained/README.md")


def quoted_figures(page: str) -> set[tuple[float, float, float]]:
    prose = GENERATED.sub("", (PROJECT / page).read_text())  # the generated blocks are checked elsewhere
    return {tuple(float(v) for v in match) for match in QUOTED.findall(prose)}


def test_the_pages_that_discuss_results_quote_figures():
    for page in ("docs/benchmark.md", "policies/lerobot_policy_srpnet/pretrained/README.md"):
        assert quoted_figures(page), f"no paired differences quoted in {page}? (the pattern may have gone stale)"


@pytest.mark.parametrize("page", PAGES)
def test_every_figure_with_a_ci_quoted_in_prose_comes_from_a_committed_run(page):
    unknown = sorted(quoted_figures(page) - derivable_differences() - physics_comparisons())
    assert not unknown, f"{page} quotes figures no committed run gives: {unknown}"


PRETRAINED_README = PRETRAINED_DIR / "README.md"


def table_rows(text: str, first_cell: re.Pattern) -> list[list[str]]:
    """The cells of the markdown table rows whose first cell matches ``first_cell``."""
    rows = [
        [c.strip() for c in line.strip().strip("|").split("|")] for line in text.splitlines() if line.startswith("|")
    ]
    return [row for row in rows if first_cell.fullmatch(row[0])]


def test_the_checkpoint_table_quotes_each_checkpoints_ap_json_and_weights():
    rows = table_rows(PRETRAINED_README.read_text(), re.compile(r"`(\w+)`"))
    shipped = {path.name for path in PRETRAINED_DIR.iterdir() if (path / "config.json").is_file()}
    assert {row[0].strip("`") for row in rows} == shipped >= {"vines", "vines_fast", "dracaena", "dracaena_fast"}
    for folder, *_, step, val_ap, test_ap, threshold, size in rows:
        checkpoint = PRETRAINED_DIR / folder.strip("`")
        ap = json.loads((checkpoint / "ap.json").read_text())
        config = json.loads((checkpoint / "config.json").read_text())
        quoted = (int(step), val_ap, test_ap, float(threshold), size)
        size_mb = (checkpoint / "model.safetensors").stat().st_size / 1e6
        expected = (ap["best_step"], f"{100 * ap['val_ap']:.1f} %", f"{100 * ap['test_ap']:.1f} %")
        assert quoted[:3] == expected, folder
        assert quoted[3] == round(ap["val_f1_threshold"], 3) == round(config["reveal_threshold"], 3), folder
        assert quoted[4] == f"{size_mb:.1f} MB", folder


def test_the_test_ap_table_and_the_val_curves_quote_the_committed_table1_runs():
    text = PRETRAINED_README.read_text()
    runs = {path.stem: json.loads(path.read_text()) for path in (PRETRAINED_DIR / "table1").glob("*_seed0*.json")}
    columns = ["vines_all_cpu_seed0", "vines_all_cpu_200px_seed0_full", "vines_5cm_cpu_seed0", "dracaena_cpu_seed0"]
    variants = {"SRPNet (full)": "full", "No action": "no_action", "No RGB, no height map": "no_image"}
    rows = table_rows(text, re.compile("|".join(re.escape(v) for v in variants)))
    assert len(rows) == 3
    for label, *cells in rows:
        for column, cell in zip(columns, cells[: len(columns)], strict=True):
            result = runs[column]["results"].get(variants[label])
            assert cell.strip("*") == ("-" if result is None else f"{100 * result['test_ap']:.1f}"), (label, column)
    for name, column in (("vines_all cpu", "vines_all_cpu_seed0"), ("cpu_200px", "vines_all_cpu_200px_seed0_full")):
        curve = ", ".join(f"{100 * h['val_ap']:.1f}" for h in runs[column]["results"]["full"]["history"])
        assert re.sub(r"\s+", " ", f"{name} {curve}") in re.sub(r"\s+", " ", text), name
