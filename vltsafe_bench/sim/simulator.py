"""A thin shell around MuJoCo: control, stepping and the read-out of the task state.

The env hands this class actions and placements and gets plain arrays back (``SceneState``);
all task logic (margins, outcomes, tokens) lives in ``vltsafe_bench.core``.

Actuation follows the reference (docs/reference.md §1.2): a mocap target dragged by the action and
welded to the end-effector, the arm's motors set to ``qfrc_bias`` once per env step (gravity
and Coriolis compensation), fingers commanded closed.
"""
from __future__ import annotations

import copy
import logging
import math
from typing import NamedTuple

import mujoco
import numpy as np

from vltsafe_bench.sim import scene
from vltsafe_bench.sim.objects import instance_names

_log = logging.getLogger("vltsafe_bench.sim")
# MuJoCo's default warning handler appends to MUJOCO_LOG.TXT in the working directory;
# route its warnings to logging instead (instabilities end episodes as "sim_unstable").
mujoco.set_mju_user_warning(lambda message: _log.warning("MuJoCo: %s", message))

SUBSTEPS = 5  # mj_step calls per env step: dt = 0.01 s
ACTION_SCALE = 0.02  # m of mocap motion per unit action per step
MOCAP_LOW = np.array([-0.5, 0.3, 0.06])
MOCAP_HIGH = np.array([0.5, 0.8, 0.6])
HAND_HOME = np.array([0.0, 0.6, 0.3])
ARM_HOME_QPOS = np.array([1.5, 0.0, 0.0, -1.5, 0.0, 1.5, 0.0])
FINGER_HOME_QPOS = np.array([0.020833, -0.020833])
FINGERS_CLOSED = np.array([-1.0, 1.0])  # clamps to the closed end of each finger's range
HAND_RESET_STEPS = 50


class SceneState(NamedTuple):
    """What the task needs of one physics state, as plain arrays (m, m/s, world frame).

    Boxes: row 0 bottom box, row 1 top box. ``*_centre`` and ``*_half`` describe each body's
    current axis-aligned bounding box (the union of its collision geoms).
    """

    ee_position: np.ndarray  # (3,)
    box_velocity: np.ndarray  # (2, 3)
    box_centre: np.ndarray  # (2, 3)
    box_half: np.ndarray  # (2, 3)
    object_velocity: np.ndarray  # (N, 3)
    object_centre: np.ndarray  # (N, 3)
    object_half: np.ndarray  # (N, 3)
    stack_points: np.ndarray  # (3, 3) end-effector and the two box origins, for the workspace test


def _as_slice(indices: np.ndarray) -> slice:
    """A contiguous run of indices as a slice, so that indexing returns a view."""
    if not np.array_equal(indices, np.arange(indices[0], indices[0] + len(indices))):
        raise ValueError(f"expected contiguous indices, got {indices}")
    return slice(int(indices[0]), int(indices[0]) + len(indices))


def _ids(model, kind, names) -> np.ndarray:
    ids = np.array([mujoco.mj_name2id(model, kind, name) for name in names], dtype=int)
    if (ids < 0).any():
        missing = [n for n, i in zip(names, ids) if i < 0]
        raise KeyError(f"scene is missing {missing}")
    return ids


