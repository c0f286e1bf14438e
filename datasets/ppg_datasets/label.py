"""Turn a recorded interaction log into a training dataset: a space-revealed label for every push.

    ppg-label --source_repo_id=me/ppg_vines --source_root=data/ppg_vines \\
              --target_root=data/ppg_vines_all [--rule=vines_all] [--split_seed=0]

The labelled dataset holds the recording's trials (one plant each, from a reset to the next; one per
episode, or two when a trial has a single push) and one frame per executed push: the scene before it (workspace maps, state), the
push, and its labels on the workspace map (the label image ``observation.revealed``: revealed and valid;
for the Dracaena also the aligned height decrease ``observation.height_drop``; see
``ppg_lerobot.label_storage``). Its episodes are ordered train, val, test (8:1:1 by trial, shuffled with
``split_seed``) and LeRobot's ``splits`` in ``meta/info.json`` give their ranges; ``meta/ppg_labels.json``
records the rule, the split, where every episode came from, the trials the recording cut short and the
label statistics, and ``meta/ppg_checksums.json`` the SHA-256 of every file. The source is only read. The result is written next to the target and moved into place
when complete, so an interrupted run leaves nothing that loads as a dataset.
"""

import contextlib
import json
import logging
import math
import shutil
from dataclasses import dataclass, field
from pathlib import Path

import draccus
import numpy as np
from tqdm import tqdm

from ppg_lerobot.cli import user_errors_exit_cleanly
from ppg_lerobot.features import (
    ACTION_KEY,
    CAMERA_DEPTH_KEY,
    CAMERA_RGB_KEY,
    HEIGHT_DROP,
    LABEL_KEYS,
    MAP_DEPTH_KEY,
    MAP_RGB_KEY,
    PUSH_LOAD,
    PUSH_LOAD_NAMES,
    SCENE_SEED,
    STATE,
    STATE_KEYS,
)
from ppg_lerobot.geometry import MapImages
from ppg_lerobot.integrity import write_checksums
from ppg_lerobot.label_storage import label_features, label_frame
from ppg_lerobot.labels import Label, LabelRule, check_rule
from ppg_lerobot.plants import PlantSetup

from .hub import publish
from .label_workers import check_workers, label_trials
from .reading import LABELS_FILE, DatasetReadError, open_dataset
from .recorded_trials import RecordedTrial, incomplete_trials, trials, warn_incomplete
from .schema import InteractionLog, SchemaError, check_interaction_log, plant_of
from .splits import SPLITS, split_episodes

logger = logging.getLogger(__name__)
MAP_STORAGES = ("image", "video")
IMAGE_WRITER_THREADS = 2
MM_PER_M = 1000.0
# x265 with closed GOPs: LeRobot 0.6.1 concatenates episode videos by stream copy, and the default open
# GOPs then cannot be decoded at the first frames of later episodes.
DEPTH_X265_PARAMS = "lossless=1:open-gop=0:bframes=0:log-level=error"
OPEN_GOP_HINT = (
    "LeRobot 0.6.1 concatenates episode videos, and depth encoded with x265's default open GOPs cannot be "
    "decoded at later episodes' first frames. Record with "
    f'--dataset.depth_encoder.extra_options=\'{{"x265-params": "{DEPTH_X265_PARAMS}"}}\''
)


@dataclass
class LabelConfig:
    source_repo_id: str = ""
    source_root: str = ""
    target_root: str = ""
    target_repo_id: str | None = None  # default: <source_repo_id>_<rule>
    rule: str | None = None  # one of the plant's rules (vines: vines_all | vines_5cm; dracaena); default: its first
    split_seed: int = 0
    keep_camera: bool = False  # also copy the raw camera RGB-D streams
    # How the map streams are stored: image (PNG colour, 16-bit mm TIFF depth: lerobot-train decodes it
    # about 7x faster) or video (AV1 colour, lossless HEVC depth: about 5x smaller on disk)
    map_storage: str = "image"
    overwrite: bool = False
    push_to_hub: bool = False
    private: bool = False
    tags: list[str] = field(default_factory=list)
    # Processes that decode and label trials while this one writes them (0: all in this process). The
    # labels are the same either way. On 2 cores they were slower: 52 Dracaena pushes at 2.05 pushes/s in
    # this process, 1.56 with one worker, 1.47 with two (AMD EPYC); worth it where cores are spare.
    workers: int = 0


