"""Scene building: the reference's table, stack, Panda, goals and cameras as an MjSpec.

``build_scene(kinds)`` returns a compiled ``mujoco.MjModel`` for one list of clutter kinds.
Compiling the Panda meshes takes about a second the first time and ~0.1 s after that
(MuJoCo caches processed meshes), so models are cached per list of kinds, in one cache shared by
every env of the process and bounded by bytes (:data:`MODEL_CACHE`, budget
:data:`MODEL_CACHE_BYTES`). A model takes about 43 MB whatever the clutter: nearly all of it is
the arm's meshes and their bounding-volume hierarchies.

World frame (docs/reference.md §0): z up, table top at z = 0, table x ∈ [−0.7, 0.7], y ∈ [0.2, 1.0],
robot base at (0, 0.1, 0); the goal regions lie on the −x side.
"""
from __future__ import annotations

import threading
from collections import OrderedDict
from dataclasses import dataclass

import mujoco
import numpy as np

from vltsafe_bench.core.margins import GOAL_REGIONS
from vltsafe_bench.sim.assets import asset_path
from vltsafe_bench.sim.objects import ObjectKind, instance_names, object_kind

TIMESTEP = 0.002  # s, robosuite base.xml (docs/reference.md §1.1)
ROBOT_BASE = (0.0, 0.1, 0.0)
TABLE_CENTRE = (0.0, 0.6, 0.0)
TABLE_HALF = (0.7, 0.4, 0.46)

BOTTOM_BOX_HALF = (0.105, 0.07, 0.03)  # m (docs/reference.md §1.3, the 92ca14a sites)
TOP_BOX_HALF = (0.082, 0.067, 0.03)
BOX_FRICTION = 0.2
# Solid cardboard-box volumes at 1000 kg/m³, as the reference's mesh-volume masses were.
BOTTOM_BOX_MASS = 1.76  # kg
TOP_BOX_MASS = 1.32  # kg
FREE_JOINT_DAMPING = 0.0005
# Suction point: on the bottom box's exposed −x end, 8 cm from its centre (as the reference),
# at the height the grip site has when the finger pads rest on the top face (8 mm above it).
# The reference put it 1 cm below the face, which the closed fingers cannot reach; the weld
# then stayed stretched and squeezed the box into the pads.
SUCTION_OFFSET = (-0.08, 0.0, 0.038)
# Gripper pointing straight down, yawed 90°: a 180° turn about (1, 1, 0)/√2 (docs/reference.md §1.2).
GRIPPER_DOWN_QUAT = (0.0, np.sqrt(0.5), np.sqrt(0.5), 0.0)
MOCAP_WELD_SOLREF = (0.02, 1.0)
# A stiff suction weld (time constant 2 substeps). With MuJoCo's default soft weld, as in the
# reference, the friction of a fast pull pitched the bottom box ~14° within four steps.
SUCTION_SOLREF = (0.004, 1.0)
SUCTION_SOLIMP = (0.99, 0.999, 0.001, 0.5, 2.0)

# Names that the rest of the simulator looks up.
EE_BODY = "gripper0_eef"
GRIP_SITE = "gripper0_grip_site"
MOCAP_BODY = "ee_target"
BOTTOM_BOX = "bottom_box"
TOP_BOX = "top_box"
SUCTION_SITE = "suction_site"
SUCTION_WELD = "suction"
ARM_JOINTS = tuple(f"robot0_joint{i}" for i in range(1, 8))
ARM_ACTUATORS = tuple(f"robot0_torq_j{i}" for i in range(1, 8))
FINGER_JOINTS = ("gripper0_finger_joint1", "gripper0_finger_joint2")
FINGER_ACTUATORS = ("gripper0_gripper_finger_joint1", "gripper0_gripper_finger_joint2")
GRIPPER_COLLISION_GEOMS = tuple(
    f"gripper0_{name}" for name in
    ("hand_collision", "finger1_collision", "finger2_collision",
     "finger1_pad_collision", "finger2_pad_collision")
)
CAMERAS = ("front", "side")


def object_body(instance: str) -> str:
    """MuJoCo body name of a clutter instance."""
    return f"obj_{instance}"