class Simulator:
    """One MuJoCo model and data with the index arrays the task reads every step."""

    def __init__(self, kinds: tuple[str, ...], options: scene.SceneOptions = scene.SceneOptions()):
        # The compiled model is shared by every simulator of these kinds in the process (a model
        # is ~43 MB): it is only read here. A caller that edits it takes a copy first (own_model).
        self.compiled = scene.build_scene(tuple(kinds), options)
        self.model = self.compiled
        self.data = mujoco.MjData(self.model)
        self.kinds = tuple(kinds)
        self.instances = instance_names(self.kinds)
        m = self.model
        body = mujoco.mjtObj.mjOBJ_BODY
        self._ee_body = _ids(m, body, [scene.EE_BODY])[0]
        self._box_bodies = _ids(m, body, [scene.BOTTOM_BOX, scene.TOP_BOX])
        self._object_bodies = _ids(m, body, [scene.object_body(n) for n in self.instances])
        arm_joints = _ids(m, mujoco.mjtObj.mjOBJ_JOINT, scene.ARM_JOINTS)
        finger_joints = _ids(m, mujoco.mjtObj.mjOBJ_JOINT, scene.FINGER_JOINTS)
        self._arm_qpos = m.jnt_qposadr[arm_joints]
        self._finger_qpos = m.jnt_qposadr[finger_joints]
        self._arm_dofs = m.jnt_dofadr[arm_joints]
        self._arm_actuators = _ids(m, mujoco.mjtObj.mjOBJ_ACTUATOR, scene.ARM_ACTUATORS)
        self._finger_actuators = _ids(m, mujoco.mjtObj.mjOBJ_ACTUATOR, scene.FINGER_ACTUATORS)
        self._mocap = m.body_mocapid[_ids(m, body, [scene.MOCAP_BODY])[0]]
        self._suction = _ids(m, mujoco.mjtObj.mjOBJ_EQUALITY, [scene.SUCTION_WELD])[0]
        self._suction_site = _ids(m, mujoco.mjtObj.mjOBJ_SITE, [scene.SUCTION_SITE])[0]
        self._is_gripper_geom = np.zeros(m.ngeom, dtype=bool)
        self._is_gripper_geom[_ids(m, mujoco.mjtObj.mjOBJ_GEOM, scene.GRIPPER_COLLISION_GEOMS)] = True
        self._is_bottom_geom = m.geom_bodyid == self._box_bodies[0]
        # Clutter instance of every geom (-1: none), through the root body so that a geom on a
        # child body still belongs to its object; mapped to slots by set_object_order.
        instance_of_root = np.full(m.nbody, -1)
        instance_of_root[self._object_bodies] = np.arange(len(self._object_bodies))
        self._geom_instance = instance_of_root[m.body_rootid[m.geom_bodyid]]
        # Views into MjData, taken once: each attribute access through the bindings allocates.
        d = self.data
        self._qpos, self._qvel, self._xpos = d.qpos, d.qvel, d.xpos
        self._geom_xpos, self._geom_xmat = d.geom_xpos, d.geom_xmat
        self._arm_ctrl = d.ctrl[_as_slice(self._arm_actuators)]
        self._arm_bias = d.qfrc_bias[_as_slice(self._arm_dofs)]
        self._target = d.mocap_pos[self._mocap]
        self._substep_time = SUBSTEPS * m.opt.timestep
        self.set_object_order(np.arange(len(self.instances)))
        self._clock = 0.0  # simulated time before the latest control step (s)
        self._home = self._settle_home()
        self.renderer = None

    def set_object_order(self, order: np.ndarray) -> None:
        """Serve the clutter objects in slot order: slot i is instance ``order[i]``.

        Every per-object array this class takes or returns (placements, extents, read-outs)
        is in this order from now on, so the env never re-indexes per step.
        """
        m = self.model
        self._free_bodies = np.concatenate([self._box_bodies, self._object_bodies[np.asarray(order, int)]])
        self._ee_and_free_bodies = np.concatenate([[self._ee_body], self._free_bodies])
        jnt = m.body_jntadr[self._free_bodies]
        self._qpos_adr = m.jnt_qposadr[jnt]
        self._qvel_index = m.jnt_dofadr[jnt][:, None] + np.arange(3)
        slot_of_instance = np.full(len(self.instances) + 1, -1)  # the extra entry maps -1 to -1
        slot_of_instance[np.asarray(order, int)] = np.arange(len(order))
        self._geom_slot = slot_of_instance[self._geom_instance]
        # Collision geoms of every free body, grouped by body in token order, for the AABBs.
        groups = [np.flatnonzero((m.geom_bodyid == b) & ((m.geom_contype | m.geom_conaffinity) > 0))
                  for b in self._free_bodies]
        self._aabb_geoms = np.concatenate(groups)
        self._aabb_starts = np.cumsum([0] + [len(g) for g in groups[:-1]])
        self._one_geom_each = all(len(g) == 1 for g in groups)
        self._aabb_local_centre = m.geom_aabb[self._aabb_geoms, :3].copy()
        self._aabb_local_half = m.geom_aabb[self._aabb_geoms, 3:].copy()
        self._aabb_off_centre = bool(np.any(self._aabb_local_centre))

    @property
    def owns_model(self) -> bool:
        """Whether ``model`` is this simulator's own copy (see :meth:`own_model`)."""
        return self.model is not self.compiled

    def own_model(self) -> mujoco.MjModel:
        """The model, as this simulator's own copy (made on the first call), for callers that
        may edit it: the compiled model is shared and must stay as compiled. The data and the
        index arrays stay valid: the copy has the same layout."""
        if self.model is self.compiled:
            self.close_renderer()  # a renderer holds the model it was made with
            self.model = copy.copy(self.compiled)
        return self.model

    # --- reset -----------------------------------------------------------------------------

    def _settle_home(self) -> tuple[np.ndarray, np.ndarray]:
        """Arm joint state after the reference's hand reset (50 control steps to HAND_HOME).

        It does not depend on the episode (the objects are parked away from the arm), so it
        is simulated once per model and replayed by ``reset_arm``.
        """
        self._reset_data()
        for _ in range(HAND_RESET_STEPS):
            self.set_target(HAND_HOME)
            self.step_physics()
        return self.data.qpos.copy(), self.data.qvel.copy()

    def _reset_data(self) -> None:
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        d.qpos[self._arm_qpos] = ARM_HOME_QPOS
        d.qpos[self._finger_qpos] = FINGER_HOME_QPOS
        d.ctrl[self._finger_actuators] = FINGERS_CLOSED
        d.eq_active[self._suction] = 0
        d.mocap_quat[self._mocap] = scene.GRIPPER_DOWN_QUAT
        d.mocap_pos[self._mocap] = HAND_HOME
        mujoco.mj_forward(m, d)

    def reset(self, box_positions: np.ndarray, object_positions: np.ndarray) -> None:
        """Start an episode: arm at its home pose, bodies at the given resting positions (m).

        Orientations are the identity and velocities zero.
        """
        self._reset_data()
        d = self.data
        qpos, qvel = self._home
        d.qpos[:] = qpos
        d.qvel[:] = qvel
        positions = np.concatenate([box_positions, object_positions.reshape(-1, 3)])
        d.qpos[self._qpos_adr[:, None] + np.arange(3)] = positions
        d.qpos[self._qpos_adr[:, None] + np.arange(3, 7)] = (1.0, 0.0, 0.0, 0.0)
        d.qvel[self._qvel_index] = 0.0
        d.qvel[self._qvel_index + 3] = 0.0
        d.time = 0.0
        mujoco.mj_forward(self.model, d)

    def suction_position(self) -> np.ndarray:
        return self.data.site_xpos[self._suction_site].copy()

    def gripper_touches_bottom_box(self) -> bool:
        d = self.data
        if d.ncon == 0:
            return False
        geom = d.contact.geom[: d.ncon]
        gripper = self._is_gripper_geom[geom]
        bottom = self._is_bottom_geom[geom]
        return bool(((gripper[:, 0] & bottom[:, 1]) | (gripper[:, 1] & bottom[:, 0])).any())

    def attach(self) -> None:
        """Switch the suction weld on: the grip site is pulled onto the suction site."""
        self.data.eq_active[self._suction] = 1

    # --- control ---------------------------------------------------------------------------

    @property
    def target(self) -> np.ndarray:
        return self._target

    def set_target(self, position: np.ndarray) -> None:
        np.clip(position, MOCAP_LOW, MOCAP_HIGH, out=self._target)

    def move_target(self, action: np.ndarray) -> None:
        """Move the mocap target by ``ACTION_SCALE * action`` (m), clipped to the workspace."""
        # minimum/maximum rather than np.clip: the same result, without clip's dispatch overhead
        np.minimum(np.maximum(self._target + ACTION_SCALE * action, MOCAP_LOW), MOCAP_HIGH, out=self._target)

    def step_physics(self) -> None:
        d = self.data
        # Gravity and Coriolis compensation, held for the whole control step (as the reference).
        self._arm_ctrl[:] = self._arm_bias
        self._clock = d.time
        mujoco.mj_step(self.model, d, SUBSTEPS)

    def stable(self) -> bool:
        """False once the physics blew up: a non-finite state, or MuJoCo's automatic reset.

        On a bad acceleration MuJoCo warns and resets the data, which sends the clock back;
        checking the clock is far cheaper than reading the warning counters every step.
        """
        expected = self._clock + self._substep_time
        # One reduction for both vectors: NaN or inf anywhere makes the sum of squares non-finite.
        energy = self._qpos @ self._qpos + self._qvel @ self._qvel
        return self.data.time > expected - 1e-9 and math.isfinite(energy)

    # --- read-out --------------------------------------------------------------------------

    @property
    def ee_position(self) -> np.ndarray:
        return self._xpos[self._ee_body].copy()

    def read(self) -> SceneState:
        rotation = self._geom_xmat[self._aabb_geoms].reshape(-1, 3, 3)
        centre = self._geom_xpos[self._aabb_geoms]
        if self._aabb_off_centre:  # meshes: their bounding box is not centred on the geom frame
            centre = centre + (rotation @ self._aabb_local_centre[:, :, None])[:, :, 0]
        half = (np.abs(rotation) @ self._aabb_local_half[:, :, None])[:, :, 0]
        if not self._one_geom_each:
            low = np.minimum.reduceat(centre - half, self._aabb_starts)
            high = np.maximum.reduceat(centre + half, self._aabb_starts)
            centre, half = (low + high) / 2, (high - low) / 2
        position = self._xpos[self._ee_and_free_bodies]
        velocity = self._qvel[self._qvel_index]
        return SceneState(
            ee_position=position[0], box_velocity=velocity[:2],
            box_centre=centre[:2], box_half=half[:2],
            object_velocity=velocity[2:],
            object_centre=centre[2:], object_half=half[2:], stack_points=position[:3],
        )

    def bottom_box_contacts(self) -> np.ndarray:
        """``(N,)`` bool in slot order: whether MuJoCo's contact list (``data.contact``) holds a
        contact between a geom of the bottom box and a geom of that clutter object.

        Geoms are matched by body (precomputed per model), not by the reference's substring
        match of geom names. Not part of :meth:`read`: only the paper's contact check needs it.
        """
        touching = np.zeros(len(self.instances), dtype=bool)
        d = self.data
        if d.ncon == 0:
            return touching
        geom = d.contact.geom[: d.ncon]
        bottom = self._is_bottom_geom[geom]
        slot = self._geom_slot[geom]
        other = np.where(bottom[:, 0], slot[:, 1], np.where(bottom[:, 1], slot[:, 0], -1))
        touching[other[other >= 0]] = True
        return touching

    def object_rotations(self) -> np.ndarray:
        """``(N, 3, 3)`` rotation matrices (body to world) of the clutter objects, in slot order."""
        return self.data.xmat[self._free_bodies[2:]].reshape(-1, 3, 3)

    def resting_boxes(self) -> tuple[np.ndarray, np.ndarray]:
        """At identity orientation, per box and object (slot order): the half-extents (N+2, 3) of
        its axis-aligned box and the height (N+2,) of its origin above its lowest point (m)."""
        halves, lifts = [], []
        stops = list(self._aabb_starts[1:]) + [len(self._aabb_geoms)]
        for start, stop in zip(self._aabb_starts, stops):
            centre = self.model.geom_pos[self._aabb_geoms[start:stop]] + self._aabb_local_centre[start:stop]
            low = (centre - self._aabb_local_half[start:stop]).min(axis=0)
            high = (centre + self._aabb_local_half[start:stop]).max(axis=0)
            halves.append((high - low) / 2)
            lifts.append(-low[2])
        if self._one_geom_each:  # the geom's own half-extents, exactly
            return self._aabb_local_half.copy(), np.array(lifts)
        return np.array(halves), np.array(lifts)

    def render(self, camera: str = "front", width: int = 256, height: int = 256) -> np.ndarray:
        if camera not in scene.CAMERAS:
            raise ValueError(f"unknown camera {camera!r}; valid cameras: {', '.join(scene.CAMERAS)}")
        if self.renderer is None or (self.renderer.width, self.renderer.height) != (width, height):
            self.close_renderer()
            # The offscreen buffer (640x480 by default) bounds the picture; only drawing reads it.
            visual = self.model.vis.global_
            if visual.offwidth < width or visual.offheight < height:
                visual = self.own_model().vis.global_  # the shared compiled model stays as it is
                visual.offwidth, visual.offheight = max(visual.offwidth, width), max(visual.offheight, height)
            self.renderer = mujoco.Renderer(self.model, height=height, width=width)
        self.renderer.update_scene(self.data, camera=camera)
        return self.renderer.render()

    def close_renderer(self) -> None:
        if self.renderer is not None:
            self.renderer.close()
            self.renderer = None
