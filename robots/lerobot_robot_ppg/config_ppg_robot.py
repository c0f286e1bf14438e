from __future__ import annotations

from dataclasses import dataclass

from lerobot.robots import RobotConfig


@dataclass
class PPGRobotConfig(RobotConfig):
    """What every ppg robot takes (``ppg_sim``, ``ppg_franka``)."""

    publish_camera: bool = True  # also publish the raw camera RGB-D, not only the workspace maps
    # Opt in: SIGTERM (kill <pid>, a job scheduler) then stops lerobot-record as Ctrl-C does, so that it
    # finalizes and keeps every finished episode; Python's default ends the process at once and leaves a
    # recording that does not load. It installs a process-wide handler at connect (unless one is set).
    stop_on_sigterm: bool = False
    # Also observe what the previous push did to the plant (last_push_*.pos: peak contact force, work, largest
    # bend), so that a recording keeps each push's load; ppg-label then labels it per push. The simulator
    # knows all three; the Franka estimates the first two from the force it feels (the bend is NaN).
    record_push_load: bool = False
