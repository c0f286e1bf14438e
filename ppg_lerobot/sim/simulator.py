"""The simulated plant test-bed: MuJoCo physics, a kinematic grabber, RGB-D rendering and ground truth.

``PlantSim`` executes the paper's 4-waypoint push primitive (approach, insert, push, retract), lets the
plant settle, and renders what an RGB-D camera sees, resampled onto the plant's workspace map exactly as
a real robot's frames are. Ground truth (board / plant / robot segmentation, the plant's rigid pose) is
available through ``ground_truth()`` for validation only; it is never part of an observation.

Speed comes from MuJoCo 4's island sleeping: every scene is settled once with sleep off and heavy
damping, then put to sleep; a push wakes only what it touches, and everything falls asleep again before
the after-image, so untouched vines cannot drift.
"""

from __future__ import annotations

import copy
import math

import mujoco
import numpy as np

from ..actions import Push, push_waypoints
from ..geometry import (
    CameraModel,
    MapImages,
    MapLookup,
    board_lookup,
    capsule_footprint,
    make_workspace_maps,
)
from ..plants import get_plant, plant_setup
from . import scene_cache
from .config import SimConfig, check_sim_config
from .plant_load import PlantLoadMeter
from .records import GroundTruth, PushResult, SceneObservation, SimSnapshot, ToolMove
from .rendering import headless_renderer, render_rgbd
from .scene import (
    CLASS_OTHER,
    CLASS_PLANT,
    CLASS_ROBOT,
    CLASS_SURFACE,
    PLANT_BASE_BODY,
    PLANT_PREFIX,
    TOOL_BODY,
    SceneModel,
    quat_from_matrix,
    rotation_zyx,
)
from .sensor import apply_sensor

SLEEP_FLAG = int(mujoco.mjtEnableBit.mjENBL_SLEEP)
NEVER_SLEEP = int(mujoco.mjtSleepPolicy.mjSLEEP_NEVER)


def integrator_code(name: str) -> int:
    """MuJoCo's code of an integrator named as SimConfig.integrator takes it (euler, implicitfast, ...)."""
    return int(getattr(mujoco.mjtIntegrator, f"mjINT_{name.upper()}"))


def build_scene(config: SimConfig, seed: int) -> SceneModel:
    plant = get_plant(config.plant)
    return plant.build_scene(plant.scene_params(config.variant, config.size), seed)


