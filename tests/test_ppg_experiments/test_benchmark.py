"""The online experiments: the gym env under lerobot-eval, the trial runner and ppg-benchmark."""

import json
import shlex
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch
from conftest import PROJECT, dataset_config, project_checkpoint, run_command


def test_the_committed_checkpoints_load_for_both_plants():
    from ppg_experiments.average_precision import load_policy

    checkpoints = {"vines": "vines", "vines_no_image": "vines", "vines_fast": "vines"}
    checkpoints |= {"dracaena": "dracaena", "dracaena_fast": "dracaena"}
    for name, plant in checkpoints.items():
        policy = load_policy(project_checkpoint(name))
        assert policy.config.plant == plant and 0 < policy.config.reveal_threshold < 0.5  # chosen on val
        assert sum(p.numel() for p in policy.parameters()) * 4 < 20e6


def test_the_docs_benchmark_tables_are_the_committed_runs():
    from lerobot_policy_srpnet import PRETRAINED_DIR

    committed = json.loads((PRETRAINED_DIR / "benchmark_results.json").read_text())
    assert committed["config"]["seed"] >= 100000  # fresh scene seeds: no checkpoint or setting was chosen on them
    result = run_command("python", str(PROJECT / "scripts" / "benchmark_tables.py"), "--check")
    assert result.returncode == 0, result.stdout + result.stderr


@pytest.mark.parametrize("results", [None, "benchmark_seeds500000.json"])  # the main run's, or --results'
def test_the_committed_runs_figures_are_drawn_again_from_its_trials(tmp_path, results):
    from lerobot_policy_srpnet import PRETRAINED_DIR

    named = [f"--results={PRETRAINED_DIR / results}"] if results else []
    result = run_command("python", str(PROJECT / "scripts" / "benchmark_tables.py"), f"--figures={tmp_path}", *named)
    assert result.returncode == 0, result.stdout + result.stderr
    for name in ("exploration", "targeted", "calibration"):
        image = cv2.imread(str(tmp_path / f"{name}.png"))
        assert image is not None and image.shape[0] > 200 and image.std() > 10, name  # a drawn picture


def docs_command(start: str) -> list[str]:
    """docs/benchmark.md's fenced shell command that starts with ``start``, as argv (continuation lines joined)."""
    text = (PROJECT / "docs" / "benchmark.md").read_text()
    at = text.index(start)
    lines = []
    for line in text[at:].splitlines():
        lines.append(line.rstrip("\\ "))
        if not line.rstrip().endswith("\\"):
            break
    return shlex.split(" ".join(lines))


# docs/benchmark.md's commands and the committed runs they made: (command start, run, the settings a run
# predates, as it planned without them)
DOCS_RUNS = {
    "fast networks": ("ppg-benchmark --output_dir=outputs/benchmark_fast", "benchmark_results.json", {}, {}),
    "standard networks, AMX": (
        "ppg-benchmark --output_dir=outputs/benchmark_paper",
        "benchmark_standard_amx.json",
        {"revisit_discount": 1.0, "networks": "standard"},  # every method planned with 1, on the standard ones
        {"tool_force_limit_n": None, "integrator": None},  # the tool had no contact limit; the scenes' integrator
    ),
}


@pytest.mark.parametrize("run", sorted(DOCS_RUNS))
def test_the_docs_benchmark_commands_reproduce_the_committed_runs(run):
    import draccus
    from lerobot_policy_srpnet import PRETRAINED_DIR
    from ppg_experiments.benchmark import BenchmarkConfig

    start, results, predates, sim_predates = DOCS_RUNS[run]
    argv = docs_command(start)
    config = draccus.encode(draccus.parse(BenchmarkConfig, args=argv[1:]))
    committed = json.loads((PRETRAINED_DIR / results).read_text())["config"]
    for key, value in predates.items():
        committed.setdefault(key, value)
    for key, value in sim_predates.items():
        committed["sim"].setdefault(key, value)
    # where a run's files went is no part of what it measured
    differing = {k: (config.get(k), v) for k, v in committed.items() if config.get(k) != v and k != "output_dir"}
    assert differing == {}, differing
    defaults = draccus.encode(BenchmarkConfig())
    unrecorded = {k for k in set(config) - set(committed) if config[k] != defaults[k]}
    assert not unrecorded, unrecorded  # nothing set that the committed run did not record


