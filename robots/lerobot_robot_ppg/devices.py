"""What the ppg LeRobot devices share."""

import logging

import numpy as np

from ppg_lerobot.actions import Push

logger = logging.getLogger(__name__)


def log_clipping(requested: Push, executed: Push) -> None:
    """Say when a robot executes another push than it was sent (clipped to its workspace)."""
    if not np.allclose(executed.to_array(), requested.to_array(), atol=1e-6):  # not float32 rounding
        logger.info("Push clipped to the workspace: %s -> %s", requested, executed)


class NothingToCalibrate:
    """For devices that know their geometry exactly (simulated ones) or have nothing to tune."""

    @property
    def is_calibrated(self) -> bool:
        return True

    def calibrate(self) -> None:
        pass

    def configure(self) -> None:
        pass
