"""Settled scenes kept on disk. Building a scene and settling it is the same work every time a seed is
used again (vines: about 9.5 s, 8 of them presettling 12 simulated seconds with every vine awake;
``scripts/profile_sim.py``), and a benchmark uses each seed once per method. A cached scene is the pickled
scene, model and settled MuJoCo data, so what follows is bitwise what a fresh build gives.

The key covers what a settled scene depends on: the plant, variant, size, seed and sleep setting, the
source of ``ppg_lerobot.sim`` and ``ppg_lerobot.plants``, and the MuJoCo and numpy versions. A file that
cannot be read is rebuilt and replaced. ``PPG_SCENE_CACHE`` names the directory (default
``~/.cache/ppg_lerobot/scenes``); ``PPG_SCENE_CACHE=off`` turns the cache off. The oldest files go once the
cache passes ``MAX_CACHE_BYTES``.
"""

from __future__ import annotations

import functools
import hashlib
import json
import logging
import os
import pickle
import tempfile
import zlib
from pathlib import Path

import mujoco
import numpy as np

from .config import SimConfig
from .scene import SceneModel

CACHE_ENV = "PPG_SCENE_CACHE"
MAX_CACHE_BYTES = 2 * 1024**3  # a vines scene takes about 2 MB
PACKAGE = Path(__file__).resolve().parents[1]
logger = logging.getLogger(__name__)


def cache_dir() -> Path | None:
    setting = os.environ.get(CACHE_ENV, "")
    if setting.lower() in ("off", "0", "false", "no"):
        return None
    return Path(setting).expanduser() if setting else Path.home() / ".cache" / "ppg_lerobot" / "scenes"


@functools.cache
def source_digest() -> str:
    """SHA-256 over the code that builds and settles scenes: any edit there makes earlier entries miss."""
    digest = hashlib.sha256(f"mujoco {mujoco.__version__} numpy {np.__version__}".encode())
    for path in sorted([*(PACKAGE / "sim").glob("*.py"), *(PACKAGE / "plants").rglob("*.py")]):
        digest.update(path.relative_to(PACKAGE).as_posix().encode() + path.read_bytes())
    return digest.hexdigest()


def scene_key(config: SimConfig, seed: int) -> str:
    scene = {"plant": config.plant, "variant": config.variant, "size": config.size, "seed": seed, "sleep": config.sleep}
    if config.integrator is not None:  # keys of scenes under the default integrator stay as they were
        scene["integrator"] = config.integrator
    return hashlib.sha256((json.dumps(scene, sort_keys=True) + source_digest()).encode()).hexdigest()[:32]


def load(key: str) -> tuple[SceneModel, mujoco.MjModel, mujoco.MjData] | None:
    directory = cache_dir()
    path = None if directory is None else directory / f"{key}.pkl.z"
    if path is None or not path.is_file():
        return None
    try:
        scene, model, settled, scalars = pickle.loads(zlib.decompress(path.read_bytes()))
        for name, value in scalars.items():
            setattr(settled, name, value)
        path.touch()  # recently used: evicted last
    except Exception as err:  # a truncated or foreign file: rebuild, and store() replaces it
        logger.warning("Rebuilding the scene: the cached %s cannot be read (%s)", path, err)
        return None
    return scene, model, settled


def store(key: str, scene: SceneModel, model: mujoco.MjModel, settled: mujoco.MjData) -> None:
    directory = cache_dir()
    if directory is None:
        return
    try:
        directory.mkdir(parents=True, exist_ok=True)
        entry = (scene, model, settled, scalars_the_pickle_drops(settled))
        blob = zlib.compress(pickle.dumps(entry, protocol=pickle.HIGHEST_PROTOCOL), 1)
        with tempfile.NamedTemporaryFile(dir=directory, suffix=".tmp", delete=False) as f:
            f.write(blob)
        os.replace(f.name, directory / f"{key}.pkl.z")  # atomic: concurrent workers never read half a file
        evict_oldest(directory)
    except OSError as err:  # a full or read-only disk costs speed, never a result
        logger.warning("Not caching the settled scene in %s: %s", directory, err)


def scalars_the_pickle_drops(data: mujoco.MjData) -> dict[str, int | float]:
    """The writable MjData scalars that its pickle does not keep (MuJoCo 4.0.1: the awake counts of island
    sleeping, without which the next step finds contacts between sleeping bodies and stops)."""
    copy = pickle.loads(pickle.dumps(data))
    dropped = {}
    for name in dir(data):
        prop = getattr(type(data), name, None)
        if name.startswith("_") or not isinstance(prop, property) or prop.fset is None:
            continue
        value = getattr(data, name)
        if isinstance(value, int | float) and getattr(copy, name) != value:
            dropped[name] = value
    return dropped


def evict_oldest(directory: Path, max_bytes: int = MAX_CACHE_BYTES) -> None:
    entries = sorted(directory.glob("*.pkl.z"), key=lambda p: p.stat().st_mtime)
    total = sum(p.stat().st_size for p in entries)
    for path in entries:
        if total <= max_bytes:
            break
        total -= path.stat().st_size
        path.unlink(missing_ok=True)
