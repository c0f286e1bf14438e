"""The Franka robot plugin: calibration, the safety envelope, and franky-control driving franky-sim's FR3
over the real libfranka protocol on loopback (the simulator is started by the tests)."""

import dataclasses
import itertools
import json
import logging
import math
import os
import signal
import threading
import time
from typing import ClassVar

import franky
import numpy as np
import pytest
from conftest import CALIBRATIONS, replay_setup
from lerobot_robot_ppg import PPGFrankaRobot, PPGFrankaRobotConfig, ReplayRGBDCameraConfig, franka_arm
from lerobot_robot_ppg.arm_health import JointLimits, swing_problem
from lerobot_robot_ppg.arm_load import push_load_from_motion
from lerobot_robot_ppg.ppg_franka import PushFailed
from lerobot_robot_ppg.reach import (
    CornerReading,
    MotionReading,
    ReachLimits,
    corner_pushes,
    edge_pushes,
    edge_sweeps,
    interior_pushes,
    on_outer_ring,
    refusal,
    shrunk,
)

from ppg_lerobot.actions import ACTION_NAMES, Push
from ppg_lerobot.arm import (
    DEFAULT_CONTACT_LIMITS,
    ArmCalibration,
    ContactLimits,
    Envelope,
    UnsafeMotion,
    fit_rigid_transform,
    rms,
)
from ppg_lerobot.features import PUSH_LOAD_KEYS, maps_from_observation
from ppg_lerobot.plants import plant_setup

FAST = {"velocity_factor": 0.5, "acceleration_factor": 0.3, "jerk_factor": 0.3}
WAYPOINT_TOLERANCE_M = 0.001  # what the tests demand of franky-sim's tracking (the robot's fault limit is 5 mm)


def make_robot(tmp_path, plant, host, envelope: Envelope | None = None, **options) -> tuple[PPGFrankaRobot, list]:
    """The Franka robot on a replayed camera, and the simulator's own maps of the replayed frames;
    ``envelope`` replaces the example calibration's."""
    recording, calibration, sim_maps = replay_setup(tmp_path, plant)
    if envelope is not None:
        dataclasses.replace(ArmCalibration.load(calibration), envelope=envelope).save(calibration)
    config = PPGFrankaRobotConfig(
        robot_ip=host,
        plant=plant,
        calibration_path=str(calibration),
        camera=ReplayRGBDCameraConfig(path=str(recording)),
        realtime=False,
        **{**FAST, **options},
    )
    return PPGFrankaRobot(config), sim_maps


# ---- calibration -----------------------------------------------------------------------------------
def test_calibration_files_round_trip_and_bad_files_are_named(tmp_path):
    example = ArmCalibration.load(CALIBRATIONS / "franky_sim_vines.json")
    example.save(tmp_path / "copy.json")
    again = ArmCalibration.load(tmp_path / "copy.json")
    np.testing.assert_array_equal(again.base_from_workspace, example.base_from_workspace)
    assert again.envelope.to_dict() == example.envelope.to_dict()
    data = example.to_dict()

    def refused(text: str, match: str):
        path = tmp_path / "bad.json"
        path.write_text(text)
        with pytest.raises(ValueError, match=match):
            ArmCalibration.load(path)

    refused(json.dumps(data)[:40], "not valid JSON")  # truncated
    refused(json.dumps({k: v for k, v in data.items() if k != "envelope"}), r"missing \['envelope'\]")
    sheared = np.array(data["base_from_workspace"])
    sheared[0, 1] = 0.3
    refused(json.dumps({**data, "base_from_workspace": sheared.tolist()}), "not orthonormal")
    refused(json.dumps({**data, "home": [0.0, 0.0, 0.9]}), "home position 0 .* outside the safety envelope")
    refused(json.dumps({**data, "envelope": {"min": [0, 0, 0], "max": [0.1, -0.1, 0.1]}}), "envelope is empty")
    # contact limits: the plant's defaults where a file has none, written out, and checked
    assert again.contact_limits == example.contact_limits == DEFAULT_CONTACT_LIMITS["vines"]
    older = ArmCalibration.from_dict({k: v for k, v in data.items() if k != "contact_limits"})
    assert older.contact_limits == DEFAULT_CONTACT_LIMITS["vines"] and "contact_limits" in older.to_dict()
    gentler = ContactLimits([10.0] * 7, [12.0, 12.0, 12.0, 5.0, 5.0, 5.0])
    assert ArmCalibration.from_dict({**data, "contact_limits": gentler.to_dict()}).contact_limits == gentler
    refused(
        json.dumps({**data, "contact_limits": {"joint_torque_nm": [10] * 6, "cartesian_force": [5] * 6}}), "7 positive"
    )
    refused(
        json.dumps({**data, "contact_limits": {"joint_torque_nm": [10] * 7, "cartesian_force": [-5] * 6}}), "6 positive"
    )
    refused(json.dumps({**data, "contact_limits": [1, 2]}), "contact_limits must be")
    with pytest.raises(FileNotFoundError, match="does not exist"):
        ArmCalibration.load(tmp_path / "nowhere.json")
    with pytest.raises(ValueError, match="calibration is for 'vines'"):
        example.restrict(plant_setup("dracaena"))


