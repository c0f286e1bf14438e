"""What LeRobot devices without hardware calibration share."""


class NothingToCalibrate:
    """For devices that know their geometry exactly (simulated ones) or have nothing to tune."""

    @property
    def is_calibrated(self) -> bool:
        return True

    def calibrate(self) -> None:
        pass

    def configure(self) -> None:
        pass
