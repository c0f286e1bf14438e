"""What a push does to the plant, read from the physics without changing it: the peak contact force
between the tool and the plant, the energy the tool puts into the plant (its positive work), and the largest bend of any plant
joint away from where it was before the push (a damage proxy: the paper's future work asks to rank
pushes by the damage they cause).

The forces are MuJoCo's contact forces (``mj_contactForce``) of the contacts between the tool's geoms
and the plant's, summed as vectors: the net force on the plant at that step.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np


@dataclass(frozen=True)
class PlantLoad:
    peak_force_n: float  # largest net tool-plant contact force at any step (N)
    work_mj: float  # energy the tool put into the plant (mJ): force along the tool's motion, where positive
    peak_bend_deg: float  # largest change of any plant hinge angle from its angle before the push (deg)


class PlantLoadMeter:
    """Follows one push step by step (``after_step``), then reports its ``PlantLoad``."""

    def __init__(self, model: mujoco.MjModel, tool_geoms: np.ndarray, plant_geoms: np.ndarray):
        self.model = model
        self.tool = np.zeros(model.ngeom, dtype=bool)
        self.tool[tool_geoms] = True
        self.plant = np.zeros(model.ngeom, dtype=bool)
        self.plant[plant_geoms] = True
        plant_bodies = np.unique(model.geom_bodyid[plant_geoms])
        hinges = np.flatnonzero(
            (model.jnt_type == mujoco.mjtJoint.mjJNT_HINGE) & np.isin(model.jnt_bodyid, plant_bodies)
        )
        self.hinge_qpos = model.jnt_qposadr[hinges]
        self._wrench = np.zeros(6)

    def start(self, data: mujoco.MjData, tool_position: np.ndarray) -> None:
        self.rest = data.qpos[self.hinge_qpos].copy()
        self.last_tool = np.asarray(tool_position, dtype=np.float64).copy()
        self.peak_force = self.work = self.peak_bend = self.force_n = 0.0

    def after_step(self, data: mujoco.MjData, tool_position: np.ndarray, world_from_workspace: np.ndarray) -> None:
        force = self._force_on_plant(data)  # world frame
        self.force_n = float(np.linalg.norm(force))
        step = world_from_workspace[:3, :3] @ (np.asarray(tool_position) - self.last_tool)
        self.last_tool = np.asarray(tool_position, dtype=np.float64).copy()
        self.peak_force = max(self.peak_force, self.force_n)
        self.work += max(0.0, float(force @ step))  # what the plant gives back as it springs is not undone
        if self.hinge_qpos.size:
            self.peak_bend = max(self.peak_bend, float(np.abs(data.qpos[self.hinge_qpos] - self.rest).max()))

    def _force_on_plant(self, data: mujoco.MjData) -> np.ndarray:
        total = np.zeros(3)
        n = data.ncon
        if n == 0:
            return total
        g1, g2 = data.contact.geom1[:n], data.contact.geom2[:n]
        touching = np.flatnonzero((self.tool[g1] & self.plant[g2]) | (self.plant[g1] & self.tool[g2]))
        for i in touching:
            mujoco.mj_contactForce(self.model, data, int(i), self._wrench)
            frame = data.contact.frame[i].reshape(3, 3)  # rows: normal, then the tangents
            on_geom2 = frame.T @ self._wrench[:3]  # what geom1 exerts on geom2
            total += on_geom2 if self.plant[g2[i]] else -on_geom2
        return total

    def result(self) -> PlantLoad:
        return PlantLoad(self.peak_force, 1000.0 * self.work, math.degrees(self.peak_bend))
