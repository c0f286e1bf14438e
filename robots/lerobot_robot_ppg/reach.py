"""``ppg-franka-check-reach``: does the arm track well everywhere a calibration's envelope lets it go?

Three samples of the push region the envelope leaves, at every insertion level of the plant:

- the pushes that end at its corners, along each edge, each way down, along and up measured from rest:
  how far the measured path strayed from the straight way, where the tip settled (the arm's own
  tracking), the joints' margins to their limits (from the URDF the arm reports) and the manipulability;
  thin margins are warned about;
- sweeps along each side of the outer ring of grid starts, through every start on it, run as the robot
  runs a push (from home, down, along, up, home, one motion) and measured by the tip's closest approach
  to each start: every one-cell push along the edge, one after another, where the arm is most stretched
  or folded;
- one-cell pushes along the edge from seeded random starts on the ring, and random grid pushes from
  inside it, each run as the robot runs it and measured the same way at its waypoints.

An envelope where the arm does not track within 1 mm is refused, or, with ``--shrink=true``, shrunk side
by side until it passes and written to ``--output``. Run it with the plant out of the way: the tool goes
down to the insertion heights across the whole region.
"""

import dataclasses
import logging
import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import draccus
import numpy as np
from tqdm import tqdm

from ppg_lerobot.actions import ActionSpace, Push
from ppg_lerobot.arm import ArmCalibration, Envelope
from ppg_lerobot.cli import user_errors_exit_cleanly
from ppg_lerobot.plants import PlantSetup, plant_setup

from .franka_arm import ArmFault, Dynamics, FrankaArm, import_franky

logger = logging.getLogger(__name__)


@dataclass
class ReachLimits:
    max_tracking_error_m: float = 0.001  # the worst a corner may be passed or settled at
    min_joint_margin_rad: float = 0.1  # a joint nearer its limit at a corner is warned about
    min_manipulability: float = 0.02  # warned below; Yoshikawa's measure, about 0.09 at the FR3's home


@dataclass
class ReachCheckConfig:
    calibration_path: str = ""
    robot_ip: str = "172.16.0.2"
    realtime: bool = True  # false only for franky-sim
    dynamics: Dynamics = field(default_factory=Dynamics)
    insert_speed_factor: float = 0.5  # the way down to an insertion level, as a push inserts
    limits: ReachLimits = field(default_factory=ReachLimits)
    shrink: bool = False  # shrink an envelope that fails, and write the calibration to --output
    shrink_step_m: float = 0.02
    output: str = ""
    edge_sweeps: bool = True  # along each side of the outer ring of grid starts, through every start on it
    edge_pushes: int = 8  # one-cell pushes along the edge from that many random starts on the ring
    interior_pushes: int = 20  # random grid pushes from starts inside the ring
    seed: int = 0  # of the random pushes


@dataclass(frozen=True)
class CornerReading:
    point: np.ndarray  # workspace frame (m)
    path_m: float  # the measured path's largest distance from the straight way down, along and up
    settled_m: float  # the tip's distance from it once the arm stopped
    joint_margin_rad: float
    tightest_joint: int  # 1-based
    manipulability: float
    unsettled: str | None = None  # why the arm did not come to rest there

    def tracking_problem(self, limits: ReachLimits) -> str | None:
        """What refuses the corner: the arm does not come to rest, or does not track within the limit."""
        if self.unsettled:
            return self.unsettled
        worst = max(self.path_m, self.settled_m)
        if worst <= limits.max_tracking_error_m:
            return None
        return f"tracks at {worst * 1000:.2f} mm (limit {limits.max_tracking_error_m * 1000:.1f} mm)"

    def margin_warnings(self, limits: ReachLimits) -> list[str]:
        """Margins the model finds thin. They warn and do not refuse: franky-sim's inverse kinematics
        ignores joint limits (it rests joint 5 on its stop across the vines envelope and still tracks to
        0.1 mm), where a real arm would stop with a joint-limit reflex."""
        found = []
        if self.joint_margin_rad < limits.min_joint_margin_rad:
            found.append(f"joint {self.tightest_joint} {self.joint_margin_rad:.3f} rad from its limit")
        if self.manipulability < limits.min_manipulability:
            found.append(f"manipulability {self.manipulability:.4f} < {limits.min_manipulability}")
        return found

    def row(self, limits: ReachLimits) -> str:
        x, y, z = self.point
        verdict = self.tracking_problem(limits) or "ok"
        warnings = self.margin_warnings(limits)
        if warnings:
            verdict += " (warning: " + "; ".join(warnings) + ")"
        return (
            f"  ({x:+.3f}, {y:+.3f}, {z:.3f})  path {self.path_m * 1000:6.3f} mm  settled "
            f"{self.settled_m * 1000:6.3f} mm  joint {self.tightest_joint} margin {self.joint_margin_rad:+.3f} rad  "
            f"manipulability {self.manipulability:.4f}  {verdict}"
        )