def test_auto_networks_are_the_fast_checkpoints_where_bfloat16_is_slow(monkeypatch):
    from ppg_experiments import benchmark, checkpoints
    from ppg_experiments.benchmark import BenchmarkConfig, MethodBook

    for bf16_fast in (True, False):
        monkeypatch.setattr(checkpoints, "bf16_is_fast", lambda device, fast=bf16_fast: fast)
        for choice, wanted in (
            ("standard", "vines"),
            ("fast", "vines_fast"),
            ("auto", "vines" if bf16_fast else "vines_fast"),
        ):
            book = MethodBook(BenchmarkConfig(networks=choice))
            assert book.checkpoint("vines", "srpnet").name == wanted, (choice, bf16_fast)
            assert book.checkpoint("dracaena", "srpnet_prior").name == wanted.replace("vines", "dracaena")
            assert book.checkpoint("vines", "srpnet_no_image").name == "vines_no_image"  # cheap already
    with pytest.raises(ValueError, match=r"networks must be one of \['auto', 'standard', 'fast'\], got 'narrow'"):
        benchmark.jobs_of(BenchmarkConfig(networks="narrow"))


def test_the_prior_method_blends_srpnet_with_its_image_blind_model_under_the_revisit_discount():
    from ppg_experiments.average_precision import load_policy
    from ppg_experiments.benchmark import BenchmarkConfig, MethodBook

    from ppg_lerobot.geometry import MapImages
    from ppg_lerobot.plants.dracaena import DRACAENA
    from ppg_lerobot.scorers import BlendedScorer, NetworkScorer

    book = MethodBook(BenchmarkConfig(prior_weight=0.25, revisit_discount=0.5))
    chooser = book.get("dracaena", "srpnet_prior")
    blend = chooser.scorer.model
    assert isinstance(blend, BlendedScorer) and blend.weights == [0.75, 0.25]
    assert [m.predictor.image_blind for m in blend.models] == [False, True]
    assert all(isinstance(m, NetworkScorer) for m in blend.models) and chooser.revisit.factor == 0.5
    assert book.get("dracaena", "spaghetti").revisit.factor == 0.5  # every PPG method plans alike
    # by default each checkpoint plans with the discount chosen for it on val, the hand-crafted models with none
    own = MethodBook(BenchmarkConfig())
    assert (
        own.get("dracaena", "srpnet").revisit.factor
        == load_policy(project_checkpoint("dracaena")).config.revisit_discount
    )
    assert (
        own.get("dracaena", "srpnet_no_image").revisit.factor == 1.0 == own.get("dracaena", "spaghetti").revisit.factor
    )
    shape = DRACAENA.workspace_map.shape
    rng = np.random.default_rng(0)
    maps = MapImages(
        rng.integers(0, 255, (*shape, 3), dtype=np.uint8), np.full(shape, 0.3, np.float32), np.ones(shape, bool)
    )
    chooser.reset(rng)
    push = chooser.choose(maps, np.zeros(shape, bool))
    assert DRACAENA.action_space.is_feasible(push) and chooser.last_plan.score > 0


def test_the_ensemble_method_plans_its_srpnet_with_the_other_members_under_pessimism():
    from ppg_experiments.benchmark import BenchmarkConfig, MethodBook

    from ppg_lerobot.geometry import MapImages
    from ppg_lerobot.plants.dracaena import DRACAENA
    from ppg_lerobot.scorers import EnsembleScorer

    members = [str(project_checkpoint("dracaena_fast"))]
    book = MethodBook(BenchmarkConfig(ensemble_checkpoints=members, ensemble_pessimism=0.5, networks="standard"))
    chooser = book.get("dracaena", "srpnet_ensemble")
    ensemble = chooser.scorer.model
    assert isinstance(ensemble, EnsembleScorer) and ensemble.pessimism == 0.5 and len(ensemble.models) == 2
    assert "ensemble of 2 less 0.5 sd" in chooser.name
    assert chooser.predicted_scale == 1.0  # the members' own counts, not one member's calibration
    shape = DRACAENA.workspace_map.shape
    rng = np.random.default_rng(0)
    maps = MapImages(
        rng.integers(0, 255, (*shape, 3), dtype=np.uint8), np.full(shape, 0.3, np.float32), np.ones(shape, bool)
    )
    chooser.reset(rng)
    assert DRACAENA.action_space.is_feasible(chooser.choose(maps, np.zeros(shape, bool)))
    with pytest.raises(ValueError, match="--ensemble_checkpoints"):
        MethodBook(BenchmarkConfig()).get("vines", "srpnet_ensemble")
    with pytest.raises(ValueError, match="--ensemble_checkpoints"):  # members of another plant do not count
        book.get("vines", "srpnet_ensemble")