@dataclass
class PushStats:
    theta_deg: float
    revealed_cm2: float
    revealed_px: int
    valid_px: int


def _hwc(tensor) -> np.ndarray:
    return np.ascontiguousarray(tensor.numpy().transpose(1, 2, 0))


def frame_maps(item: dict, setup: PlantSetup, where: str) -> MapImages:
    rgb = _hwc(item[MAP_RGB_KEY])
    depth = item[MAP_DEPTH_KEY].numpy()
    try:
        height, valid = setup.workspace_map.depth_to_height(depth)
    except ValueError as err:
        raise ValueError(f"{where}: {err}") from err
    return MapImages(rgb=rgb, height=height, valid=valid)


def target_features(
    source: dict, setup: PlantSetup, rule: LabelRule, keep_camera: bool, map_storage: str, push_load: bool = False
) -> dict:
    streams = [MAP_RGB_KEY, MAP_DEPTH_KEY]
    if keep_camera:
        streams += [k for k in (CAMERA_RGB_KEY, CAMERA_DEPTH_KEY) if k in source]
    features = {}
    for key in [ACTION_KEY, STATE, *streams]:
        spec = source[key]
        features[key] = {"dtype": spec["dtype"], "shape": tuple(spec["shape"]), "names": spec.get("names")}
        if key in streams:
            features[key]["dtype"] = map_storage
            features[key]["info"] = {"is_depth_map": bool((spec.get("info") or {}).get("is_depth_map", False))}
    features.update(label_features(setup.workspace_map.shape, rule.regresses_height_drop))
    if push_load:  # the state is the scene before the push; the load moves to the push it belongs to
        features[STATE].update(shape=(len(STATE_KEYS),), names=list(STATE_KEYS))
        features[PUSH_LOAD] = {"dtype": "float32", "shape": (len(PUSH_LOAD_NAMES),), "names": list(PUSH_LOAD_NAMES)}
    return features


def _output_frame(item: dict, features: dict, label: Label, state_columns: list[int] | None) -> dict:
    frame = {}
    for key, spec in features.items():
        if key in LABEL_KEYS or key == PUSH_LOAD:  # made here, not read from the recording
            continue
        value = item[key][state_columns] if key == STATE and state_columns is not None else item[key]
        if spec["dtype"] == "image" and spec["info"]["is_depth_map"]:
            frame[key] = np.round(_hwc(value) * MM_PER_M).astype(np.uint16)  # LeRobot reads uint16 as mm
        elif spec["dtype"] in ("video", "image"):
            frame[key] = _hwc(value)  # uint8 colour, float32 metres for depth
        else:
            frame[key] = value.numpy().astype(np.float32)
    frame.update(label_frame(label, HEIGHT_DROP in features))
    frame["task"] = item["task"]
    return frame


def episode_groups(split: dict[str, list[int]], pushes: list[int]) -> dict[str, list[list[int]]]:
    """Trials per labelled episode, in split order; every episode gets at least two frames.

    LeRobot 0.6.1 computes the statistics of a 2-D array feature (the label maps) with a different
    shape for a one-frame episode than for longer ones, and then fails to aggregate them; so a one-push
    trial shares its episode with a neighbour of the same split. A val or test split with a single push
    joins train (too small to evaluate on anyway).
    """
    split = {name: list(trials) for name, trials in split.items()}
    for name in ("val", "test"):
        if 0 < sum(pushes[k] for k in split[name]) < 2:
            split["train"] += split[name]
            split[name] = []
    groups: dict[str, list[list[int]]] = {}
    for name in SPLITS:
        groups[name] = []
        current: list[int] = []
        for k in split[name]:
            current.append(k)
            if sum(pushes[j] for j in current) >= 2:
                groups[name].append(current)
                current = []
        if current:
            if not groups[name]:
                raise SchemaError("A labelled dataset needs at least two executed pushes with after-images")
            groups[name][-1] += current
    return groups