def test_fit_rigid_transform_recovers_the_board_frame():
    rng = np.random.default_rng(0)
    truth = ArmCalibration.load(CALIBRATIONS / "franky_sim_vines.json").base_from_workspace
    board = np.array([[0, 0, 0], [0.2, 0, 0], [0, 0.2, 0], [-0.2, -0.1, 0], [0.15, 0.18, 0]], dtype=float)
    touched = board @ truth[:3, :3].T + truth[:3, 3] + rng.normal(0, 0.0005, board.shape)  # 0.5 mm jitter
    fitted, residuals = fit_rigid_transform(board, touched)
    assert rms(residuals) < 0.001
    probe = np.array([0.2, 0.2, 0.1])
    assert np.linalg.norm((fitted - truth)[:3, :3] @ probe + (fitted - truth)[:3, 3]) < 0.002
    with pytest.raises(ValueError, match="collinear"):
        fit_rigid_transform(np.array([[0, 0, 0], [0.1, 0, 0], [0.2, 0, 0]]), touched[:3])


def test_a_push_load_counts_only_the_push_and_the_force_beyond_the_estimates_offset():
    """A straight-line motion home -> above the start -> inserted -> pushed 10 cm -> above the end -> home
    at 1 kHz; the arm feels a constant offset, a 500 N spike on the way from home (not the push's), and
    12 N against the tool along the push."""
    calibration = ArmCalibration.load(CALIBRATIONS / "franky_sim_vines.json")
    setup = calibration.restrict(plant_setup("vines"))
    push = Push(0.0, 0.0, setup.action_space.z_levels[0], 0.0, 0.1)
    waypoints = calibration.primitive(push, setup)
    targets = np.vstack([calibration.home, waypoints, calibration.home])
    trace = np.vstack([np.linspace(a, b, 400, endpoint=False) for a, b in itertools.pairwise(targets)])
    ee = trace @ calibration.base_from_workspace[:3, :3].T  # any rigid frame: only differences count
    offset = np.array([1.5, -2.0, 7.0])
    force = np.tile(offset, (len(trace), 1))
    force[150] += [500.0, 0.0, 0.0]  # on the way from home to above the start
    along = ee[2 * 400 + 1] - ee[2 * 400]
    force[2 * 400 : 3 * 400] -= 12.0 * along / np.linalg.norm(along)  # the plant pushes back while pushed
    peak, work_mj, bend = push_load_from_motion(trace, ee, force, waypoints)
    assert peak == pytest.approx(12.0)
    assert work_mj == pytest.approx(12.0 * 0.1 * 1000, rel=0.01)  # 12 N over 10 cm
    assert math.isnan(bend)  # a real arm cannot see the bend
    # the estimate's sign convention is reported both ways: either gives the same load
    assert push_load_from_motion(trace, ee, -force, waypoints)[:2] == pytest.approx((peak, work_mj))
    assert push_load_from_motion(trace[:1], ee[:1], force[:1], waypoints)[:2] == (0.0, 0.0)


def test_joint_limits_come_from_the_urdf_and_a_swing_is_named():
    urdf = """<robot name="arm">
      <joint name="j1" type="revolute"><limit lower="-2.9" upper="2.9"/></joint>
      <joint name="tool" type="fixed"/>
      <joint name="j2" type="revolute"><limit lower="-3.077" upper="-0.117"/></joint></robot>"""
    limits = JointLimits.from_urdf(urdf)
    np.testing.assert_allclose(limits.margins([2.8, -1.0]), [0.1, 0.883])
    assert limits.margins([0.0, 1.2])[1] < 0  # outside its range
    with pytest.raises(ValueError, match="no joint limits"):
        JointLimits.from_urdf('<robot name="arm"><joint name="j" type="revolute"/></robot>')
    assert swing_problem(np.zeros(7), np.full(7, 0.5), 0.2) is None  # 0.5 rad for 20 cm: allowed (0.9)
    swung = np.zeros(7)
    swung[0] = 2.75
    assert (
        swing_problem(np.zeros(7), swung, 0.2)
        == "joint 1 turned 2.75 rad for a 200 mm move (at most 0.90 rad expected)"
    )


