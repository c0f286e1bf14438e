"""What a push did to the plant, as the Franka felt it: from the arm's estimate of the external force on
its end effector (libfranka's ``O_F_ext_hat_K``), sampled at 1 kHz through the push's motion.

Only the push itself counts: from the tool's arrival above the start to its arrival above the end, so that
the estimate's errors while the arm sweeps to and from home are left out. The estimate's offset (the
tool's mass and the model's bias) is its value at the first of those arrivals, where the tool is in the air
and at rest. A real arm cannot see how far a leaf bent: that figure is NaN.
"""

from __future__ import annotations

import math

import numpy as np

OFFSET_WINDOW = 20  # samples (20 ms at 1 kHz) averaged for the estimate's offset


def arrival_indices(trace: np.ndarray, points: np.ndarray) -> np.ndarray:
    """For each of ``points`` (N, 3), in order, the sample of ``trace`` (T, 3) nearest to it after the one
    before's: when the tool arrived there."""
    arrivals, start = [], 0
    for point in np.atleast_2d(points):
        start += int(np.argmin(np.linalg.norm(trace[start:] - point, axis=1)))
        arrivals.append(start)
    return np.array(arrivals)


def push_load_from_motion(
    trace: np.ndarray, ee_positions: np.ndarray, external_force_n: np.ndarray, push_waypoints: np.ndarray
) -> tuple[float, float, float]:
    """(peak force N, work mJ, NaN) of a push whose tool-tip ``trace`` (T, 3, workspace frame), end-effector
    positions and external force estimates (T, 3 each, base frame) were sampled together; the push's
    waypoints are its first ``len(push_waypoints)`` targets."""
    if len(trace) < 2:
        return 0.0, 0.0, math.nan
    first, last = arrival_indices(trace, push_waypoints)[[0, -1]]
    offset = external_force_n[first : first + OFFSET_WINDOW].mean(axis=0)
    force = external_force_n[first : last + 1] - offset
    peak = float(np.linalg.norm(force, axis=1).max())
    # A plant at rest before the push takes in net work >= 0 (it stores or dissipates it). The estimate's
    # sign is reported both ways (the force on the arm, or the arm's on the world), so its magnitude.
    steps = np.diff(ee_positions[first : last + 1], axis=0)
    work_j = abs(float(np.sum(force[:-1] * steps)))
    return peak, work_j * 1000.0, math.nan
