"""``ppg-benchmark``: the paper's online experiments in simulation, every method side by side.

- single push (Table 2): the first push on fresh plants, ``single_step_trials`` per method and plant;
- exploration (Fig. 5): ``trials`` trials of ``steps`` pushes per setting (vines base, sparse, separated;
  Dracaena base), cumulative revealed area with 95% bootstrap CIs;
- targeted revealing (Fig. 6): as exploration on the vines, counting only the space inside ``target_rect``.

Writes ``results.md`` (the tables), ``results.json`` (every trial; ``trials.jsonl`` grows as they
finish), ``exploration.png``, ``targeted.png`` and ``trial_strip.png`` (one SRPNet trial, push by push;
``trial.rrd`` for rerun with the ``[viz]`` extra) to ``output_dir``. SRPNet comes from the project's checkpoints by default:

    ppg-benchmark --output_dir=outputs/benchmark
"""

import json
import logging
import multiprocessing
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import draccus
import numpy as np
import torch
from lerobot_policy_srpnet import PRETRAINED_DIR
from tqdm import tqdm

from ppg_lerobot.allocator import keep_freed_memory
from ppg_lerobot.baselines import baseline_chooser, baseline_names
from ppg_lerobot.cli import user_errors_exit_cleanly
from ppg_lerobot.online_learning import OnlineLearning
from ppg_lerobot.planner import PushChooser, RevisitDiscount
from ppg_lerobot.plants import get_plant, plant_setup
from ppg_lerobot.precision import check_precision
from ppg_lerobot.scorers import BlendedScorer, EnsembleScorer
from ppg_lerobot.sim import SimConfig
from ppg_lerobot.trials import Setting, TrialRunner, TrialStep
from ppg_lerobot.visualize import save_trial_rerun, save_trial_strip

from .average_precision import load_policy
from .benchmark_figures import write_figures
from .benchmark_log import TRIALS_FILE, finished_trials, job_key
from .benchmark_methods import (
    BENCHMARK_METHODS,
    COMPARED_WITH,
    DEFAULT_METHODS,
    EXPLORATION_METHODS,
    SCORING_OF,
    SINGLE_STEP_METHODS,
    SRPNET_ENSEMBLE,
    SRPNET_EXPECTED,
    SRPNET_FEEDBACK,
    SRPNET_GENTLE,
    SRPNET_ONLINE,
    SRPNET_PRIOR,
    SRPNET_VARIANTS,
    TARGETED_METHODS,
)
from .benchmark_stats import calibration, fruitless_pushes, paired_differences, plant_loads
from .checkpoints import SRPNET, SRPNET_NO_IMAGE, checkpoint_paths, fast_networks, planning_precision
from .results_markdown import results_table

logger = logging.getLogger(__name__)


