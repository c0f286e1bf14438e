"""The calibration commands, as subprocesses: the arm's workspace frame and the camera's pose."""

import json

import numpy as np
import pytest
from conftest import CALIBRATIONS, replay_setup, run_command
from lerobot_robot_ppg.rgbd_camera import open_recording

from ppg_lerobot.arm import ArmCalibration

MARKS = [[0.0, 0.0], [0.15, 0.0], [0.0, 0.15], [-0.15, -0.1], [0.12, 0.14]]
# spread over the image: a PnP pose's depth is only as good as the marks' spread in pixels
CAMERA_MARKS = [[-0.35, -0.35], [0.35, -0.35], [0.35, 0.35], [-0.35, 0.35], [0.1, 0.0]]


def arm_flags(example: ArmCalibration, output) -> list[str]:
    return [
        f"--output={output}",
        f"--plant={example.plant}",
        f"--points={json.dumps(MARKS)}",
        f"--envelope_min={example.envelope.low.tolist()}",
        f"--envelope_max={example.envelope.high.tolist()}",
        f"--home={example.home.tolist()}",
    ]


@pytest.mark.slow
def test_arm_calibration_from_touched_points_recovers_the_frame(tmp_path):
    example = ArmCalibration.load(CALIBRATIONS / "franky_sim_vines.json")
    surface = np.array([[*m, 0.0] for m in MARKS])
    touched = surface @ example.base_from_workspace[:3, :3].T + example.base_from_workspace[:3, 3]
    touched += np.random.default_rng(1).normal(0, 0.0003, touched.shape)
    output = tmp_path / "vines.json"
    result = run_command("ppg-franka-calibrate", *arm_flags(example, output), f"--base_points={touched.tolist()}")
    assert result.returncode == 0, result.stderr[-2000:]
    assert "Fit RMS" in result.stderr
    assert (
        "Contact limits, sent to the arm at connect (contact_limits in the file): joint torques [20.0" in result.stderr
    )
    fitted = ArmCalibration.load(output)
    assert json.loads(output.read_text())["contact_limits"] == example.contact_limits.to_dict()
    np.testing.assert_allclose(fitted.base_from_workspace, example.base_from_workspace, atol=2e-3)
    # a mis-touched mark is refused, and the file is left as it was
    touched[2] += [0.0, 0.02, 0.0]
    before = output.read_text()
    result = run_command("ppg-franka-calibrate", *arm_flags(example, output), f"--base_points={touched.tolist()}")
    assert result.returncode != 0 and "re-touch the marks" in result.stderr
    assert output.read_text() == before


@pytest.mark.slow
def test_arm_calibration_touching_with_the_arm_refuses_untouched_marks(tmp_path, franky_sim):
    """Interactive mode on franky-sim: nobody moves the arm between the prompts, so every mark reads the
    same tip position, and the fit must refuse it rather than write a calibration."""
    import subprocess

    from conftest import BIN

    host, _ = franky_sim
    example = ArmCalibration.load(CALIBRATIONS / "franky_sim_vines.json")
    command = [
        str(BIN / "ppg-franka-calibrate"),
        *arm_flags(example, tmp_path / "x.json"),
        f"--robot_ip={host}",
        "--realtime=false",
    ]
    result = subprocess.run(command, input="\n" * len(MARKS), capture_output=True, text=True, timeout=120)
    assert result.returncode != 0
    assert result.stderr.count("  tip at [") == len(MARKS)  # read from the arm, once per mark
    assert "target points are (nearly) collinear or coincide" in result.stderr
    assert not (tmp_path / "x.json").exists()