def allowed_setup(calibration: ArmCalibration) -> PlantSetup:
    """The calibration's plant with the push region its envelope leaves."""
    return calibration.restrict(plant_setup(calibration.plant))


def corner_pushes(calibration: ArmCalibration) -> list[tuple[np.ndarray, np.ndarray]]:
    """(start, end) of the pushes that end at a corner of the push region, one along each edge, at every
    insertion level: the farthest the arm goes at each level."""
    setup = allowed_setup(calibration)
    region, length = setup.action_space.region, setup.action_space.max_length
    pushes = []
    for z in setup.action_space.z_levels:
        for x, y in [
            (region.x_min, region.y_min),
            (region.x_max, region.y_min),
            (region.x_max, region.y_max),
            (region.x_min, region.y_max),
        ]:
            corner = np.array([x, y, z])
            from_x = min(x + length, region.x_max) if x == region.x_min else max(x - length, region.x_min)
            from_y = min(y + length, region.y_max) if y == region.y_min else max(y - length, region.y_min)
            pushes.append((np.array([from_x, y, z]), corner))
            pushes.append((np.array([x, from_y, z]), corner))
    return pushes


@dataclass(frozen=True)
class MotionReading:
    """A motion run as the robot runs a push (one motion, home to home), and how near the arm came to
    each place it was sent at the insertion level."""

    what: str
    places: np.ndarray  # (K, 3) workspace frame
    errors_m: np.ndarray  # (K,) the measured tip's closest approach to each
    failed: str | None = None

    @property
    def point(self) -> np.ndarray:
        return self.places[int(np.argmax(self.errors_m))]

    @property
    def worst_m(self) -> float:
        return float(np.max(self.errors_m))

    def tracking_problem(self, limits: ReachLimits) -> str | None:
        if self.failed:
            return self.failed
        if self.worst_m <= limits.max_tracking_error_m:
            return None
        x, y, z = self.point
        return (
            f"tracks at {self.worst_m * 1000:.2f} mm at ({x:+.3f}, {y:+.3f}, {z:.3f}) "
            f"(limit {limits.max_tracking_error_m * 1000:.1f} mm)"
        )

    def row(self, limits: ReachLimits) -> str:
        x, y, z = self.point
        return (
            f"  {self.what}: worst {self.worst_m * 1000:.3f} mm at ({x:+.3f}, {y:+.3f}, {z:.3f})  "
            f"{self.tracking_problem(limits) or 'ok'}"
        )


def on_outer_ring(space: ActionSpace, starts: np.ndarray) -> np.ndarray:
    """Which grid starts (N, 2) lie on the outermost ring of the grid: within one cell of an edge."""
    xs, ys = space.grid_x, space.grid_y
    x, y = starts[:, 0], starts[:, 1]
    return np.isclose(x, xs[0]) | np.isclose(x, xs[-1]) | np.isclose(y, ys[0]) | np.isclose(y, ys[-1])


def edge_sweeps(calibration: ArmCalibration) -> list[tuple[str, np.ndarray]]:
    """At every insertion level, along each side of the outer ring, every grid start on it in order: the
    one-cell pushes along the edge, one after another (each way the plant pushes: the vines go up the
    sides)."""
    space = allowed_setup(calibration).action_space
    xs, ys = space.grid_x, space.grid_y
    sides = [  # (name, the ring's starts along it, the direction they go in)
        (f"y = {ys[0]:+.3f}", [(x, ys[0]) for x in xs], 0.0),
        (f"x = {xs[-1]:+.3f}", [(xs[-1], y) for y in ys], math.pi / 2),
        (f"y = {ys[-1]:+.3f}", [(x, ys[-1]) for x in xs[::-1]], math.pi),
        (f"x = {xs[0]:+.3f}", [(xs[0], y) for y in ys[::-1]], 3 * math.pi / 2),
    ]
    sweeps = []
    for z in space.z_levels:
        for name, starts, theta in sides:
            if not space.theta_allowed(theta):
                starts = starts[::-1]
            sweeps.append((f"sweep along {name} at z {z:.3f}", np.array([(x, y, z) for x, y in starts])))
    return sweeps