@dataclass
class BenchmarkConfig:
    output_dir: str = "outputs/benchmark"
    # SRPNet checkpoints in place of the plants' defaults (the project's own): each one's config names its
    # plant, and one without image inputs serves srpnet_no_image
    checkpoints: list[str] = field(default_factory=list)
    # The plants' default SRPNets: standard (the vines' 200 px network), fast (narrower ones that plan
    # about 3x faster in float32), or auto: fast where the CPU computes bfloat16 slowly (no AVX-512 BF16 / AMX)
    networks: str = "auto"
    # Every SRPNet's planning precision (auto | float32 | bfloat16); None: each checkpoint's own (auto:
    # bfloat16 where the CPU runs it natively). A run goes on only in the precision it began in
    precision: str | None = None
    methods: list[str] = field(default_factory=lambda: list(DEFAULT_METHODS))
    settings: list[str] = field(
        default_factory=lambda: ["vines/base", "vines/sparse", "vines/separated", "dracaena/base"]
    )
    single_step_plants: list[str] = field(default_factory=lambda: ["vines", "dracaena"])
    single_step_trials: int = 20
    trials: int = 10
    steps: int = 10
    targeted_setting: str = "vines/base"
    targeted_trials: int = 10
    targeted_steps: int = 10
    target_rect: list[float] = field(default_factory=lambda: [-0.10, 0.10, -0.05, 0.15])  # m
    planner: str = "cem"  # cem | exhaustive
    # Every PPG method's scores of pushes starting within revisit_radius_m of an earlier push of the trial,
    # times revisit_discount (1: the paper's planner; ppg_lerobot.planner.RevisitDiscount). None: each
    # SRPNet checkpoint's own (chosen on validation seeds) and the paper's for the hand-crafted models
    revisit_discount: float | None = None
    revisit_radius_m: float | None = None
    # true: learn that discount from the trial's own pushes (RevisitDiscount.from_trial); None: each SRPNet
    # checkpoint's own, false for the hand-crafted models. srpnet_feedback always learns it
    revisit_from_trial: bool | None = None
    # srpnet_prior: the image-blind SRPNet's share of the blended score (the full SRPNet's is 1 - it)
    prior_weight: float = 0.5
    # srpnet_gentle: the force budget (N) its planner keeps under, by the plant's force model; 300 N kept
    # the most area of 80-1000 N on the Dracaena's validation seeds (pretrained/gentle_tradeoff_val.json)
    force_budget_n: float = 300.0
    # srpnet_ensemble: more SRPNets of a plant (other training seeds or resamples), planned with its
    # SRPNet as one ensemble scored by the members' mean less ensemble_pessimism standard deviations
    ensemble_checkpoints: list[str] = field(default_factory=list)
    ensemble_pessimism: float = 1.0
    # srpnet_online: Adam steps at online_lr on the trial's pushes after each push (SRPNetConfig.online_steps)
    online_steps: int = 3
    online_lr: float = 1e-4
    seed: int = 90000  # first scene seed; trial i uses seed + i on every method (training used < 10000)
    workers: int = 2  # processes; each runs torch on one thread
    # What every scene shares (--sim.size for smaller scenes, camera, timeline, the sensor model); the
    # plant, variant and seed come from the settings and the trial. Methods see the sensed frames; the
    # revealed area is measured on the exact ones (--sim.sensor.enabled=false: both exact).
    sim: SimConfig = field(default_factory=SimConfig)
    # Pictures of the first trial of the first setting by trial_strip_method (one of --methods; None: the
    # SRPNet, where it runs): trial_strip.png (and, with the [viz] extra, trial.rrd for rerun)
    trial_strip: bool = True
    trial_strip_method: str | None = None
    # Start again even if output_dir holds finished trials (by default a rerun skips them)
    overwrite: bool = False


@dataclass
class Job:
    experiment: str  # single_step | exploration | targeted
    setting: Setting
    method: str
    seed: int
    steps: int
    pictures: bool = False  # keep every push of the trial, with SRPNet's predicted reveal, for trial_strip.png


@dataclass
class TrialPictures:
    """A trial push by push, as ``save_trial_strip`` draws it."""

    method: str  # the planner's name
    steps: list[TrialStep] = field(default_factory=list)
    predicted: list[np.ndarray | None] = field(default_factory=list)
    threshold: float = 0.5


def setting_of(cfg: BenchmarkConfig, name: str, target_rect: list[float] | None = None) -> Setting:
    """``plant/variant`` (or ``plant``: its base variant) on the shared scene settings."""
    plant, _, variant = name.partition("/")
    try:
        return Setting(replace(cfg.sim, plant=plant, variant=variant or "base"), target_rect)
    except ValueError as err:
        raise ValueError(f"Setting {name!r}: {err} (write plant/variant, e.g. vines/sparse)") from None


PAPER_PLANNER = RevisitDiscount()  # no discount


def revisit_of(cfg: BenchmarkConfig, default: RevisitDiscount = PAPER_PLANNER) -> RevisitDiscount:
    """The benchmark's revisit discount, where it sets one, over ``default``."""
    factor = default.factor if cfg.revisit_discount is None else cfg.revisit_discount
    radius = default.radius_m if cfg.revisit_radius_m is None else cfg.revisit_radius_m
    return RevisitDiscount(
        factor, radius, default.from_trial if cfg.revisit_from_trial is None else cfg.revisit_from_trial
    )


