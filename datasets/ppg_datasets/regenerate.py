"""``ppg-regenerate-datasets``: the paper-size datasets from nothing, in one command, checked against the
committed manifest.

    ppg-regenerate-datasets                      # both plants, every label rule, all cores
    ppg-regenerate-datasets --plants='[dracaena]' --workers=1

Each plant is recorded in chunks of trials by the stock ``lerobot-record`` (``ppg_sim`` robot, sensor
model on, ``ppg_random_push`` teleoperator; one episode per trial, see ``recording_driver``), merged by
``lerobot-edit-dataset`` and labelled by ``ppg-label`` with each of the plant's rules. The jobs run
``--workers`` at a time. Everything goes where LeRobot looks by default, ``$HF_LEROBOT_HOME/ppg_lerobot/``
(``~/.cache/huggingface/lerobot``), as the repo ids ``ppg_lerobot/<name>``.

A dataset already there is verified (its checksums, its recipe, its counts) and kept; a damaged, partial
or stale one, or one made by another recipe, is rebuilt, and so is everything made from it. Then every
dataset is compared with ``datasets/manifests/<plan>.json`` (``manifest``): counts and recipe exactly,
files identical or, from another CPU, label statistics within tolerance. ``--write_manifest=true`` records
this run's datasets there instead. Ctrl-C or SIGTERM stops every command it runs; run it again to go on.
"""

import contextlib
import logging
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from concurrent.futures import FIRST_COMPLETED, Future, ThreadPoolExecutor, wait
from dataclasses import dataclass
from pathlib import Path

import draccus

from ppg_lerobot.cli import user_errors_exit_cleanly
from ppg_lerobot.integrity import CHECKSUMS_FILE, DamagedDatasetError, verify_checksums, write_checksums

from .dataset_plans import RECORDING_FPS, REPO_OWNER, SENSOR_MODEL, Job, plan_jobs, read_recipe, write_recipe
from .label import DEPTH_X265_PARAMS
from .manifest import (
    Finding,
    compare,
    file_checksums,
    labelled_facts,
    load_manifest,
    machine_description,
    made_alike,
    recording_facts,
    save_manifest,
    summary_lines,
)
from .reading import DatasetReadError
from .recording_driver import log_tail, record_trials

logger = logging.getLogger(__name__)
MANIFESTS = Path(__file__).resolve().parents[1] / "manifests"


@dataclass
class RegenerateConfig:
    plan: str = "paper"  # paper (vines >= 3,529 pushes, Dracaena >= 2,175), sample (minutes) or tiny (tests)
    plants: list[str] | None = None  # default: every plant of the plan
    workers: int = 0  # jobs at a time; 0: one per core
    root: str | None = None  # default: $HF_LEROBOT_HOME/ppg_lerobot
    manifest: str | None = None  # default: datasets/manifests/<plan>.json
    write_manifest: bool = False  # record this run's datasets in the manifest instead of checking them
    bin_dir: str | None = None  # where lerobot-record and ppg-label are; default: beside this Python