def test_the_feedback_method_learns_its_revisit_discount_and_only_it_does():
    from ppg_experiments import benchmark
    from ppg_experiments.average_precision import load_policy
    from ppg_experiments.benchmark import BenchmarkConfig, MethodBook

    book = MethodBook(BenchmarkConfig())
    feedback, paper = book.get("vines", "srpnet_feedback"), book.get("vines", "srpnet")
    assert feedback.revisit.from_trial and not paper.revisit.from_trial
    assert "learned from the trial" in feedback.name and "learned" not in paper.name
    assert book.checkpoint("vines", "srpnet_feedback") == book.checkpoint("vines", "srpnet")
    assert not book.get("vines", "spaghetti").revisit.from_trial
    assert MethodBook(BenchmarkConfig(revisit_from_trial=True)).get("vines", "spaghetti").revisit.from_trial
    jobs = benchmark.jobs_of(BenchmarkConfig(methods=["srpnet", "srpnet_feedback"], trials=1, targeted_trials=1))
    # a first push has nothing to learn from: the single-push experiment runs it as srpnet only
    assert {j.method for j in jobs if j.experiment == "single_step"} == {"srpnet"}
    assert {j.method for j in jobs if j.experiment != "single_step"} == {"srpnet", "srpnet_feedback"}
    assert "srpnet_feedback" not in BenchmarkConfig().methods  # a candidate, run on request
    gentle = benchmark.jobs_of(BenchmarkConfig(methods=["srpnet_gentle"], settings=[], targeted_trials=0))
    assert {j.experiment for j in gentle} == {"single_step"}  # the force budget binds on a first push too
    # the checkpoint's calibration holds for its own scores, not for a variant's
    own_scale = load_policy(book.checkpoint("vines", "srpnet")).config.predicted_area_scale
    assert paper.predicted_scale == own_scale == feedback.predicted_scale
    assert (
        book.get("vines", "srpnet_expected").predicted_scale == 1.0 == book.get("vines", "srpnet_prior").predicted_scale
    )
    # each SRPNet scores as its checkpoint does, chosen on validation seeds: the fast Dracaena one by
    # expected area, with its calibration for those scores
    fast = MethodBook(BenchmarkConfig(networks="fast"))
    for plant in ("vines", "dracaena"):
        own = load_policy(fast.checkpoint(plant, "srpnet")).config
        planned = fast.policy(plant, "srpnet").config
        assert (planned.scoring, planned.predicted_area_scale) == (own.scoring, own.predicted_area_scale)
    assert fast.policy("dracaena", "srpnet").config.scoring == "expected"
    assert fast.get("dracaena", "srpnet_expected").predicted_scale == own.predicted_area_scale != 1.0


def test_the_online_method_learns_during_its_trials_and_only_it_does():
    from ppg_experiments import benchmark
    from ppg_experiments.benchmark import BenchmarkConfig, MethodBook

    book = MethodBook(BenchmarkConfig(online_steps=2, online_lr=3e-4))
    online, paper = book.get("dracaena", "srpnet_online"), book.get("dracaena", "srpnet")
    assert online.learner is not None and online.learner.settings.steps == 2 and online.learner.settings.lr == 3e-4
    assert paper.learner is None and "learning online (2 steps a push at lr 0.0003)" in online.name
    # its own copy of the network, which it changes
    assert book.policy("dracaena", "srpnet_online").model is not book.policy("dracaena", "srpnet").model
    jobs = benchmark.jobs_of(BenchmarkConfig(methods=["srpnet_online"], trials=1, targeted_trials=1))
    assert {j.experiment for j in jobs} == {"exploration", "targeted"}  # a first push has nothing to learn from
    with pytest.raises(ValueError, match="--online_steps=0 would be srpnet"):
        benchmark.jobs_of(BenchmarkConfig(methods=["srpnet_online"], online_steps=0))
    with pytest.raises(ValueError, match="learning rate must be positive"):
        benchmark.jobs_of(BenchmarkConfig(online_lr=0.0))


