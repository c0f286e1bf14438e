"""What ``ppg-regenerate-datasets`` makes: the plans by name (each plant's chunks of trials, its label
rules) and the jobs they become: a recording per chunk, their merge, a labelled dataset per rule."""

import json
from dataclasses import asdict, dataclass, field
from pathlib import Path

REPO_OWNER = "ppg_lerobot"  # the datasets' repo ids are ppg_lerobot/<name>
RECIPE_FILE = "meta/ppg_recipe.json"  # how a dataset was made (Job.recipe), covered by its checksums
RECORDING_FPS = 10  # lerobot-record's loop rate; the driver ends each trial's episode
SENSOR_MODEL = True  # recordings see the simulated camera's errors, as the paper's robot did


@dataclass(frozen=True)
class PlantPlan:
    """One plant's datasets: chunks of ``trials`` trials on plant seeds ``seed``, ``seed + 1``, ..."""

    plant: str
    rules: tuple[str, ...]
    chunk_seeds: tuple[int, ...]
    trials: int
    pushes_per_trial: int = 10
    size: int | None = None  # the plant's size override (vines, leaves): only for small test plans
    camera_px: int = 480
    # Record each push's load (ppg_sim's record_push_load): the labelled datasets then carry it per push
    record_push_load: bool = False

    def labelled_name(self, plan: str, rule: str) -> str:
        return f"{self.plant}_{plan}_{rule}"


# The plans by name: "paper" is the paper's scale (vines >= 3,529 pushes, Dracaena >= 2,175, all seeds
# below 10000: the benchmark's start at 90000); "sample" is a few full-size trials of each plant (minutes: a
# first look, and what scripts/speed_labels.py times ppg-label on); "tiny" is for tests.
PLANS: dict[str, tuple[PlantPlan, ...]] = {
    "paper": (
        # 45 trials a chunk: about 25 min of one core, so that a stopped run loses little
        PlantPlan(
            "vines",
            ("vines_all", "vines_5cm"),
            (1000, 1045, 2000, 2045, 3000, 3045, 4000, 4045),
            trials=45,
            record_push_load=True,
        ),
        PlantPlan("dracaena", ("dracaena",), (6000, 7000, 8000, 9000), trials=55, record_push_load=True),
    ),
    "sample": (
        PlantPlan("vines", ("vines_all",), (500,), trials=4),
        PlantPlan("dracaena", ("dracaena",), (600,), trials=6),
    ),
    "tiny": (
        PlantPlan("vines", ("vines_all",), (1000, 2000), trials=2, pushes_per_trial=2, size=4, camera_px=64),
        PlantPlan("dracaena", ("dracaena",), (6000,), trials=2, pushes_per_trial=2, size=6, camera_px=64),
    ),
}


@dataclass
class Job:
    """One dataset to make at ``root`` (``Regeneration.make``), once the jobs in ``needs`` are done."""

    name: str
    kind: str  # recording | merge | labelled
    root: Path
    plant: PlantPlan
    needs: list[str] = field(default_factory=list)
    seed: int | None = None  # a chunk's first plant seed
    rule: str | None = None

    @property
    def repo_id(self) -> str:
        return f"{REPO_OWNER}/{self.name}"

    def recipe(self) -> dict:
        """What makes the dataset what it is, beyond its counts: a recording's plant settings and seed, what
        a merge or a labelling was made from. Kept with the dataset and in the manifest."""
        if self.kind == "recording":
            plant = {k: v for k, v in asdict(self.plant).items() if k not in ("rules", "chunk_seeds")}
            if not plant["record_push_load"]:  # recipes from before the option stay what they were
                del plant["record_push_load"]
            return {
                "kind": self.kind,
                **plant,
                "first_seed": self.seed,
                "sensor_model": SENSOR_MODEL,
                "fps": RECORDING_FPS,
            }
        return {"kind": self.kind, "made_from": list(self.needs), **({"rule": self.rule} if self.rule else {})}


def read_recipe(root: Path) -> dict | None:
    """The recipe stored with the dataset at ``root``, or None (made before recipes were kept)."""
    path = root / RECIPE_FILE
    return json.loads(path.read_text()) if path.is_file() else None


def write_recipe(job: Job) -> None:
    (job.root / RECIPE_FILE).write_text(json.dumps(job.recipe(), indent=1, sort_keys=True) + "\n")


def plan_jobs(plan: str, plants: list[str] | None, root: Path) -> list[Job]:
    """Every dataset of ``plan`` as a job, recordings first."""
    if plan not in PLANS:
        raise ValueError(f"Unknown plan {plan!r}: give one of {sorted(PLANS)}")
    known = [p.plant for p in PLANS[plan]]
    unknown = sorted(set(plants or []) - set(known))
    if unknown:
        raise ValueError(f"The {plan} plan has no plant {unknown}: give some of {known}")
    jobs: list[Job] = []
    for p in PLANS[plan]:
        if plants is not None and p.plant not in plants:
            continue
        chunks = [
            Job(f"{p.plant}_{plan}_{seed}", "recording", root / f"{p.plant}_{plan}_{seed}", p, seed=seed)
            for seed in p.chunk_seeds
        ]
        merged = Job(f"{p.plant}_{plan}", "merge", root / f"{p.plant}_{plan}", p, needs=[c.name for c in chunks])
        labelled = [
            Job(p.labelled_name(plan, r), "labelled", root / p.labelled_name(plan, r), p, needs=[merged.name], rule=r)
            for r in p.rules
        ]
        jobs += [*chunks, merged, *labelled]
    return jobs