@pytest.mark.slow
def test_camera_pose_from_marked_pixels(tmp_path):
    recording, calibration, _ = replay_setup(tmp_path, "vines", frames=1, camera_size=480)
    truth = ArmCalibration.load(calibration).workspace_from_camera
    intrinsics, _ = open_recording(recording)
    model = intrinsics.camera_model(truth)
    pixels, _ = model.project(np.array([[*m, 0.0] for m in CAMERA_MARKS]))
    pixels += np.random.default_rng(2).normal(0, 0.2, pixels.shape)  # clicking is not exact
    example = ArmCalibration.load(CALIBRATIONS / "franky_sim_vines.json")
    example.save(tmp_path / "target.json")
    result = run_command(
        "ppg-camera-calibrate",
        f"--calibration={tmp_path / 'target.json'}",
        f"--recording={recording}",
        f"--points={json.dumps(CAMERA_MARKS)}",
        f"--pixels={pixels.tolist()}",
    )
    assert result.returncode == 0, result.stderr[-2000:]
    pose = ArmCalibration.load(tmp_path / "target.json").workspace_from_camera
    assert np.linalg.norm(pose[:3, 3] - truth[:3, 3]) < 0.02  # at a 1 m stand-off, 0.2 px clicks on a 480 px image
    assert np.degrees(np.arccos(np.clip((np.trace(pose[:3, :3].T @ truth[:3, :3]) - 1) / 2, -1, 1))) < 1.0
    # the rest of the file is untouched
    np.testing.assert_array_equal(
        ArmCalibration.load(tmp_path / "target.json").base_from_workspace, example.base_from_workspace
    )


@pytest.mark.slow
def test_camera_capture_writes_a_replayable_recording(tmp_path):
    recording, _, _ = replay_setup(tmp_path, "dracaena", frames=1)
    result = run_command(
        "ppg-camera-capture",
        "--camera.type=ppg_replay",
        f"--camera.path={recording}",
        f"--output_dir={tmp_path / 'copy'}",
        "--frames=2",
    )
    assert result.returncode == 0, result.stderr[-2000:]
    intrinsics, frames = open_recording(tmp_path / "copy")
    assert len(frames) == 2 and intrinsics == open_recording(recording)[0]


@pytest.mark.slow
def test_arm_calibration_checks_home_before_asking_for_marks(tmp_path):
    example = ArmCalibration.load(CALIBRATIONS / "franky_sim_vines.json")
    flags = [f for f in arm_flags(example, tmp_path / "x.json") if not f.startswith("--home")]
    result = run_command("ppg-franka-calibrate", *flags, "--home=[0, 0, 0.9]", "--robot_ip=127.0.0.1")
    assert result.returncode != 0 and "--home 0 at [0.0, 0.0, 0.9]" in result.stderr
    assert "Guide the tool tip" not in result.stdout and "Could not connect" not in result.stderr


def check_reach(calibration, host, *flags):
    """The reach check at 2.5-3x the robot's default dynamics, to be quick. franky-sim's arm then passes a
    corner now and then off by more than the real arm's 1 mm (a late control cycle: one corner at 1.25 mm
    and one at 2.43 mm in two failed runs whose output was kept, every other under 0.7 mm), so the limit
    here is 3 mm; the refusals have their own unit tests."""
    fast = ["--dynamics.velocity=0.5", "--dynamics.acceleration=0.3", "--dynamics.jerk=0.3"]
    fast.append("--limits.max_tracking_error_m=0.003")
    return run_command(
        "ppg-franka-check-reach",
        f"--calibration_path={calibration}",
        f"--robot_ip={host}",
        "--realtime=false",
        *fast,
        *flags,
    )


@pytest.mark.slow
def test_reach_check_passes_the_vines_example(franky_sim):
    host, _ = franky_sim
    # one random push on the edge and one inside, against the default 8 and 20: the same code, less time
    passed = check_reach(CALIBRATIONS / "franky_sim_vines.json", host, "--edge_pushes=1", "--interior_pushes=1")
    print(passed.stdout)
    assert passed.returncode == 0, passed.stdout[-3000:] + passed.stderr[-3000:]
    # 4 corners x 2 edges, 4 sides of the ring, at the vines' 1 insertion level
    assert "The envelope passes: 8 corner pushes, 4 edge sweeps, 1 edge pushes, 1 interior pushes" in passed.stdout
    rows = [line for line in passed.stdout.splitlines() if line.startswith("  (")]
    assert len(rows) == 8 and all(" path " in row and " settled " in row and "manipulability" in row for row in rows)
    # the sweeps pass all 76 starts of the ring (the corners on two sides each), each push 2 waypoints
    assert "4 edge sweeps (80 places): worst sweep along" in passed.stdout
    assert "1 edge pushes (2 places)" in passed.stdout and "1 interior pushes (2 places)" in passed.stdout