def edge_pushes(calibration: ArmCalibration) -> list[Push]:
    """At every insertion level, from every start on the outer ring, a one-cell push along the edge to
    the next start (the other way where the plant does not push that way, as the vines never push down)."""
    space = allowed_setup(calibration).action_space
    starts = space.grid_starts()
    starts = starts[on_outer_ring(space, starts)]
    pushes = []
    for z in space.z_levels:
        for x, y in starts:
            on_row = np.isclose(y, space.grid_y[0]) or np.isclose(y, space.grid_y[-1])
            along = (0.0, math.pi) if on_row else (math.pi / 2, 3 * math.pi / 2)
            for theta in (*along, *reversed(along)):
                push = Push(float(x), float(y), z, theta, space.cell)
                if space.theta_allowed(theta) and space.is_feasible(push):
                    pushes.append(push)
                    break
    return pushes


def sampled(pushes: list[Push], count: int, rng: np.random.Generator) -> list[Push]:
    return [pushes[i] for i in rng.choice(len(pushes), size=min(count, len(pushes)), replace=False)]


def interior_pushes(calibration: ArmCalibration, count: int, rng: np.random.Generator) -> list[Push]:
    """``count`` random grid pushes (each its feasible full length) from starts inside the ring."""
    space = allowed_setup(calibration).action_space
    grid = space.grid()
    grid = grid[~on_outer_ring(space, grid[:, :2])]
    return [Push.from_array(grid[i]) for i in rng.integers(len(grid), size=count)]


def push_motion(calibration: ArmCalibration, setup: PlantSetup, push: Push) -> tuple[str, np.ndarray]:
    """A push's name and its waypoints (above the start, the start, the end, above the end)."""
    what = f"push ({push.x:+.3f}, {push.y:+.3f}, {push.z:.3f}) at {math.degrees(push.theta):.0f} deg, {push.length * 100:.0f} cm"
    return what, calibration.primitive(push, setup)


def sweep_motion(calibration: ArmCalibration, places: np.ndarray) -> np.ndarray:
    """Above the first place, down to it, through every place, up: a push through many waypoints."""
    clearance = plant_setup(calibration.plant).clearance_z
    above = places[[0, -1]].copy()
    above[:, 2] = clearance
    return np.vstack([above[:1], places, above[1:]])


def check_motions(
    arm: FrankaArm, calibration: ArmCalibration, motions: list[tuple[str, np.ndarray]], cfg: ReachCheckConfig, what: str
) -> tuple[list[MotionReading], str | None]:
    """Every motion (its waypoints, the first above the first place and the last above the last) as the
    robot runs a push: from home, down and along at the push speed, up, home; measured only. A motion the
    arm fails is a failing reading and the check goes on, or stops (and says why) where the arm cannot get
    home."""
    franky = import_franky()
    readings = []
    for name, waypoints in tqdm(motions, desc=what, unit="motion"):
        places = waypoints[1:-1]
        try:
            report = arm.run_push(waypoints, cfg.insert_speed_factor, tolerance_m=math.inf)
            readings.append(MotionReading(name, places, report.waypoint_errors_m[1:-2]))
        except (RuntimeError, franky.Exception) as err:
            readings.append(MotionReading(name, places, np.full(len(places), math.inf), f"the arm failed: {err}"))
            arm.recover_in_place()
            try:
                arm.move_tip_through(calibration.home[None], tolerance_m=math.inf, from_outside=True)
            except (RuntimeError, franky.Exception) as home_err:
                return readings, f"the arm could not go home after the {name} ({home_err}); guide it home"
    return readings, None


