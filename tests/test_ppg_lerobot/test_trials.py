"""Trials of the online experiments on the simulator."""

import numpy as np
import pytest

from ppg_lerobot.baselines import RandomPushes, Tiling
from ppg_lerobot.plants.vines import VINES
from ppg_lerobot.sim import SimConfig
from ppg_lerobot.trials import Setting, TrialRunner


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