@dataclass
class LabelJob:
    """A source dataset opened for labelling, and how its pushes are labelled."""

    source: object  # LeRobotDataset
    root: Path
    log: InteractionLog
    columns: object  # the source's table, as numpy
    setup: PlantSetup
    rule_name: str
    rule: LabelRule
    features: dict  # of the labelled dataset
    # where the labelled state's values are in the recording's; None: all of it (no push load to leave out)
    state_columns: list[int] | None = None

    @classmethod
    def open(cls, cfg: LabelConfig) -> "LabelJob":
        root = Path(cfg.source_root)
        source = open_dataset(cfg.source_repo_id, root)
        log = check_interaction_log(source.meta.features, f"dataset at {root}")
        if source.num_episodes == 0:
            raise SchemaError(f"The dataset at {root} has no episodes")
        columns = source.hf_dataset.with_format("numpy")
        setup = plant_of(log, columns[0][STATE])
        name = cfg.rule or setup.label_rule
        rule = check_rule(name, setup)
        features = target_features(
            source.meta.features, setup, rule, cfg.keep_camera, cfg.map_storage, log.has_push_load
        )
        state_columns = [log.state_index[k] for k in STATE_KEYS] if log.has_push_load else None
        return cls(source, root, log, columns, setup, name, rule, features, state_columns)

    def origin(self, k: int, trial: RecordedTrial) -> dict:
        """Where labelled trial ``k`` came from in the source."""
        episodes = np.asarray(self.columns["episode_index"][trial.first : trial.last])
        return {
            "trial": k,
            "source_frames": [trial.first, trial.last],
            "source_episodes": sorted({int(e) for e in episodes}),
            "scene_seed": self.log.value(self.columns[trial.first][STATE], SCENE_SEED),
        }


def _check_paths(cfg: LabelConfig) -> tuple[Path, Path]:
    if not cfg.source_repo_id or not cfg.source_root or not cfg.target_root:
        raise ValueError("--source_repo_id, --source_root and --target_root are required")
    source_root, target_root = Path(cfg.source_root), Path(cfg.target_root)
    if target_root.resolve() == source_root.resolve():
        raise ValueError("The target must differ from the source: the source is never modified")
    check_workers(cfg.workers)  # a negative count fails here, before anything is read
    if cfg.map_storage not in MAP_STORAGES:
        raise ValueError(f"--map_storage must be one of {MAP_STORAGES}, got {cfg.map_storage!r}")
    if target_root.exists() and not cfg.overwrite:
        raise FileExistsError(f"{target_root} exists; pass --overwrite=true to replace it")
    return source_root, target_root


def label_dataset(cfg: LabelConfig) -> dict:
    """Label ``cfg.source_root`` into ``cfg.target_root``; returns the summary written to ppg_labels.json."""
    source_root, target_root = _check_paths(cfg)
    job = LabelJob.open(cfg)
    states = np.asarray(job.columns[STATE])
    found, skipped = trials(job.log, states, np.asarray(job.columns[ACTION_KEY]))
    incomplete = incomplete_trials(job.log, found, states)
    warn_incomplete(incomplete, source_root)
    labelled_trials = [t for t in found if t.pushes]
    if not labelled_trials:
        raise SchemaError(f"The dataset at {source_root} holds no executed push with an after-image")
    split = split_episodes(list(range(len(labelled_trials))), seed=cfg.split_seed)
    groups = episode_groups(split, [len(t.pushes) for t in labelled_trials])
    repo_id = cfg.target_repo_id or f"{cfg.source_repo_id}_{job.rule_name}"
    partial = target_root.parent / f".{target_root.name}.partial"
    shutil.rmtree(partial, ignore_errors=True)
    partial.parent.mkdir(parents=True, exist_ok=True)
    origin, stats = _write_labelled(cfg, job, repo_id, partial, groups, labelled_trials)
    sizes = [len(labelled_trials[k].pushes) for name in SPLITS for group in groups[name] for k in group]
    summary = _summary(cfg, repo_id, job, groups, origin, stats, skipped, incomplete, sizes)
    (partial / LABELS_FILE).write_text(json.dumps(summary, indent=2))
    write_checksums(partial)
    if target_root.exists():
        shutil.rmtree(target_root)
    partial.rename(target_root)
    logger.info("Labelled %d pushes into %s", len(stats), target_root)
    if cfg.push_to_hub:
        publish(repo_id, target_root, private=cfg.private, tags=cfg.tags)
    return summary