def test_reach_check_visits_every_corner_at_every_level_and_shrinks_the_failing_sides():
    calibration = ArmCalibration.load(CALIBRATIONS / "franky_sim_dracaena.json")
    pushes = corner_pushes(calibration)
    assert len(pushes) == 24  # 4 corners x 2 edges x 3 insertion levels
    for start, corner in pushes:
        assert np.count_nonzero(start != corner) == 1 and np.linalg.norm(start - corner) == pytest.approx(0.15)
        assert calibration.envelope.contains(start).all() and calibration.envelope.contains(corner).all()
    failing = CornerReading(np.array([0.29, -0.27, 0.225]), 0.03, 0.02, 0.5, 4, 0.05)
    assert failing.tracking_problem(ReachLimits()) == "tracks at 30.00 mm (limit 1.0 mm)"
    unsettled = CornerReading(np.array([0.29, 0.27, 0.225]), 0.0, 0.0, 0.5, 4, 0.05, "joint 5 still moves")
    assert unsettled.tracking_problem(ReachLimits()) == "joint 5 still moves"
    tracked = CornerReading(np.array([-0.29, 0.27, 0.225]), 0.0004, 0.0001, 0.03, 4, 0.004)
    assert tracked.tracking_problem(ReachLimits()) is None  # thin margins warn only
    assert tracked.margin_warnings(ReachLimits()) == [
        "joint 4 0.030 rad from its limit",
        "manipulability 0.0040 < 0.02",
    ]
    message = refusal("lab.json", [failing, failing, unsettled])
    assert "does not track: (+0.290, -0.270, 0.225), (+0.290, +0.270, 0.225). Shrink it" in message
    smaller = shrunk(calibration.envelope, [failing], 0.02)
    np.testing.assert_allclose(smaller.low, [-0.22, -0.26, 0.2])
    np.testing.assert_allclose(smaller.high, [0.28, 0.28, 0.75])


@pytest.mark.parametrize("plant, ring", [("vines", 76), ("dracaena", 100)])
def test_reach_check_pushes_from_every_start_on_the_rings_edge_and_inside_it(plant, ring):
    calibration = ArmCalibration.load(CALIBRATIONS / f"franky_sim_{plant}.json")
    setup = calibration.restrict(plant_setup(plant))
    space = setup.action_space
    pushes = edge_pushes(calibration)
    assert len(pushes) == ring * len(space.z_levels)  # 20 x 20 and 25 x 27 cells: their outer rings
    starts = {(round(p.x, 3), round(p.y, 3), p.z) for p in pushes}
    assert len(starts) == len(pushes)  # every start of the ring once per level
    for push in pushes:
        assert space.is_feasible(push) and push.length == pytest.approx(space.cell)
        assert min(abs(push.x - space.grid_x[[0, -1]]).min(), abs(push.y - space.grid_y[[0, -1]]).min()) < 1e-9
        assert math.isclose(math.sin(push.theta) * math.cos(push.theta), 0.0, abs_tol=1e-9)  # along an edge
        calibration.primitive(push, setup)  # inside the envelope
    sweeps = edge_sweeps(calibration)
    assert len(sweeps) == 4 * len(space.z_levels)
    swept = {(round(x, 3), round(y, 3), z) for _, places in sweeps for x, y, z in places}
    assert swept == starts  # every start of the ring, at every level
    for _, places in sweeps:  # one cell at a time, along an edge, the way the plant pushes
        steps = np.diff(places, axis=0)
        np.testing.assert_allclose(np.linalg.norm(steps, axis=1), space.cell)
        assert all(space.theta_allowed(math.atan2(dy, dx) % (2 * math.pi)) for dx, dy, _ in steps)
    inside = interior_pushes(calibration, 30, np.random.default_rng(1))
    assert inside == interior_pushes(calibration, 30, np.random.default_rng(1))
    assert inside != interior_pushes(calibration, 30, np.random.default_rng(2))
    assert len(inside) == 30 and all(space.is_feasible(p) for p in inside)
    assert not on_outer_ring(space, np.array([[p.x, p.y] for p in inside])).any()
    places = np.array([[0.1, 0.0, 0.3], [0.12, 0.0, 0.3]])
    slow = MotionReading("push", places, np.array([0.0002, 0.0039]))
    assert slow.tracking_problem(ReachLimits()) == "tracks at 3.90 mm at (+0.120, +0.000, 0.300) (limit 1.0 mm)"
    np.testing.assert_allclose(slow.point, places[1])  # where it tracked worst: the side to shrink
    assert MotionReading("push", places, np.full(2, 0.0004)).tracking_problem(ReachLimits()) is None


