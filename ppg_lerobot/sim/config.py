"""What one simulated scene is: which plant, how it is seen, how it is pushed. Light (no MuJoCo), so that
the robot, env and benchmark configs that compose it import fast."""

from __future__ import annotations

from dataclasses import dataclass, field

from ..plants import get_plant, plant_setup
from .sensor import SensorConfig

INTEGRATORS = ("euler", "implicitfast", "implicit", "rk4")  # MuJoCo's, as mjtIntegrator names them


@dataclass
class PushTimeline:
    """Durations of the push primitive's phases (simulated seconds)."""

    insert_s: float = 0.4
    push_speed: float = 0.15  # m/s along the board or ground
    retract_s: float = 0.3
    # After the retract, everything the push woke stays awake until it has been calm (tip speed under
    # the sleep tolerance) for calm_s, at most settle_s; then MuJoCo puts it to sleep.
    calm_s: float = 1.2
    settle_s: float = 5.0
    max_sleep_wait_s: float = 1.0


@dataclass
class SimConfig:
    """One simulated scene: which plant, how it is seen, how it is pushed. The robot, the env and the
    benchmark all take this config whole (``--robot.sim.*``, ``--env.sim.*``, ``--sim.*``)."""

    plant: str = "vines"  # a registered plant: vines | dracaena
    variant: str = "base"  # vines: base | sparse | separated; dracaena: base | grown
    seed: int = 0  # seed of the (first) plant
    camera_width: int = 480
    camera_height: int = 480
    timeline: PushTimeline = field(default_factory=PushTimeline)
    # Override of the variant's size, for quick tests: vines in the curtain, leaves on the Dracaena (the
    # plant's size_field).
    size: int | None = None
    # Island sleeping: what makes pushes fast and keeps untouched foliage still. Off only to compare.
    sleep: bool = True
    # Rectangle (x_min, x_max, y_min, y_max, m) where no push may start; None keeps the plant's default,
    # [] removes it.
    excluded_rect: list[float] | None = None
    # The camera's errors (depth noise and holes, colour jitter), on by default wherever a scene is
    # built (recording, lerobot-eval, ppg-benchmark); --*.sim.sensor.enabled=false gives the exact frames.
    sensor: SensorConfig = field(default_factory=SensorConfig)
    # The arm's contact limit (N): a push whose tool presses the plant harder stops where it is and
    # retracts straight up, as a Franka does in a reflex at its collision thresholds (the calibration's
    # contact_limits). None: the tool presses as hard as the push needs, as in the recordings.
    tool_force_limit_n: float | None = None
    # MuJoCo's integrator (euler | implicitfast | implicit | rk4); None: the scene's own, implicitfast.
    # euler is faster and a push reveals the same within noise, but vines drift more after pushes and the
    # benchmark's ranking moved under it (docs/simulator.md): opt-in only.
    integrator: str | None = None

    def __post_init__(self):
        if self.integrator is not None:  # one spelling from here on (the cache key, MuJoCo's code)
            self.integrator = self.integrator.lower()
        check_sim_config(self)


def check_sim_config(config: SimConfig) -> None:
    """Fail early, naming the problem, on an unknown plant or variant."""
    get_plant(config.plant).scene_params(config.variant, config.size)
    plant_setup(config.plant, config.excluded_rect)
    if config.camera_width < 16 or config.camera_height < 16:
        raise ValueError("Camera images must be at least 16 x 16 pixels")
    if config.size is not None and config.size < 1:
        raise ValueError(f"size must be at least 1, got {config.size}")
    if config.integrator is not None and config.integrator not in INTEGRATORS:
        raise ValueError(
            f"Unknown integrator {config.integrator!r}; choose one of {list(INTEGRATORS)} or leave it unset"
        )
    if config.tool_force_limit_n is not None and not config.tool_force_limit_n > 0:
        raise ValueError(
            f"tool_force_limit_n must be a positive force in N (None: no limit), got {config.tool_force_limit_n}"
        )
