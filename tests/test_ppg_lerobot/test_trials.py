"""Trials of the online experiments on the simulator."""

import numpy as np
import pytest

from ppg_lerobot.baselines import RandomPushes, Tiling
from ppg_lerobot.plants.vines import VINES
from ppg_lerobot.sim import SimConfig
from ppg_lerobot.sim.sensor import SensorConfig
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


class WatchedTiling(Tiling):
    """Tiling (which ignores what it sees) that keeps the maps and C_t it was shown."""

    def __init__(self, setup):
        super().__init__(setup)
        self.seen = []

    def choose(self, maps, revealed):
        self.seen.append((maps, revealed.copy()))
        return super().choose(maps, revealed)


def test_methods_see_sensed_maps_and_the_trial_measures_on_exact_ones():
    results, seen = {}, {}
    for name, sensor in {"exact": SensorConfig(enabled=False), "sensed": SensorConfig()}.items():
        runner, method = TrialRunner(), WatchedTiling(VINES)  # a runner keeps one simulator per setting name
        try:
            results[name] = runner.run(Setting(SimConfig(size=6, sensor=sensor)), method, 5, 2, "vines_all")
        finally:
            runner.close()
        seen[name] = method.seen
    assert results["sensed"].pushes == results["exact"].pushes
    assert results["sensed"].revealed_cm2 == pytest.approx(results["exact"].revealed_cm2)  # noise earns nothing
    assert results["exact"].revealed_cm2[-1] > 0
    (exact_maps, _), (sensed_maps, _) = seen["exact"][0], seen["sensed"][0]
    assert sensed_maps.valid.sum() < exact_maps.valid.sum()  # the method saw the sensor's holes
    assert not np.array_equal(seen["sensed"][1][1], seen["exact"][1][1])  # and kept its own C_t from them
