"""What ``ppg-regenerate-datasets`` makes: the plans by name (each plant's chunks of trials, its label
rules) and the jobs they become: a recording per chunk, their merge, a labelled dataset per rule."""

from dataclasses import dataclass, field
from pathlib import Path

REPO_OWNER = "ppg_lerobot"  # the datasets' repo ids are ppg_lerobot/<name>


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

    def labelled_name(self, plan: str, rule: str) -> str:
        return f"{self.plant}_{plan}_{rule}"


# The plans by name: "paper" is the paper's scale (vines >= 3,529 pushes, Dracaena >= 2,175, all seeds
# below 10000: the benchmark's start at 90000); "tiny" is for tests.
PLANS: dict[str, tuple[PlantPlan, ...]] = {
    "paper": (
        # 45 trials a chunk: about 25 min of one core, so that a stopped run loses little
        PlantPlan("vines", ("vines_all", "vines_5cm"), (1000, 1045, 2000, 2045, 3000, 3045, 4000, 4045), trials=45),
        PlantPlan("dracaena", ("dracaena",), (6000, 7000, 8000, 9000), trials=55),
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
