from __future__ import annotations

from dataclasses import dataclass

from lerobot.teleoperators import TeleoperatorConfig

from ppg_lerobot.plants import plant_setup


@TeleoperatorConfig.register_subclass("ppg_random_push")
@dataclass
class RandomPushTeleopConfig(TeleoperatorConfig):
    """Self-supervised data collection: uniformly random pushes from the plant's action grid.

    Each trial is ``pushes_per_trial`` pushes followed by one end-of-trial action, so that the
    recorded frame after the last push carries its after-image. After ``trials`` trials only
    end-of-trial actions follow, which move nothing: record for long enough and the recording ends after
    whole trials. (lerobot-record ends episodes by time; ppg-label groups frames by trial, not episode.)
    """

    plant: str = "vines"
    seed: int = 0
    pushes_per_trial: int = 10
    trials: int | None = None  # then only end-of-trial actions; None: push for as long as recording lasts
    angles_deg: list[float] | None = None  # restrict to some of the plant's angles, e.g. [0, 180]
    excluded_rect: list[float] | None = None  # as the robot's: where no push may start
    # A Franka's calibration file: push only inside its safety envelope, as the robot will
    calibration_path: str | None = None

    def __post_init__(self):
        plant_setup(self.plant, self.excluded_rect)
        if self.pushes_per_trial < 1:
            raise ValueError(f"pushes_per_trial must be at least 1, got {self.pushes_per_trial}")
        if self.trials is not None and self.trials < 1:
            raise ValueError(f"trials must be at least 1, got {self.trials}")
