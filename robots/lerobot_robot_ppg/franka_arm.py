"""The Franka arm through franky-control: tool-tip waypoint motions behind the safety envelope.

Every motion goes through ``FrankaArm.move_tip_through``, which checks all its targets (and the tool's
current position) against the calibration's envelope before anything is sent. franky's blocking
``CartesianWaypointMotion`` stops at every waypoint, so the path between two targets is the straight
segment between them and stays in the (convex) envelope.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from ppg_lerobot.arm import ArmCalibration

from .arm_health import STILL_RAD_S, STILL_WINDOW_S, JointLimits, manipulability, swing_problem

logger = logging.getLogger(__name__)


class ArmFault(RuntimeError):
    """A motion failed on the arm (a reflex, a lost connection, a waypoint not reached)."""


class ArmUntrusted(ArmFault):
    """The arm failed its tracking check after a recovery; it moves no more until reconnected."""


SETTLE_TIMEOUT_S = 5.0  # how long an arm may take to come to rest after a motion or a reconnect
RESTART_HINT = "Restart the arm (franky-sim: restart its server), then reconnect the robot"
CHECK_PROBE_M = 0.01  # the small checked motion after a recovery: down and back up from home
WAYPOINT_REACHED_M = 0.002  # how near a target counts as reached, for on_waypoint


@dataclass(frozen=True)
class Dynamics:
    """franky's relative dynamics factors, each in (0, 1] of the arm's limits."""

    velocity: float = 0.2
    acceleration: float = 0.1
    jerk: float = 0.1

    def __post_init__(self):
        for name in ("velocity", "acceleration", "jerk"):
            value = getattr(self, name)
            if not 0.0 < value <= 1.0:
                raise ValueError(f"The {name} factor must be in (0, 1], got {value}")


JOIN_POLL_S = 0.1
STOP_JOIN_S = 5.0
# A motion may take this long per metre of its path plus a fixed margin before it counts as hung: the
# slowest push runs at 0.1 of franky's velocity factor 0.2 (about 0.04 m/s)
MOTION_S_PER_M, MOTION_MARGIN_S = 50.0, 30.0


def motion_deadline_s(points: np.ndarray) -> float:
    """The longest a motion through ``points`` may run before it counts as hung: generous (over a
    minute for a push, about ten times what it takes); the way to the first point is in the margin."""
    path = float(np.sum(np.linalg.norm(np.diff(points, axis=0), axis=1))) if len(points) > 1 else 0.0
    return MOTION_MARGIN_S + MOTION_S_PER_M * path


@dataclass
class MotionReport:
    duration_s: float
    waypoint_errors_m: np.ndarray  # the measured tool tip's closest approach to each waypoint
    trace: np.ndarray  # (T, 3) measured tool-tip positions at 1 kHz, workspace frame
    ee_positions: np.ndarray  # (T, 3) the end effector's positions then, base frame
    external_force_n: np.ndarray  # (T, 3) the arm's estimate of the external force on it then, base frame


def import_franky():
    try:
        import franky
    except ImportError as err:
        raise ImportError("The Franka robot needs franky-control: pip install 'lerobot_robot_ppg[franka]'") from err
    return franky


class FrankaArm:
    def __init__(
        self, robot_ip: str, calibration: ArmCalibration, dynamics: Dynamics, realtime: bool, tolerance_m: float
    ):
        self.robot_ip = robot_ip
        self.calibration = calibration
        self.dynamics = dynamics
        self.realtime = realtime
        self.tolerance_m = tolerance_m
        self._robot = None
        self._limits: JointLimits | None = None  # read from the arm when first needed
        self.untrusted: str | None = None  # why the arm may not move, after a failed tracking check
        # Called from the control loop with k when the tool tip first comes within WAYPOINT_REACHED_M of
        # target k of a motion, in order: a hook at a push's phases (a push's targets are above the start,
        # inserted, pushed, retracted, home). Tests inject faults with it at a phase, not at a time.
        self.on_waypoint: Callable[[int], None] | None = None

    @property
    def is_connected(self) -> bool:
        return self._robot is not None

    def connect(self, check_envelope: bool = True) -> None:
        """Open the connection; ``check_envelope=False`` only to read poses (calibration)."""
        self._robot = self._open()
        self.untrusted = None
        tip = self.tip()
        if check_envelope:
            self.calibration.envelope.check(
                tip, "The tool tip (guide the arm into the envelope before connecting): point"
            )
            try:
                self.wait_until_still()
            except ArmFault as err:
                self._robot = None
                raise ConnectionError(
                    f"The Franka at {self.robot_ip} is not fit to move: {err}. {RESTART_HINT}"
                ) from err
        logger.info("Franka at %s connected; tool tip at %s m (workspace frame)", self.robot_ip, np.round(tip, 4))

    def _open(self):
        franky = import_franky()
        mode = franky.RealtimeConfig.Enforce if self.realtime else franky.RealtimeConfig.Ignore
        try:
            robot = franky.Robot(self.robot_ip, realtime_config=mode)
            robot.recover_from_errors()
        except franky.RealtimeException as err:
            raise ConnectionError(
                f"{err}. A real arm needs a PREEMPT_RT kernel; pass --robot.realtime=false only for franky-sim"
            ) from err
        except (franky.Exception, RuntimeError) as err:
            raise ConnectionError(f"Could not connect to the Franka at {self.robot_ip}: {err}") from err
        d = self.dynamics
        robot.relative_dynamics_factor = franky.RelativeDynamicsFactor(d.velocity, d.acceleration, d.jerk)
        limits = self.calibration.contact_limits
        robot.set_collision_behavior(list(limits.joint_torque_nm), list(limits.cartesian_force))
        logger.info("Collision behaviour sent to %s: %s", self.robot_ip, limits.describe())
        return robot

    def joints(self) -> np.ndarray:
        return np.array(self._robot.state.q)

    def manipulability(self) -> float:
        franky = import_franky()
        return manipulability(self._robot.model.zero_jacobian(franky.Frame.EndEffector, self._robot.state))

    def joint_margins(self, q: np.ndarray) -> np.ndarray:
        if self._limits is None:
            self._limits = JointLimits.from_urdf(self._robot.model_urdf)
        return self._limits.margins(q)

    def wait_until_still(self, timeout_s: float = SETTLE_TIMEOUT_S) -> np.ndarray:
        """Wait for every joint to come to rest; raises ``ArmFault`` if one keeps moving. A motion started
        while the arm still moves (after a lost connection the arm coasts on) sends franky-sim's arm
        into a joint configuration far outside its range."""
        deadline = time.monotonic() + timeout_s
        before = self.joints()
        while True:
            time.sleep(STILL_WINDOW_S)
            now = self.joints()
            speed = np.abs(now - before) / STILL_WINDOW_S
            if speed.max() <= STILL_RAD_S:
                return now
            if time.monotonic() > deadline:
                moving = int(np.argmax(speed))
                raise ArmFault(
                    f"joint {moving + 1} still moves at {speed[moving]:.3f} rad/s {timeout_s:.0f} s "
                    "after the arm should have stopped"
                )
            before = now

    def move_without_swing(
        self,
        points: np.ndarray,
        tolerance_m: float,
        factors: Sequence[float] | None = None,
        from_outside: bool = False,
    ) -> None:
        """A motion checked twice: each point reached within ``tolerance_m``, and no joint swung far more
        than the tool's straight path needs."""
        start = self.wait_until_still()
        path = np.vstack([self.tip(), np.atleast_2d(points)])
        self.move_tip_through(points, factors, from_outside=from_outside, tolerance_m=tolerance_m)
        length = float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum())
        problem = swing_problem(start, self.wait_until_still(), length)
        if problem:
            raise ArmFault(problem)

    def verify_tracking(self, home: np.ndarray, tolerance_m: float) -> str:
        """After a recovery: home, then a small motion down and back, each within ``tolerance_m`` and
        without a joint swing. On failure the arm refuses every later motion until reconnected."""
        home = np.asarray(home, dtype=np.float64)
        probe = home - [0.0, 0.0, CHECK_PROBE_M]
        try:
            self.move_without_swing(home[None], tolerance_m)
            self.move_without_swing(np.array([probe, home]), tolerance_m)
        except (ArmFault, RuntimeError) as err:
            raise self._distrust(err) from err
        return (
            f"the arm tracked home and a {CHECK_PROBE_M * 1000:.0f} mm check motion within {tolerance_m * 1000:.1f} mm"
        )

    def _ee_pose(self) -> np.ndarray:
        return np.asarray(self._robot.current_cartesian_state.pose.end_effector_pose.matrix)

    def tip(self) -> np.ndarray:
        """The measured tool tip in the workspace frame."""
        return self.calibration.tip_of(self._ee_pose())

    def move_tip_through(
        self,
        points: np.ndarray,
        factors: Sequence[float] | None = None,
        from_outside: bool = False,
        tolerance_m: float | None = None,
    ) -> MotionReport:
        """One blocking motion of the tool tip through workspace-frame ``points`` (N, 3); ``factors``
        scale the dynamics of the way to each point. ``from_outside`` lets a recovery start outside;
        ``tolerance_m`` replaces the arm's fault limit (``math.inf``: only measure)."""
        franky = import_franky()
        if self.untrusted is not None:
            raise ArmUntrusted(
                f"The arm failed its tracking check after a recovery ({self.untrusted}); nothing was sent. "
                f"{RESTART_HINT}"
            )
        tolerance_m = self.tolerance_m if tolerance_m is None else tolerance_m
        points = np.atleast_2d(np.asarray(points, dtype=np.float64))
        envelope = self.calibration.envelope
        envelope.check(points, "Tool tip target")  # the gate: before anything is sent
        if not from_outside:
            envelope.check(self.tip(), "The current tool tip")
        factors = [1.0] * len(points) if factors is None else list(factors)
        waypoints = [
            franky.CartesianWaypoint(
                franky.Affine(pose), relative_dynamics_factor=franky.RelativeDynamicsFactor(*_values(f))
            )
            for pose, f in zip(self.calibration.ee_targets(points), factors, strict=True)
        ]
        motion = franky.CartesianWaypointMotion(waypoints)
        measured: list[np.ndarray] = []
        forces: list[np.ndarray] = []
        reached = [0]  # targets reached so far, for on_waypoint

        def on_state(state, *_):
            measured.append(np.asarray(state.O_T_EE.matrix))
            forces.append(np.asarray(state.O_F_ext_hat_K)[:3])
            hook = self.on_waypoint
            if hook is not None and reached[0] < len(points):
                tip = self.calibration.tip_of(measured[-1][None])[0]
                if np.linalg.norm(tip - points[reached[0]]) < WAYPOINT_REACHED_M:
                    reached[0] += 1
                    hook(reached[0] - 1)

        motion.register_callback(on_state)
        start = time.monotonic()
        self._robot.move(motion, asynchronous=True)
        self._join(motion_deadline_s(points))
        duration = time.monotonic() - start
        poses = np.stack(measured) if measured else self._ee_pose()[None]
        trace = self.calibration.tip_of(poses)
        errors = np.array([np.min(np.linalg.norm(trace - p, axis=1)) for p in points])
        final = float(np.linalg.norm(self.tip() - points[-1]))
        worst = int(np.argmax(errors))
        if errors[worst] > tolerance_m or final > tolerance_m:
            raise ArmFault(
                f"The arm did not reach waypoint {worst} {np.round(points[worst], 4).tolist()} m within "
                f"{tolerance_m * 1000:.1f} mm (closest {errors[worst] * 1000:.1f} mm, final error "
                f"{final * 1000:.1f} mm): out of reach, blocked, or stopped by a reflex"
            )
        external = np.stack(forces) if forces else np.zeros((1, 3))
        return MotionReport(duration, errors, trace, poses[:, :3, 3], external)

    def run_push(self, waypoints: np.ndarray, speed_factor: float, tolerance_m: float | None = None) -> MotionReport:
        """A push's waypoints (above its start, at the insertion level, above its end) as the robot runs
        them, in one blocking motion: down and along at ``speed_factor`` of the dynamics, up, home. The
        report's errors are the waypoints' and then home's."""
        slow = [speed_factor] * (len(waypoints) - 2)
        points = np.vstack([waypoints, self.calibration.home])
        return self.move_tip_through(points, [1.0, *slow, 1.0, 1.0], tolerance_m=tolerance_m)

    def _join(self, deadline_s: float) -> None:
        """Wait for the motion in short joins (so that Ctrl+C and SIGTERM get through); one still running
        after ``deadline_s`` is stopped and is a fault: an arm that does not converge (franky-sim does
        this near its singularities) would otherwise hang the caller."""
        waited = time.monotonic()
        while not self._robot.join_motion(JOIN_POLL_S):
            if time.monotonic() - waited > deadline_s:
                self._robot.stop()
                try:  # the stopped motion ends with franky's preemption error: take it, or the next move gets it
                    self._robot.join_motion(STOP_JOIN_S)
                except (import_franky().Exception, RuntimeError):
                    pass
                raise ArmFault(
                    f"The motion did not finish within {deadline_s:.0f} s and was stopped: the arm does not "
                    "converge there (near a singularity or a joint limit)"
                )

    def recover(self, clearance_z: float, cause: BaseException) -> str:
        """Clear the arm's errors (reconnecting when the connection died) and retract the tool tip
        straight up to clearance height; returns what was done, raises ``ArmFault`` if impossible."""
        franky = import_franky()
        if isinstance(cause, franky.NetworkException) or not self.recover_in_place():
            self._robot = None  # libfranka's connection does not survive a network fault
            try:
                self._robot = self._open()
            except ConnectionError as err:
                raise ArmFault(f"automatic recovery failed, the arm is unreachable ({err})") from err
        tip = self.tip()
        envelope = self.calibration.envelope
        target = np.clip([tip[0], tip[1], max(tip[2], clearance_z)], envelope.low, envelope.high)
        try:
            # waits for the arm to stop first: a motion started on a coasting arm swings it astray
            self.move_without_swing(target[None], self.tolerance_m, [0.5], from_outside=True)
        except (franky.Exception, RuntimeError) as err:
            failed = f"recovered from the error, but the retract to {np.round(target, 3).tolist()} failed: {err}"
            raise self._distrust(failed) from err
        return f"recovered from the error and retracted the tool to {np.round(target, 3).tolist()} m"

    def _distrust(self, err: BaseException | str) -> ArmUntrusted:
        self.untrusted = str(err)
        return ArmUntrusted(
            f"the arm failed its tracking check after recovering ({err}); it accepts no more motions. {RESTART_HINT}"
        )

    def recover_in_place(self) -> bool:
        """Clear the arm's errors on the open connection; False where that fails."""
        franky = import_franky()
        try:
            self._robot.recover_from_errors()
            return True
        except (franky.Exception, RuntimeError):
            return False

    def disconnect(self) -> None:
        self._robot = None


def _values(factor: float) -> tuple[float, float, float]:
    # a waypoint's factor multiplies the robot-wide one; franky wants each in (0, 1]
    f = min(1.0, max(1e-3, float(factor)))
    return f, f, f
