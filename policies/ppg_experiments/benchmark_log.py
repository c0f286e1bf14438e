"""A benchmark run's log: every finished trial, a line each in ``trials.jsonl``, and the configuration
that made them, so that a run stopped or killed resumes where it was."""

import json
import logging
from dataclasses import asdict
from pathlib import Path

from .checkpoints import fast_networks

logger = logging.getLogger(__name__)

TRIALS_FILE, CONFIG_FILE = "trials.jsonl", "benchmark_config.json"
# What may change between a run and its resumption without changing any trial; networks and precision are
# compared by what they resolve to on the machine (a run resumed on another CPU kind names them outright)
RESUMABLE_FIELDS = ("output_dir", "workers", "trial_strip", "trial_strip_method", "overwrite", "networks", "precision")


def job_key(experiment: str, setting: str, method: str, seed: int, steps: int) -> tuple:
    return experiment, setting, method, seed, steps


def read_trials_log(log: Path) -> list[dict]:
    """The trials a run's ``trials.jsonl`` holds; a line cut short by a kill is left out, with a warning."""
    records = []
    for number, line in enumerate(log.read_text().splitlines(), 1):
        try:
            records.append(json.loads(line))
        except json.JSONDecodeError:
            logger.warning(
                "%s line %d was cut short (the run was killed while writing it): its trial is left out, and a resumed run runs it again",
                log,
                number,
            )
    return records


def finished_trials(out: Path, cfg, planning_precision: str) -> list[dict]:
    """The trials an earlier run into ``out`` finished, checked to come from the same configuration; a
    line cut short by a kill is dropped (its trial runs again) and the log rewritten without it."""
    log, saved = out / TRIALS_FILE, out / CONFIG_FILE
    config = {k: v for k, v in asdict(cfg).items() if k not in RESUMABLE_FIELDS}
    config["fast_networks"] = fast_networks(cfg.networks)  # what auto chose: the CPU of a resumed run may differ
    config["planning_precision"] = planning_precision
    if cfg.overwrite or not log.is_file():
        saved.write_text(json.dumps(config, indent=1))
        log.write_text("")
        return []
    if saved.is_file():
        earlier = {k: v for k, v in json.loads(saved.read_text()).items() if k not in RESUMABLE_FIELDS}
        differs = sorted(k for k in set(config) | set(earlier) if config.get(k) != earlier.get(k))
        if differs:
            raise ValueError(
                f"{out} holds trials of another configuration (it differs in {differs}); "
                "pass another --output_dir, or --overwrite=true to start again"
            )
    records = read_trials_log(log)
    log.write_text("".join(json.dumps(r) + "\n" for r in records))
    saved.write_text(json.dumps(config, indent=1))
    return records
