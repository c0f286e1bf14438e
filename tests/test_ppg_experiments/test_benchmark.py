"""The online experiments: the gym env under lerobot-eval, the trial runner and ppg-benchmark."""

import json

import cv2
import numpy as np
import pytest
from conftest import project_checkpoint, run_command


def test_the_committed_checkpoints_load_for_both_plants():
    from ppg_experiments.average_precision import load_policy

    for name, plant in (("vines", "vines"), ("vines_no_image", "vines"), ("dracaena", "dracaena")):
        policy = load_policy(project_checkpoint(name))
        assert policy.config.plant == plant and 0 < policy.config.reveal_threshold < 0.5  # chosen on val
        assert sum(p.numel() for p in policy.parameters()) * 4 < 20e6


@pytest.mark.slow
def test_ppg_benchmark_writes_the_tables_and_curves(tmp_path):
    out = tmp_path / "bench"
    result = run_command(
        "ppg-benchmark",
        f"--output_dir={out}",
        "--methods=[tiling,random,spaghetti,srpnet_no_image,srpnet]",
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
    assert {t["key"] for t in exploration} == {"tiling", "spaghetti", "srpnet_no_image", "srpnet"}  # Fig. 5's
    assert all(len(t["revealed_cm2"]) == 3 and np.all(np.diff(t["revealed_cm2"]) >= 0) for t in exploration)
    assert sorted({t["seed"] for t in exploration}) == [90000, 90001]
    assert len(summary["trials"]["single_step"]) == 2 * 5 and len(summary["trials"]["targeted"]) == 3
    assert len((out / "trials.jsonl").read_text().splitlines()) == 8 + 10 + 3  # kept as they finished
    table = (out / "results.md").read_text()
    assert "| vines/base | Tiling | 2 |" in table and "Targeted revealing" in table
    assert (out / "exploration.png").stat().st_size > 10_000 and (out / "targeted.png").is_file()
    # the first SRPNet trial again, push by push: one row of four 240 px tiles per push
    strip = cv2.imread(str(out / "trial_strip.png"))
    assert strip.shape[1] == 4 * 240 + 3 * 4 and strip.shape[0] == 2 * 240 + 4
    assert "Trial strip (vines/base, seed 90000, PPG w/ SRPNet)" in result.stderr
    assert (out / "trial.rrd").stat().st_size > 10_000  # rerun-sdk comes with the [viz] extra the tests install


@pytest.mark.slow
def test_ppg_benchmark_names_an_unknown_method(tmp_path):
    result = run_command("ppg-benchmark", f"--output_dir={tmp_path}", "--methods=[srpnet,magic]", timeout=120)
    assert result.returncode != 0 and "Unknown methods ['magic']" in result.stderr
