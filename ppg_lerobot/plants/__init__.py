"""The plants: each one a module that registers itself (``ppg_lerobot.plants.base`` says what a plant
holds and how it is found).

Datasets store a plant and its variant as fixed codes in ``scene_plant.pos`` and ``scene_variant.pos``.
A code, once published, keeps its meaning; a new plant or variant takes an unused one.

| plant (code)    | variants (code)                        |
|-----------------|----------------------------------------|
| vines (0)       | base (0), sparse (1), separated (2)    |
| dracaena (1)    | base (0), grown (1)                    |

Codes 0-99 are the project's; a plant of your own takes one from 100 up.
"""

from .base import (
    Plant,
    PlantSetup,
    Variant,
    get_plant,
    known_plants,
    plant_setup,
    plant_with_code,
    register_plant,
)

__all__ = [
    "Plant",
    "PlantSetup",
    "Variant",
    "get_plant",
    "known_plants",
    "plant_setup",
    "plant_with_code",
    "register_plant",
]
