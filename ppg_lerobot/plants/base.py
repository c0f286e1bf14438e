"""What a plant is to the project, and the registry that finds one by name.

A plant is a ``Plant`` subclass registered with ``@register_plant(name)``. It holds everything that is
particular to it: its set-up (action space, workspace map, region of interest), its simulated scene and
variants, its label rules, the plant-specific parts of the baselines, SRPNet's height scaling and its
default checkpoints. The rest of the project asks the plant and never compares plant names.

Plants are found by the ``ppg_lerobot.plants`` entry-point group: a package adds one by declaring
``[project.entry-points."ppg_lerobot.plants"] <name> = "<module>"``; importing a module that
registers a plant (as the tests do) works as well.
"""

from __future__ import annotations

import functools
import importlib.metadata
from collections.abc import Mapping
from dataclasses import dataclass, replace
from functools import cached_property
from typing import TYPE_CHECKING, Any, ClassVar

import draccus
import numpy as np

from ..actions import ActionSpace, Push, Rect
from ..geometry import WorkspaceMap
from ..model import HeightScaling
from ..registry import registered

if TYPE_CHECKING:
    from ..sim.scene import SceneModel

ENTRY_POINT_GROUP = "ppg_lerobot.plants"


@dataclass(frozen=True)
class PlantSetup:
    """A plant's geometry as the robot and the planner see it. The simulator uses the plant's nominal
    set-up; a real robot may narrow it from its calibration."""

    name: str
    action_space: ActionSpace
    workspace_map: WorkspaceMap
    region_of_interest: Rect  # where revealed space is counted
    clearance_z: float  # tool height at which it is clear of the plant (approach and retract)
    crop_size: int = 200  # SRPNet's crop, in map pixels

    @property
    def plant(self) -> Plant:
        return get_plant(self.name)

    @property
    def label_rule(self) -> str:
        """The plant's default label rule."""
        return self.plant.label_rules[0]

    @cached_property
    def roi_mask(self) -> np.ndarray:
        r = self.region_of_interest
        return self.workspace_map.rect_mask(r.x_min, r.x_max, r.y_min, r.y_max)

    def area_cm2(self, mask: np.ndarray) -> float:
        """Area of the map pixels of ``mask`` that lie in the region of interest."""
        return float(np.count_nonzero(mask & self.roi_mask)) * self.workspace_map.pixel_area_cm2


@dataclass(frozen=True)
class Variant:
    """A simulated version of a plant. ``code`` is what datasets store in ``scene_variant.pos``: fixed
    once published, whatever order the variants are declared in."""

    code: int
    params: Any  # the scene builder's parameters


class Plant(draccus.ChoiceRegistry):
    """One kind of plant. Subclasses set the class attributes and implement the methods they support;
    ``register_plant`` makes them known by name."""

    code: ClassVar[int]  # stored in ``scene_plant.pos``; unique and never reused (see ppg_lerobot.plants)
    setup: ClassVar[PlantSetup]
    label_rules: ClassVar[tuple[str, ...]]  # names in ppg_lerobot.labels' registry; the first is the default
    height_scaling: ClassVar[HeightScaling]  # SRPNet's height channel
    variants: ClassVar[Mapping[str, Variant]] = {}
    size_field: ClassVar[str | None] = None  # the scene parameter that SimConfig.size overrides
    # SRPNet checkpoints the benchmark uses by default: method -> directory name in the policy's pretrained/
    default_checkpoints: ClassVar[Mapping[str, str]] = {}
    # Narrower ones that plan fast in float32, for CPUs without native bfloat16: method -> directory
    fast_checkpoints: ClassVar[Mapping[str, str]] = {}
    random_baseline_name: ClassVar[str] = "Random"
    spaghetti_baseline_name: ClassVar[str] = "PPG w/ spaghetti"
    # A 10-push trial succeeds (the env's is_success) once it revealed this share of the space hidden at
    # its start; set per plant where the project's SRPNet passes and the baselines mostly do not
    success_fraction: ClassVar[float] = 0.25

    @property
    def name(self) -> str:
        return self.setup.name

    def default_checkpoint(self, method: str, fast: bool) -> str | None:
        """The directory of ``method``'s SRPNet in the policy's pretrained/: with ``fast``, the fast one where
        the plant has one."""
        if fast and method in self.fast_checkpoints:
            return self.fast_checkpoints[method]
        return self.default_checkpoints.get(method)

    # ---- the simulated scene --------------------------------------------------------------------------
    def build_scene(self, params: Any, seed: int) -> SceneModel:
        raise NotImplementedError(f"The {self.name} plant has no simulated scene")

    def variant(self, name: str) -> Variant:
        try:
            return self.variants[name]
        except KeyError:
            raise ValueError(f"Unknown {self.name} variant {name!r}; choose one of {sorted(self.variants)}") from None

    def variant_with_code(self, code: int) -> str:
        for name, variant in self.variants.items():
            if variant.code == code:
                return name
        raise ValueError(f"No {self.name} variant has code {code}; known: {self.variant_codes}")

    def scene_codes(self, variant: str) -> tuple[int, int]:
        """What a recording stores for this plant and ``variant``: ``scene_plant.pos``, ``scene_variant.pos``."""
        return self.code, self.variant(variant).code

    @property
    def variant_codes(self) -> dict[str, int]:
        return {name: v.code for name, v in self.variants.items()}

    def scene_params(self, variant: str, size: int | None = None) -> Any:
        """The scene parameters of ``variant``, with its size (``size_field``) overridden when given."""
        params = self.variant(variant).params
        if size is None:
            return params
        if self.size_field is None:
            raise ValueError(f"The {self.name} scene has no size to override; leave size unset")
        return replace(params, **{self.size_field: size})

    # ---- the baselines' plant-specific parts (ppg_lerobot.baselines) ------------------------------
    def tiling_pushes(self, setup: PlantSetup) -> list[Push]:
        """The pushes of the tiling baseline: a fixed pattern that ignores the scene."""
        raise NotImplementedError(f"The {self.name} plant has no tiling pattern")

    def random_push(self, setup: PlantSetup, rng: np.random.Generator) -> Push:
        """The random baseline's push: a random grid start and z, at the plant's ``random_angle``."""
        space = setup.action_space
        x, y = (float(v) for v in space.grid_starts()[rng.integers(len(space.grid_starts()))])
        theta = self.random_angle(setup, x, y, rng)
        z = float(rng.choice(space.z_levels))
        return space.clip(Push(x, y, z, theta, space.max_length))

    def random_angle(self, setup: PlantSetup, x: float, y: float, rng: np.random.Generator) -> float:
        """The random baseline's push angle from (x, y). Default: any angle of the action space."""
        return float(rng.choice(setup.action_space.angles))

    def spaghetti_mask(self, setup: PlantSetup, push: Push) -> np.ndarray:
        """The hand-crafted model's revealed space for one push, on the workspace map."""
        raise NotImplementedError(f"The {self.name} plant has no hand-crafted model")


