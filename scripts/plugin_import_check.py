"""What importing each of the project's LeRobot plugins costs and changes, as a LeRobot CLI imports it.

Each plugin is imported in a fresh interpreter after what every LeRobot CLI has imported already
(``lerobot.configs``, the robot, camera, teleoperator, env and policy bases). Reported per plugin: the
import's wall time (best of ``--repeats`` fresh processes), the heavy modules it pulled in (MuJoCo, numba,
open3d, the fused planning kernels, the simulator), and every change to the process's global state: environment
variables, signal handlers, torch's thread count, the root logger's level and handlers, the warnings
filters, and MuJoCo's GL backend (imported afterwards: still the one MUJOCO_GL picks).

    python scripts/plugin_import_check.py            # a table
    python scripts/plugin_import_check.py --json     # the same as JSON (tests read it)
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys

PLUGINS = ("lerobot_robot_ppg", "lerobot_env_ppg", "lerobot_policy_srpnet")
HEAVY = ("mujoco", "numba", "llvmlite", "open3d", "ppg_lerobot.planning_kernels", "ppg_lerobot.sim.simulator")

PROBE = r"""
import json, logging, os, signal, sys, time, warnings
import lerobot.configs, lerobot.robots, lerobot.cameras, lerobot.teleoperators, lerobot.envs.configs
import lerobot.policies.pretrained, lerobot.processor
import torch

def state():
    return {
        "environ": dict(os.environ),
        "signals": {s.name: repr(signal.getsignal(s)) for s in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)},
        "torch_threads": torch.get_num_threads(),
        "root_logger": [logging.getLogger().level, [repr(h) for h in logging.getLogger().handlers]],
        "warnings_filters": len(warnings.filters),
    }

before, modules = state(), set(sys.modules)
start = time.perf_counter()
__import__(sys.argv[1])
seconds = time.perf_counter() - start
after = state()
changes = {}
for key in before:
    if key == "environ":
        diff = {k: [before[key].get(k), after[key].get(k)] for k in set(before[key]) | set(after[key])
                if before[key].get(k) != after[key].get(k)}
        if diff:
            changes[key] = diff
    elif before[key] != after[key]:
        changes[key] = [before[key], after[key]]
heavy = sorted(m for m in json.loads(sys.argv[2]) if m in sys.modules and m not in modules)
# MuJoCo's GL backend, chosen from MUJOCO_GL when mujoco is imported, must still be its own choice
from mujoco.rendering.classic import gl_context
expected = "mujoco." + (os.environ.get("MUJOCO_GL") or "glfw")
chosen = getattr(gl_context.GLContext, "__module__", "")
if chosen != expected:
    changes["mujoco_gl_context"] = [expected, chosen]
print(json.dumps({"seconds": seconds, "changes": changes, "heavy_modules": heavy}))
"""


def probe(plugin: str) -> dict:
    result = subprocess.run(
        [sys.executable, "-c", PROBE, plugin, json.dumps(HEAVY)], capture_output=True, text=True, check=False
    )
    if result.returncode != 0:
        raise RuntimeError(f"importing {plugin} failed:\n{result.stderr[-2000:]}")
    return json.loads(result.stdout.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3, help="fresh processes per plugin (best time kept)")
    parser.add_argument("--json", action="store_true", help="print JSON instead of a table")
    args = parser.parse_args()
    report = {}
    for plugin in PLUGINS:
        runs = [probe(plugin) for _ in range(args.repeats)]
        best = min(runs, key=lambda run: run["seconds"])
        report[plugin] = {**best, "seconds_all": [round(run["seconds"], 3) for run in runs]}
    if args.json:
        print(json.dumps(report, indent=2))
        return
    print(f"| plugin | import (s, best of {args.repeats}) | heavy modules pulled in | global state changed |")
    print("|---|---|---|---|")
    for plugin, run in report.items():
        changed = ", ".join(sorted(run["changes"])) or "none"
        print(f"| `{plugin}` | {run['seconds']:.3f} | {', '.join(run['heavy_modules']) or 'none'} | {changed} |")


if __name__ == "__main__":
    main()
