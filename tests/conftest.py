import os

os.environ.setdefault("MUJOCO_GL", "egl")  # before anything imports mujoco

import pytest

from ppg_lerobot.sim import PlantSim, SimConfig

# Small scenes keep the suite fast; the physics and rendering paths are the full ones.
SMALL_VINES = SimConfig(plant="vines", n_vines=10, camera_width=128, camera_height=128, seed=3)
SMALL_DRACAENA = SimConfig(plant="dracaena", n_leaves=10, camera_width=128, camera_height=128, seed=3)


@pytest.fixture
def vines_sim():
    sim = PlantSim(SMALL_VINES)
    yield sim
    sim.close()


@pytest.fixture
def dracaena_sim():
    sim = PlantSim(SMALL_DRACAENA)
    yield sim
    sim.close()