_codes: dict[int, str] = {}


def register_plant(name: str):
    """Class decorator: make a ``Plant`` known by ``name``, refusing a code another plant holds."""

    def register(cls: type[Plant]) -> type[Plant]:
        if cls.setup.name != name:
            raise ValueError(f"Plant {name!r} has a set-up named {cls.setup.name!r}; give both the same name")
        holder = _codes.get(cls.code)
        if holder is not None and holder != name:
            raise ValueError(f"Plant code {cls.code} of {name!r} is already {holder!r}'s; pick an unused one")
        codes = [v.code for v in cls.variants.values()]
        if len(set(codes)) != len(codes):
            raise ValueError(f"The variants of {name!r} share codes {codes}; give each its own")
        if not cls.label_rules:
            raise ValueError(f"Plant {name!r} names no label rule")
        _codes[cls.code] = name
        get_plant.cache_clear()
        return Plant.register_subclass(name)(cls)

    return register


@functools.cache
def load_plant_plugins() -> None:
    """Import every module that the ``ppg_lerobot.plants`` entry points name (the built-in plants
    included), so that they register."""
    for entry_point in importlib.metadata.entry_points(group=ENTRY_POINT_GROUP):
        try:
            entry_point.load()
        except ImportError as err:
            raise ImportError(
                f"The plant {entry_point.name!r} ({entry_point.value}, entry point of "
                f"{entry_point.dist.name if entry_point.dist else 'an unknown package'}) cannot be imported: {err}"
            ) from err


def known_plants() -> dict[str, Plant]:
    load_plant_plugins()
    return {name: get_plant(name) for name in Plant.get_known_choices()}


@functools.cache
def get_plant(name: str) -> Plant:
    return registered(Plant, name, "plant", load_plant_plugins)


def plant_with_code(code: int) -> Plant:
    """The plant a dataset's ``scene_plant.pos`` names."""
    load_plant_plugins()
    if code not in _codes:
        raise ValueError(
            f"Plant code {code} names no known plant; known: { {c: n for c, n in sorted(_codes.items())} }"
        )
    return get_plant(_codes[code])


def plant_setup(name: str, excluded_rect: list[float] | tuple[float, ...] | None = None) -> PlantSetup:
    """A plant's set-up; ``excluded_rect`` = (x_min, x_max, y_min, y_max) replaces the rectangle in which
    no push may start (the Dracaena's stem), an empty sequence removes it."""
    setup = get_plant(name).setup
    if excluded_rect is None:
        return setup
    if len(excluded_rect) not in (0, 4):
        raise ValueError(f"excluded_rect needs x_min, x_max, y_min, y_max in metres, got {list(excluded_rect)}")
    excluded = Rect(*(float(v) for v in excluded_rect)) if excluded_rect else None
    return replace(setup, action_space=replace(setup.action_space, excluded=excluded))
