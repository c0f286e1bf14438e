"""``ppg-table1-campaign``: Table 1 over several sessions. It verifies (or regenerates) the paper-size
datasets, then trains only the cells whose committed result file is missing, one ``ppg-srpnet-ablation``
run per label rule x variant x training seed, each to a plateau (early stopping on val AP under a cap), and
writes each cell's result into ``pretrained/table1/campaign/`` the moment it finishes, ready to commit.

    ppg-table1-campaign                                    # every missing cell, a cell per core
    ppg-table1-campaign --rules='[dracaena]' --dry_run=true   # which cells are there and which are missing
    ppg-table1-campaign --stop_after_min=120               # start no new cell after two hours
    ppg-table1-campaign --end_within_min=170               # start only cells expected to end within 170 min
    ppg-table1-campaign --rules='[vines_5cm]' &            # a second campaign beside the first: it leaves
                                                           # every cell the first is training to it

A killed campaign leaves no result file half-written (each is written whole, then renamed into place); a
cell it cut goes on next time from its last validation (its training state is kept in ``--work_dir``), or
is trained afresh where that is gone. A vines cell can take longer than a session. Every cell trains in
float32 (``--precision``), whatever the CPU, so that a column never mixes precisions.
"""

import fcntl
import json
import logging
import os
import shlex
import subprocess
import sys
import time
from concurrent.futures import FIRST_COMPLETED, ThreadPoolExecutor, wait
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import draccus
from lerobot_policy_srpnet import PRETRAINED_DIR
from ppg_datasets.dataset_plans import PLANS
from ppg_datasets.regenerate import default_root

from ppg_lerobot.cli import user_errors_exit_cleanly
from ppg_lerobot.integrity import written_whole
from ppg_lerobot.precision import AUTO, PRECISIONS, resolve_precision
from ppg_lerobot.training import TrainSettings, saved_progress

from .ablation import ABLATIONS, ablation_table, by_column
from .experiment import ModelArgs

logger = logging.getLogger(__name__)

PLAN = "paper"
MAIN_VARIANTS = ("full", "no_action", "no_image")  # the rows that need several seeds to compare
RESULTS_DIR = PRETRAINED_DIR / "table1" / "campaign"  # committed, one file per cell
TAG = "table1-campaign"  # the generated block of docs/training.md (scripts/ablation_table.py --campaign)


@dataclass
class CampaignConfig:
    rules: list[str] = field(default_factory=lambda: [r for p in PLANS[PLAN] for r in p.rules])
    # The network size validation favoured per rule: the 200 px crop for the vines (pretrained/README.md)
    presets: dict[str, str] = field(
        default_factory=lambda: {"vines_all": "cpu_200px", "vines_5cm": "cpu_200px", "dracaena": "cpu"}
    )
    seeds: int = 3  # training seeds 0.. of full, no action and no image
    other_seeds: int = 1  # of the other ablations (no RGB, no height, no flips, no jitter)
    # Every cell trains so, to a plateau: stopped after `patience` validations without a better val AP,
    # at most `steps`; the seed is the cell's
    train: TrainSettings = field(default_factory=lambda: TrainSettings(steps=6000, eval_every=200, patience=5))
    model: ModelArgs = field(default_factory=ModelArgs)  # overrides on top of the rule's preset (tests: tiny)
    # every cell in one precision, so that seeds and sessions compare (auto would train bfloat16 on an AMX
    # machine, float32 on others, and mix the two in a column)
    precision: str = "float32"
    jobs: int = 0  # cells trained at a time, one thread each; 0: one per core
    stop_after_min: float = 0.0  # start no new cell after this many minutes; 0: no limit
    # start a cell only if it is expected to end within this many minutes of the campaign's start, by the
    # longest committed cell of its rule and network (a cell with none is started while time is left); 0: no limit
    end_within_min: float = 0.0
    verify_datasets: bool = True  # run ppg-regenerate-datasets first (verifies, or makes what is missing)
    data_root: str | None = None  # default: $HF_LEROBOT_HOME/ppg_lerobot, where ppg-regenerate-datasets puts them
    results_dir: str | None = None  # default: policies/lerobot_policy_srpnet/pretrained/table1/campaign
    # each cell's run (checkpoint, log, training state); default: $HF_LEROBOT_HOME/ppg_lerobot/table1_runs,
    # beside the datasets, so that a cell a session cut goes on next session if the machine is kept
    work_dir: str | None = None
    bin_dir: str | None = None  # where ppg-srpnet-ablation is; default: beside this Python
    dry_run: bool = False  # only list the cells, done and missing

    def __post_init__(self):
        known = [r for p in PLANS[PLAN] for r in p.rules]
        if unknown := sorted(set(self.rules) - set(known)):
            raise ValueError(f"Unknown rules {unknown}: give some of {known}")
        if missing := sorted(set(self.rules) - set(self.presets)):
            raise ValueError(f"No network size for {missing}: add --presets='{{{missing[0]}: cpu}}'")
        if self.stop_after_min < 0 or self.end_within_min < 0:
            raise ValueError("Give --stop_after_min and --end_within_min >= 0 (0: no limit)")
        if self.precision not in PRECISIONS:
            raise ValueError(f"Give --precision one of {list(PRECISIONS)}: every cell is trained in it")
        if self.model.precision is not None:
            raise ValueError(f"Give the cells' precision as --precision={self.model.precision}, not --model.precision")
        if self.seeds < 1 or self.other_seeds < 0 or self.train.patience < 1:
            raise ValueError("Give --seeds >= 1, --other_seeds >= 0 and --train.patience >= 1 (a plateau to stop at)")

    def cell_settings(self, cell: "Cell") -> dict:
        """What a cell is trained with, as ppg-srpnet-ablation records it in results.json's ``settings``."""
        model = {**self.model.overrides(), "preset": cell.preset}
        return {"train": asdict(replace(self.train, seed=cell.seed)), "model": model}