def jobs_of(cfg: BenchmarkConfig) -> list[Job]:
    revisit_of(cfg)  # a bad discount or radius fails before any trial runs
    fast_networks(cfg.networks)
    if cfg.precision is not None:
        check_precision(cfg.precision)
    if not 0.0 <= cfg.prior_weight <= 1.0:
        raise ValueError(
            f"prior_weight is the image-blind model's share of the score: give it in [0, 1], not {cfg.prior_weight}"
        )
    OnlineLearning(cfg.online_steps, cfg.online_lr)  # bad settings fail here too
    if SRPNET_ONLINE in cfg.methods and cfg.online_steps == 0:
        raise ValueError("srpnet_online with --online_steps=0 would be srpnet: give it 1 or more steps")
    unknown = [m for m in cfg.methods if m not in BENCHMARK_METHODS]
    if unknown:
        raise ValueError(f"Unknown methods {unknown}; choose from {list(BENCHMARK_METHODS)}")
    jobs = []

    def add(experiment, setting, methods, trials, steps):
        for i in range(trials):
            jobs.extend(Job(experiment, setting, m, cfg.seed + i, steps) for m in methods if m in cfg.methods)

    for plant in cfg.single_step_plants:
        add("single_step", setting_of(cfg, plant), SINGLE_STEP_METHODS, cfg.single_step_trials, 1)
    for name in cfg.settings:
        add("exploration", setting_of(cfg, name), EXPLORATION_METHODS, cfg.trials, cfg.steps)
    if cfg.targeted_trials:
        targeted = setting_of(cfg, cfg.targeted_setting, cfg.target_rect)
        add("targeted", targeted, TARGETED_METHODS, cfg.targeted_trials, cfg.targeted_steps)
    exploring = [m for m in cfg.methods if m in EXPLORATION_METHODS]  # the strip's trial is an exploration one
    if cfg.trial_strip_method not in (None, *exploring):
        raise ValueError(
            f"trial_strip_method {cfg.trial_strip_method!r} is not one of the exploring --methods {exploring}: "
            "add it to --methods, or name one of them"
        )
    if cfg.trial_strip:  # the strip's trial keeps its pushes as it runs, so it need not run twice
        first, method = (cfg.settings[0] if cfg.settings else None), cfg.trial_strip_method or SRPNET
        for job in jobs:
            if (job.experiment, job.setting.name, job.method, job.seed) == ("exploration", first, method, cfg.seed):
                job.pictures = True
    return jobs


class MethodBook:
    """Builds each method once per plant, in the worker process."""

    def __init__(self, cfg: BenchmarkConfig):
        self.cfg, self.methods, self.policies = cfg, {}, {}
        self.checkpoints = checkpoint_paths(cfg.checkpoints)
        self.fast = fast_networks(cfg.networks)

    def get(self, plant: str, method: str) -> PushChooser:
        key = (plant, method)
        if key not in self.methods:
            self.methods[key] = self._build(plant, method)
        return self.methods[key]

    def checkpoint(self, plant: str, method: str) -> Path:
        method = SRPNET if method in SRPNET_VARIANTS else method
        if (plant, method) in self.checkpoints:
            return self.checkpoints[(plant, method)]
        default = get_plant(plant).default_checkpoint(method, self.fast)
        if default is None:
            raise ValueError(f"The {plant} plant has no default {method} checkpoint; pass --checkpoints=[<dir>]")
        return PRETRAINED_DIR / default

    def _build(self, plant: str, method: str) -> PushChooser:
        cfg = self.cfg
        if method in baseline_names():
            return baseline_chooser(method, plant_setup(plant), planner=cfg.planner, revisit=revisit_of(cfg))
        policy = self.policy(plant, method)
        if method == SRPNET_PRIOR:
            prior = self.policy(plant, SRPNET_NO_IMAGE).reveal_model()
            blend = BlendedScorer([policy.reveal_model(), prior], [1 - cfg.prior_weight, cfg.prior_weight])
            chooser = policy.push_chooser(SRPNET, blend)
            chooser.name += f", {cfg.prior_weight:g} image-blind"
            return chooser
        if method == SRPNET_ENSEMBLE:
            members = [policy, *self.ensemble_members(plant, policy.config.scoring)]
            ensemble = EnsembleScorer([m.reveal_model() for m in members], cfg.ensemble_pessimism)
            chooser = policy.push_chooser(SRPNET, ensemble)
            chooser.name += f", ensemble of {len(members)} less {cfg.ensemble_pessimism:g} sd"
            return chooser
        chooser = policy.push_chooser(SRPNET)
        if method == SRPNET_EXPECTED:
            chooser.name += ", expected area"
        return chooser

    def ensemble_members(self, plant: str, scoring: str) -> list:
        """The ensemble's other SRPNets of ``plant``, planned as its SRPNet is."""
        members = []
        for path in self.cfg.ensemble_checkpoints:
            member = load_policy(Path(path), self.cfg.precision)
            if member.config.plant == plant:
                member.config.planner, member.config.scoring = self.cfg.planner, scoring
                members.append(member)
        if not members:
            raise ValueError(
                f"srpnet_ensemble on {plant} needs more SRPNets of it: --ensemble_checkpoints=[<dir>, ...] "
                "(other training seeds of its SRPNet)"
            )
        return members

    def policy(self, plant: str, method: str):
        """The method's SRPNet, with the benchmark's planner settings (loaded once)."""
        if (plant, method) not in self.policies:
            self.policies[(plant, method)] = self._load_policy(plant, method)
        return self.policies[(plant, method)]

    def _load_policy(self, plant: str, method: str):
        cfg, path = self.cfg, self.checkpoint(plant, method)
        policy = load_policy(path, cfg.precision)
        if policy.config.plant != plant:
            raise ValueError(f"{path} is an SRPNet for {policy.config.plant}, not {plant}")
        own_scoring = policy.config.scoring
        policy.config.planner, policy.config.scoring = cfg.planner, SCORING_OF.get(method, own_scoring)
        revisit = revisit_of(cfg, policy.config.revisit)
        policy.config.revisit_discount, policy.config.revisit_radius_m = revisit.factor, revisit.radius_m
        policy.config.revisit_from_trial = revisit.from_trial or method == SRPNET_FEEDBACK
        if policy.config.scoring != own_scoring or method in (SRPNET_PRIOR, SRPNET_ENSEMBLE):
            policy.config.predicted_area_scale = 1.0  # the scale was fitted to the checkpoint's own scores
        if method == SRPNET_GENTLE:
            policy.config.force_budget_n = cfg.force_budget_n
        if method == SRPNET_ONLINE:
            policy.config.online_steps, policy.config.online_lr = cfg.online_steps, cfg.online_lr
        return policy