def _write_labelled(
    cfg: LabelConfig, job: LabelJob, repo_id: str, partial: Path, groups, labelled_trials: list[RecordedTrial]
):
    """Write the labelled episodes, split by split, into ``partial``; removed again on any failure."""
    from lerobot.configs.video import DepthEncoderConfig
    from lerobot.datasets import LeRobotDataset
    from lerobot.datasets.io_utils import write_info

    stats: list[PushStats] = []
    origin, ranges = [], {}
    out = None
    try:
        out = LeRobotDataset.create(
            repo_id,
            job.source.fps,
            features=job.features,
            root=partial,
            robot_type=job.source.meta.robot_type,
            use_videos=True,
            depth_encoder=DepthEncoderConfig(extra_options={"x265-params": DEPTH_X265_PARAMS}),
            # PNG-encode the frames' images in threads (zlib lets go of the GIL) while this one decodes
            image_writer_threads=IMAGE_WRITER_THREADS,
        )
        total = sum(len(t.pushes) for t in labelled_trials)
        order = [labelled_trials[k] for name in SPLITS for group in groups[name] for k in group]
        labelled = label_trials(cfg, job, order, trial_frames, LabelJob.open)  # in this order
        desc = f"labelling ({job.rule_name}" + (f", {cfg.workers} workers)" if cfg.workers else ")")
        with tqdm(total=total, desc=desc, unit="push") as progress, contextlib.closing(labelled):
            for name in SPLITS:
                ranges[name] = [len(origin), len(origin)]
                for group in groups[name]:
                    for _ in group:
                        for frame, push_stats in next(labelled):
                            out.add_frame(frame)
                            stats.append(push_stats)
                            progress.update()
                    out.save_episode()
                    origin.append([job.origin(k, labelled_trials[k]) for k in group])
                ranges[name][1] = len(origin)
        out.finalize()
        out.meta.info.splits = {name: f"{a}:{b}" for name, (a, b) in ranges.items() if b > a}
        write_info(out.meta.info, partial)
    except BaseException:
        if out is not None:
            # close LeRobot's writers first: their finalizer would otherwise write metadata into the
            # removed folder when the object is collected
            with contextlib.suppress(Exception):
                out.finalize()
        shutil.rmtree(partial, ignore_errors=True)
        raise
    return origin, stats


def trial_frames(job: LabelJob, trial: RecordedTrial) -> list[tuple[dict, PushStats]]:
    """The labelled frame of every push of ``trial`` and its statistics (in a worker, or in-process)."""
    frames, setup = [], job.setup
    items = _read_trial(job, trial)
    for i in trial.pushes:
        where = f"{job.root} frame {i}"
        before_item, after_item = items[i], items[i + 1]
        before = frame_maps(before_item, setup, where)
        after = frame_maps(after_item, setup, f"{job.root} frame {i + 1}")
        label = job.rule.reveal(before, after, setup.workspace_map)
        push = job.log.push(before_item[ACTION_KEY].numpy())
        stats = PushStats(
            math.degrees(push.theta), setup.area_cm2(label.revealed), int(label.revealed.sum()), int(label.valid.sum())
        )
        frame = _output_frame(before_item, job.features, label, job.state_columns)
        if job.log.has_push_load:  # this push's load: what the after-frame says the push before it did
            frame[PUSH_LOAD] = job.log.last_push_load(after_item[STATE].numpy())
        frames.append((frame, stats))
    return frames


