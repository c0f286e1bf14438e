"""A minimal reproduction, for an upstream report to franky-sim, of the arm that goes astray after a
lost connection: franky-control and franky-sim only, no project code.

It starts franky-sim, runs a push as the project's robot does, freezes the server (SIGSTOP) mid-push until
libfranka times out, reconnects at once and retracts the tool straight up, then prints the joints. With --settle it
first waits for the arm to stop, as the project's recovery does.

    python scripts/franky_sim_reconnect.py            # joints far from home, one outside its range
    python scripts/franky_sim_reconnect.py --settle   # the joints the same motion should give
"""

import argparse
import os
import signal
import subprocess
import sys
import threading
import time
import xml.etree.ElementTree as ET
from pathlib import Path

import franky
import numpy as np


def start_server(host: str) -> subprocess.Popen:
    command = [str(Path(sys.executable).parent / "franky-sim"), "--simulator", "mujoco", "--hostname", host]
    server = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    for line in server.stdout:
        if "Connect to the server" in line:
            threading.Thread(target=server.stdout.read, daemon=True).start()  # keep the pipe drained
            return server
    raise RuntimeError(f"franky-sim did not start (exit code {server.wait()})")


def connect(host: str) -> franky.Robot:
    robot = franky.Robot(host, realtime_config=franky.RealtimeConfig.Ignore)
    robot.recover_from_errors()
    robot.relative_dynamics_factor = franky.RelativeDynamicsFactor(0.5, 0.3, 0.3)
    return robot


DOWN = np.diag([1.0, -1.0, -1.0])  # the tool pointing down, as the project pushes a Dracaena
HOME = [0.55, 0.0, 0.5]
# a push as the project's robot runs it: above the start, insert, push, retract, home (base frame, m)
PUSH = [
    ([0.5, 0.0, 0.35], 1.0),
    ([0.5, 0.0, 0.025], 0.5),
    ([0.65, 0.0, 0.025], 0.5),
    ([0.65, 0.0, 0.35], 1.0),
    (HOME, 1.0),
]


def move_through(robot: franky.Robot, targets) -> None:
    waypoints = []
    for position, factor in targets:
        pose = np.eye(4)
        pose[:3, :3], pose[:3, 3] = DOWN, position
        dynamics = franky.RelativeDynamicsFactor(factor, factor, factor)
        waypoints.append(franky.CartesianWaypoint(franky.Affine(pose), relative_dynamics_factor=dynamics))
    robot.move(franky.CartesianWaypointMotion(waypoints))


def joints(robot: franky.Robot, limits) -> str:
    state = robot.state
    q, q_d, dq = (np.array(v) for v in (state.q, state.q_d, state.dq))
    outside = [i + 1 for i in range(7) if not limits[0][i] <= q_d[i] <= limits[1][i]]
    return (
        f"q {np.round(q, 3).tolist()}\n  q_d - q {np.round(q_d - q, 3).tolist()}\n  |dq| max "
        f"{np.abs(dq).max():.3f} rad/s; commanded joints outside their range: {outside or 'none'}"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--settle", action="store_true", help="wait for the arm to stop before moving")
    parser.add_argument("--host", default="127.0.88.8")
    args = parser.parse_args()
    server = start_server(args.host)
    try:
        robot = connect(args.host)
        urdf_joints = [j for j in ET.fromstring(robot.model_urdf).iter("joint") if j.get("type") == "revolute"]
        limits = [[float(j.find("limit").get(k)) for j in urdf_joints] for k in ("lower", "upper")]
        move_through(robot, [(HOME, 1.0)])
        move_through(robot, PUSH)
        print("at home after a push:\n ", joints(robot, limits))
        threading.Timer(1.2, os.kill, (server.pid, signal.SIGSTOP)).start()
        threading.Timer(3.0, os.kill, (server.pid, signal.SIGCONT)).start()
        try:
            move_through(robot, PUSH)
        except franky.Exception as err:
            print(f"the frozen motion raised {type(err).__name__}: {err}")
        del robot  # libfranka's connection does not survive a network fault
        robot = connect(args.host)
        print("reconnected:\n ", joints(robot, limits))
        if args.settle:
            while np.abs(np.array(robot.state.dq)).max() > 1e-3:
                time.sleep(0.01)
        tip = np.array(robot.current_cartesian_state.pose.end_effector_pose.matrix)[:3, 3]
        move_through(robot, [([tip[0], tip[1], 0.35], 0.5)])  # retract straight up
        time.sleep(2.0)
        print("2 s after retracting straight up:\n ", joints(robot, limits))
    finally:
        server.kill()
        server.wait()


if __name__ == "__main__":
    main()