def srpnet_checkpoints(cfg: BenchmarkConfig, jobs: list[Job]) -> set[Path]:
    """Every SRPNet checkpoint the jobs plan with."""
    book = MethodBook(cfg)
    paths = {Path(p) for p in cfg.ensemble_checkpoints} if SRPNET_ENSEMBLE in cfg.methods else set()
    for job in jobs:
        if job.method not in baseline_names():
            paths.add(book.checkpoint(job.setting.plant, job.method))
        if job.method == SRPNET_PRIOR:
            paths.add(book.checkpoint(job.setting.plant, SRPNET_NO_IMAGE))
    return paths


_worker: tuple[MethodBook, TrialRunner] | None = None


def _init_worker(cfg: BenchmarkConfig) -> None:
    global _worker
    torch.set_num_threads(1)
    keep_freed_memory()  # a vines CEM step spent a third of its CPU in page faults (ppg_lerobot.allocator)
    logging.getLogger().setLevel(logging.WARNING)
    _worker = (MethodBook(cfg), TrialRunner())


def run_trial(book: MethodBook, runner: TrialRunner, job: Job) -> tuple[dict, TrialPictures | None]:
    """One trial's record; with its pictures where the job asks for them."""
    method = book.get(job.setting.plant, job.method)
    rule = plant_setup(job.setting.plant).label_rule
    pictures, keep = None, None
    if job.pictures:  # a baseline's strip has no predicted reveal
        policy = None if job.method in baseline_names() else book.policy(job.setting.plant, job.method)
        pictures = TrialPictures(method.name)
        if policy is not None:
            pictures.threshold = policy.config.reveal_threshold

        def keep(step: TrialStep) -> None:
            pictures.steps.append(step)
            if policy is not None:
                pictures.predicted.append(policy.predicted_reveal(step.before, step.push))

    with torch.inference_mode():
        trial = runner.run(job.setting, method, job.seed, job.steps, rule, on_step=keep)
    return {**asdict(trial), "key": job.method}, pictures


def _run(job: Job) -> tuple[str, dict, TrialPictures | None]:
    return job.experiment, *run_trial(*_worker, job)


def spread_plants(jobs: list[Job], workers: int) -> list[Job]:
    """The jobs in an order where the trials that run at once are on different plants: each plant is built
    and settled once (a worker meeting it again restores it, or loads it from the settled-scene cache),
    not by every worker at the same moment."""
    by_plant: dict[tuple, list[Job]] = {}
    for job in jobs:
        by_plant.setdefault((job.experiment, job.setting.name, job.seed), []).append(job)
    plants = list(by_plant.values())
    ordered, at_once = [], max(1, workers)
    for start in range(0, len(plants), at_once):
        block = plants[start : start + at_once]
        for i in range(max(len(p) for p in block)):
            ordered.extend(p[i] for p in block if i < len(p))
    return ordered