def test_envelope_restricts_the_action_space_to_whole_cells():
    calibration = ArmCalibration.load(CALIBRATIONS / "franky_sim_dracaena.json")
    narrow = ArmCalibration(
        "dracaena", calibration.base_from_workspace, Envelope([-0.105, -0.2, 0.2], [0.25, 0.2, 0.75]), calibration.home
    )
    setup = narrow.restrict(plant_setup("dracaena"))
    assert setup.action_space.region.x_min == pytest.approx(-0.09)  # whole 2 cm cells of the paper's grid
    assert setup.action_space.region.x_max == pytest.approx(0.25)
    for push in setup.action_space.grid():
        narrow.primitive(Push.from_array(push), setup)  # every grid push fits the envelope
    with pytest.raises(UnsafeMotion, match=r"push waypoint 0 .* outside the safety envelope"):
        narrow.primitive(Push(-0.2, 0.0, 0.3, 0.0, 0.1), setup)
    with pytest.raises(ValueError, match="below the clearance height"):
        ArmCalibration("dracaena", calibration.base_from_workspace, calibration.envelope, [0.15, 0.0, 0.5]).restrict(
            plant_setup("dracaena")
        )
    with pytest.raises(ValueError, match="must hold the insertion heights"):
        ArmCalibration(
            "dracaena", calibration.base_from_workspace, Envelope([-1, -1, 0.3], [1, 1, 0.75]), calibration.home
        ).restrict(plant_setup("dracaena"))


# ---- franky-sim: accuracy, observations, faults ------------------------------------------------------
@pytest.mark.slow
@pytest.mark.parametrize("plant", ["vines", "dracaena"])
def test_pushes_reach_their_waypoints_on_franky_sim(tmp_path, franky_sim, plant, caplog):
    host, _ = franky_sim
    robot, sim_maps = make_robot(tmp_path, plant, host, record_push_load=True)
    with caplog.at_level(logging.INFO, logger="lerobot_robot_ppg.franka_arm"):
        robot.connect()
    try:
        # the plant's contact limits went to the arm, before anything moved
        assert f"Collision behaviour sent to {host}: {DEFAULT_CONTACT_LIMITS[plant].describe()}" in caplog.text
        np.testing.assert_allclose(robot.arm.tip(), robot.calibration.home, atol=WAYPOINT_TOLERANCE_M)
        observation = robot.get_observation()
        assert set(observation) == set(robot.observation_features)
        maps = maps_from_observation(observation, robot.setup.workspace_map)
        assert (maps.valid == sim_maps[0].valid).mean() > 0.9  # all but the tool's footprint at home
        z = robot.setup.action_space.z_levels[0]
        times = []
        for push in (Push(0.1, 0.0, z, math.pi / 3, 0.12), Push(-0.18, -0.16, z, 0.0, 0.15)):
            executed = robot.send_action(push.to_action())
            assert Push.from_action(executed) == push
            report = robot.last_report
            assert report.waypoint_errors_m.shape == (5,)
            # the push's load, from the force estimate sampled with every pose (franky-sim's is 0)
            assert report.external_force_n.shape == report.ee_positions.shape == report.trace.shape
            after = robot.get_observation()
            felt = [after[key] for key in PUSH_LOAD_KEYS]
            assert felt[:2] == pytest.approx(robot.last_push_load[:2]) and felt[0] >= 0 and math.isnan(felt[2])
            assert np.all(report.waypoint_errors_m < WAYPOINT_TOLERANCE_M), report.waypoint_errors_m
            assert np.all(robot.calibration.envelope.contains(report.trace, tol=WAYPOINT_TOLERANCE_M))
            times.append(report.duration_s)
            print(
                f"{plant}: push {push} in {report.duration_s:.2f} s, waypoint errors (mm) "
                f"{np.round(report.waypoint_errors_m * 1000, 3).tolist()}"
            )
        assert robot.push_index == 2
        np.testing.assert_allclose(robot.arm.tip(), robot.calibration.home, atol=WAYPOINT_TOLERANCE_M)
        assert "tracked at" not in caplog.text  # within the reach check's 1 mm: nothing to warn about
        # a push tracked worse than the warning's limit is warned about, once
        robot.config.tracking_warning_m = 1e-7
        with caplog.at_level(logging.WARNING, logger="lerobot_robot_ppg.ppg_franka"):
            robot.send_action(Push(0.0, 0.0, z, 0.0, 0.1).to_action())
        assert caplog.text.count("tracked at") == 1 and "ppg-franka-check-reach" in caplog.text
    finally:
        robot.disconnect()