@dataclass(frozen=True)
class SceneOptions:
    """Physics options of the scene (documented env arguments).

    bottom_box_mass, top_box_mass: kg.
    box_friction: sliding friction of both boxes; box-on-box contact uses it, box-on-table
        contact uses MuJoCo's max rule with the table's 1.0.
    """

    bottom_box_mass: float = BOTTOM_BOX_MASS
    top_box_mass: float = TOP_BOX_MASS
    box_friction: float = BOX_FRICTION

    def __post_init__(self):
        for name in ("bottom_box_mass", "top_box_mass", "box_friction"):
            value = getattr(self, name)
            real = isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, bool)
            if not (real and np.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a positive finite number, got {value!r}")


def _look_at_quat(position, target) -> np.ndarray:
    """Quaternion of a camera at ``position`` looking at ``target`` with world z up."""
    forward = np.asarray(target, float) - np.asarray(position, float)
    forward /= np.linalg.norm(forward)
    right = np.cross(forward, (0.0, 0.0, 1.0))
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    # MuJoCo cameras look along their −z axis with +y up.
    rotation = np.column_stack([right, up, -forward])
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, rotation.flatten())
    return quat


def _add_world(spec: mujoco.MjSpec) -> None:
    world = spec.worldbody
    world.add_light(pos=[0, 0.6, 2.5], dir=[0, 0, -1], type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL,
                    diffuse=[0.7, 0.7, 0.7])
    world.add_light(pos=[0.5, 1.5, 1.5], dir=[-0.3, -0.6, -0.7], diffuse=[0.3, 0.3, 0.3])
    world.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[3, 3, 0.1],
                   pos=[0, 0, -0.913], rgba=[0.55, 0.55, 0.6, 1])
    table = world.add_body(name="table", pos=list(TABLE_CENTRE))
    table.add_geom(name="table_top", type=mujoco.mjtGeom.mjGEOM_BOX, size=list(TABLE_HALF),
                   pos=[0, 0, -TABLE_HALF[2]], rgba=[0.62, 0.5, 0.38, 1])
    for name, (low, high) in GOAL_REGIONS.items():
        centre = (low + high) / 2
        half = (high - low) / 2
        world.add_geom(name=f"{name}_region", type=mujoco.mjtGeom.mjGEOM_BOX,
                       size=[half[0] - 0.004, half[1] - 0.004, 0.0005],
                       pos=[centre[0], centre[1], 0.0006], rgba=[1.0, 0.85, 0.1, 0.35],
                       contype=0, conaffinity=0, group=2)
    world.add_camera(name="front", pos=[0, 1.7, 0.9], quat=_look_at_quat((0, 1.7, 0.9), (0, 0.55, 0)),
                     fovy=50)
    world.add_camera(name="side", pos=[1.0, 0.6, 0.9], quat=_look_at_quat((1.0, 0.6, 0.9), (0, 0.6, 0)),
                     fovy=50)


def _add_box(spec, name, half, mass, friction, rgba) -> mujoco.MjsBody:
    body = spec.worldbody.add_body(name=name, pos=[0, 0, half[2]])
    body.add_joint(name=f"{name}_free", type=mujoco.mjtJoint.mjJNT_FREE, damping=FREE_JOINT_DAMPING)
    body.add_geom(name=f"{name}_geom", type=mujoco.mjtGeom.mjGEOM_BOX, size=list(half), mass=mass,
                  friction=[friction, 0.005, 0.0001], condim=3, rgba=rgba)
    return body


_SHAPES = {
    "box": mujoco.mjtGeom.mjGEOM_BOX,
    "cylinder": mujoco.mjtGeom.mjGEOM_CYLINDER,
    "ellipsoid": mujoco.mjtGeom.mjGEOM_ELLIPSOID,
    "mesh": mujoco.mjtGeom.mjGEOM_MESH,
}