def run_benchmark(cfg: BenchmarkConfig) -> dict:
    jobs = jobs_of(cfg)
    out = Path(cfg.output_dir)
    out.mkdir(parents=True, exist_ok=True)
    trials: dict[str, list[dict]] = {"single_step": [], "exploration": [], "targeted": []}
    done = set()
    precision = planning_precision(srpnet_checkpoints(cfg, jobs), cfg.precision)
    for record in finished_trials(out, cfg, precision):
        experiment = record.pop("experiment")
        trials[experiment].append(record)
        done.add(job_key(experiment, record["setting"], record["key"], record["seed"], len(record["revealed_cm2"]) - 1))
    todo = [j for j in jobs if job_key(j.experiment, j.setting.name, j.method, j.seed, j.steps) not in done]
    if done:
        logger.info(
            "Resuming %s: %d of %d trials finished before, %d to run", out, len(jobs) - len(todo), len(jobs), len(todo)
        )
    todo = spread_plants(todo, cfg.workers)
    context = multiprocessing.get_context("spawn")  # MuJoCo's EGL renderer does not survive fork
    log = out / TRIALS_FILE  # every finished trial at once, so an interrupted run keeps them
    pictures = None
    with context.Pool(cfg.workers, initializer=_init_worker, initargs=(cfg,)) as pool, log.open("a") as sink:
        for experiment, trial, kept in tqdm(
            pool.imap_unordered(_run, todo), total=len(todo), desc="trials", unit="trial"
        ):
            if kept is not None:
                pictures = kept
            trials[experiment].append(trial)
            sink.write(json.dumps({"experiment": experiment, **trial}) + "\n")
            sink.flush()
    order = {name: i for i, name in enumerate(dict.fromkeys(job.setting.name for job in jobs))}
    for records in trials.values():  # settings in the order asked for, then method and seed
        records.sort(key=lambda t: (order[t["setting"]], t["key"], t["seed"]))
    summary = {
        "config": asdict(cfg),
        "fast_networks": fast_networks(cfg.networks),
        "planning_precision": precision,
        "paired_differences": paired_differences(trials, COMPARED_WITH),
        "calibration": calibration(trials),
        "fruitless_pushes": fruitless_pushes(trials),
        "plant_load": plant_loads(trials),
        "trials": trials,
    }
    (out / "results.json").write_text(json.dumps(summary, indent=1))
    (out / "results.md").write_text(results_table(trials, COMPARED_WITH))
    write_figures(out, trials)
    picture_job = next((job for job in jobs if job.pictures), None)
    if picture_job is not None:
        write_trial_pictures(out, picture_job, pictures or rerun_for_pictures(cfg, picture_job))
    return summary


def rerun_for_pictures(cfg: BenchmarkConfig, job: Job) -> TrialPictures:
    """The pictures of a trial that finished in an earlier run (which this one resumed): run it again."""
    logger.info("Running trial %s/%s/%d again for its pictures", job.setting.name, job.method, job.seed)
    runner = TrialRunner()
    try:
        return run_trial(MethodBook(cfg), runner, job)[1]
    finally:
        runner.close()


def write_trial_pictures(out: Path, job: Job, pictures: TrialPictures) -> Path:
    """The trial push by push: before and after each push, the push, SRPNet's predicted reveal and C_t."""
    wmap = plant_setup(job.setting.plant).workspace_map
    kept = (pictures.steps, pictures.predicted or None, pictures.threshold)
    strip = save_trial_strip(out / "trial_strip.png", wmap, *kept)
    logger.info("Trial strip (%s, seed %d, %s): %s", job.setting.name, job.seed, pictures.method, strip)
    try:
        logger.info("Rerun recording of the same trial: %s", save_trial_rerun(out / "trial.rrd", wmap, *kept))
    except ImportError as err:
        logger.info("No rerun recording: %s", err)
    return strip


@user_errors_exit_cleanly
@draccus.wrap()
def main(cfg: BenchmarkConfig) -> None:
    logging.basicConfig(level=logging.INFO, format="%(message)s", force=True)
    run_benchmark(cfg)
    print((Path(cfg.output_dir) / "results.md").read_text())


if __name__ == "__main__":
    main()