@dataclass(frozen=True)
class Cell:
    rule: str
    variant: str
    seed: int
    preset: str

    @property
    def name(self) -> str:
        return f"{self.rule}_{self.preset}_{self.variant}_seed{self.seed}"


def planned_cells(cfg: CampaignConfig) -> list[Cell]:
    """Every cell of the table: full, no action and no image first, every seed of them (the comparison
    the seeds are for), then the other ablations."""
    cells = []
    for variant in ABLATIONS:
        seeds = cfg.seeds if variant in MAIN_VARIANTS else cfg.other_seeds
        cells += [Cell(r, variant, s, cfg.presets[r]) for s in range(seeds) for r in cfg.rules]
    return sorted(cells, key=lambda c: (c.variant not in MAIN_VARIANTS, c.seed))


def is_done(cell: Cell, results_dir: Path, cfg: CampaignConfig) -> bool:
    """The cell's committed result exists and was trained as this campaign trains, in its precision."""
    path = results_dir / f"{cell.name}.json"
    if not path.is_file():
        return False
    summary = json.loads(path.read_text())
    settings = summary["settings"]
    model = {k: v for k, v in settings["model"].items() if k != "precision"}  # checked as trained, below
    trained_in = summary["results"][cell.variant]["dtype"]
    return {**settings, "model": model} == cfg.cell_settings(cell) and trained_in == cfg.precision


def precision_flags(cfg: CampaignConfig) -> list[str]:
    """The cells' precision as a flag, only where this machine's auto would pick another: the flag is part
    of the network config a training state is made by, so always passing it would orphan the states that
    the campaign saved before it had the flag."""
    if resolve_precision(AUTO, "cpu") == PRECISIONS[cfg.precision]:
        return []
    return [f"--model.precision={cfg.precision}"]


def dataset_of(rule: str) -> str:
    return next(p.labelled_name(PLAN, rule) for p in PLANS[PLAN] if rule in p.rules)


def cell_run_dir(cell: Cell, cfg: CampaignConfig) -> Path:
    """Where a cell's run goes; its log, with the training's progress bar, is beside it."""
    return (Path(cfg.work_dir) if cfg.work_dir else default_root() / "table1_runs") / cell.name