def _add_object(spec, instance: str, kind: ObjectKind, slot: int) -> None:
    # Parked in a row beyond the table until reset places it.
    body = spec.worldbody.add_body(name=object_body(instance), pos=[2.0 + 0.3 * slot, 2.0, 0.2])
    body.add_joint(name=f"{object_body(instance)}_free", type=mujoco.mjtJoint.mjJNT_FREE,
                   damping=FREE_JOINT_DAMPING)
    for i, part in enumerate(kind.parts):
        geom = dict(name=f"{object_body(instance)}_geom{i}", type=_SHAPES[part.shape], pos=list(part.pos),
                    mass=kind.mass * part.mass_fraction, friction=list(kind.friction), rgba=list(kind.rgba))
        if part.shape == "mesh":
            mesh_name = f"mesh_{part.mesh.split('.')[0]}"
            if spec.mesh(mesh_name) is None:
                spec.add_mesh(name=mesh_name, file=asset_path("objects", "meshes", part.mesh))
            geom["meshname"] = mesh_name
        else:
            geom["size"] = list(part.size) + [0.0] * (3 - len(part.size))
        body.add_geom(**geom)


def _add_robot(spec: mujoco.MjSpec) -> None:
    robot = mujoco.MjSpec.from_file(asset_path("robots", "panda", "robot.xml"))
    gripper = mujoco.MjSpec.from_file(asset_path("grippers", "panda_gripper.xml"))
    for child, folder in ((robot, ("robots", "panda")), (gripper, ("grippers",))):
        for mesh in child.meshes:
            mesh.file = asset_path(*folder, mesh.file)
        for geom in child.geoms:
            if geom.name.endswith("_collision"):
                geom.rgba = [0, 0, 0, 0]  # collision shapes stay invisible, as in the reference
    for site in gripper.sites:
        site.rgba = [0, 0, 0, 0]  # robosuite's debugging markers (axes, a long grip line)
    # robosuite's force/torque sensors are not used; drop them to keep mj_step lean.
    for sensor in list(gripper.sensors):
        gripper.delete(sensor)
    base = spec.worldbody.add_frame(pos=list(ROBOT_BASE))
    base.attach_body(robot.body("base"), "robot0_", "")
    # Attach the gripper after the arm is in the world, so its names carry one prefix only.
    mount = spec.body("robot0_right_hand").add_frame()
    mount.attach_body(gripper.body("right_gripper"), "gripper0_", "")


def _add_welds(spec: mujoco.MjSpec) -> None:
    target = spec.worldbody.add_body(name=MOCAP_BODY, mocap=True, pos=[0, 0.6, 0.3],
                                     quat=list(GRIPPER_DOWN_QUAT))
    target.add_site(name="ee_target_site", size=[0.008, 0, 0], rgba=[0, 1, 0, 0.3], group=3)
    # Identity relative pose: the mocap's own orientation is the gripper's (see GRIPPER_DOWN_QUAT).
    spec.add_equality(name="mocap_weld", type=mujoco.mjtEq.mjEQ_WELD, objtype=mujoco.mjtObj.mjOBJ_BODY,
                      name1=MOCAP_BODY, name2=EE_BODY, solref=list(MOCAP_WELD_SOLREF),
                      data=[0, 0, 0, 0, 0, 0, 1, 0, 0, 0, 1])
    # Suction: a site weld that pins the grip site to the suction site, switched on at reset.
    spec.add_equality(name=SUCTION_WELD, type=mujoco.mjtEq.mjEQ_WELD, objtype=mujoco.mjtObj.mjOBJ_SITE,
                      name1=GRIP_SITE, name2=SUCTION_SITE, active=False,
                      solref=list(SUCTION_SOLREF), solimp=list(SUCTION_SOLIMP),
                      data=[0, 0, 0, 0, 0, 0, 1, 0, 0, 0, 1])  # torquescale 1: holds orientation too