def test_two_runs_pair_on_their_common_seeds(tmp_path):
    from ppg_experiments.run_comparison import paired_across_runs

    def run(finals: dict) -> dict:
        records = [
            {"setting": "vines/base", "key": key, "seed": seed, "revealed_cm2": [0.0, area]}
            for (key, seed), area in finals.items()
        ]
        return {"trials": {"exploration": records, "single_step": [], "targeted": []}}

    candidate = run({("srpnet", 1): 110.0, ("srpnet", 2): 130.0, ("srpnet", 3): 500.0, ("tiling", 1): 50.0})
    baseline = run({("srpnet", 1): 100.0, ("srpnet", 2): 100.0, ("spaghetti", 1): 70.0})
    (row,) = paired_across_runs(candidate, baseline)  # seed 3 and the methods of one run only are left out
    assert (row["method"], row["trials"], row["mean_cm2"]) == ("srpnet", 2, pytest.approx(20.0))
    assert row["ci95_cm2"][0] <= 20.0 <= row["ci95_cm2"][1]
    (across,) = paired_across_runs(candidate, baseline, ("tiling", "spaghetti"))  # one method against another
    assert (across["method"], across["trials"], across["mean_cm2"]) == ("tiling - spaghetti", 1, pytest.approx(-20.0))
    # the candidate as a run still going (trials.jsonl), the baseline as a finished one (results.json)
    lines = [json.dumps({"experiment": "exploration", **t}) for t in candidate["trials"]["exploration"]]
    (tmp_path / "trials.jsonl").write_text("\n".join(lines) + "\n")
    (tmp_path / "results.json").write_text(json.dumps(baseline))

    def compare(baseline_file):
        script = str(PROJECT / "scripts" / "compare_benchmark_runs.py")
        return run_command("python", script, f"--candidate={tmp_path / 'trials.jsonl'}", f"--baseline={baseline_file}")

    result = compare(tmp_path / "results.json")
    assert result.returncode == 0 and "| exploration | vines/base | srpnet | 2 | 120.0 | 100.0 | +20.0" in result.stdout
    (tmp_path / "other.json").write_text(json.dumps(run({("tiling", 9): 1.0})))
    result = compare(tmp_path / "other.json")
    assert result.returncode == 2 and "share no trials" in result.stderr and "Traceback" not in result.stderr


def test_the_gentle_trade_off_pairs_each_budget_with_the_planner_without_one(tmp_path):
    from ppg_experiments.benchmark_stats import force_tradeoff

    from ppg_lerobot.visualize import plot_force_tradeoff

    def trials(finals: dict[int, float], force: float) -> list[dict]:
        return [
            {"seed": s, "revealed_cm2": [0.0, a], "peak_force_n": [force] * 19 + [10 * force]}
            for s, a in finals.items()
        ]

    reference = trials({1: 100.0, 2: 200.0, 3: 300.0}, 100.0)
    gentle = {300.0: trials({1: 90.0, 2: 180.0, 3: 270.0}, 30.0), 50.0: trials({1: 50.0, 2: 100.0, 4: 1.0}, 5.0)}
    tight, loose = force_tradeoff(reference, gentle)  # by budget, and on the seeds both ran
    assert (tight["budget_n"], tight["trials"], tight["mean_cm2"]) == (50.0, 2, pytest.approx(-75.0))
    assert loose["area_kept"] == pytest.approx(0.9) and loose["mean_cm2"] == pytest.approx(-20.0)
    # the 95th percentile of 19 pushes at F and one at 10 F, interpolated: F + 0.05 * 9 F
    assert loose["reference_peak_force_n"]["p95"] == pytest.approx(145.0)
    assert loose["p95_lowered_by"] == pytest.approx(0.7)
    result = {"setting": "dracaena/base", "seeds": [1, 3], "budgets": [tight, loose]}
    picture = cv2.imread(str(plot_force_tradeoff(tmp_path / "tradeoff.png", result)))
    assert picture is not None and picture.std() > 0
    with pytest.raises(ValueError, match="share no seed"):
        force_tradeoff(reference, {10.0: trials({9: 1.0}, 1.0)})


def test_the_gentle_trade_off_tables_are_the_committed_runs():
    pretrained = PROJECT / "policies" / "lerobot_policy_srpnet" / "pretrained"
    text = (pretrained / "README.md").read_text().replace("**", "")
    for seeds in ("val", "test"):
        result = json.loads((pretrained / f"gentle_tradeoff_{seeds}.json").read_text())
        name = {"val": "validation", "test": "test"}[seeds]
        for row in result["budgets"]:
            low, high = row["ci95_cm2"]
            line = (
                f"| {name} | {row['budget_n']:g} | {row['ours_cm2']:.1f} | {row['area_kept'] * 100:.0f} % | "
                f"{row['mean_cm2']:+.1f} [{low:+.1f}, {high:+.1f}] | {row['peak_force_n']['p95']:.0f} | "
                f"{row['p95_lowered_by'] * 100:.0f} % |"
            )
            assert line in text, line
        reference = result["budgets"][0]
        none = f"| {name} | none | {reference['theirs_cm2']:.1f} | | | {reference['reference_peak_force_n']['p95']:.0f} | |"
        assert none in text, none