def train_cell(cell: Cell, cfg: CampaignConfig, data_root: Path, results_dir: Path, bin_dir: Path) -> dict:
    """One ppg-srpnet-ablation run of one variant; its results.json, with the wall time, into results_dir."""
    out = cell_run_dir(cell, cfg)
    out.mkdir(parents=True, exist_ok=True)
    (out / "results.json").unlink(missing_ok=True)  # a killed run's leftovers are not this run's
    dataset = dataset_of(cell.rule)
    settings = cfg.cell_settings(cell)
    flags = [f"--{group}.{k}={json.dumps(v)}" for group, values in settings.items() for k, v in values.items()]
    command = [
        str(bin_dir / "ppg-srpnet-ablation"),
        f"--dataset.root={data_root / dataset}",
        f"--dataset.repo_id=ppg_lerobot/{dataset}",
        f"--output_dir={out}",
        f"--variants=[{cell.variant}]",
        *flags,
        *precision_flags(cfg),
        "--threads=1",
        "--resume=true",  # a cell cut by the end of a session goes on from its last validation
        "--figure_pushes=0",
    ]
    start = time.perf_counter()
    with open(out.with_suffix(".log"), "a") as log:  # appended: a resumed cell keeps its earlier sessions' log
        log.write(f"\n=== {time.strftime('%Y-%m-%d %H:%M:%S')}: {shlex.join(command)}\n")
        log.flush()
        done = subprocess.run(command, stdout=log, stderr=subprocess.STDOUT, check=False)
    if done.returncode != 0:
        raise RuntimeError(f"{cell.name}: ppg-srpnet-ablation exited {done.returncode}; see {out.with_suffix('.log')}")
    summary = json.loads((out / "results.json").read_text())
    result = summary["results"][cell.variant]
    summary["campaign"] = {
        "cell": asdict(cell),
        # this session's, and the training of the sessions before that it resumed from
        "wall_seconds": time.perf_counter() - start + result["earlier_sessions_seconds"],
        "sessions": result["sessions"],
    }
    with written_whole(results_dir / f"{cell.name}.json") as partial:
        partial.write_text(json.dumps(summary, indent=2) + "\n")
    return summary


def claim(cell: Cell, cfg: CampaignConfig):
    """A lock on the cell for as long as the returned file is open; None when another campaign holds it."""
    lock_path = cell_run_dir(cell, cfg).with_suffix(".lock")
    lock_path.parent.mkdir(parents=True, exist_ok=True)
    lock = open(lock_path, "w")
    try:
        fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)  # released by the kernel when a killed campaign dies
    except BlockingIOError:
        lock.close()
        return None
    return lock


def progress_line(cell: Cell, cfg: CampaignConfig) -> str:
    """Where a missing cell stands: how far its saved training state got, if it has one."""
    progress = saved_progress(cell_run_dir(cell, cfg) / f"{cell.variant}.training_state.pt")
    if progress is None:
        return "missing"
    return (
        f"missing; its training state is at step {progress['step']}, best val AP "
        f"{100 * progress['best_val_ap']:.1f} at step {progress['best_step']}, "
        f"{progress['wall_seconds'] / 60:.0f} min over {progress['sessions']} session(s)"
    )


def expected_minutes(cell: Cell, results_dir: Path) -> float | None:
    """The longest wall time of the committed cells of ``cell``'s rule and network; None when there are none."""
    walls = []
    for path in results_dir.glob("*.json"):
        campaign = json.loads(path.read_text()).get("campaign", {})
        if (campaign.get("cell", {}).get("rule"), campaign.get("cell", {}).get("preset")) == (cell.rule, cell.preset):
            walls.append(campaign["wall_seconds"] / 60)
    return max(walls, default=None)


def may_start(cell: Cell, elapsed_min: float, cfg: CampaignConfig, results_dir: Path) -> bool:
    """Whether the session's budget lets ``cell`` start ``elapsed_min`` into the campaign."""
    if cfg.stop_after_min and elapsed_min > cfg.stop_after_min:
        return False
    if not cfg.end_within_min:
        return True
    expected = expected_minutes(cell, results_dir) or 0.0
    return elapsed_min + expected <= cfg.end_within_min


def cell_line(cell: Cell, summary: dict) -> str:
    result = summary["results"][cell.variant]
    return (
        f"{cell.name}: val AP {100 * result['val_ap']:.1f}, test AP {100 * result['test_ap']:.1f}, "
        f"best step {result['best_step']} of {result['steps_run']}, "
        f"{'plateaued' if result['plateaued'] else 'not plateaued'}, {summary['campaign']['wall_seconds'] / 60:.1f} min"
    )


