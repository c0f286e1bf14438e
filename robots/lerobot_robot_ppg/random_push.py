from __future__ import annotations

import logging
import math

import numpy as np
from lerobot.teleoperators import Teleoperator

from ppg_lerobot.actions import Push, sample_grid_pushes
from ppg_lerobot.arm import ArmCalibration
from ppg_lerobot.features import action_features
from ppg_lerobot.plants import plant_setup
from ppg_lerobot.recording_progress import ALL_TRIALS_DONE, TRIAL_DONE

from .config_random_push import RandomPushTeleopConfig
from .devices import NothingToCalibrate

logger = logging.getLogger(__name__)


class RandomPushTeleop(NothingToCalibrate, Teleoperator):
    """Emits random grid pushes, an end-of-trial action after every ``pushes_per_trial``, and only
    end-of-trial actions once ``trials`` trials are done."""

    config_class = RandomPushTeleopConfig
    name = "ppg_random_push"

    def __init__(self, config: RandomPushTeleopConfig):
        super().__init__(config)
        self.config = config
        setup = plant_setup(config.plant, config.excluded_rect)
        if config.calibration_path:
            setup = ArmCalibration.load(config.calibration_path).restrict(setup)
        self.space = setup.action_space
        self.angles = None if config.angles_deg is None else tuple(math.radians(a) for a in config.angles_deg)
        self._rng: np.random.Generator | None = None
        self._pushes_in_trial = 0
        self._trials_done = 0

    @property
    def action_features(self) -> dict:
        return action_features()

    @property
    def feedback_features(self) -> dict:
        return {}

    @property
    def is_connected(self) -> bool:
        return self._rng is not None

    def connect(self, calibrate: bool = True) -> None:
        self._rng = np.random.default_rng(self.config.seed)
        self._pushes_in_trial = 0
        self._trials_done = 0
        sample_grid_pushes(self.space, self._rng, 0, self.angles)  # fail now on bad angles

    def get_action(self) -> dict:
        finished = self.config.trials is not None and self._trials_done >= self.config.trials
        if finished or self._pushes_in_trial == self.config.pushes_per_trial:
            self._pushes_in_trial = 0
            if not finished:
                self._trials_done += 1
                self._log_trial_done()
            return Push.end_of_trial().to_action()
        self._pushes_in_trial += 1
        return sample_grid_pushes(self.space, self._rng, 1, self.angles)[0].to_action()

    def _log_trial_done(self) -> None:
        trials = self.config.trials
        if self._trials_done == trials:
            logger.info(ALL_TRIALS_DONE.format(trials=trials))
        else:
            logger.info(TRIAL_DONE.format(done=self._trials_done, trials=trials or "unlimited"))

    def send_feedback(self, feedback: dict) -> None:
        pass

    def disconnect(self) -> None:
        self._rng = None