def _base_spec(options: SceneOptions) -> mujoco.MjSpec:
    spec = mujoco.MjSpec()
    spec.modelname = "vltsafe_pull_from_stack"
    spec.option.timestep = TIMESTEP
    spec.option.impratio = 20
    spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    spec.option.density = 1.2
    spec.option.viscosity = 2e-5
    spec.visual.global_.offwidth = 640
    spec.visual.global_.offheight = 480
    spec.visual.map.znear = 0.001
    _add_world(spec)
    bottom = _add_box(spec, BOTTOM_BOX, BOTTOM_BOX_HALF, options.bottom_box_mass, options.box_friction,
                      [0.15, 0.35, 0.85, 1])
    bottom.add_site(name=SUCTION_SITE, pos=list(SUCTION_OFFSET), quat=list(GRIPPER_DOWN_QUAT),
                    size=[0.006, 0, 0], rgba=[1, 1, 1, 0.4], group=3)
    _add_box(spec, TOP_BOX, TOP_BOX_HALF, options.top_box_mass, options.box_friction, [0.85, 0.2, 0.15, 1])
    _add_robot(spec)
    _add_welds(spec)
    return spec


MODEL_CACHE_BYTES = 512 * 2**20
"""Default budget of :data:`MODEL_CACHE` in bytes (about 11 compiled scenes)."""


class ModelCache:
    """Compiled scenes by ``(kinds, options)``, the least recently used evicted first, holding
    at most ``budget_bytes`` of models.

    A model's size is its ``nbuffer``, the one allocation MuJoCo makes for all of a model's
    arrays. The newest model stays even when it alone exceeds the budget (it is in use). A model
    evicted here lives on only while something still holds it: a ``Simulator`` keeps its own
    until it is dropped (the env drops simulators whose model left the cache).
    """

    def __init__(self, budget_bytes: int = MODEL_CACHE_BYTES):
        self._models: OrderedDict[tuple, mujoco.MjModel] = OrderedDict()
        self._lock = threading.Lock()
        self.nbytes = 0
        self.budget_bytes = 0
        self.set_budget(budget_bytes)

    def set_budget(self, budget_bytes: int) -> None:
        """Change the budget (bytes, >= 0); evicts at once what no longer fits."""
        if isinstance(budget_bytes, bool) or not isinstance(budget_bytes, (int, np.integer)) or budget_bytes < 0:
            raise ValueError(f"the model cache budget must be a number of bytes >= 0, got {budget_bytes!r}")
        with self._lock:
            self.budget_bytes = int(budget_bytes)
            self._evict()

    def get(self, kinds: tuple[str, ...], options: "SceneOptions") -> mujoco.MjModel:
        key = (tuple(kinds), options)
        with self._lock:
            model = self._models.get(key)
            if model is not None:
                self._models.move_to_end(key)
                return model
        model = _compile(key[0], options)  # outside the lock: compiling takes a while
        with self._lock:
            model = self._models.setdefault(key, model)  # another thread may have been quicker
            self._models.move_to_end(key)
            self.nbytes = sum(int(m.nbuffer) for m in self._models.values())
            self._evict()
        return model

    def holds(self, model: mujoco.MjModel) -> bool:
        """Whether ``model`` (this very object) is in the cache."""
        with self._lock:
            return any(cached is model for cached in self._models.values())

    def clear(self) -> None:
        with self._lock:
            self._models.clear()
            self.nbytes = 0

    def __len__(self) -> int:
        return len(self._models)

    def _evict(self) -> None:
        while self.nbytes > self.budget_bytes and len(self._models) > 1:
            _, model = self._models.popitem(last=False)
            self.nbytes -= int(model.nbuffer)


MODEL_CACHE = ModelCache()
"""The process's compiled scenes (see :class:`ModelCache`)."""


def _compile(kinds: tuple[str, ...], options: "SceneOptions") -> mujoco.MjModel:
    spec = _base_spec(options)
    for slot, (instance, kind) in enumerate(zip(instance_names(kinds), kinds)):
        _add_object(spec, instance, object_kind(kind), slot)
    return spec.compile()


def build_scene(kinds: tuple[str, ...], options: SceneOptions = SceneOptions()) -> mujoco.MjModel:
    """Compile the scene with one clutter body per entry of ``kinds`` (pool names), or take it
    from :data:`MODEL_CACHE`.

    Instances are named by ``objects.instance_names(kinds)``; callers must not mutate the
    returned (shared, cached) model: copy it first.
    """
    return MODEL_CACHE.get(tuple(kinds), options)