def test_the_trial_strip_paints_only_new_space_as_predicted_and_what_the_pushes_revealed():
    from ppg_lerobot.visualize import PREDICTED_RGB, predicted_overlay, revealed_so_far_overlay

    scene = np.full((40, 40, 3), 100, np.uint8)
    seen = np.zeros((40, 40), bool)
    seen[:, :20] = True  # C_t before the push: the left half
    probability = np.full((40, 40), 0.9)  # the model predicts the whole board
    painted = predicted_overlay(scene, probability, 0.5, seen).astype(int)
    assert (painted[:, :20] == 100).all()  # nothing painted inside C_t
    assert np.abs(painted[20, 30] - PREDICTED_RGB).sum() < np.abs(painted[20, 30] - 100).sum()  # new space is
    at_start = np.zeros((40, 40), bool)
    at_start[:, :10] = True  # in view before the trial's first push
    overlay = revealed_so_far_overlay(scene, seen, at_start).astype(int)
    assert (overlay[:, :10] == 100).all() and (overlay[:, 20:] == 100).all()  # neither is the pushes'
    assert (overlay[:, 10:20] != 100).any(axis=-1).all()  # what the pushes revealed is tinted


@pytest.fixture(scope="module")
def tiny_vines_checkpoints(labelled_vines, tmp_path_factory) -> list[Path]:
    """Untrained narrow SRPNets for vines, with and without image inputs, as complete checkpoints: the
    benchmark's code paths at a fraction of the shipped networks' planning time."""
    from lerobot_policy_srpnet import SRPNetPolicy
    from ppg_experiments.experiment import save_checkpoint

    directory = tmp_path_factory.mktemp("tiny_checkpoints")
    variants = {"srpnet": {}, "srpnet_no_image": {"use_rgb": False, "use_height": False}}
    for name, flags in variants.items():
        torch.manual_seed(0)
        save_checkpoint(SRPNetPolicy(dataset_config(labelled_vines, **flags)), directory / name)
    return [directory / name for name in variants]


