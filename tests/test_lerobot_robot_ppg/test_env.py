"""The ppg_sim env under lerobot-eval."""

import json

import numpy as np
import pytest
from conftest import project_checkpoint, run_command

from ppg_lerobot.plants.vines import VINES
from ppg_lerobot.sim import SimConfig


@pytest.mark.slow
@pytest.mark.parametrize(
    ("method", "flags", "chooser"),
    [
        # SRPNet's planner, learning from the trial's pushes under lerobot-eval's inference mode too
        ("srpnet", ["--policy.online_steps=1"], "PPG w/ SRPNet, learning online (1 step a push at lr 0.0001)"),
        ("tiling", [], "Tiling"),
    ],
    ids=["srpnet_online", "tiling"],
)
def test_lerobot_eval_runs_trials_and_sums_the_revealed_area(tmp_path, method, flags, chooser):
    result = run_command(
        "lerobot-eval",
        "--env.type=ppg_sim",
        "--env.sim.size=6",
        "--env.episode_length=2",
        f"--policy.path={project_checkpoint('vines')}",
        "--policy.cem_samples=30",
        "--policy.depth_unit=m",  # the env gives metres, as the robots do
        f"--policy.method={method}",
        *flags,
        "--policy.device=cpu",
        "--eval.n_episodes=2",
        "--eval.batch_size=1",
        "--env.success_fraction=0.001",  # two pushes reveal that much of the hidden space
        f"--output_dir={tmp_path / 'eval'}",
    )
    assert result.returncode == 0, result.stderr[-3000:]
    assert result.stderr.count(f"{chooser} plans push") == 4 and "Traceback" not in result.stderr
    info = json.loads((tmp_path / "eval" / "eval_info.json").read_text())
    rewards = info["per_task"][0]["metrics"]["sum_rewards"]
    assert len(rewards) == 2 and all(r > 0 for r in rewards)  # two pushes on dense vines reveal something
    assert info["per_task"][0]["metrics"]["successes"] == [True, True]


def test_the_env_rewards_new_space_and_refuses_a_nan_push():
    import gymnasium as gym
    from lerobot_env_ppg import GYM_ID

    env = gym.make(GYM_ID, sim=SimConfig(size=6), max_episode_steps=2)
    try:
        obs, info = env.reset(seed=3)
        assert obs["pixels"]["map_rgb"].shape == (*VINES.workspace_map.shape, 3)
        assert 0.3 < obs["map_depth"].max() < 2  # metres, as the robots give it
        assert info["revealed_fraction"] == 0 and not info["is_success"]
        _, reward, _, truncated, info = env.step(np.array([0.0, 0.1, 0.012, 0.0, 0.15]))
        assert reward > 0 and info["revealed_cm2"] == pytest.approx(reward) and not truncated
        hidden = env.unwrapped.area.hidden_cm2
        assert info["revealed_fraction"] == pytest.approx(reward / hidden) and hidden > 100
        assert info["is_success"] == (info["revealed_fraction"] >= VINES.plant.success_fraction)
        with pytest.raises(ValueError, match="not finite: push_x"):
            env.step(np.array([np.nan, 0.1, 0.012, 0.0, 0.15]))
        _, _, _, truncated, _ = env.step(np.array([0.1, 0.0, 0.012, np.pi, 0.1]))
        assert truncated  # the trial's length
    finally:
        env.close()
