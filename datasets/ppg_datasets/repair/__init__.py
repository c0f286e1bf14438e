"""Make a recording that ``lerobot-record`` was killed in (SIGKILL, a crash) load again.

    ppg-repair-recording --root=data/ppg_vines [--dry_run=true]

LeRobot 0.6.1 keeps the data parquet open across episodes and buffers the episode metadata, and writes
both only when it finalizes: a kill leaves the finished episodes' row groups without a parquet footer and
``meta/episodes/`` missing or footer-less, and the dataset then does not load and ``--resume=true`` fails.
``meta/info.json``, ``meta/stats.json``, ``meta/tasks.parquet`` and the videos are up to date for the
finished episodes. The repair keeps every episode that is complete on disk (its rows in the data, its
frames in every camera's video), drops the rest and says why:

- the data parquet gets its row groups back (``parquet_recovery``), every page decoded;
- ``meta/episodes/`` gets a row per episode, as LeRobot writes it: where its frames are (data file, video
  file and timestamps, from the frame counts and fps, checked against each video's length) and its
  statistics (recomputed with LeRobot's ``compute_episode_stats``; ``episode_stats``), or the row LeRobot
  had flushed before the kill;
- ``meta/info.json`` and ``meta/stats.json`` are rewritten only when they disagree with what is kept;
- the frames LeRobot staged for the episode in progress (``images/``) are moved out: a resumed recording
  would otherwise encode them into its first episode's video.

Nothing is deleted: every file replaced or moved out goes to ``<root>.damaged/`` (beside the dataset, so
that pushing it to the Hub leaves them out), with ``repair.json`` saying what was done.
"""

from .applying import apply_repair
from .cli import RepairConfig, main, repair_recording
from .planning import Plan, plan_repair
from .survey import RepairError

__all__ = ["Plan", "RepairConfig", "RepairError", "apply_repair", "main", "plan_repair", "repair_recording"]
