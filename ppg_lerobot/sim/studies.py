"""Measurements of the simulator itself: speed, drift and what random pushes reveal.

They back the claims the test-bed must meet (a push in about a second, no drift, horizontal pushes
revealing more than vertical ones) and are run by ``scripts/speed_sim.py`` and
``scripts/sim_statistics.py``.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
from tqdm import tqdm

from ..actions import Push, sample_grid_pushes
from ..labels import reveal
from .config import SimConfig
from .simulator import PlantSim, SceneObservation


def add_integrator_option(parser) -> None:
    """``--integrator`` for a study script: MuJoCo's integrator of its scenes (``SimConfig.integrator``)."""
    parser.add_argument(
        "--integrator", default=None, help="MuJoCo's integrator (SimConfig.integrator); default the scene's"
    )


def revealed_cm2(sim: PlantSim, before: SceneObservation, after: SceneObservation) -> float:
    label = reveal(sim.setup.label_rule, before.maps, after.maps, sim.setup.workspace_map)
    return sim.setup.area_cm2(label.revealed)


@dataclass
class PushTiming:
    push_s: float  # physics of the whole primitive, settling included
    observe_s: float  # rendering and resampling onto the workspace map

    @property
    def total_s(self) -> float:
        return self.push_s + self.observe_s


def time_pushes(config: SimConfig, n_pushes: int, seed: int = 0, progress: bool = True) -> list[PushTiming]:
    """Wall time of random pushes on one scene (the scene is built and settled beforehand, untimed)."""
    sim = PlantSim(config)
    pushes = sample_grid_pushes(sim.setup.action_space, np.random.default_rng(seed), n_pushes)
    timings = []
    try:
        for push in tqdm(pushes, desc=f"timing {config.plant}", unit="push", disable=not progress):
            t0 = time.perf_counter()
            sim.push(push)
            t1 = time.perf_counter()
            sim.observe()
            timings.append(PushTiming(t1 - t0, time.perf_counter() - t1))
    finally:
        sim.close()
    return timings


@dataclass
class DriftRecord:
    scene_seed: int
    warmup_pushes: int  # random pushes made on the scene before the measurement
    null_cm2: float  # the push timeline with the tool kept clear and every tree awake
    poke_cm2: float  # a zero-length push: insert and retract in place
    push_cm2: float  # a full push from the same start
    max_drift_mm: float  # largest body displacement during the null rollout


def drift_study(
    config: SimConfig, n_scenes: int, warmup_pushes: int = 0, seed: int = 0, progress: bool = True
) -> list[DriftRecord]:
    """Per scene: what nothing, a poke and a push reveal, each from the same state.

    The state is a freshly settled scene, or the scene after ``warmup_pushes`` random pushes, which
    shows whether earlier pushes leave strain behind that a later wake-up releases.
    """
    rng = np.random.default_rng(seed)
    sim = PlantSim(config)
    timeline = config.timeline
    null_seconds = timeline.insert_s + sim.setup.action_space.max_length / timeline.push_speed + timeline.retract_s
    records = []
    try:
        for k in tqdm(range(n_scenes), desc=f"drift after {warmup_pushes} pushes", unit="scene", disable=not progress):
            sim.reset(config.seed + k)
            for push in sample_grid_pushes(sim.setup.action_space, rng, warmup_pushes):
                sim.push(push)
            start = sim.snapshot()
            push = sample_grid_pushes(sim.setup.action_space, rng, 1)[0]
            before, positions = sim.observe(), sim.data.xpos.copy()
            sim.null_rollout(null_seconds)
            null = revealed_cm2(sim, before, sim.observe())
            drift = float(np.linalg.norm(sim.data.xpos - positions, axis=1).max() * 1000.0)
            sim.restore(start)
            sim.push(Push(push.x, push.y, push.z, push.theta, 0.0))
            poke = revealed_cm2(sim, before, sim.observe())
            sim.restore(start)
            sim.push(push)
            full = revealed_cm2(sim, before, sim.observe())
            records.append(DriftRecord(sim.seed, warmup_pushes, null, poke, full, drift))
    finally:
        sim.close()
    return records


@dataclass
class PushRecord:
    scene_seed: int
    push: Push
    revealed_cm2: float