@pytest.mark.franky_sim
def test_the_calibrations_contact_limits_reach_the_arm_at_connect():
    """franky-sim receives the collision behaviour and logs it (with --verbose); it simulates no reflex,
    so the reflex path is the fault path the other tests drive."""
    from conftest import franky_sim_server
    from lerobot_robot_ppg.franka_arm import Dynamics, FrankaArm

    calibration = ArmCalibration.load(CALIBRATIONS / "franky_sim_dracaena.json")
    gentle = ContactLimits([11.0, 12.0, 13.0, 14.0, 15.0, 16.0, 17.0], [21.0, 22.0, 23.0, 6.0, 7.0, 8.0])
    log: list[str] = []
    policy, param = os.sched_getscheduler(0), os.sched_getparam(0)
    try:
        with franky_sim_server(log) as (host, _):
            arm = FrankaArm(host, dataclasses.replace(calibration, contact_limits=gentle), Dynamics(), False, 0.005)
            arm.connect(check_envelope=False)
            ours = "Lower torque thresholds acc: [11.0, 12.0, 13.0, 14.0, 15.0, 16.0, 17.0]"
            deadline = time.monotonic() + 10
            while not any(ours in line for line in log) and time.monotonic() < deadline:
                time.sleep(0.1)
    finally:
        os.sched_setscheduler(0, policy, param)
    # franky sends its own defaults when it connects (20 Nm), then ours
    assert any(ours in line for line in log), [line for line in log if "thresholds" in line]
    assert any("Received SetCollisionBehavior" in line for line in log)


INSERTED = 1  # a push's targets: above the start, inserted, pushed, retracted, home


def when_inserted(robot, fault) -> None:
    """Run ``fault`` once, when the tool reaches its insertion depth: mid-push, whatever the machine's speed."""

    def hook(target: int) -> None:
        if target == INSERTED:
            robot.arm.on_waypoint = None
            fault()

    robot.arm.on_waypoint = hook


def freeze_mid_push(robot, server) -> None:
    """Freezing the simulator mid-push drops libfranka's 1 kHz packets: the driver raises, as on a
    communication fault of a real arm. It thaws 1.8 s later."""

    def freeze() -> None:
        os.kill(server.pid, signal.SIGSTOP)
        threading.Timer(1.8, os.kill, (server.pid, signal.SIGCONT)).start()

    when_inserted(robot, freeze)


@pytest.mark.slow
def test_a_fault_mid_push_recovers_checks_tracking_and_pushes_again(tmp_path, franky_sim, monkeypatch):
    host, server = franky_sim
    robot, _ = make_robot(tmp_path, "dracaena", host)
    robot.connect()
    push = Push(0.1, 0.0, 0.225, 0.0, 0.15)
    freeze_mid_push(robot, server)
    with pytest.raises(PushFailed, match=r"failed on the Franka .*recovered from the error and retracted") as failure:
        robot.send_action(push.to_action())
    print(failure.value)
    assert "tracked home and a 10 mm check motion within 1.0 mm" in str(failure.value)
    assert "not recorded as executed" in str(failure.value)
    assert robot.push_index == 0
    np.testing.assert_allclose(robot.arm.tip(), robot.calibration.home, atol=WAYPOINT_TOLERANCE_M)
    for again in (push, Push(-0.1, 0.1, 0.275, math.pi / 2, 0.12)):  # the arm tracks as before the fault
        assert Push.from_action(robot.send_action(again.to_action())) == again
        errors = robot.last_report.waypoint_errors_m
        assert np.all(errors < WAYPOINT_TOLERANCE_M), errors
        print(f"after recovery: push {again}, waypoint errors (mm) {np.round(errors * 1000, 3).tolist()}")
    assert robot.push_index == 2
    # a motion that runs past its deadline (as one that never converges would) is stopped and recovered;
    # only the push's own deadline is cut, so that the recovery's motions keep theirs on a slow machine
    deadlines = iter([0.5])
    real_deadline = franka_arm.motion_deadline_s
    with monkeypatch.context() as patched:
        patched.setattr(franka_arm, "motion_deadline_s", lambda points: next(deadlines, real_deadline(points)))
        with pytest.raises(PushFailed, match=r"did not finish within 0 s and was stopped.*recovered"):
            robot.send_action(push.to_action())
    assert Push.from_action(robot.send_action(push.to_action())) == push and robot.push_index == 3
    robot.disconnect()