def reach_motions(calibration: ArmCalibration, cfg: ReachCheckConfig) -> dict[str, list[tuple[str, np.ndarray]]]:
    """The check's motions beyond the corner pushes, by kind."""
    rng = np.random.default_rng(cfg.seed)
    sweeps = edge_sweeps(calibration) if cfg.edge_sweeps else []
    pushes = {
        "edge pushes": sampled(edge_pushes(calibration), cfg.edge_pushes, rng),
        "interior pushes": interior_pushes(calibration, cfg.interior_pushes, rng),
    }
    motions = {"edge sweeps": [(name, sweep_motion(calibration, places)) for name, places in sweeps]}
    setup = allowed_setup(calibration)
    motions.update({kind: [push_motion(calibration, setup, p) for p in found] for kind, found in pushes.items()})
    return motions


def motion_summary(what: str, readings: list[MotionReading], limits: ReachLimits) -> list[str]:
    """One line for the sample (its worst motion), then every other failing motion's row."""
    if not readings:
        return []
    worst = max(readings, key=lambda r: r.worst_m)
    places = sum(len(r.places) for r in readings)
    lines = [f"{len(readings)} {what} ({places} places): worst {worst.row(limits).strip()}"]
    return lines + [r.row(limits) for r in readings if r is not worst and r.tracking_problem(limits)]


def check_corners(
    arm: FrankaArm, calibration: ArmCalibration, cfg: ReachCheckConfig
) -> tuple[list[CornerReading], str | None]:
    """Every corner push as the robot runs one: from home above its start at clearance height, down,
    along to the corner, up and home. Measured: the way down, the push and the way up. A push the arm
    fails is a failing reading; the check goes on from home, or stops (and says why) where the arm cannot
    get home."""
    clearance = plant_setup(calibration.plant).clearance_z
    readings = []
    for start, corner in corner_pushes(calibration):
        try:
            readings.append(corner_push(arm, start, corner, clearance, cfg.insert_speed_factor))
        except (RuntimeError, import_franky().Exception) as err:
            readings.append(failed_reading(arm, corner, err))
            arm.recover_in_place()
        try:
            arm.move_tip_through(calibration.home[None], tolerance_m=math.inf, from_outside=True)
        except (RuntimeError, import_franky().Exception) as err:
            return readings, f"the arm could not go home after it ({err}); guide it home"
    logger.info("%d corner pushes done", len(readings))
    return readings, None


def corner_push(arm: FrankaArm, start: np.ndarray, corner: np.ndarray, clearance: float, speed: float) -> CornerReading:
    above_start, above_corner = start.copy(), corner.copy()
    above_start[2] = above_corner[2] = clearance
    # the way there is not measured: franky's time-synchronised diagonal moves bow off the straight line
    arm.move_tip_through(above_start[None], tolerance_m=math.inf, from_outside=True)
    arm.wait_until_still()  # each measured move starts at rest
    down, push, up = measure(arm, start, speed), measure(arm, corner, speed), measure(arm, above_corner, 1.0)
    return dataclasses.replace(push, path_m=max(down.path_m, push.path_m, up.path_m))


def failed_reading(arm: FrankaArm, corner: np.ndarray, err: BaseException) -> CornerReading:
    return reading_at(arm, corner, math.inf, arm.joints(), f"the arm failed: {err}")


def reading_at(arm: FrankaArm, point: np.ndarray, path_m: float, q: np.ndarray, unsettled: str | None) -> CornerReading:
    margins = arm.joint_margins(q)
    tightest = int(np.argmin(margins))
    settled = float(np.linalg.norm(arm.tip() - point))
    return CornerReading(
        point, path_m, settled, float(margins[tightest]), tightest + 1, arm.manipulability(), unsettled
    )


def path_deviation(trace: np.ndarray, start: np.ndarray, end: np.ndarray) -> float:
    """The measured path's largest distance from the straight segment it was commanded along."""
    direction = end - start
    t = np.clip((trace - start) @ direction / max(float(direction @ direction), 1e-12), 0.0, 1.0)
    return float(np.max(np.linalg.norm(trace - (start + t[:, None] * direction), axis=1)))


def measure(arm: FrankaArm, point: np.ndarray, factor: float) -> CornerReading:
    start = arm.tip()
    # from_outside: the tip settled at the last corner may lie a few microns outside the envelope
    report = arm.move_tip_through(point[None], [factor], tolerance_m=math.inf, from_outside=True)
    try:
        q, unsettled = arm.wait_until_still(), None
    except ArmFault as err:  # a reading, not the end of the check
        q, unsettled = arm.joints(), str(err)
    return reading_at(arm, point, path_deviation(report.trace, start, point), q, unsettled)


