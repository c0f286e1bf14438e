"""The figures that README prose quotes come from committed results: every ``mean [low, high]`` in README.md
or pretrained/README.md is one that the committed ppg-benchmark runs give: a method's final area, or a
paired difference within a run or between two runs on their common seeds (as
scripts/compare_benchmark_runs.py pairs them)."""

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


@pytest.mark.parametrize("readme", ["README.md", "policies/lerobot_policy_srpnet/pretrained/README.md"])
def test_every_figure_with_a_ci_quoted_in_prose_comes_from_a_committed_run(readme):
    prose = GENERATED.sub("", (PROJECT / readme).read_text())  # the generated blocks are checked elsewhere
    quoted = {tuple(float(v) for v in match) for match in QUOTED.findall(prose)}
    assert quoted, f"no paired differences quoted in {readme}?"
    unknown = sorted(quoted - derivable_differences())
    assert not unknown, f"{readme} quotes figures no committed run gives: {unknown}"