@pytest.mark.slow
def test_an_arm_that_fails_its_tracking_check_refuses_every_later_push(tmp_path, franky_sim):
    host, server = franky_sim
    # a check tolerance no arm meets stands in for an arm that tracks badly after recovering
    robot, _ = make_robot(tmp_path, "dracaena", host, tracking_check_m=1e-7)
    robot.connect()
    freeze_mid_push(robot, server)
    with pytest.raises(PushFailed, match=r"failed its tracking check after recovering .*Restart the arm"):
        robot.send_action(Push(0.1, 0.0, 0.225, 0.0, 0.15).to_action())
    tip = robot.arm.tip()
    with pytest.raises(PushFailed, match=r"was refused: The arm failed its tracking check .*nothing was sent"):
        robot.send_action(Push(-0.1, 0.1, 0.275, 0.0, 0.12).to_action())
    np.testing.assert_allclose(robot.arm.tip(), tip, atol=1e-4)  # it did not move
    assert robot.push_index == 0
    robot.disconnect()  # moving home is refused too, and only logged
    assert not robot.is_connected


@pytest.mark.slow
def test_losing_the_arm_mid_push_is_a_clear_error(tmp_path, franky_sim):
    host, server = franky_sim
    robot, _ = make_robot(tmp_path, "vines", host)
    robot.connect()
    when_inserted(robot, server.kill)
    with pytest.raises(PushFailed, match=r"automatic recovery failed, the arm is unreachable"):
        robot.send_action(Push(0.0, 0.0, 0.012, 0.0, 0.15).to_action())
    assert not robot.is_connected


def test_robot_config_errors_are_named(tmp_path):
    with pytest.raises(ValueError, match=r"needs --robot\.calibration_path"):
        PPGFrankaRobotConfig()
    no_camera = ArmCalibration.load(CALIBRATIONS / "franky_sim_vines.json").to_dict()
    del no_camera["workspace_from_camera"]
    path = tmp_path / "cal.json"
    ArmCalibration.from_dict(no_camera).save(path)
    with pytest.raises(ValueError, match="no workspace_from_camera"):
        PPGFrankaRobot(PPGFrankaRobotConfig(calibration_path=str(path)))


# ---- the envelope under fuzzing ----------------------------------------------------------------------
def fuzzed_actions(rng: np.random.Generator, n: int):
    """NaN, infinite, huge, negative, out-of-grid and plausible values, malformed dicts among them."""
    specials = [math.nan, math.inf, -math.inf, 1e12, -1e12, 1e3, -1e3, -1.0, -0.01, 0.0, 3.0, -3.0, 40.0]
    for i in range(n):
        kind = i % 50
        if kind == 0:
            yield {k: v for k, v in zip(ACTION_NAMES, rng.normal(0, 0.2, 5), strict=True) if rng.random() < 0.7}
        elif kind == 1:
            yield {**Push(0.0, 0.0, 0.0, 0.0, 0.1).to_action(), ACTION_NAMES[rng.integers(5)]: "far"}
        elif kind == 2:
            yield {"tool_x.pos": 0.3, "tool_y.pos": 0.0}  # a state dict (lerobot-rollout's return home)
        else:
            values = rng.uniform(-1.5, 1.5, 5) * rng.choice([0.1, 1.0, 10.0], 5)
            special = rng.random(5) < 0.2
            values[special] = rng.choice(specials, int(special.sum()))
            yield dict(zip(ACTION_NAMES, values.tolist(), strict=True))


