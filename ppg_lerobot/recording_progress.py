"""What the random-push teleoperator logs as a recording goes (``lerobot_robot_ppg.random_push``), and how
whatever drives ``lerobot-record`` reads it (``ppg_datasets.recording_driver``): one definition for both."""

import re

TRIAL_DONE = "ppg_random_push: trial {done} of {trials} done"
ALL_TRIALS_DONE = "ppg_random_push: all {trials} trials done: press q to stop the recording"
TRIAL_DONE_PATTERN = re.compile(r"ppg_random_push: trial (\d+) of \S+ done")
ALL_TRIALS_DONE_PATTERN = re.compile(r"ppg_random_push: all (\d+) trials done")