class Regeneration:
    """The jobs of one run, their commands, and the check of what is already there."""

    def __init__(self, cfg: RegenerateConfig, root: Path, bin_dir: Path):
        self.cfg, self.root, self.bin = cfg, root, bin_dir
        self.jobs = {job.name: job for job in plan_jobs(cfg.plan, cfg.plants, root)}
        self.rebuilt: set[str] = set()
        self.logs = root / "logs"
        self._facts: dict[str, dict] = {}
        self._children: set[subprocess.Popen] = set()  # what the worker threads run, to stop on failure
        self._stopping = False
        self._lock = threading.Lock()  # _children and _stopping: no command starts once stopping began

    # --- is it there already?
    def is_sound(self, job: Job) -> str | None:
        """Why ``job``'s dataset must be made again, or None when it is there and verified."""
        if any(need in self.rebuilt for need in job.needs):
            return "made from a dataset rebuilt in this run"
        if not (job.root / "meta" / "info.json").is_file():
            return "not there"
        try:
            if not verify_checksums(job.root):
                return "unfinished (no checksums)"
            self.facts(job)  # a dataset that does not load is damaged
        except (DamagedDatasetError, DatasetReadError, OSError, ValueError, KeyError) as err:
            return f"damaged: {err}"
        stored, asked = read_recipe(job.root), job.recipe()
        if stored is not None and stored != asked:
            changed = {k: (stored.get(k), v) for k, v in asked.items() if stored.get(k) != v}
            return f"made by another recipe: {changed} (found, asked)"
        wrong = self.wrong_counts(job)
        return f"incomplete: {wrong}" if wrong else None

    def keep(self, job: Job) -> None:
        """Keep a verified dataset; one made before recipes were kept gets its recipe (its counts match
        the plan's), covered by its checksums."""
        if read_recipe(job.root) is None:
            write_recipe(job)
            write_checksums(job.root)
            self._facts.pop(job.name, None)
            logger.info("%s: there and verified, kept; its recipe recorded (%s)", job.name, job.root)
        else:
            logger.info("%s: there and verified, kept (%s)", job.name, job.root)

    def wrong_counts(self, job: Job) -> str | None:
        """Which of the dataset's counts differ from what the plan asks (found, asked), or None."""
        facts = self.facts(job)
        wrong = {k: (facts.get(k), v) for k, v in self.expected_counts(job).items() if facts.get(k) != v}
        return f"{wrong} (found, asked)" if wrong else None

    def expected_counts(self, job: Job) -> dict:
        """One episode per trial, each its pushes and an end-of-trial frame (a late key would shift them)."""
        p = job.plant
        trials = p.trials * (1 if job.kind == "recording" else len(p.chunk_seeds))
        counts = {"trials": trials, "pushes": trials * p.pushes_per_trial}
        if job.kind != "labelled":
            counts |= {"trials_ended": trials, "episodes": trials, "frames": trials * (p.pushes_per_trial + 1)}
        return counts

    def facts(self, job: Job) -> dict:
        """What the manifest holds of ``job``'s dataset, read once its checksums are verified or written."""
        if job.name not in self._facts:
            facts = labelled_facts(job.root) if job.kind == "labelled" else recording_facts(job.repo_id, job.root)
            self._facts[job.name] = {**facts, "recipe": read_recipe(job.root), "files": file_checksums(job.root)}
        return self._facts[job.name]

    # --- making it
    def command(self, job: Job) -> list[str]:
        p = job.plant
        if job.kind == "recording":
            return [
                str(self.bin / "lerobot-record"),
                "--robot.type=ppg_sim",
                f"--robot.sim.plant={p.plant}",
                f"--robot.sim.seed={job.seed}",
                *([f"--robot.sim.size={p.size}"] if p.size else []),
                f"--robot.sim.camera_width={p.camera_px}",
                f"--robot.sim.camera_height={p.camera_px}",
                f"--robot.sim.sensor.enabled={str(SENSOR_MODEL).lower()}",
                "--robot.publish_camera=false",
                f"--robot.record_push_load={str(p.record_push_load).lower()}",
                "--robot.stop_on_sigterm=true",
                "--teleop.type=ppg_random_push",
                f"--teleop.plant={p.plant}",
                f"--teleop.seed={job.seed}",
                f"--teleop.pushes_per_trial={p.pushes_per_trial}",
                f"--teleop.trials={p.trials}",
                f"--dataset.repo_id={job.repo_id}",
                f"--dataset.root={job.root}",
                # One episode per trial, ended by the driver; the time is only a ceiling (30 s a push).
                f"--dataset.num_episodes={p.trials}",
                f"--dataset.fps={RECORDING_FPS}",
                f"--dataset.episode_time_s={30 * (p.pushes_per_trial + 1)}",
                "--dataset.reset_time_s=0",
                "--dataset.single_task=reveal the space behind the leaves",
                "--dataset.push_to_hub=false",
                "--play_sounds=false",
                f'--dataset.depth_encoder.extra_options={{"x265-params": "{DEPTH_X265_PARAMS}"}}',
            ]
        if job.kind == "merge":
            chunks = [self.jobs[n] for n in job.needs]
            return [
                str(self.bin / "lerobot-edit-dataset"),
                f"--new_repo_id={job.repo_id}",
                f"--new_root={job.root}",
                "--operation.type=merge",
                f"--operation.repo_ids=[{', '.join(c.repo_id for c in chunks)}]",
                f"--operation.roots=[{', '.join(str(c.root) for c in chunks)}]",
            ]
        source = self.jobs[job.needs[0]]
        return [
            str(self.bin / "ppg-label"),
            f"--source_repo_id={source.repo_id}",
            f"--source_root={source.root}",
            f"--target_root={job.root}",
            f"--target_repo_id={job.repo_id}",
            f"--rule={job.rule}",
            "--overwrite=true",
        ]

    def _started(self, process: subprocess.Popen) -> None:
        with self._lock:
            self._children.add(process)
            if self._stopping:  # started as the run stopped: it goes too
                os.killpg(process.pid, signal.SIGKILL)

    def make(self, job: Job) -> float:
        """Build ``job``'s dataset from scratch (in a worker thread); returns the minutes it took."""
        if self._stopping:
            raise RuntimeError(f"{job.name}: not started, the run is stopping")
        start = time.perf_counter()
        self._facts.pop(job.name, None)
        shutil.rmtree(job.root, ignore_errors=True)
        log_path = self.logs / f"{job.name}.log"
        log_path.parent.mkdir(parents=True, exist_ok=True)
        if job.kind == "recording":
            done = record_trials(
                self.command(job),
                job.plant.trials,
                log_path,
                lambda k, n: logger.info("  %s: trial %d of %d", job.name, k, n),
                self._started,
            )
            if done != job.plant.trials:
                raise RuntimeError(
                    f"{job.name}: the teleoperator finished {done} of {job.plant.trials} trials; see {log_path}"
                )
        else:
            with log_path.open("w") as log:
                process = subprocess.Popen(
                    self.command(job), stdout=log, stderr=subprocess.STDOUT, start_new_session=True
                )
                self._started(process)
                process.wait()
            if process.returncode != 0:
                tail = log_tail(log_path)
                raise RuntimeError(
                    f"{job.name}: {Path(self.command(job)[0]).name} failed; the end of {log_path}:\n{tail}"
                )
        write_recipe(job)
        write_checksums(job.root)  # over ppg-label's own too, to cover the recipe
        return (time.perf_counter() - start) / 60

    def report(self, job: Job, minutes: float) -> str:
        """A line on what ``job`` made (in the main thread: opening datasets in threads trips tqdm)."""
        facts = self.facts(job)
        asked = f" of {job.plant.trials} asked" if job.kind == "recording" else ""
        return f"made {job.name}: {facts['trials']} trials{asked}, {facts['pushes']} pushes, {minutes:.1f} min"

    # --- the whole run
    def run(self) -> dict[str, dict]:
        """Verify or make every job, ``cfg.workers`` at a time; returns each dataset's facts."""
        pending = dict(self.jobs)
        finished: set[str] = set()
        workers = self.cfg.workers or os.cpu_count() or 1
        with ThreadPoolExecutor(max_workers=workers) as pool:
            running: dict[Future, Job] = {}
            try:
                self._run_jobs(pool, pending, running, finished)
            except BaseException:  # a failed job, Ctrl-C or SIGTERM: stop the other jobs' commands too
                for signum in (signal.SIGINT, signal.SIGTERM):  # a second one would cut the stopping short
                    signal.signal(signum, signal.SIG_IGN)
                self.stop_children()
                pool.shutdown(wait=False, cancel_futures=True)
                raise
        return {name: self.facts(job) for name, job in self.jobs.items()}

    def stop_children(self, grace_s: float = 60.0) -> None:
        """SIGTERM to every command still running, and to what it forked; SIGKILL after ``grace_s``.
        What they leave has no checksums, so the next run makes it again."""
        with self._lock:
            self._stopping = True
            alive = [p for p in self._children if p.poll() is None]
        for signum in (signal.SIGTERM, signal.SIGKILL):
            for process in alive:
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(process.pid, signum)
            deadline = time.monotonic() + grace_s
            while (alive := [p for p in alive if p.poll() is None]) and time.monotonic() < deadline:
                time.sleep(0.2)

    def _run_jobs(self, pool, pending: dict, running: dict, finished: set) -> None:
        """Submit each job once what it needs is finished; wait for one to end; until all are done."""
        retried: set[str] = set()
        while pending or running:
            for name, job in list(pending.items()):
                if all(n in finished for n in job.needs):
                    del pending[name]
                    why = self.is_sound(job)
                    if why is None:
                        self.keep(job)
                        finished.add(name)
                        continue
                    logger.info("%s: %s; making it", name, why)
                    self.rebuilt.add(name)
                    self.unverify_dependents(name)
                    running[pool.submit(self.make, job)] = job
            if not running:
                if pending:
                    raise RuntimeError(f"Jobs wait for jobs that are not in the plan: {sorted(pending)}")
                continue
            done, _ = wait(running, return_when=FIRST_COMPLETED)
            for future in done:
                job = running.pop(future)
                minutes = future.result()  # a failure stops the run here
                wrong = self.wrong_counts(job)
                if wrong and job.name not in retried:  # e.g. a key pressed a frame late: once more
                    logger.warning("%s was made with %s; making it again", job.name, wrong)
                    retried.add(job.name)
                    running[pool.submit(self.make, job)] = job
                    continue
                if wrong:
                    raise RuntimeError(f"{job.name} was made twice with {wrong}; see {self.logs / job.name}.log")
                logger.info(self.report(job, minutes))
                finished.add(job.name)

    def unverify_dependents(self, name: str) -> None:
        """Remove the checksums of everything made from ``name``, which is being made again: a run stopped
        before they are made again too must not find them sound next time."""
        for job in self.jobs.values():
            if name in job.needs:
                (job.root / CHECKSUMS_FILE).unlink(missing_ok=True)
                self.unverify_dependents(job.name)