class RecordingArm:
    """franky.Robot at the driver boundary: records every Cartesian target it is sent and reports the
    arm at it, so that 10,000 actions run in seconds. Everything above it is the real plugin."""

    start: ClassVar[np.ndarray] = np.eye(4)  # the EE pose it reports before the first motion

    def __init__(self, host, realtime_config=None):
        self.targets: list[np.ndarray] = []
        self.pose = franky.Affine(np.asarray(self.start))
        self.relative_dynamics_factor = None
        self.collision_behavior = None
        RecordingArm.last = self

    def recover_from_errors(self):
        return True

    def set_collision_behavior(self, torque_thresholds, force_thresholds):
        self.collision_behavior = (list(torque_thresholds), list(force_thresholds))

    @property
    def current_cartesian_state(self):
        return franky.CartesianState(franky.RobotPose(self.pose))

    @property
    def state(self):  # at rest: the plugin waits for that on connecting
        return type("State", (), {"q": np.zeros(7)})()

    def move(self, motion, asynchronous=False):  # done at once, whether asked to wait or not
        for waypoint in motion.waypoints:
            self.pose = waypoint.target.pose.end_effector_pose
            self.targets.append(np.asarray(self.pose.matrix))
            for callback in RecordingMotion.callbacks:
                state = type("State", (), {"O_T_EE": self.pose, "O_F_ext_hat_K": np.zeros(6)})()
                callback(state, None, None, None, None)
        RecordingMotion.callbacks.clear()

    def join_motion(self, timeout=None):
        return True


class RecordingMotion(franky.CartesianWaypointMotion):
    callbacks: ClassVar[list] = []

    def register_callback(self, callback):
        RecordingMotion.callbacks.append(callback)
        super().register_callback(callback)


@pytest.mark.slow
@pytest.mark.parametrize("plant", ["vines", "dracaena"])
def test_ten_thousand_fuzzed_actions_never_send_a_target_outside_the_envelope(tmp_path, monkeypatch, plant):
    example = ArmCalibration.load(CALIBRATIONS / f"franky_sim_{plant}.json").envelope
    # a tighter envelope than the plant's action space, so clipping and the envelope both matter
    low, high = example.low.copy(), example.high.copy()
    low[:2], high[:2] = low[:2] + 0.05, high[:2] - 0.03
    robot, _ = make_robot(tmp_path, plant, "127.0.0.1", envelope=Envelope(low, high))
    tight = robot.calibration
    monkeypatch.setattr(franky, "Robot", RecordingArm)
    monkeypatch.setattr(franky, "CartesianWaypointMotion", RecordingMotion)
    monkeypatch.setattr(RecordingArm, "start", tight.ee_targets(tight.home)[0])
    robot.connect()
    outcomes = {"executed": 0, "refused": 0, "ended": 0}
    for action in fuzzed_actions(np.random.default_rng(7), 10_000):
        try:
            executed = robot.send_action(action)
        except ValueError as err:
            assert "Push" in str(err) or "push" in str(err)
            outcomes["refused"] += 1
            continue
        outcomes["ended" if "push_length.pos" not in executed or executed["push_length.pos"] < 0 else "executed"] += 1
    targets = np.stack(RecordingArm.last.targets)
    tips = tight.tip_of(targets)  # back from the EE poses the arm received, independently of the plugin
    escapes = int((~tight.envelope.contains(tips, tol=1e-9)).sum())
    print(
        f"{plant}: {sum(outcomes.values())} fuzzed actions {outcomes}, {len(targets)} targets sent, {escapes} escapes"
    )
    assert sum(outcomes.values()) == 10_000
    assert escapes == 0
    limits = tight.contact_limits
    assert RecordingArm.last.collision_behavior == (list(limits.joint_torque_nm), list(limits.cartesian_force))
    assert outcomes["executed"] > 1000 and outcomes["refused"] > 1000 and outcomes["ended"] > 100
    assert len(targets) >= 5 * outcomes["executed"]