def campaign_block(summaries: list[dict]) -> str:
    """Table 1 from the campaign's cells, beside the paper's, then a row per cell: how it trained."""
    if not summaries:
        return "No cell of the campaign is committed yet: run `ppg-table1-campaign`."
    lines = [ablation_table(by_column(summaries), with_paper=True), "Each cell's run:", ""]
    lines += [
        "| cell | steps | best step | val AP | test AP | plateaued | wall (min) | sessions |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for summary in summaries:
        cell = Cell(**summary["campaign"]["cell"])
        result = summary["results"][cell.variant]
        lines.append(
            f"| {cell.name} | {result['steps_run']} | {result['best_step']} | {100 * result['val_ap']:.1f} | "
            f"{100 * result['test_ap']:.1f} | {'yes' if result['plateaued'] else 'no'} | "
            f"{summary['campaign']['wall_seconds'] / 60:.1f} | {summary['campaign'].get('sessions', 1)} |"
        )
    return "\n".join(lines)


def run_campaign(cfg: CampaignConfig) -> list[Cell]:
    """Train the missing cells; the cells left missing (none when the table is complete)."""
    results_dir = Path(cfg.results_dir) if cfg.results_dir else RESULTS_DIR
    data_root = Path(cfg.data_root) if cfg.data_root else default_root()
    bin_dir = Path(cfg.bin_dir) if cfg.bin_dir else Path(sys.executable).parent
    cells = planned_cells(cfg)
    missing = [c for c in cells if not is_done(c, results_dir, cfg)]
    print(f"Table 1: {len(cells) - len(missing)} of {len(cells)} cells done; {len(missing)} to train")
    if cfg.dry_run:
        for cell in cells:
            print(f"  {cell.name}: {progress_line(cell, cfg) if cell in missing else 'done'}")
        return missing
    if not missing:
        return []
    if cfg.verify_datasets:
        plants = sorted({p.plant for p in PLANS[PLAN] for c in missing if c.rule in p.rules})
        regenerate = [str(bin_dir / "ppg-regenerate-datasets"), f"--plants=[{', '.join(plants)}]"]
        if cfg.data_root:
            regenerate.append(f"--root={data_root}")
        subprocess.run(regenerate, check=True)
    results_dir.mkdir(parents=True, exist_ok=True)
    start, jobs = time.monotonic(), cfg.jobs or os.cpu_count() or 1
    queue, running, locks, finished = list(missing), {}, {}, 0
    with ThreadPoolExecutor(jobs) as pool:
        while queue or running:
            elapsed_min = (time.monotonic() - start) / 60
            while len(running) < jobs:
                startable = [c for c in queue if may_start(c, elapsed_min, cfg, results_dir)]
                if not startable:
                    break
                cell = startable[0]
                queue.remove(cell)
                if (lock := claim(cell, cfg)) is None:
                    print(f"{cell.name}: another campaign is training it; left to that one", flush=True)
                    continue
                locks[cell] = lock
                progress = cell_run_dir(cell, cfg).with_suffix(".log")
                expected = expected_minutes(cell, results_dir)
                about = f"; its committed twins took up to {expected:.0f} min" if expected else ""
                print(
                    f"[{finished + len(running) + 1}/{len(missing)}] {cell.name}: training ({progress}{about})",
                    flush=True,
                )
                running[pool.submit(train_cell, cell, cfg, data_root, results_dir, bin_dir)] = cell
            if not running:
                break
            done, _ = wait(running, return_when=FIRST_COMPLETED)
            for future in done:
                cell, finished = running.pop(future), finished + 1
                locks.pop(cell).close()
                print(f"[{finished}/{len(missing)}] {cell_line(cell, future.result())}", flush=True)
    left = [c for c in missing if not is_done(c, results_dir, cfg)]
    if left:
        budget = f"--stop_after_min={cfg.stop_after_min:g}, --end_within_min={cfg.end_within_min:g}"
        print(f"{len(left)} cells left for the next run ({budget})")
    return left


@user_errors_exit_cleanly
@draccus.wrap()
def main(cfg: CampaignConfig) -> None:
    logging.basicConfig(level=logging.INFO, format="%(message)s", force=True)
    run_campaign(cfg)


if __name__ == "__main__":
    main()
