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
