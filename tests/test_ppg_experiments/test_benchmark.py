"""The online experiments: the gym env under lerobot-eval, the trial runner and ppg-benchmark."""

import json

import numpy as np
import pytest
from conftest import run_command

from ppg_lerobot.baselines import RandomPushes, Tiling
from ppg_lerobot.evaluation import best_f1_threshold
from ppg_lerobot.plants.vines import VINES
from ppg_lerobot.sim import SimConfig
from ppg_lerobot.trials import Setting, TrialRunner


def project_checkpoint(name: str):
    from lerobot_policy_srpnet import PRETRAINED_DIR

    return PRETRAINED_DIR / name


def test_the_committed_checkpoints_load_for_both_plants():
    from ppg_experiments.average_precision import load_policy

    for name, plant in (("vines", "vines"), ("vines_no_image", "vines"), ("dracaena", "dracaena")):
        policy = load_policy(project_checkpoint(name))
        assert policy.config.plant == plant and 0 < policy.config.reveal_threshold < 0.5  # chosen on val
        assert sum(p.numel() for p in policy.parameters()) * 4 < 20e6


@pytest.mark.parametrize(("method", "chooser"), [("srpnet", "PPG w/ SRPNet"), ("tiling", "Tiling")])
def test_lerobot_eval_runs_trials_and_sums_the_revealed_area(tmp_path, method, chooser):
    result = run_command(
        "lerobot-eval",
        "--env.type=ppg_sim",
        "--env.sim.size=6",
        "--env.episode_length=2",
        f"--policy.path={project_checkpoint('vines')}",
        "--policy.cem_samples=30",
        f"--policy.method={method}",
        "--policy.device=cpu",
        "--eval.n_episodes=2",
        "--eval.batch_size=1",
        f"--output_dir={tmp_path / 'eval'}",
    )
    assert result.returncode == 0, result.stderr[-3000:]
    assert result.stderr.count(f"{chooser} plans push") == 4 and "Traceback" not in result.stderr
    info = json.loads((tmp_path / "eval" / "eval_info.json").read_text())
    rewards = info["per_task"][0]["metrics"]["sum_rewards"]
    assert len(rewards) == 2 and all(r > 0 for r in rewards)  # two pushes on dense vines reveal something


def test_the_env_rewards_new_space_and_refuses_a_nan_push():
    import gymnasium as gym
    from lerobot_robot_ppg.env_ppg_sim import GYM_ID

    env = gym.make(GYM_ID, sim=SimConfig(size=6), max_episode_steps=2)
    try:
        obs, info = env.reset(seed=3)
        assert obs["pixels"]["map_rgb"].shape == (*VINES.workspace_map.shape, 3)
        assert obs["map_depth"].max() > 100  # mm, as LeRobot decodes depth from datasets
        _, reward, _, truncated, info = env.step(np.array([0.0, 0.1, 0.012, 0.0, 0.15]))
        assert reward > 0 and info["revealed_cm2"] == pytest.approx(reward) and not truncated
        with pytest.raises(ValueError, match="not finite: push_x"):
            env.step(np.array([np.nan, 0.1, 0.012, 0.0, 0.15]))
        _, _, _, truncated, _ = env.step(np.array([0.1, 0.0, 0.012, np.pi, 0.1]))
        assert truncated  # the trial's length
    finally:
        env.close()


def test_targeted_trials_count_only_the_target():
    runner = TrialRunner()
    try:
        everywhere = runner.run(Setting(SimConfig(size=6)), Tiling(VINES), seed=5, steps=2, rule="vines_all")
        corner = Setting(SimConfig(size=6), target_rect=[0.25, 0.30, 0.25, 0.30])  # a corner no push reaches
        targeted = runner.run(corner, Tiling(VINES), seed=5, steps=2, rule="vines_all")
    finally:
        runner.close()
    assert everywhere.pushes == targeted.pushes  # the same scene and pushes
    assert everywhere.revealed_cm2[-1] > 0 and max(targeted.revealed_cm2) < everywhere.revealed_cm2[-1] / 4
    assert all(np.diff(everywhere.revealed_cm2) >= 0)  # the space revealed so far only grows


def test_every_method_sees_the_same_scene_for_a_seed():
    runner = TrialRunner()
    try:
        first = runner.run(Setting(SimConfig(size=6)), RandomPushes(VINES), seed=8, steps=1, rule="vines_all")
        again = runner.run(Setting(SimConfig(size=6)), RandomPushes(VINES), seed=8, steps=1, rule="vines_all")
    finally:
        runner.close()
    assert first.pushes == again.pushes and first.revealed_cm2 == pytest.approx(again.revealed_cm2)


def test_ppg_benchmark_writes_the_tables_and_curves(tmp_path):
    out = tmp_path / "bench"
    result = run_command(
        "ppg-benchmark",
        f"--output_dir={out}",
        "--methods=[tiling,random,spaghetti,srpnet_no_image]",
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
    assert {t["key"] for t in exploration} == {"tiling", "spaghetti", "srpnet_no_image"}  # Fig. 5's, as chosen
    assert all(len(t["revealed_cm2"]) == 3 and np.all(np.diff(t["revealed_cm2"]) >= 0) for t in exploration)
    assert sorted({t["seed"] for t in exploration}) == [90000, 90001]
    assert len(summary["trials"]["single_step"]) == 2 * 4 and len(summary["trials"]["targeted"]) == 2
    assert len((out / "trials.jsonl").read_text().splitlines()) == 6 + 8 + 2  # kept as they finished
    table = (out / "results.md").read_text()
    assert "| vines/base | Tiling | 2 |" in table and "Targeted revealing" in table
    assert (out / "exploration.png").stat().st_size > 10_000 and (out / "targeted.png").is_file()


def test_ppg_benchmark_names_an_unknown_method(tmp_path):
    result = run_command("ppg-benchmark", f"--output_dir={tmp_path}", "--methods=[srpnet,magic]", timeout=120)
    assert result.returncode != 0 and "Unknown methods ['magic']" in result.stderr


def test_the_f1_threshold_separates_a_clean_ranking():
    threshold, f1 = best_f1_threshold([0.9, 0.3, 0.2, 0.1], [True, True, False, False])
    assert threshold == pytest.approx(0.3) and f1 == pytest.approx(1.0)
    threshold, f1 = best_f1_threshold([0.9, 0.8, 0.1], [True, False, True])
    assert f1 == pytest.approx(max(2 * 0.5 * 0.5 / 1.0, 2 * (2 / 3) * 1 / (2 / 3 + 1)))