def _read_trial(job: LabelJob, trial: RecordedTrial) -> dict[int, dict]:
    """Each push's frame and after-frame of ``trial`` by index, its videos decoded once per stream."""
    from .frame_reader import read_frames  # torch and LeRobot's decoders: not for --help

    indices = sorted({k for i in trial.pushes for k in (i, i + 1)})
    try:
        return dict(zip(indices, read_frames(job.source, indices), strict=True))
    except Exception as err:
        hint = f" {OPEN_GOP_HINT}" if type(err).__name__ == "FrameTimestampError" else ""
        where = f"{job.root} frames {indices[0]}-{indices[-1]}"
        raise DatasetReadError(f"Cannot read {where}: {type(err).__name__}: {err}{hint}") from err


def _summary(
    cfg, repo_id, job: LabelJob, split, origin, stats: list[PushStats], skipped, incomplete, trial_sizes: list[int]
) -> dict:
    by_angle: dict[str, dict] = {}
    for angle in job.setup.action_space.angles:
        areas = [s.revealed_cm2 for s in stats if abs(s.theta_deg - math.degrees(angle)) < 0.5]
        by_angle[f"{math.degrees(angle):.0f}"] = {
            "pushes": len(areas),
            "mean_revealed_cm2": round(float(np.mean(areas)), 2) if areas else None,
        }
    areas = [s.revealed_cm2 for s in stats]
    rates = [s.revealed_px / s.valid_px if s.valid_px else 0.0 for s in stats]
    ends = np.cumsum(trial_sizes)[:-1]  # the stats are in the labelled trials' order
    trial_areas = [float(np.mean(a)) for a in np.split(np.array(areas), ends)]
    trial_rates = [float(np.mean(r)) for r in np.split(np.array(rates), ends)]
    return {
        "source_repo_id": cfg.source_repo_id,
        "repo_id": repo_id,
        "plant": job.setup.name,
        "rule": job.rule_name,
        "split_seed": cfg.split_seed,
        "split_trials": {name: [k for g in groups for k in g] for name, groups in split.items()},
        "episodes": origin,  # per labelled episode, the trials it holds and where they came from
        "pushes": len(stats),
        "skipped_frames": skipped,
        "incomplete_trials": incomplete,
        "statistics": {
            "mean_revealed_cm2": round(float(np.mean(areas)), 2) if areas else None,
            "mean_revealed_px": round(float(np.mean([s.revealed_px for s in stats])), 1) if stats else None,
            "positive_rate": round(float(np.mean(rates)), 5) if rates else None,  # revealed of valid pixels
            # spreads, so that a regeneration's means can be compared within their noise: over pushes, and
            # over the trials' means (a trial's pushes share a plant, so they are not independent)
            "sd_revealed_cm2": round(float(np.std(areas, ddof=1)), 3) if len(areas) > 1 else None,
            "sd_positive_rate": round(float(np.std(rates, ddof=1)), 5) if len(rates) > 1 else None,
            "trials": len(trial_sizes),
            "sd_trial_mean_revealed_cm2": round(float(np.std(trial_areas, ddof=1)), 3)
            if len(trial_areas) > 1
            else None,
            "sd_trial_positive_rate": round(float(np.std(trial_rates, ddof=1)), 6) if len(trial_rates) > 1 else None,
            "pushes_revealing_nothing": int(sum(1 for s in stats if s.revealed_px == 0)),
            "by_angle_deg": by_angle,
        },
    }


@user_errors_exit_cleanly
@draccus.wrap()
def main(cfg: LabelConfig) -> None:
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    summary = label_dataset(cfg)
    shown = ("repo_id", "rule", "pushes", "skipped_frames", "incomplete_trials", "statistics")
    print(json.dumps({k: summary[k] for k in shown}, indent=2))


if __name__ == "__main__":
    main()
