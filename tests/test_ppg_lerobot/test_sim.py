import json
import math
import os
import subprocess
import sys
import zlib
from dataclasses import replace

import numpy as np
import pytest
from conftest import SMALL_DRACAENA, SMALL_VINES

from ppg_lerobot.actions import Push
from ppg_lerobot.plants.vines import revealed_board
from ppg_lerobot.sim import PlantSim
from ppg_lerobot.sim.scene import CLASS_PLANT, CLASS_ROBOT, CLASS_SURFACE
from ppg_lerobot.sim.sensor import SensorConfig
from ppg_lerobot.sim.studies import drift_study, time_pushes

FINGERPRINT = """
import hashlib, json, sys
from ppg_lerobot.actions import Push
from ppg_lerobot.sim import PlantSim, SimConfig
sim = PlantSim(SimConfig(**json.loads(sys.argv[1])))
digest = hashlib.sha256()
for push in [Push(-0.05, 0.0, 0.012, 0.0, 0.15), Push(0.1, 0.1, 0.012, 2.0, 0.1)]:
    sim.push(push)
    seen = sim.observe()
    for a in (seen.camera_rgb, seen.camera_depth, seen.maps.rgb, seen.maps.height, seen.maps.valid):
        digest.update(a.tobytes())
print(digest.hexdigest())
"""


def fingerprint(config: dict, **env: str) -> str:
    out = subprocess.run(
        [sys.executable, "-c", FINGERPRINT, json.dumps(config)],
        capture_output=True,
        text=True,
        check=True,
        env={**os.environ, **env},
    )
    return out.stdout.strip().splitlines()[-1]


@pytest.mark.slow
def test_same_seed_and_pushes_give_bit_identical_images_across_processes():
    config = {"plant": "vines", "size": 8, "camera_width": 96, "camera_height": 96, "seed": 5}
    first, second = fingerprint(config), fingerprint(config)
    assert first == second
    assert fingerprint({**config, "seed": 6}) != first