# ---- lerobot-record on franky-sim --------------------------------------------------------------------
@pytest.mark.slow
def test_killing_the_arm_under_lerobot_record_keeps_the_finished_episodes(tmp_path, franky_sim):
    import subprocess
    import time

    from conftest import BIN, record_dataset_flags
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    host, server = franky_sim
    recording, calibration, _ = replay_setup(tmp_path, "dracaena")
    root = tmp_path / "dataset"
    command = [
        str(BIN / "lerobot-record"),
        "--robot.type=ppg_franka",
        f"--robot.robot_ip={host}",
        "--robot.plant=dracaena",
        f"--robot.calibration_path={calibration}",
        "--robot.camera.type=ppg_replay",
        f"--robot.camera.path={recording}",
        "--robot.realtime=false",
        "--robot.record_push_load=true",
        *(f"--robot.{k}={v}" for k, v in FAST.items()),
        "--teleop.type=ppg_random_push",
        "--teleop.plant=dracaena",
        f"--teleop.calibration_path={calibration}",
        "--teleop.pushes_per_trial=2",
        *record_dataset_flags("local/franka_test", root, episodes=5, episode_time_s=5),
    ]
    record = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    output = []
    deadline = time.monotonic() + 300
    second_episode = False
    for line in record.stdout:
        output.append(line)
        second_episode |= "Recording episode 1" in line
        if second_episode and "Pushing Push" in line:
            time.sleep(0.8)  # well inside the ~2.5 s primitive
            server.kill()
            break
        assert time.monotonic() < deadline, "".join(output[-30:])
    output.extend(record.stdout)
    record.wait(timeout=120)
    log = "".join(output)
    assert record.returncode != 0, log[-3000:]
    assert "PushFailed" in log and "the arm is unreachable" in log and "not recorded as executed" in log, log[-3000:]
    dataset = LeRobotDataset("local/franka_test", root=root)
    assert dataset.num_episodes == 1  # the finished episode; the one cut short is not in the dataset
    frame = dataset[0]
    assert frame["observation.images.map_depth"].shape[-2:] == (386, 400)
    assert set(dataset.meta.features) >= {"action", "observation.state", "observation.images.camera_rgb"}
    # each push's load as the arm felt it: force and work from its estimate, the bend unknown (NaN)
    names = dataset.meta.features["observation.state"]["names"]
    states = np.stack([dataset[i]["observation.state"].numpy() for i in range(dataset.num_frames)])
    load = states[:, [names.index(key) for key in PUSH_LOAD_KEYS]]
    pushed = states[:, names.index("push_index.pos")] > 0
    assert pushed.any() and np.isnan(load[pushed, 2]).all() and np.isfinite(load[:, :2]).all()


@pytest.mark.slow
def test_lerobot_rollout_runs_srpnet_on_franky_sim(tmp_path, franky_sim):
    from conftest import run_command

    host, _ = franky_sim
    recording, calibration, _ = replay_setup(tmp_path, "vines")
    checkpoint = CALIBRATIONS.parents[1] / "policies" / "lerobot_policy_srpnet" / "pretrained" / "vines"
    result = run_command(
        "lerobot-rollout",
        "--robot.type=ppg_franka",
        f"--robot.robot_ip={host}",
        "--robot.plant=vines",
        f"--robot.calibration_path={calibration}",
        "--robot.camera.type=ppg_replay",
        f"--robot.camera.path={recording}",
        "--robot.realtime=false",
        *(f"--robot.{k}={v}" for k, v in FAST.items()),
        f"--policy.path={checkpoint}",
        "--policy.cem_samples=20",
        "--policy.depth_unit=m",
        "--duration=6",
        "--fps=1",
        "--task=reveal the board",
        "--play_sounds=false",
        "--return_to_initial_position=false",
        timeout=300,
    )
    assert result.returncode == 0, result.stderr[-3000:]
    assert result.stderr.count("SRPNet plans push") >= 1 and "Traceback" not in result.stderr, result.stderr[-3000:]
    assert result.stderr.count("Push executed in") >= 1


def test_random_push_teleop_stays_inside_a_calibrated_envelope(tmp_path):
    from lerobot_robot_ppg import RandomPushTeleop, RandomPushTeleopConfig

    calibration = ArmCalibration.load(CALIBRATIONS / "franky_sim_dracaena.json")
    tight = ArmCalibration(
        "dracaena", calibration.base_from_workspace, Envelope([-0.1, -0.1, 0.2], [0.2, 0.1, 0.75]), calibration.home
    )
    tight.save(tmp_path / "tight.json")
    teleop = RandomPushTeleop(RandomPushTeleopConfig(plant="dracaena", calibration_path=str(tmp_path / "tight.json")))
    teleop.connect()
    setup = tight.restrict(plant_setup("dracaena"))
    pushes = [Push.from_action(teleop.get_action()) for _ in range(300)]
    starts = np.array([[p.x, p.y] for p in pushes if not p.is_end_of_trial])
    assert len(starts) > 250 and starts[:, 0].min() >= -0.1 and starts[:, 0].max() <= 0.2
    for push in pushes:
        if not push.is_end_of_trial:
            tight.primitive(push, setup)  # raises if any waypoint leaves the envelope
