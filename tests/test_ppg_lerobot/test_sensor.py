"""The sensor model: the simulator's frames with a depth camera's errors, reproducible from the seed."""

import dataclasses

import numpy as np
import pytest
from conftest import SMALL_DRACAENA, SMALL_VINES

from ppg_lerobot.sim import SimConfig
from ppg_lerobot.sim.sensor import DEPTH_NOISE_MODELS, SensorConfig, discontinuities, thin_foreground
from ppg_lerobot.sim.simulator import PlantSim


def observe(config: SimConfig, sensor: SensorConfig):
    sim = PlantSim(dataclasses.replace(config, sensor=sensor))
    try:
        return sim.observe(), sim._frames()
    finally:
        sim.close()


@pytest.mark.parametrize("config", [SMALL_VINES, SMALL_DRACAENA], ids=["vines", "dracaena"])
def test_the_sensor_adds_range_noise_holes_and_colour_jitter_and_is_exact_when_off(config):
    exact, frames = observe(config, SensorConfig(enabled=False))
    assert np.array_equal(exact.camera_depth, frames[1]) and np.array_equal(exact.camera_rgb, frames[0])
    seen, _ = observe(config, SensorConfig(enabled=True))
    again, _ = observe(config, SensorConfig(enabled=True))
    assert np.array_equal(seen.camera_depth, again.camera_depth)  # the same seed, the same errors
    truth, noisy = exact.camera_depth, seen.camera_depth
    both = (truth > 0) & (noisy > 0)
    error_mm = (noisy - truth)[both] * 1000
    assert 0.5 < np.std(error_mm) < 10, np.std(error_mm)  # Kinect v2 at 0.95-1.45 m: 1.3-1.4 mm and more at slants
    lost = (truth > 0) & (noisy == 0)
    assert lost.any() and np.all(lost <= discontinuities(truth, 0.03) | thin_foreground(truth, 0.03, 2))
    assert 0.5 < np.abs(seen.camera_rgb.astype(float) - exact.camera_rgb).mean() < 30
    assert seen.maps.valid.sum() < exact.maps.valid.sum()  # holes reach the workspace maps


def test_depth_noise_grows_with_range_and_slant():
    # past 1 m: the Kinect v2 fit has its minimum near 0.83 m, as Fankhauser et al. measured
    z, flat, slanted = np.array([1.0, 1.5, 2.0]), np.zeros(3), np.full(3, np.radians(60))
    for sigma in DEPTH_NOISE_MODELS.values():
        assert np.all(np.diff(sigma(z, flat)) > 0)
    kinect = DEPTH_NOISE_MODELS["kinect_v2"]
    np.testing.assert_allclose(kinect(np.array([0.95]), np.zeros(1)) * 1000, [1.5 - 0.475 + 0.27075])
    assert np.all(kinect(z, slanted) > kinect(z, flat))


def test_a_thin_stem_loses_its_depth_and_a_wide_leaf_keeps_it():
    depth = np.full((40, 40), 1.0, dtype=np.float32)
    depth[5:35, 10:12] = 0.8  # a stem 2 px wide, 20 cm in front of the board
    depth[5:35, 20:32] = 0.8  # a leaf 12 px wide
    thin = thin_foreground(depth, 0.03, 2)
    assert thin[5:35, 10:12].all() and not thin[10:30, 22:30].any()


def test_bad_sensor_settings_are_named():
    with pytest.raises(ValueError, match="Unknown depth noise model 'tof'; choose one of"):
        SensorConfig(depth_model="tof")
    with pytest.raises(ValueError, match=r"edge_dropout must be in \[0, 1\]"):
        SensorConfig(edge_dropout=2.0)


def test_recording_eval_and_benchmark_see_the_sensor_unless_told_otherwise():
    import draccus
    from lerobot_env_ppg import PPGSimEnvConfig
    from lerobot_robot_ppg import PPGSimRobotConfig
    from ppg_experiments.benchmark import BenchmarkConfig

    # draccus builds a partly overridden nested config from its class defaults: the sensor stays on
    for config in (PPGSimRobotConfig, PPGSimEnvConfig, BenchmarkConfig):
        assert draccus.parse(config, args=[]).sim.sensor.enabled
        assert draccus.parse(config, args=["--sim.plant=dracaena", "--sim.sensor.rgb_sigma=3"]).sim.sensor.enabled
        assert not draccus.parse(config, args=["--sim.plant=dracaena", "--sim.sensor.enabled=false"]).sim.sensor.enabled
