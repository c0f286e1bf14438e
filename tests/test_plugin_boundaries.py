"""The plugins run inside every LeRobot process: importing one changes nothing global and pulls in nothing
heavy, rendering sets up its own GL backend without touching MuJoCo's choice, and process-wide signal
handling is opt-in."""

import json
import os
import signal
import subprocess
import sys

import pytest
import torch
from conftest import PROJECT

from ppg_lerobot.sim import SimConfig
from ppg_lerobot.sim.sensor import SensorConfig

WITHOUT_GL = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "PYOPENGL_PLATFORM", "DISPLAY")}


def test_importing_each_plugin_changes_no_global_state_and_loads_nothing_heavy():
    result = subprocess.run(
        [sys.executable, str(PROJECT / "scripts" / "plugin_import_check.py"), "--json", "--repeats=1"],
        capture_output=True,
        text=True,
        env=WITHOUT_GL,
    )
    assert result.returncode == 0, result.stderr[-2000:]
    report = json.loads(result.stdout)
    assert set(report) == {"lerobot_robot_ppg", "lerobot_env_ppg", "lerobot_policy_srpnet"}
    for plugin, run in report.items():
        assert run["changes"] == {}, (plugin, run["changes"])
        assert run["heavy_modules"] == [], (plugin, run["heavy_modules"])


def test_a_plant_sim_renders_headless_and_leaves_mujocos_gl_backend_as_it_chose():
    script = """
import os
from mujoco.rendering.classic import gl_context
from ppg_lerobot.sim import PlantSim, SimConfig
chosen = gl_context.GLContext
sim = PlantSim(SimConfig(size=3, camera_width=32, camera_height=32))
rgb = sim.observe().maps.rgb
assert rgb.std() > 0, "a blank render"
assert gl_context.GLContext is chosen, (chosen, gl_context.GLContext)
assert "MUJOCO_GL" not in os.environ
print(chosen.__module__)
"""
    result = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, env=WITHOUT_GL)
    assert result.returncode == 0, result.stderr[-2000:]
    assert result.stdout.strip() == "mujoco.glfw"  # MuJoCo's own default without MUJOCO_GL, kept for others


@pytest.mark.parametrize("opted_in", [False, True])
def test_the_sim_robot_handles_sigterm_only_when_asked(opted_in):
    from lerobot_robot_ppg import PPGSimRobot, PPGSimRobotConfig

    config = SimConfig(size=3, camera_width=32, camera_height=32, sensor=SensorConfig(enabled=False))
    robot = PPGSimRobot(PPGSimRobotConfig(sim=config, stop_on_sigterm=opted_in))
    before = signal.getsignal(signal.SIGTERM)
    try:
        robot.connect()
        installed = signal.getsignal(signal.SIGTERM) is not before
    finally:
        robot.disconnect()
        signal.signal(signal.SIGTERM, before)
    assert installed == opted_in


def test_srpnet_refuses_to_plan_a_chunk_of_pushes():
    from conftest import project_checkpoint
    from lerobot_policy_srpnet import SRPNetPolicy

    policy = SRPNetPolicy.from_pretrained(project_checkpoint("vines"))
    with pytest.raises(NotImplementedError, match="use select_action"):
        policy.predict_action_chunk({"observation.images.map_rgb": torch.zeros(1, 3, 400, 400)})
