"""The RGB-D camera plugins: RealSense through its SDK boundary (replayed), and the replay camera."""

import sys

import fake_pyrealsense2
import numpy as np
import pytest
from conftest import replay_setup
from lerobot_robot_ppg.config_rgbd_camera import RealSenseRGBDCameraConfig, ReplayRGBDCameraConfig
from lerobot_robot_ppg.rgbd_camera import RealSenseRGBDCamera, ReplayRGBDCamera, open_recording, read_recorded_frame

from ppg_lerobot.arm import ArmCalibration
from ppg_lerobot.geometry import make_workspace_maps
from ppg_lerobot.plants import plant_setup


@pytest.fixture(scope="module")
def dracaena_recording(tmp_path_factory):
    return replay_setup(tmp_path_factory.mktemp("camera"), "dracaena")


def test_realsense_aligns_depth_and_gives_colour_intrinsics(dracaena_recording, monkeypatch):
    recording, calibration_file, sim_maps = dracaena_recording
    monkeypatch.setitem(sys.modules, "pyrealsense2", fake_pyrealsense2)
    monkeypatch.setattr(fake_pyrealsense2, "RECORDING", recording)
    recorded, stems = open_recording(recording)
    camera = RealSenseRGBDCamera(
        RealSenseRGBDCameraConfig(width=recorded.width, height=recorded.height, warmup_frames=3)
    )
    camera.connect()
    assert camera.intrinsics == recorded
    assert {s[0] for s in fake_pyrealsense2.calls["started"]} == {"color", "depth"}
    frame = camera.read_rgbd()
    assert fake_pyrealsense2.calls["aligned"] == 4 and fake_pyrealsense2.calls["unaligned_reads"] == 0
    expected = read_recorded_frame(stems[3 % len(stems)])
    np.testing.assert_array_equal(frame.rgb, expected.rgb)
    np.testing.assert_allclose(frame.depth, expected.depth, atol=fake_pyrealsense2.DEPTH_SCALE)  # scale applied
    # the workspace maps from the camera and the calibration are the simulator's own maps
    first = RealSenseRGBDCamera(
        RealSenseRGBDCameraConfig(width=recorded.width, height=recorded.height, warmup_frames=0)
    )
    first.connect()
    model = first.intrinsics.camera_model(ArmCalibration.load(calibration_file).workspace_from_camera)
    frame = first.read_rgbd()
    maps, _ = make_workspace_maps(frame.rgb, frame.depth, model, plant_setup("dracaena").workspace_map)
    both = maps.valid & sim_maps[0].valid
    assert (maps.valid == sim_maps[0].valid).mean() > 0.99
    np.testing.assert_array_equal(maps.rgb[both], sim_maps[0].rgb[both])
    np.testing.assert_allclose(maps.height[both], sim_maps[0].height[both], atol=2e-3)  # mm depth quantisation
    camera.disconnect()
    first.disconnect()
    assert not camera.is_connected


def test_realsense_without_sdk_names_the_extra(monkeypatch):
    monkeypatch.setitem(sys.modules, "pyrealsense2", None)  # import fails
    with pytest.raises(ImportError, match=r"lerobot_robot_ppg\[realsense\]"):
        RealSenseRGBDCamera(RealSenseRGBDCameraConfig()).connect()


def test_realsense_refuses_an_unsupported_resolution(dracaena_recording, monkeypatch):
    monkeypatch.setitem(sys.modules, "pyrealsense2", fake_pyrealsense2)
    monkeypatch.setattr(fake_pyrealsense2, "RECORDING", dracaena_recording[0])
    with pytest.raises(ConnectionError, match="Could not start the RealSense"):
        RealSenseRGBDCamera(RealSenseRGBDCameraConfig(width=1000, height=3)).connect()


def test_replay_camera_replays_and_names_bad_recordings(dracaena_recording, tmp_path):
    recording = dracaena_recording[0]
    camera = ReplayRGBDCamera(ReplayRGBDCameraConfig(path=str(recording), loop=False))
    camera.connect()
    first = camera.read_rgbd()
    assert first.depth.dtype == np.float32 and first.rgb.dtype == np.uint8
    assert camera.read().shape == (camera.height, camera.width, 3)  # LeRobot's read(): the colour image
    with pytest.raises(RuntimeError, match="no frames left"):
        camera.read_rgbd()
    with pytest.raises(ValueError, match=r"needs --robot\.camera\.path"):
        ReplayRGBDCameraConfig()
    with pytest.raises(FileNotFoundError, match=r"no intrinsics\.json"):
        ReplayRGBDCamera(ReplayRGBDCameraConfig(path=str(tmp_path)))
    broken = tmp_path / "broken"
    broken.mkdir()
    for f in recording.iterdir():
        (broken / f.name).write_bytes(f.read_bytes())
    (broken / "000001_depth.png").unlink()
    with pytest.raises(ValueError, match=r"lacks the depth image of frames \['000001'\]"):
        ReplayRGBDCamera(ReplayRGBDCameraConfig(path=str(broken)))
    data = (recording / "000000_depth.png").read_bytes()
    (broken / "000001_depth.png").write_bytes(data[: len(data) // 3])  # truncated
    camera = ReplayRGBDCamera(ReplayRGBDCameraConfig(path=str(broken)))
    camera.connect()
    camera.read_rgbd()
    with pytest.raises(ValueError, match="unreadable"):
        camera.read_rgbd()
