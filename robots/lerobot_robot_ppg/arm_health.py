"""What the arm's own model says about where it stands: joint-limit margins (limits from the URDF the
arm reports), manipulability, and joint swings out of proportion to a tool move.

A motion started while franky-sim's arm still coasts after a lost connection swings its joints into
another configuration (a commanded joint outside its range), while the tool tip still reaches its
targets; later motions then miss by centimetres (docs/franka.md, "Recovering from a fault").
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass

import numpy as np

STILL_RAD_S = 0.01  # the fastest joint of an arm at rest, averaged over STILL_WINDOW_S
STILL_WINDOW_S = 0.1  # franky-sim's joint 7 chatters at about 0.08 rad/s in place; a window averages it out
SWING_RAD_PER_M = 4.0  # a straight move of the tool at fixed orientation turns no joint more than this
SWING_SLACK_RAD = 0.1


@dataclass(frozen=True)
class JointLimits:
    lower: np.ndarray
    upper: np.ndarray

    @classmethod
    def from_urdf(cls, urdf: str) -> JointLimits:
        """The limits of the arm's revolute joints, in the URDF's order."""
        joints = [j for j in ET.fromstring(urdf).iter("joint") if j.get("type") == "revolute"]
        limits = [j.find("limit") for j in joints]
        if not limits or any(limit is None for limit in limits):
            raise ValueError("The arm's URDF has no joint limits; franky-control >= 1.0 reads them from the arm")
        return cls(
            np.array([float(limit.get("lower")) for limit in limits]),
            np.array([float(limit.get("upper")) for limit in limits]),
        )

    def margins(self, q: np.ndarray) -> np.ndarray:
        """How far each joint is from its nearer limit (rad); negative outside the range."""
        q = np.asarray(q, dtype=np.float64)
        return np.minimum(q - self.lower, self.upper - q)


def manipulability(jacobian: np.ndarray) -> float:
    """Yoshikawa's measure sqrt(det(J J^T)) of the 6x7 Jacobian: 0 at a singularity."""
    jacobian = np.asarray(jacobian, dtype=np.float64)
    return float(np.sqrt(max(np.linalg.det(jacobian @ jacobian.T), 0.0)))


def swing_problem(q_before: np.ndarray, q_after: np.ndarray, distance_m: float) -> str | None:
    """A joint that turned far more than a straight move of ``distance_m`` needs: the arm swung through
    another configuration (franky-sim's after a lost connection), which the next motions cannot trust."""
    turned = np.abs(np.asarray(q_after) - np.asarray(q_before))
    allowed = SWING_RAD_PER_M * distance_m + SWING_SLACK_RAD
    joint = int(np.argmax(turned))
    if turned[joint] <= allowed:
        return None
    return (
        f"joint {joint + 1} turned {turned[joint]:.2f} rad for a {distance_m * 1000:.0f} mm move "
        f"(at most {allowed:.2f} rad expected)"
    )