def shrunk(envelope: Envelope, failing: list[CornerReading | MotionReading], step: float) -> Envelope:
    """The envelope with the sides nearest each failing corner moved ``step`` inwards."""
    low, high = envelope.low.copy(), envelope.high.copy()
    centre = (envelope.low + envelope.high) / 2
    for reading in failing:
        for axis in (0, 1):
            if reading.point[axis] < centre[axis]:
                low[axis] = envelope.low[axis] + step
            else:
                high[axis] = envelope.high[axis] - step
    return Envelope(low, high)


def refusal(calibration_path: str, failing: list[CornerReading | MotionReading]) -> str:
    corners = dict.fromkeys(f"({r.point[0]:+.3f}, {r.point[1]:+.3f}, {r.point[2]:.3f})" for r in failing)
    return (
        f"The envelope of {calibration_path} reaches where the arm does not track: {', '.join(corners)}. "
        "Shrink it (--shrink=true --output=<file>), or move the set-up where the arm reaches it comfortably"
    )


def check_reach(cfg: ReachCheckConfig) -> ArmCalibration:
    """The calibration whose envelope passes (shrunk if asked); raises ``ValueError`` naming the corners
    that fail otherwise."""
    calibration = ArmCalibration.load(cfg.calibration_path)
    while True:
        arm = FrankaArm(cfg.robot_ip, calibration, cfg.dynamics, cfg.realtime, tolerance_m=math.inf)
        arm.connect()
        motions = reach_motions(calibration, cfg)
        started = time.monotonic()
        try:
            arm.move_tip_through(calibration.home[None], tolerance_m=math.inf, from_outside=True)
            corners, stopped = check_corners(arm, calibration, cfg)
            runs = {}
            for what, found in motions.items():
                if stopped is None and found:
                    runs[what], stopped = check_motions(arm, calibration, found, cfg, what)
        finally:
            arm.disconnect()
        env = calibration.envelope
        print(f"Reach check of {cfg.calibration_path}, envelope {env.to_dict()}:")
        for reading in corners:
            print(reading.row(cfg.limits))
        for what, readings in runs.items():
            print("\n".join(motion_summary(what, readings, cfg.limits)))
        measured = [*corners, *(r for readings in runs.values() for r in readings)]
        failing = [r for r in measured if r.tracking_problem(cfg.limits)]
        if stopped:
            raise ValueError(f"The reach check stopped after {len(measured)} motions: {stopped}")
        counts = ", ".join(f"{len(r)} {what}" for what, r in [("corner pushes", corners), *runs.items()])
        if not failing:
            print(f"The envelope passes: {counts} within the limits ({time.monotonic() - started:.0f} s)")
            return calibration
        if not cfg.shrink:
            raise ValueError(refusal(cfg.calibration_path, failing))
        smaller = shrunk(env, failing, cfg.shrink_step_m)
        print(f"Shrinking the envelope: {env.to_dict()} -> {smaller.to_dict()}")
        try:
            calibration = dataclasses.replace(calibration, envelope=smaller)
        except ValueError as err:
            raise ValueError(f"Shrinking the envelope left no valid envelope ({err}); move the set-up") from err


@user_errors_exit_cleanly
@draccus.wrap()
def main(cfg: ReachCheckConfig) -> None:
    logging.basicConfig(level=logging.INFO, format="%(message)s", force=True)
    if not cfg.calibration_path:
        raise ValueError("--calibration_path=<calibration JSON> is required")
    for name in ("edge_pushes", "interior_pushes"):
        if getattr(cfg, name) < 0:
            raise ValueError(f"--{name} must be 0 or more, got {getattr(cfg, name)}")
    if cfg.shrink and not cfg.output:
        raise ValueError("--shrink=true writes the shrunk calibration: give --output=<file>")
    calibration = check_reach(cfg)
    if cfg.shrink:
        Path(cfg.output).parent.mkdir(parents=True, exist_ok=True)
        calibration.save(cfg.output)
        print(f"Wrote {cfg.output}; its push region: {allowed_setup(calibration).action_space.region}")