@pytest.mark.slow
def test_ppg_benchmark_writes_the_tables_and_curves(tmp_path, tiny_vines_checkpoints):
    out = tmp_path / "bench"
    result = run_command(
        "ppg-benchmark",
        f"--output_dir={out}",
        f"--checkpoints=[{','.join(map(str, tiny_vines_checkpoints))}]",
        "--methods=[tiling,random,spaghetti,srpnet_no_image,srpnet,srpnet_expected,srpnet_feedback]",
        "--revisit_discount=0.5",
        "--settings=[vines/base]",
        "--single_step_plants=[vines]",
        "--single_step_trials=2",
        "--trials=2",
        "--steps=2",
        "--targeted_trials=1",
        "--targeted_steps=1",
        "--sim.size=6",
        "--workers=2",
    )
    assert result.returncode == 0, result.stderr[-3000:]
    summary = json.loads((out / "results.json").read_text())
    exploration = summary["trials"]["exploration"]
    assert {t["key"] for t in exploration} == {
        "tiling",
        "spaghetti",
        "srpnet_no_image",
        "srpnet",
        "srpnet_expected",
        "srpnet_feedback",
    }
    assert all(len(t["revealed_cm2"]) == 3 and np.all(np.diff(t["revealed_cm2"]) >= 0) for t in exploration)
    assert sorted({t["seed"] for t in exploration}) == [90000, 90001]
    assert len(summary["trials"]["single_step"]) == 2 * 6 and len(summary["trials"]["targeted"]) == 5
    assert len((out / "trials.jsonl").read_text().splitlines()) == 12 + 12 + 5  # kept as they finished
    table = (out / "results.md").read_text()
    assert "| vines/base | Tiling | 2 |" in table and "Targeted revealing" in table
    assert "PPG w/ SRPNet, expected area" in table
    # paired differences on the same seeds, for each SRPNet against the others
    final = {(t["key"], t["seed"]): t["revealed_cm2"][-1] for t in exploration}
    row = next(
        r
        for r in summary["paired_differences"]
        if r["experiment"] == "exploration" and r["method"] == "PPG w/ SRPNet" and r["minus"] == "Tiling"
    )
    expected = np.mean([final[("srpnet", seed)] - final[("tiling", seed)] for seed in (90000, 90001)])
    assert row["trials"] == 2 and row["mean_cm2"] == pytest.approx(expected)
    assert row["ci95_cm2"][0] <= row["mean_cm2"] <= row["ci95_cm2"][1]
    assert {(r["method"], r["minus"]) for r in summary["paired_differences"] if r["experiment"] == "targeted"} == {
        ("PPG w/ SRPNet", "PPG w/ SRPNet (no image)"),
        ("PPG w/ SRPNet", "PPG w/ hanging spaghetti"),
        ("PPG w/ SRPNet, expected area", "PPG w/ SRPNet"),
        ("PPG w/ SRPNet, expected area", "PPG w/ SRPNet (no image)"),
        ("PPG w/ SRPNet, expected area", "PPG w/ hanging spaghetti"),
        *(("PPG w/ SRPNet, revisits learned from the trial", m) for m in ("PPG w/ SRPNet", "PPG w/ SRPNet (no image)")),
        ("PPG w/ SRPNet, revisits learned from the trial", "PPG w/ hanging spaghetti"),
    }
    assert "Paired differences" in table
    # every planned push's predicted area against what it revealed; the baselines plan nothing
    assert all(p is None for t in exploration if t["key"] == "tiling" for p in t["predicted_cm2"])
    assert all(p >= 0 for t in exploration if t["key"] == "srpnet" for p in t["predicted_cm2"])
    row = next(r for r in summary["calibration"] if r["experiment"] == "exploration" and r["method"] == "PPG w/ SRPNet")
    srpnet_trials = [t for t in exploration if t["key"] == "srpnet"]
    assert row["pushes"] == 4 and row["revealed_cm2_per_push"] == pytest.approx(
        np.mean([np.diff(t["revealed_cm2"]) for t in srpnet_trials])
    )
    assert "Calibration" in table and (out / "calibration.png").stat().st_size > 10_000
    # pushes that revealed under 10 cm^2, counted per trial
    row = next(r for r in summary["fruitless_pushes"] if r["experiment"] == "exploration" and r["method"] == "Tiling")
    tiling = [np.sum(np.diff(t["revealed_cm2"]) < 10) for t in exploration if t["key"] == "tiling"]
    assert row["trials"] == 2 and row["fruitless_per_trial"] == pytest.approx(np.mean(tiling))
    assert "Fruitless pushes" in table
    # what each push did to the plant, per push, and its mean and 95th percentile per method
    assert all(len(t["peak_force_n"]) == len(t["work_mj"]) == len(t["peak_bend_deg"]) == 2 for t in exploration)
    forces = [f for t in exploration if t["key"] == "tiling" for f in t["peak_force_n"]]
    row = next(r for r in summary["plant_load"] if r["experiment"] == "exploration" and r["method"] == "Tiling")
    assert row["pushes"] == 4 and row["peak_force_n"]["mean"] == pytest.approx(np.mean(forces))
    assert row["peak_force_n"]["p95"] == pytest.approx(np.percentile(forces, 95))
    assert max(f for t in exploration for f in t["peak_force_n"]) > 0  # some push touched the plant
    assert "What a push does to the plant" in table
    # the README's tables come from such a results.json
    readme = tmp_path / "README.md"
    readme.write_text("# x\n\n<!-- benchmark-tables: begin -->\nold\n<!-- benchmark-tables: end -->\n\nrest\n")
    script = str(PROJECT / "scripts" / "benchmark_tables.py")
    tables = ["python", script, f"--results={out / 'results.json'}", f"--page={readme}"]
    assert run_command(*tables, "--check").returncode == 1  # out of date
    assert run_command(*tables).returncode == 0 and run_command(*tables, "--check").returncode == 0
    written = readme.read_text()
    assert "old" not in written and written.endswith("<!-- benchmark-tables: end -->\n\nrest\n")
    srpnet = np.mean([final[("srpnet", seed)] for seed in (90000, 90001)])
    assert f"| vines/base | {srpnet:.1f} [" in written or f"| vines/base | **{srpnet:.1f} [" in written
    assert "2 trials of 2 pushes" in written and "sensor model on" in written
    assert (out / "exploration.png").stat().st_size > 10_000 and (out / "targeted.png").is_file()
    # the first SRPNet trial, push by push, kept as it ran: one row of four 240 px tiles per push
    strip = cv2.imread(str(out / "trial_strip.png"))
    assert strip.shape[1] == 4 * 240 + 3 * 4 and strip.shape[0] == 2 * 240 + 4
    assert "Trial strip (vines/base, seed 90000, PPG w/ SRPNet)" in result.stderr
    assert "again for its pictures" not in result.stderr  # not run a second time
    assert (out / "trial.rrd").stat().st_size > 10_000  # rerun-sdk comes with the [viz] extra the tests install


@pytest.mark.slow
def test_ppg_benchmark_names_an_unknown_method(tmp_path):
    result = run_command("ppg-benchmark", f"--output_dir={tmp_path}", "--methods=[srpnet,magic]", timeout=120)
    assert result.returncode != 0 and "Unknown methods ['magic']" in result.stderr