def random_push_study(
    config: SimConfig, n_scenes: int, pushes_per_scene: int, seed: int = 0, progress: bool = True
) -> list[PushRecord]:
    """Uniformly random grid pushes, several per scene in sequence, as in self-supervised collection."""
    rng = np.random.default_rng(seed)
    sim = PlantSim(config)
    records = []
    try:
        with tqdm(total=n_scenes * pushes_per_scene, desc="random pushes", unit="push", disable=not progress) as bar:
            for k in range(n_scenes):
                sim.reset(config.seed + k)
                before = sim.observe()
                for push in sample_grid_pushes(sim.setup.action_space, rng, pushes_per_scene):
                    executed = sim.push(push).executed
                    after = sim.observe()
                    records.append(PushRecord(sim.seed, executed, revealed_cm2(sim, before, after)))
                    before = after
                    bar.update()
    finally:
        sim.close()
    return records


def mean_by_angle(records: list[PushRecord], angles: tuple[float, ...]) -> dict[float, list[float]]:
    """Revealed areas grouped by push angle (degrees)."""
    groups: dict[float, list[float]] = {round(math.degrees(a), 1): [] for a in angles}
    for r in records:
        nearest = min(angles, key=lambda a: abs(a - r.push.theta))
        groups[round(math.degrees(nearest), 1)].append(r.revealed_cm2)
    return groups


def mask_iou(a: np.ndarray, b: np.ndarray) -> float | None:
    """Intersection over union of two masks; None when both are empty."""
    union = np.count_nonzero(a | b)
    return np.count_nonzero(a & b) / union if union else None


@dataclass
class LabelCheck:
    scene_seed: int
    push: Push
    iou: float | None  # vines: rule vs exact board visibility; None when neither reveals anything
    iou_5cm: float | None  # vines: vines_5cm on the sensed maps vs on the exact maps; None as above
    translation_error_mm: float | None  # Dracaena: estimated vs true plant wobble, at the plant centre
    rotation_error_deg: float | None
    label_s: float  # time the label rule took


def label_truth_study(
    config: SimConfig, n_scenes: int, pushes_per_scene: int, seed: int = 0, progress: bool = True
) -> list[LabelCheck]:
    """Random pushes labelled by the plant's rule and checked against the simulator's exact truth: the
    vines' colour rule against the exact segmentation, their 5 cm rule against itself on the exact maps,
    the Dracaena's registration against the plant's known wobble."""
    from ..registration import rigid_error
    from .scene import CLASS_SURFACE

    rng = np.random.default_rng(seed)
    sim = PlantSim(config)
    wmap = sim.setup.workspace_map
    centre = np.array([0.0, 0.0, 0.3])  # where the Dracaena's wobble is compared
    checks = []
    try:
        with tqdm(total=n_scenes * pushes_per_scene, desc="labels vs truth", unit="push", disable=not progress) as bar:
            for k in range(n_scenes):
                sim.reset(config.seed + k)
                before, truth_before = sim.observe(with_exact_maps=True), sim.ground_truth()
                for push in sample_grid_pushes(sim.setup.action_space, rng, pushes_per_scene):
                    executed = sim.push(push).executed
                    after, truth_after = sim.observe(with_exact_maps=True), sim.ground_truth()
                    t0 = time.perf_counter()
                    label = reveal(sim.setup.label_rule, before.maps, after.maps, wmap)
                    label_s = time.perf_counter() - t0
                    iou = iou_5cm = t_err = r_err = None
                    if truth_after.plant_pose is None:
                        truth = (truth_after.map_classes == CLASS_SURFACE) & (truth_before.map_classes != CLASS_SURFACE)
                        iou = mask_iou(label.revealed, truth & label.valid)
                        sensed = reveal("vines_5cm", before.maps, after.maps, wmap)
                        exact = reveal("vines_5cm", before.exact_maps, after.exact_maps, wmap)
                        iou_5cm = mask_iou(sensed.revealed, exact.revealed & sensed.valid)
                    else:
                        wobble = truth_after.plant_pose @ np.linalg.inv(truth_before.plant_pose)
                        t_err, r_err = rigid_error(label.registration.transform, wobble, centre)
                        t_err *= 1000.0
                    checks.append(LabelCheck(sim.seed, executed, iou, iou_5cm, t_err, r_err, label_s))
                    before, truth_before = after, truth_after
                    bar.update()
    finally:
        sim.close()
    return checks