def check_against_manifest(facts: dict[str, dict], manifest: dict) -> list[Finding]:
    findings, machine = [], machine_description()
    for name, found in facts.items():
        expected = manifest["datasets"].get(name)
        if expected is None:
            findings.append(Finding(name, "manifest entry", "missing", "record it with --write_manifest=true"))
            continue
        findings += compare(name, expected, found, same_machine=made_alike(expected, machine))
    return findings


def _interrupt(signum, frame):
    raise KeyboardInterrupt(f"signal {signum}")


def here() -> str:
    machine = machine_description()
    return f"{machine['cpu']} {machine['cpu_flags']}"


def default_root() -> Path:
    """Where the paper-size datasets go: LeRobot's default home, under the project's repo owner."""
    from lerobot.utils.constants import HF_LEROBOT_HOME

    return Path(HF_LEROBOT_HOME) / REPO_OWNER


@user_errors_exit_cleanly
@draccus.wrap()
def main(cfg: RegenerateConfig) -> None:
    logging.basicConfig(level=logging.INFO, format="%(message)s", force=True)
    if cfg.workers < 0:
        raise ValueError(f"--workers must be 0 (one per core) or more, got {cfg.workers}")
    signal.signal(signal.SIGTERM, _interrupt)  # as Ctrl-C: the jobs' commands are stopped too
    root = Path(cfg.root) if cfg.root else default_root()
    manifest_path = Path(cfg.manifest) if cfg.manifest else MANIFESTS / f"{cfg.plan}.json"
    manifest = load_manifest(manifest_path)
    regeneration = Regeneration(cfg, root, Path(cfg.bin_dir) if cfg.bin_dir else Path(sys.executable).parent)
    start = time.perf_counter()
    try:
        facts = regeneration.run()
    except KeyboardInterrupt:
        logger.error("Stopped. The datasets finished so far are kept; run the same command again to go on.")
        raise SystemExit(130) from None
    logger.info(
        "All %d datasets of the %s plan in %s (%.1f min)",
        len(facts),
        cfg.plan,
        root,
        (time.perf_counter() - start) / 60,
    )
    if cfg.write_manifest:
        machine = machine_description()
        manifest["datasets"].update({name: {**found, "made_on": machine} for name, found in facts.items()})
        save_manifest(manifest_path, manifest)
        logger.info("Wrote %d datasets into %s", len(facts), manifest_path)
        return
    findings = check_against_manifest(facts, manifest)
    makers = {f"{m['cpu']} {m['cpu_flags']}" for e in manifest["datasets"].values() if (m := e.get("made_on"))}
    logger.info("Against %s (made on %s; this machine: %s):", manifest_path, ", ".join(sorted(makers)) or "?", here())
    for line in summary_lines(findings):
        logger.info("  %s", line)
    bad = [f for f in findings if not f.ok]
    if bad:
        raise SystemExit(f"{len(bad)} of {len(findings)} checks against {manifest_path} failed: {bad[0]}")


if __name__ == "__main__":
    main()
