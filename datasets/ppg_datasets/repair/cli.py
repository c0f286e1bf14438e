"""``ppg-repair-recording``: the command."""

import json
import logging
from dataclasses import dataclass
from pathlib import Path

import draccus

from ppg_lerobot.cli import user_errors_exit_cleanly

from .applying import apply_repair, check_loads
from .planning import plan_repair

logger = logging.getLogger("ppg_datasets.repair")


@dataclass
class RepairConfig:
    root: str = ""  # the recording: lerobot-record's --dataset.root
    dry_run: bool = False  # say what would be repaired, change nothing


def repair_recording(cfg: RepairConfig) -> dict:
    """Repair the recording at ``cfg.root`` (or, with ``dry_run``, only say how); returns the report."""
    root = Path(cfg.root)
    plan = plan_repair(root)
    if cfg.dry_run:
        return {**plan.report, "dry_run": True}
    kept_aside = apply_repair(plan, root)
    check_loads(root, plan.report["episodes"], plan.report["frames"], kept_aside)
    logger.info("Repaired %s: %d episodes, %d frames", root, plan.report["episodes"], plan.report["frames"])
    return {**plan.report, "originals_moved_to": str(kept_aside)}


@user_errors_exit_cleanly
@draccus.wrap()
def main(cfg: RepairConfig) -> None:
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    print(json.dumps(repair_recording(cfg), indent=2))