TINY_BENCHMARK = [
    "--methods=[tiling,spaghetti]",
    "--settings=[vines/base]",
    "--single_step_plants=[]",
    "--trials=3",
    "--steps=2",
    "--targeted_trials=0",
    "--sim.size=6",
    "--workers=1",
]


def trial_results(out) -> list[dict]:
    """Every trial of a finished benchmark, without the timings."""
    summary = json.loads((out / "results.json").read_text())
    return [{k: v for k, v in t.items() if k != "planning_s"} for e in summary["trials"].values() for t in e]


@pytest.mark.slow
def test_a_killed_benchmark_resumes_where_it_stopped_and_ends_as_an_uninterrupted_one(tmp_path):
    import signal
    import time

    import warm_processes
    from conftest import BIN

    whole = run_command("ppg-benchmark", f"--output_dir={tmp_path / 'whole'}", *TINY_BENCHMARK)
    assert whole.returncode == 0, whole.stderr[-3000:]
    out = tmp_path / "killed"
    run = warm_processes.popen([str(BIN / "ppg-benchmark"), f"--output_dir={out}", *TINY_BENCHMARK])
    log = out / "trials.jsonl"
    deadline = time.monotonic() + 240
    while not (log.is_file() and len(log.read_text().splitlines()) >= 2):
        assert run.poll() is None and time.monotonic() < deadline
        time.sleep(0.1)
    run.send_signal(signal.SIGKILL)
    run.wait()
    with log.open("a") as sink:
        sink.write('{"experiment": "explor')  # a line the kill cut short
    finished = len(log.read_text().splitlines()) - 1
    start = time.monotonic()
    resumed = run_command("ppg-benchmark", f"--output_dir={out}", *TINY_BENCHMARK)
    seconds = time.monotonic() - start
    assert resumed.returncode == 0, resumed.stderr[-3000:]
    assert f"{finished} of 6 trials finished before, {6 - finished} to run" in resumed.stderr
    assert "line" in resumed.stderr and "cut short" in resumed.stderr
    assert len(log.read_text().splitlines()) == 6
    key = lambda t: (t["setting"], t["key"], t["seed"])  # noqa: E731
    assert sorted(trial_results(out), key=key) == sorted(trial_results(tmp_path / "whole"), key=key)
    print(f"resumed run: {6 - finished} trials in {seconds:.1f} s")
    changed = run_command("ppg-benchmark", f"--output_dir={out}", *TINY_BENCHMARK[:-1], "--steps=3", "--workers=1")
    assert changed.returncode == 2 and "differs in ['steps']" in changed.stderr


def test_trials_running_at_once_are_on_different_plants_and_none_is_dropped():
    from ppg_experiments.benchmark import BenchmarkConfig, jobs_of, spread_plants

    cfg = BenchmarkConfig(settings=["vines/base"], methods=["tiling", "spaghetti", "srpnet"], trials=4)
    cfg.single_step_trials = cfg.targeted_trials = 0
    jobs = jobs_of(cfg)
    ordered = spread_plants(jobs, workers=2)
    assert sorted(map(repr, ordered)) == sorted(map(repr, jobs))
    seeds = [job.seed for job in ordered]
    assert seeds[:2] == [cfg.seed, cfg.seed + 1]  # the first two workers build two plants, not one twice
    assert all(a != b for a, b in zip(seeds[::2], seeds[1::2], strict=True))  # two plants at a time
    for seed in set(seeds):  # each plant's methods in their order
        assert [j.method for j in ordered if j.seed == seed] == [j.method for j in jobs if j.seed == seed]


def test_a_run_goes_on_under_other_names_for_its_networks_and_precision_but_never_in_another_precision(tmp_path):
    """A benchmark spanning sessions may resume on the other CPU kind, where auto resolves otherwise: it
    then names the networks and precision it began with, and a resolution that differs is refused."""
    from dataclasses import replace

    from ppg_experiments.benchmark import BenchmarkConfig
    from ppg_experiments.benchmark_log import TRIALS_FILE, finished_trials

    began = BenchmarkConfig(output_dir=str(tmp_path), networks="auto")
    assert finished_trials(tmp_path, began, "float32") == []
    with (tmp_path / TRIALS_FILE).open("a") as log:
        log.write(json.dumps({"experiment": "single_step", "seed": 1}) + "\n")
    named = replace(began, networks="fast" if fast_networks_here() else "standard", precision="float32")
    assert finished_trials(tmp_path, named, "float32") == [{"experiment": "single_step", "seed": 1}]
    with pytest.raises(ValueError, match=r"differs in \['planning_precision'\]"):
        finished_trials(tmp_path, named, "bfloat16")
    other = replace(named, networks="standard" if fast_networks_here() else "fast")
    with pytest.raises(ValueError, match=r"differs in \['fast_networks'\]"):
        finished_trials(tmp_path, other, "float32")