class PlantSim:
    def __init__(self, config: SimConfig | None = None):
        self.config = config or SimConfig()
        check_sim_config(self.config)
        self.setup = plant_setup(self.config.plant, self.config.excluded_rect)
        self._renderer: mujoco.Renderer | None = None
        self.seed: int | None = None
        self.reset(self.config.seed)

    # ---- scene life cycle --------------------------------------------------------------------------
    def reset(self, seed: int | None = None) -> None:
        """Put the plant of ``seed`` (default: the current one) in front of the camera, at rest.

        A new seed builds and settles a new scene; the current seed restores its settled state exactly.
        """
        seed = self.seed if seed is None else int(seed)
        if seed != self.seed:
            self._build(seed)
        mujoco.mj_copyData(self.data, self.model, self._settled)
        self._wobble_rng = np.random.default_rng([seed, 1])
        self._observations = 0
        self._wobble = np.zeros(5)  # yaw, tilt about x, tilt about y, shift x, shift y
        self.tool_position = self._workspace_of(self.data.mocap_pos[self._tool_mocap])
        mujoco.mj_forward(self.model, self.data)

    def snapshot(self) -> SimSnapshot:
        """The complete state of the current scene, to come back to with ``restore``."""
        return SimSnapshot(
            self.seed,
            copy.copy(self.data),
            self.tool_position.copy(),
            self._wobble.copy(),
            copy.deepcopy(self._wobble_rng.bit_generator.state),
            self._observations,
        )

    def restore(self, snapshot: SimSnapshot) -> None:
        if snapshot.seed != self.seed:
            raise ValueError(f"Snapshot of scene {snapshot.seed} cannot be restored into scene {self.seed}")
        mujoco.mj_copyData(self.data, self.model, snapshot.data)
        self.tool_position = snapshot.tool_position.copy()
        self._wobble = snapshot.wobble.copy()
        self._wobble_rng.bit_generator.state = copy.deepcopy(snapshot.wobble_rng_state)
        self._observations = snapshot.observations
        mujoco.mj_forward(self.model, self.data)

    def _build(self, seed: int) -> None:
        self.close()
        key = scene_cache.scene_key(self.config, seed)
        cached = scene_cache.load(key)
        if cached is None:
            self.scene = build_scene(self.config, seed)
            self.model = mujoco.MjModel.from_xml_string(self.scene.xml)
            if self.config.integrator is not None:
                self.model.opt.integrator = integrator_code(self.config.integrator)
        else:
            self.scene, self.model, self._settled = cached
        scene = self.scene
        self.data = mujoco.MjData(self.model)
        self.seed = seed
        self._base_damping = self.model.dof_damping.copy()
        self._tool_body = self.model.body(TOOL_BODY).id
        self._tool_mocap = self.model.body(TOOL_BODY).mocapid[0]
        self._sleep_policy = self.model.tree_sleep_policy.copy()
        self._plant_mocap = self.model.body(PLANT_BASE_BODY).mocapid[0] if scene.wobble is not None else None
        self._camera_id = self.model.camera(scene.camera_name).id
        self._geom_classes = self._classify_geoms()
        classes = self._geom_classes
        self._load = PlantLoadMeter(
            self.model, np.flatnonzero(classes == CLASS_ROBOT), np.flatnonzero(classes == CLASS_PLANT)
        )
        if cached is None:
            self._set_sleep_lengths()
            self._presettle()
            self._settled = copy.copy(self.data)
            scene_cache.store(key, scene, self.model, self._settled)
        else:
            mujoco.mj_copyData(self.data, self.model, self._settled)
        self._renderer = headless_renderer(self.model, self.config.camera_height, self.config.camera_width)
        mujoco.mj_forward(self.model, self.data)
        self.camera = self._camera_model()
        is_board = self.setup.workspace_map.projection == "board"
        self._board = board_lookup(self.camera, self.setup.workspace_map) if is_board else None

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    def __del__(self):
        try:
            self.close()
        except Exception:
            pass

    def _set_sleep_lengths(self) -> None:
        """Measure each hinge's velocity for the sleep test at the far end of what it carries.

        MuJoCo scales angular velocities by a length of the hinge's own geometry, so a whole vine
        swinging slowly about its top hinge, its tip still moving centimetres per second, would count as
        at rest and be frozen mid-swing. With the carried length, the tolerance bounds the speed of the
        tip instead.
        """
        m, d = self.model, self.data
        mujoco.mj_kinematics(m, d)
        reach = np.zeros(m.nbody)  # farthest geometry of each body, from its origin
        np.maximum.at(reach, m.geom_bodyid, np.linalg.norm(d.geom_xpos - d.xpos[m.geom_bodyid], axis=1) + m.geom_rbound)
        subtree = [[b] for b in range(m.nbody)]
        for b in range(m.nbody - 1, 0, -1):  # MuJoCo numbers every body after its parent
            subtree[m.body_parentid[b]].extend(subtree[b])
        for dof in np.flatnonzero(m.jnt_type[m.dof_jntid] == mujoco.mjtJoint.mjJNT_HINGE):
            carried = np.array(subtree[m.dof_bodyid[dof]])
            length = np.max(np.linalg.norm(d.xpos[carried] - d.xanchor[m.dof_jntid[dof]], axis=1) + reach[carried])
            m.dof_length[dof] = max(length, m.dof_length[dof])

    def _presettle(self) -> None:
        m = self.model
        m.opt.enableflags &= ~SLEEP_FLAG
        m.dof_damping[:] = self._base_damping * self.scene.presettle_damping
        self._step(int(self.scene.presettle_s / m.opt.timestep))
        m.dof_damping[:] = self._base_damping
        if self.config.sleep:
            m.opt.enableflags |= SLEEP_FLAG
            self._wait_for_sleep(3.0)

    # ---- physics -----------------------------------------------------------------------------------
    def _step(self, n: int) -> None:
        for _ in range(n):
            mujoco.mj_step(self.model, self.data)

    def awake_trees(self) -> int:
        return int(np.sum(self.data.tree_asleep < 0))

    def _wait_for_sleep(self, max_s: float) -> int:
        if not self.config.sleep:
            return 0
        steps = 0
        while self.awake_trees() and steps * self.model.opt.timestep < max_s:
            mujoco.mj_step(self.model, self.data)
            steps += 1
        return steps

    def _world_of(self, p_ws: np.ndarray) -> np.ndarray:
        t = self.scene.world_from_workspace
        return t[:3, :3] @ p_ws + t[:3, 3]

    def _workspace_of(self, p_world: np.ndarray) -> np.ndarray:
        t = self.scene.world_from_workspace
        return t[:3, :3].T @ (np.asarray(p_world) - t[:3, 3])

    def _set_tool(self, p_ws: np.ndarray) -> None:
        self.data.mocap_pos[self._tool_mocap] = self._world_of(p_ws)
        self.tool_position = np.asarray(p_ws, dtype=np.float64).copy()

    @staticmethod
    def _plant_pose_world(wobble: np.ndarray) -> np.ndarray:
        """world_from_plant for a wobble (yaw, tilt about x, tilt about y, shift x, shift y)."""
        yaw, tilt_x, tilt_y, dx, dy = wobble
        pose = np.eye(4)
        pose[:3, :3] = rotation_zyx(yaw, tilt_y, tilt_x)
        pose[:3, 3] = [dx, dy, 0.0]
        return pose

    def _next_wobble(self) -> np.ndarray:
        w = self.scene.wobble
        step = np.array(
            [
                math.radians(w.max_yaw_deg),
                math.radians(w.max_tilt_deg),
                math.radians(w.max_tilt_deg),
                w.max_shift,
                w.max_shift,
            ]
        )
        return np.clip(self._wobble + self._wobble_rng.uniform(-step, step), -2 * step, 2 * step)

    def push(self, push: Push) -> PushResult:
        """Execute one push primitive, clipped to the workspace; return what was executed."""
        executed = self.setup.action_space.clip(push)
        waypoints = push_waypoints(executed, self.setup.clearance_z)
        timeline = self.config.timeline
        phases = [
            (waypoints[0], waypoints[1], timeline.insert_s),
            (waypoints[1], waypoints[2], executed.length / timeline.push_speed),
            (waypoints[2], waypoints[3], timeline.retract_s),
        ]
        self._set_tool(waypoints[0])  # above the start: clear of the plant, so the move there is free
        self._load.start(self.data, self.tool_position)
        wobble_from = self._wobble
        wobble_to = self._next_wobble() if self._plant_mocap is not None else wobble_from
        move = ToolMove(self._steps_of(phases), wobble_from, wobble_to, np.zeros(self.model.ntree, dtype=bool))
        move.tool_min, move.tool_max = waypoints.min(axis=0), waypoints.max(axis=0)
        limit = self.config.tool_force_limit_n
        for a, b, duration in phases[:-1]:  # down, then along, unless the arm's contact limit stops it
            if self._move_tool(move, a, b, duration, limit):
                break
        if move.reflex:  # the retract, straight up from where the tool stopped
            up = np.array([*self.tool_position[:2], waypoints[3][2]])
            self._move_tool(move, self.tool_position.copy(), up, timeline.retract_s, None)
        else:
            self._move_tool(move, *phases[-1], None)
        self._wobble = move.wobble_now if move.reflex else wobble_to  # a push that ran whole reached wobble_to
        steps = move.steps + self._settle(move.held)
        return PushResult(
            executed, steps, self.awake_trees(), move.tool_min, move.tool_max, self._load.result(), move.reflex
        )

    def _steps_of(self, phases: list) -> int:
        return sum(max(1, round(duration / self.model.opt.timestep)) for *_, duration in phases)

    def _move_tool(self, move: ToolMove, a: np.ndarray, b: np.ndarray, duration: float, limit: float | None) -> bool:
        """Move the tool from ``a`` to ``b`` in ``duration``, stepping the physics; True where it stopped
        because the tool pressed the plant harder than ``limit`` (N)."""
        n = max(1, round(duration / self.model.opt.timestep))
        for i in range(n):
            s = 0.5 - 0.5 * math.cos(math.pi * (i + 1) / n)  # smooth start and stop
            self._set_tool(a + (b - a) * s)
            move.tool_min = np.minimum(move.tool_min, self.tool_position)
            move.tool_max = np.maximum(move.tool_max, self.tool_position)
            move.steps += 1
            if self._plant_mocap is not None:
                move.wobble_now = move.wobble_from + (move.wobble_to - move.wobble_from) * move.steps / move.steps_total
                self._move_plant(move.wobble_now)
            mujoco.mj_step(self.model, self.data)
            move.held |= self._hold_newly_woken(move.held)
            self._load.after_step(self.data, self.tool_position, self.scene.world_from_workspace)
            if limit is not None and self._load.force_n > limit:
                move.reflex = True
                return True
        return False

    def _settle(self, held: np.ndarray) -> int:
        """Keep the trees the push woke (``held``) awake until each has been calm for calm_s (at most
        settle_s), so that they finish springing back instead of dozing off on the way; then let
        everything sleep."""
        m, d, timeline = self.model, self.data, self.config.timeline
        calm_needed = round(timeline.calm_s / m.opt.timestep)
        calm = np.zeros(m.ntree, dtype=np.int64)
        seen = held.copy()
        held = held.copy()
        steps = 0
        while held.any() and steps * m.opt.timestep < timeline.settle_s:
            mujoco.mj_step(m, d)
            steps += 1
            woken = self._hold_newly_woken(seen)  # by a tree that is still settling
            held |= woken
            seen |= woken
            calm = np.where(self._tree_speeds() < m.opt.sleep_tolerance, calm + 1, 0)
            released = held & (calm >= calm_needed)
            m.tree_sleep_policy[released] = self._sleep_policy[released]
            held &= ~released
        m.tree_sleep_policy[held] = self._sleep_policy[held]
        return steps + self._wait_for_sleep(timeline.max_sleep_wait_s)

    def _tree_speeds(self) -> np.ndarray:
        """Per kinematic tree, its fastest dof's speed in m/s (angular speed times carried length)."""
        speed = np.abs(self.data.qvel) * self.model.dof_length
        return np.maximum.reduceat(speed, self.model.tree_dofadr) if speed.size else np.zeros(0)

    def null_rollout(self, seconds: float) -> int:
        """The push timeline with the tool kept clear and every tree awake: what the scene does when
        nothing touches it. Sleep cannot hide drift here, so this measures the simulator's drift."""
        self.data.qvel[:] = -0.0  # bytewise non-zero: wakes every island
        self.model.tree_sleep_policy[:] = NEVER_SLEEP
        steps = round(seconds / self.model.opt.timestep)
        self._step(steps)
        return steps + self._settle(np.ones(self.model.ntree, dtype=bool))

    def _hold_newly_woken(self, known: np.ndarray) -> np.ndarray:
        """Forbid sleep to the trees that are awake and not in ``known``; return them.

        The mocap tool has no velocity for MuJoCo's sleep test, so a vine pinned against the slowing
        tool would fall asleep bent around it; and a disturbed tangle takes seconds to come to rest, so
        vines pushed by their neighbours would fall asleep on the way and hold strain that the next push
        releases. What a push wakes is therefore held awake until ``_settle`` finds it calm.
        """
        woken = (self.data.tree_asleep < 0) & ~known
        self.model.tree_sleep_policy[woken] = NEVER_SLEEP
        return woken

    def _move_plant(self, wobble: np.ndarray) -> None:
        pose = self._plant_pose_world(wobble)
        self.data.mocap_pos[self._plant_mocap] = pose[:3, 3]
        self.data.mocap_quat[self._plant_mocap] = quat_from_matrix(pose[:3, :3])
        # Trees hanging from a moving mocap body keep zero joint velocity and would doze off in place;
        # -0.0 is bytewise non-zero, which MuJoCo takes as a wake-up call, and is otherwise harmless.
        self.data.qvel[self.data.qvel == 0] = -0.0

    def park(self) -> None:
        """Move the tool (at clearance height) to its parking pose, out of the camera's view."""
        # After a push the tool is retracted to clearance height, so the way to the parking pose is free.
        self._set_tool(self._workspace_of(self.model.body(TOOL_BODY).pos))
        mujoco.mj_forward(self.model, self.data)

    # ---- sensing -----------------------------------------------------------------------------------
    def _camera_model(self) -> CameraModel:
        w, h = self.config.camera_width, self.config.camera_height
        fovy = math.radians(self.model.cam_fovy[self._camera_id])
        f = (h / 2.0) / math.tan(fovy / 2.0)
        world_from_cam = np.eye(4)
        world_from_cam[:3, :3] = self.data.cam_xmat[self._camera_id].reshape(3, 3) @ np.diag([1.0, -1.0, -1.0])
        world_from_cam[:3, 3] = self.data.cam_xpos[self._camera_id]
        workspace_from_camera = np.linalg.inv(self.scene.world_from_workspace) @ world_from_cam
        return CameraModel(w, h, f, f, (w - 1) / 2.0, (h - 1) / 2.0, workspace_from_camera)

    def _segmentation(self) -> np.ndarray:
        r = self._renderer
        r.update_scene(self.data, camera=self._camera_id)
        r.enable_segmentation_rendering()
        try:
            return r.render().copy()
        finally:
            r.disable_segmentation_rendering()

    def _tool_footprint(self) -> np.ndarray:
        tip = self.tool_position
        top = tip + np.array([0.0, 0.0, self.scene.tool_length])
        return capsule_footprint(self.camera, tip, top, self.scene.tool_radius)

    def _frames(self) -> tuple[np.ndarray, np.ndarray]:
        mujoco.mj_forward(self.model, self.data)
        rgb, depth = render_rgbd(self._renderer, self.data, self._camera_id)
        depth[depth >= self.model.vis.map.zfar * self.model.stat.extent * 0.999] = 0.0  # nothing there
        return rgb, depth

    def observe(self, with_exact_maps: bool = False) -> SceneObservation:
        exact = self._frames()
        rgb, depth = self._sensed(*exact)
        maps, _ = self._maps(rgb, depth)
        exact_maps = None
        if with_exact_maps:
            exact_maps = self._maps(*exact)[0] if self.config.sensor.enabled else maps
        return SceneObservation(rgb, depth, self.camera, maps, self.tool_position.copy(), exact_maps)

    def _sensed(self, rgb: np.ndarray, depth: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The frames as the modelled camera delivers them; each observation of a scene draws its own
        errors, reproducibly from the scene's seed."""
        if not self.config.sensor.enabled:
            return rgb, depth
        rng = np.random.default_rng([self.seed, 2, self._observations])
        self._observations += 1
        return apply_sensor(self.config.sensor, rgb, depth, self.camera.fx, rng)

    def _maps(self, rgb: np.ndarray, depth: np.ndarray) -> tuple[MapImages, MapLookup]:
        return make_workspace_maps(
            rgb, depth, self.camera, self.setup.workspace_map, occluded=self._tool_footprint(), board=self._board
        )

    def ground_truth(self) -> GroundTruth:
        """Exact segmentation of what the camera sees now, in camera and map pixels. Validation only."""
        rgb, depth = self._frames()
        _, lookup = self._maps(rgb, depth)
        seg = self._segmentation()
        ids, types = seg[..., 0], seg[..., 1]
        classes = np.full(ids.shape, CLASS_OTHER, dtype=np.uint8)
        is_geom = (types == int(mujoco.mjtObj.mjOBJ_GEOM)) & (ids >= 0)
        classes[is_geom] = self._geom_classes[ids[is_geom]]
        pose = None
        if self._plant_mocap is not None:
            pose = np.linalg.inv(self.scene.world_from_workspace) @ self._plant_pose_world(self._wobble)
        return GroundTruth(classes, lookup.resample(classes, fill=CLASS_OTHER), pose)

    def _classify_geoms(self) -> np.ndarray:
        classes = np.full(self.model.ngeom, CLASS_OTHER, dtype=np.uint8)
        for g in range(self.model.ngeom):
            body = self.model.body(self.model.geom_bodyid[g]).name
            if self.model.geom(g).name in self.scene.surface_geoms:
                classes[g] = CLASS_SURFACE
            elif body == TOOL_BODY:
                classes[g] = CLASS_ROBOT
            elif body.startswith(PLANT_PREFIX):
                classes[g] = CLASS_PLANT
        return classes