@pytest.mark.slow
def test_a_scene_from_the_cache_pushes_and_renders_bitwise_like_a_fresh_build(tmp_path):
    config = {"plant": "vines", "size": 8, "camera_width": 96, "camera_height": 96, "seed": 5}
    cache = tmp_path / "scenes"
    built = fingerprint(config, PPG_SCENE_CACHE=str(cache))  # builds, settles and stores the scene
    [entry] = cache.glob("*.pkl.z")
    stored = entry.read_bytes()
    assert fingerprint(config, PPG_SCENE_CACHE=str(cache)) == built  # loaded, not rebuilt
    assert entry.read_bytes() == stored  # a load stores nothing
    assert fingerprint(config, PPG_SCENE_CACHE="off") == built and list(cache.glob("*.pkl.z")) == [entry]
    entry.write_bytes(stored[: len(stored) // 2])  # a truncated file: rebuilt and replaced
    assert fingerprint(config, PPG_SCENE_CACHE=str(cache)) == built
    assert len(zlib.decompress(entry.read_bytes())) == len(zlib.decompress(stored))  # whole again


def test_the_scene_cache_key_covers_what_a_settled_scene_depends_on():
    from ppg_lerobot.sim import SimConfig
    from ppg_lerobot.sim.scene_cache import scene_key

    base = SimConfig(plant="vines", size=6)
    key = scene_key(base, 5)
    assert scene_key(replace(base, camera_width=64, sensor=SensorConfig(enabled=False)), 5) == key  # no physics
    others = [
        scene_key(base, 6),
        scene_key(replace(base, size=7), 5),
        scene_key(replace(base, variant="sparse"), 5),
        scene_key(replace(base, sleep=False), 5),
        scene_key(SimConfig(plant="dracaena", size=6), 5),
    ]
    assert key not in others and len(set(others)) == len(others)


def test_observation_is_consistent_with_ground_truth(vines_sim):
    seen = vines_sim.observe()
    wmap = vines_sim.setup.workspace_map
    assert seen.camera_rgb.shape == (128, 128, 3) and seen.camera_depth.dtype == np.float32
    assert seen.maps.rgb.shape == (*wmap.shape, 3) and seen.maps.valid.mean() > 0.95
    truth = vines_sim.ground_truth()
    board = truth.map_classes == CLASS_SURFACE
    assert {CLASS_SURFACE, CLASS_PLANT} <= set(np.unique(truth.map_classes))
    # the board sits at height 0 and the vines in front of it
    assert np.abs(seen.maps.height[board & seen.maps.valid]).max() < 0.005
    assert np.median(seen.maps.height[(truth.map_classes == CLASS_PLANT) & seen.maps.valid]) > 0.01


@pytest.mark.parametrize("sim_name", ["vines_sim", "dracaena_sim"])
def test_one_render_pass_gives_the_renderers_colour_and_depth_bitwise(sim_name, request):
    import mujoco

    from ppg_lerobot.sim.rendering import render_rgbd

    sim = request.getfixturevalue(sim_name)
    sim.push(Push(0.0, 0.05, 0.012, 1.0, 0.1))
    mujoco.mj_forward(sim.model, sim.data)
    rgb, depth = render_rgbd(sim._renderer, sim.data, sim._camera_id)
    renderer = sim._renderer
    renderer.update_scene(sim.data, camera=sim._camera_id)
    expected_rgb = renderer.render().copy()
    renderer.enable_depth_rendering()
    try:
        expected_depth = renderer.render().copy()
    finally:
        renderer.disable_depth_rendering()
    np.testing.assert_array_equal(rgb, expected_rgb)
    np.testing.assert_array_equal(depth, expected_depth)
    assert np.ptp(depth) > 0.05  # a scene, not an empty buffer


@pytest.mark.parametrize("sim_name", ["vines_sim", "dracaena_sim"])
def test_each_push_reports_the_force_work_and_bend_it_put_on_the_plant(sim_name, request):
    from ppg_lerobot.actions import sample_grid_pushes

    sim = request.getfixturevalue(sim_name)
    loads = [sim.push(p).load for p in sample_grid_pushes(sim.setup.action_space, np.random.default_rng(4), 12)]
    touched = [load for load in loads if load.peak_force_n > 0]
    assert touched, "no push touched the plant"
    # the tool pushes the plant along its way: energy goes in, and the plant bends
    assert all(load.work_mj >= 0 and load.peak_bend_deg > 0 for load in touched)
    assert sum(load.work_mj > 1 and load.peak_bend_deg > 5 for load in touched) >= len(touched) // 2
    assert all(load.work_mj == 0 for load in loads if load.peak_force_n == 0)
    assert all(math.isfinite(load.peak_force_n) and load.peak_bend_deg < 180 for load in loads)
    # read from the physics, not part of it: a replayed push does the same
    start = sim.snapshot()
    push = Push(0.0, 0.05, 0.3, 0.0, 0.1)
    first = sim.push(push).load
    sim.restore(start)
    assert sim.push(push).load == first


def test_the_arms_contact_limit_stops_a_push_that_presses_too_hard_and_leaves_gentle_ones_alone():
    from ppg_lerobot.actions import sample_grid_pushes
    from ppg_lerobot.sim import PlantSim, SimConfig

    sim = PlantSim(SimConfig(plant="dracaena", seed=5001, camera_width=64, camera_height=64))
    start = sim.snapshot()
    tried = []
    for push in sample_grid_pushes(sim.setup.action_space, np.random.default_rng(0), 8):
        sim.restore(start)
        tried.append((sim.push(push), push))
    hard, hard_push = max(tried, key=lambda t: t[0].load.peak_force_n)
    limit = 25.0
    gentle, gentle_push = max(
        (t for t in tried if t[0].load.peak_force_n < limit), key=lambda t: t[0].load.peak_force_n
    )
    assert hard.load.peak_force_n > 4 * limit and 0 < gentle.load.peak_force_n < limit and not hard.reflex
    sim.config.tool_force_limit_n = limit
    sim.restore(start)
    stopped = sim.push(hard_push)
    assert stopped.reflex and stopped.load.peak_force_n < hard.load.peak_force_n / 2
    assert stopped.physics_steps < hard.physics_steps or stopped.load.work_mj < hard.load.work_mj
    # it retracts straight up from where it stopped, short of the push's end
    assert sim.tool_position[2] == pytest.approx(sim.setup.clearance_z)
    assert np.linalg.norm(sim.tool_position[:2] - np.asarray(hard_push.end)) > 0.01
    sim.restore(start)
    again = sim.push(gentle_push)  # under the limit: the push as it was
    assert not again.reflex and again.load == gentle.load and again.physics_steps == gentle.physics_steps
    with pytest.raises(ValueError, match="tool_force_limit_n"):
        SimConfig(plant="dracaena", tool_force_limit_n=0)


def test_a_push_reveals_board_along_its_path(vines_sim):
    before = vines_sim.observe()
    # push horizontally through the leafiest column of the middle band
    wmap = vines_sim.setup.workspace_map
    plant = vines_sim.ground_truth().map_classes == CLASS_PLANT
    x, y = wmap.pixel_grid_xy()
    band = (np.abs(y) < 0.1) & (np.abs(x) < 0.12)
    columns = np.where(band, plant, False).sum(axis=0)
    densest = float(x[0, np.argmax(columns)])
    start = densest - 0.07
    result = vines_sim.push(Push(start, 0.0, 0.012, 0.0, 0.15))
    after = vines_sim.observe()
    revealed = revealed_board(before.maps, after.maps).revealed
    assert vines_sim.setup.area_cm2(revealed) > 5
    # what the push reveals is a band around its path, not noise across the board
    assert np.mean((x[revealed] > start - 0.05) & (x[revealed] < start + 0.15 + 0.05)) > 0.8
    assert result.awake_trees == 0  # everything came to rest before the after-image
    truth = vines_sim.ground_truth()
    assert (truth.camera_classes == CLASS_ROBOT).any()  # the retracted tool is in view ...
    robot = truth.map_classes == CLASS_ROBOT
    assert not after.maps.valid[robot].any()  # ... and masked out of the maps


def test_pushes_are_clipped_and_the_tool_never_leaves_the_workspace(vines_sim):
    space, clearance = vines_sim.setup.action_space, vines_sim.setup.clearance_z
    for push in [Push(0.9, -0.9, 0.5, 5.0, 3.0), Push(-0.25, 0.19, -1.0, 0.0, 0.15), Push(0.0, 0.0, 0.012, 1.0, 0.0)]:
        result = vines_sim.push(push)
        assert space.is_feasible(result.executed)
        region = space.region
        assert region.x_min - 1e-9 <= result.tool_min[0] and result.tool_max[0] <= region.x_max + 1e-9
        assert region.y_min - 1e-9 <= result.tool_min[1] and result.tool_max[1] <= region.y_max + 1e-9
        assert space.z_levels[0] - 1e-9 <= result.tool_min[2] and result.tool_max[2] <= clearance + 1e-9


def test_reset_restores_the_settled_plant_exactly(vines_sim):
    first = vines_sim.observe().camera_rgb
    vines_sim.push(Push(0.0, 0.0, 0.012, math.pi, 0.15))
    assert not np.array_equal(vines_sim.observe().camera_rgb, first)
    vines_sim.reset()
    assert np.array_equal(vines_sim.observe().camera_rgb, first)


@pytest.fixture(params=[False, True], ids=["exact", "sensed"])
def dracaena_sim_either_way(request):
    sim = PlantSim(replace(SMALL_DRACAENA, sensor=SensorConfig(enabled=request.param)))
    yield sim
    sim.close()


def test_snapshot_restore_replays_a_push_exactly(dracaena_sim_either_way):
    dracaena_sim = dracaena_sim_either_way  # with the sensor on, the replay sees the same sensor errors
    dracaena_sim.push(Push(0.2, 0.1, 0.275, 0.0, 0.1))
    start = dracaena_sim.snapshot()
    push = Push(-0.2, -0.1, 0.225, math.pi / 4, 0.15)
    dracaena_sim.push(push)
    first, first_pose = dracaena_sim.observe(), dracaena_sim.ground_truth().plant_pose.copy()
    dracaena_sim.restore(start)
    dracaena_sim.push(push)
    again = dracaena_sim.observe()
    assert np.array_equal(first.camera_depth, again.camera_depth)
    assert np.array_equal(first_pose, dracaena_sim.ground_truth().plant_pose)  # the wobble replays too


def test_dracaena_wobbles_rigidly_within_bounds(dracaena_sim):
    wobble = dracaena_sim.scene.wobble
    plant_bodies = [
        b for b in range(dracaena_sim.model.nbody) if dracaena_sim.model.body(b).name.startswith("plant_leaf")
    ]
    yaws, shifts = [], []
    for push in [
        Push(0.25, 0.0, 0.225, math.pi / 2, 0.15),
        Push(-0.2, 0.2, 0.275, 0.0, 0.15),
        Push(0.0, -0.25, 0.325, 0.0, 0.15),
    ]:
        pose_before = dracaena_sim.ground_truth().plant_pose
        points_before = dracaena_sim.data.xpos[plant_bodies].copy()
        dracaena_sim.push(push)
        pose_after = dracaena_sim.ground_truth().plant_pose
        relative = pose_after @ np.linalg.inv(pose_before)
        yaw = math.degrees(math.atan2(relative[1, 0], relative[0, 0]))
        tilt = math.degrees(math.acos(np.clip(relative[2, 2], -1, 1)))
        assert abs(yaw) <= wobble.max_yaw_deg + 1e-6
        assert tilt <= math.sqrt(2) * wobble.max_tilt_deg + 1e-6
        assert np.all(np.abs(pose_after[:2, 3] - pose_before[:2, 3]) <= wobble.max_shift + 1e-9)
        yaws.append(abs(yaw))
        shifts.append(np.linalg.norm(pose_after[:2, 3] - pose_before[:2, 3]))
        # leaves the probe did not touch moved with the plant: rigidly, up to their own small settling
        points_after = dracaena_sim.data.xpos[plant_bodies]
        predicted = points_before @ relative[:3, :3].T + relative[:3, 3]
        residual = np.linalg.norm(points_after - predicted, axis=1)
        moved = np.linalg.norm(points_after - points_before, axis=1)
        assert np.median(residual) < 0.002 < np.median(moved)
    assert max(yaws) > 0.2 * wobble.max_yaw_deg and max(shifts) > 0.1 * wobble.max_shift


def test_dracaena_observation_is_a_top_down_height_map(dracaena_sim):
    seen = dracaena_sim.observe()
    truth = dracaena_sim.ground_truth()
    ground = (truth.map_classes == CLASS_SURFACE) & seen.maps.valid
    plant = (truth.map_classes == CLASS_PLANT) & seen.maps.valid
    assert np.abs(seen.maps.height[ground]).max() < 0.005
    assert 0.15 < np.percentile(seen.maps.height[plant], 90) < dracaena_sim.setup.clearance_z


@pytest.mark.parametrize(
    "field, value, message",
    [
        ("plant", "fern", "Unknown plant 'fern'"),
        ("variant", "dense", "Unknown vines variant 'dense'"),
    ],
)
def test_unknown_scenes_are_named(field, value, message):
    with pytest.raises(ValueError, match=message):
        PlantSim(replace(SMALL_VINES, **{field: value}))


def test_dracaena_variant_is_checked():
    with pytest.raises(ValueError, match="Unknown dracaena variant 'sparse'"):
        PlantSim(replace(SMALL_DRACAENA, variant="sparse"))


def test_grown_dracaena_has_longer_leaves():
    from ppg_lerobot.plants import get_plant

    dracaena = get_plant("dracaena")
    base, grown = dracaena.variant("base").params, dracaena.variant("grown").params
    assert min(grown.leaf_length) > min(base.leaf_length) and max(grown.leaf_length) > max(base.leaf_length)


def test_null_rollout_barely_changes_the_scene():
    (record,) = drift_study(SMALL_VINES, n_scenes=1, seed=0, progress=False)
    assert record.null_cm2 <= 0.05 * record.push_cm2
    assert record.max_drift_mm < 2.0


def test_timing_study_reports_each_push():
    timings = time_pushes(replace(SMALL_VINES, size=6), n_pushes=2, progress=False)
    assert len(timings) == 2 and all(t.push_s > 0 and t.observe_s > 0 for t in timings)


def test_an_integrator_chosen_in_the_config_steps_the_scene_and_keys_its_cache(tmp_path, monkeypatch):
    import mujoco

    from ppg_lerobot.sim import SimConfig
    from ppg_lerobot.sim.scene_cache import CACHE_ENV, scene_key

    monkeypatch.setenv(CACHE_ENV, str(tmp_path))
    small = dict(plant="vines", size=4, seed=3, camera_width=64, camera_height=64)
    euler, default = SimConfig(**small, integrator="Euler"), SimConfig(**small)
    sim = PlantSim(euler)
    assert sim.model.opt.integrator == mujoco.mjtIntegrator.mjINT_EULER
    assert PlantSim(default).model.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    assert scene_key(euler, 3) != scene_key(default, 3)  # a scene settled under one is not the other's
    assert PlantSim(euler).model.opt.integrator == mujoco.mjtIntegrator.mjINT_EULER  # from the cache
    push = Push(0.0, 0.1, 0.012, 0.0, 0.1)
    assert sim.push(push).physics_steps > 0
    with pytest.raises(ValueError, match="Unknown integrator 'verlet'"):
        SimConfig(plant="vines", integrator="verlet")