def fast_networks_here() -> bool:
    from ppg_experiments.checkpoints import fast_networks

    return fast_networks("auto")


def test_the_planning_precision_is_each_checkpoints_own_or_the_one_asked_for(tmp_path):
    from ppg_experiments.checkpoints import planning_precision

    pinned = []
    for name in ("float32", "bfloat16"):
        (tmp_path / name).mkdir()
        (tmp_path / name / "config.json").write_text(json.dumps({"precision": name}))
        pinned.append(tmp_path / name)
    assert planning_precision({pinned[0]}, None) == "float32"
    assert planning_precision(set(pinned), None) == "mixed"
    assert planning_precision(set(pinned), "float32") == "float32"
    assert planning_precision(set(), None) == "none"
    auto = planning_precision({project_checkpoint("vines")}, None)
    assert auto == ("float32" if fast_networks_here() else "bfloat16")  # auto, resolved on this CPU


def test_the_trial_strip_draws_any_methods_trial_with_each_pushs_height_and_force(tmp_path):
    from ppg_experiments import benchmark
    from ppg_experiments.benchmark import BenchmarkConfig, MethodBook

    from ppg_lerobot.sim import SimConfig
    from ppg_lerobot.trials import TrialRunner

    only_tiling = dict(methods=["tiling"], settings=["dracaena/base"], single_step_trials=0, targeted_trials=0)
    with pytest.raises(ValueError, match=r"'srpnet_no_image' is not one of the exploring --methods \['tiling'\]"):
        benchmark.jobs_of(BenchmarkConfig(**only_tiling, trial_strip_method="srpnet_no_image"))
    with pytest.raises(ValueError, match=r"'random' is not one of the exploring --methods \['tiling'\]"):
        benchmark.jobs_of(
            BenchmarkConfig(**{**only_tiling, "methods": ["tiling", "random"]}, trial_strip_method="random")
        )
    assert not any(job.pictures for job in benchmark.jobs_of(BenchmarkConfig(**only_tiling)))  # SRPNet's, by default
    cfg = BenchmarkConfig(**only_tiling, trials=1, steps=2, trial_strip_method="tiling", sim=SimConfig(size=6))
    (job,) = benchmark.jobs_of(cfg)
    assert job.pictures
    runner = TrialRunner()
    try:
        record, pictures = benchmark.run_trial(MethodBook(cfg), runner, job)
    finally:
        runner.close()
    assert pictures.predicted == []  # a baseline predicts no reveal
    assert [round(s.peak_force_n, 3) for s in pictures.steps] == record["peak_force_n"]
    strip = cv2.imread(str(benchmark.write_trial_pictures(tmp_path, job, pictures)))
    assert strip.shape[1] == 3 * 240 + 2 * 4 and strip.shape[0] > 2 * 100  # no predicted column; a row a push


def test_two_trial_strips_go_side_by_side_under_their_titles(tmp_path):
    script = str(PROJECT / "scripts" / "side_by_side_strips.py")
    left, right = tmp_path / "left.png", tmp_path / "right.png"
    cv2.imwrite(str(left), np.full((50, 40, 3), 10, np.uint8))
    cv2.imwrite(str(right), np.full((80, 30, 3), 200, np.uint8))
    out = tmp_path / "pair.png"
    args = ["python", script, "--strips", str(left), str(right), "--output", str(out)]
    assert run_command(*args, "--titles", "a", "b", "--scale=1").returncode == 0
    pair = cv2.imread(str(out))
    assert pair.shape == (32 + 80, 40 + 16 + 30, 3)  # a title bar above, the taller one's height, a gap
    assert (pair[32:82, :40] == 10).all() and (pair[32:, 56:] == 200).all() and (pair[82:, :40] == 255).all()
    wrong = run_command(*args, "--titles", "a")
    assert (
        wrong.returncode == 2
        and "2 pictures but 1 titles: give one title per picture" in wrong.stderr
        and "Traceback" not in wrong.stderr
    )
    missing = run_command(
        "python", script, "--strips", str(tmp_path / "none.png"), "--titles", "a", "--output", str(out)
    )
    assert missing.returncode == 2 and "is not a picture OpenCV reads" in missing.stderr
