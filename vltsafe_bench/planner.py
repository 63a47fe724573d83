"""A privileged planner for the pull-from-stack task (method ``planner``).

Privileged: it reads the exact positions, sizes and *observed* constraint types in the tokens, as
no learned policy could from pixels; it never touches the simulator. It is a reference for what a
constraint-aware controller can reach, not a learned method.

Pure: the action is a function of the current observation only (no memory between steps), so it
can label arbitrary states (DAgger) and run on a batch. It replans every step:

1. **Pull-out** (while the bottom box is still under the top box): a quick, low, straight pull,
   as the scripted controller does, but along the best of a fan of directions between +y, −x and
   −y. A direction is kept only if the box's footprint, swept from here to where it clears the top
   box plus a braking distance, touches no constrained object; the rest are scored by the
   cost-to-go at that end point.
2. **Transfer**: descent of a cost-to-go field toward the goal region. The field is a shortest-path
   distance (Dijkstra) on a grid of box-centre positions in three height layers: on the table, a
   low hover (still inside the goal's height band) and a cruise height above every liftable
   object. A layer blocks a cell when the box there would come within the 5 mm threshold (plus a
   margin) of an object it is not allowed to touch: ``no_contact`` and ``soft_contact`` objects
   block the layers below their top, ``no_over`` objects block every layer (their margin is the
   footprint clearance), ``any_contact`` objects block nothing, and after the pull-out the top box
   is avoided too. Lifting costs its height plus a fixed penalty, so the box stays on the table
   unless lifting is the only or the shorter way. The box lifts in place before it moves into a
   cell that needs the height, and it slows down near obstacles.
3. **Tracking**: the mocap target leads the end-effector by about ``LAG_S`` times its velocity, so
   a desired velocity becomes the target step ``((LAG_S + DT) v* - LAG_S v_ee) / ACTION_SCALE``.

The field depends only on the obstacles and the target, not on where the box is, so it is
memoised on a quantised copy of them (``FIELD_CACHE`` scenes): the field is always computed from
the quantised values, so the cache never changes an action, it only saves the recomputation while
the clutter stands still.

Public API: :class:`PlannerPolicy` (``predict`` with the stable-baselines3 signature, one
observation or a batch), :func:`planner_action` (one token matrix), and the pure pieces
:func:`scene_from_tokens`, :func:`obstacles_of`, :func:`cost_to_go`, :func:`planned_path`,
:func:`pull_direction`, :class:`PlannerConfig`.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from typing import NamedTuple

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from vltsafe_bench.core import features as F
from vltsafe_bench.core.margins import CONTACT_THRESHOLD, GOAL_REGIONS
from vltsafe_bench.envs.pull_from_stack import DT
from vltsafe_bench.sim.scene import TOP_BOX_HALF
from vltsafe_bench.sim.simulator import ACTION_SCALE, MOCAP_HIGH, MOCAP_LOW

__all__ = ["PlannerConfig", "PlannerPolicy", "Scene", "Obstacles", "Field", "scene_from_tokens",
           "obstacles_of", "layer_heights", "cost_to_go", "planned_path", "pull_direction",
           "planner_action", "GRID_X", "GRID_Y"]

LAG_S = 0.04
"""How far (s) the mocap target leads the end-effector per unit of its velocity (fitted on
training-range seeds: target − ee ≈ 0.04 s × v_ee, residual about 1 cm)."""
SUCTION_OFFSET_X = 0.08
"""The box centre sits this far (m) along +x from the end-effector (the suction point)."""
GRID_STEP = 0.01
"""Grid spacing (m) of box-centre positions."""
# Box-centre positions the end-effector can reach: the mocap workspace shifted by the suction offset.
GRID_X = np.arange(MOCAP_LOW[0] + SUCTION_OFFSET_X, MOCAP_HIGH[0] + SUCTION_OFFSET_X + 1e-9, GRID_STEP)
GRID_Y = np.arange(MOCAP_LOW[1], MOCAP_HIGH[1] + 1e-9, GRID_STEP)
N_LAYERS = 3  # table, hover, cruise
TABLE, HOVER, CRUISE = range(N_LAYERS)
FIELD_CACHE = 256
"""Scenes whose cost-to-go field is kept (one per distinct obstacle set; a batch of envs needs one each)."""

_TYPE = {name: i for i, name in enumerate(F.CONSTRAINT_TYPES)}
_GOAL_TOP = {t: float(GOAL_REGIONS[t][1][2]) for t in F.TARGETS}


@dataclass(frozen=True)
class PlannerConfig:
    """Margins, speeds and costs of the planner (m, m/s, s; tuned on training-range seeds)."""

    hard_margin: float = 0.005
    """Clearance (m) always kept beyond the 5 mm contact threshold (covers the grid's corner cuts)."""
    comfort_margin: float = 0.015
    """Clearance (m) below which a path costs ``1 + tight_weight`` times more: tight gaps are for
    scenes with no other way."""
    tight_weight: float = 6.0
    hover_margin: float = 0.004
    """Height (m) kept above an object's top plus the threshold when hovering over it (the hover
    band below the goal's top is narrow, and a hovering box holds its height well)."""
    cruise_margin: float = 0.015
    """The same at cruise height, where the box may still be settling from the lift."""
    top_box_margin: float = 0.002
    """Clearance (m) kept from the fallen top box (touching it is no violation, pushing it far is)."""
    top_box_lift_gap: float = 0.03
    """Until the top box has settled flat on the table, the box lifts only this far (m) or more
    from its footprint."""
    near_range: float = 0.05
    """Within this distance (m) of a blocking obstacle a path costs more ..."""
    near_weight: float = 2.0
    """... up to (1 + near_weight) times its length at the obstacle."""
    hover_height: float = 0.12
    """Box-centre height (m) of the hover layer: low enough to count as inside the goal (< 0.13 m)."""
    lift_penalty: float = 0.15
    """Fixed cost (m of path) of leaving the table, so the box lifts only when it pays."""
    vertical_weight: float = 1.0
    """Cost per metre of height change, relative to a metre of horizontal path."""
    goal_inset: float = 0.004
    """How far (m) inside the goal region's faces the field's goal cells lie."""
    pull_speed: float = 0.7
    """Action magnitude of the pull-out (0.02 m per step per unit): fast enough not to drag the top box."""
    pull_clearance: float = 0.01
    """Footprint gap (m) to the top box at which the pull-out ends."""
    pull_margin: float = 0.004
    """Clearance (m) beyond the threshold that the pull-out's swept footprint keeps from objects."""
    brake_distance: float = 0.025
    soft_pull_distance: float = 0.015
    """A pull-out may start touching a ``soft_contact`` object, but must be clear of it by the
    pull margin after this distance (m), while the box is still slower than 1 m/s (the object
    may lean after the box, pushed by the dragged top box)."""
    """How far (m) the box runs on after the pull-out ends while it brakes."""
    pull_turn_weight: float = 2.0
    """Cost (m per m/s) of pulling at an angle to the box's current motion (keeps the choice steady)."""
    fan_step_deg: float = 10.0
    """Angle (degrees) between the pull-out directions tried, from +y through −x to −y."""
    fan_overhang_deg: float = 10.0
    """How far (degrees) the fan reaches past ±y toward +x: a few centimetres of +x motion still
    keep the gripper off the top box, and they open the gap to an object beside the box."""
    soft_weight: float = 3.0
    """A path through a ``soft_contact`` object's rectangle costs ``1 + soft_weight`` times more."""
    push_weight: float = 1.0
    """The same for an ``any_contact`` object: pushing it is allowed, but it may jam the box."""
    soft_speed: float = 0.4
    """Box speed (m/s) at an object it may touch (``soft_contact`` touching is allowed below 1 m/s;
    ``any_contact`` objects are pushed gently too, so that they are not thrown about)."""
    lookahead: float = 0.08
    """Path length (m) ahead of the box within which it steers at the farthest point in sight."""
    fast_speed: float = 1.0
    """Box speed (m/s) far from obstacles."""
    slow_speed: float = 0.12
    """Box speed (m/s) touching the hard margin."""
    clearance_time: float = 0.05
    """Speed = clearance / clearance_time between those two (s): the lag rounds corners by about
    ``LAG_S * speed``, which must stay inside the clearance."""
    stop_time: float = 0.12
    """Time constant (s) of the approach to a point where the box must stop (to lift)."""
    height_lead: float = 0.004
    """Commanded height (m) above a layer, so that the box settles inside it."""
    layer_tolerance: float = 0.002
    """The box counts as in the hover layer from this far (m) below its height; in the cruise
    layer from ``cruise_margin - 0.005`` below (so it stays there while the layer's height moves
    with the quantised box size)."""
    vertical_speed: float = 1.0
    """Largest vertical speed (m/s) commanded."""
    vertical_time: float = 0.05
    """Time constant (s) of the height control."""
    escape_radius: float = 0.06
    """Radius (m) searched for a reachable cell when the box's own cell is blocked."""


DEFAULT_CONFIG = PlannerConfig()


# --- reading the observation ---------------------------------------------------------------


class Scene(NamedTuple):
    """What the planner reads from one token matrix (world frame; m, m/s)."""

    ee: np.ndarray  # (3,) end-effector position
    ee_velocity: np.ndarray  # (3,)
    box: np.ndarray  # (3,) bottom box centre
    box_velocity: np.ndarray  # (3,)
    box_half: np.ndarray  # (3,)
    top: np.ndarray  # (3,) top box centre
    top_half: np.ndarray  # (3,)
    top_velocity: np.ndarray  # (3,)
    objects: np.ndarray  # (N, 3) clutter centres
    object_half: np.ndarray  # (N, 3)
    object_type: np.ndarray  # (N,) index into features.CONSTRAINT_TYPES (observed types)
    target: str


def scene_from_tokens(tokens: np.ndarray, token_mask: np.ndarray | None = None) -> Scene:
    """The planner's view of one ``(N_TOKENS, N_FEATURES)`` token matrix.

    Clutter rows are those with ``token_mask`` 1 (or, without a mask, a non-zero role one-hot).
    """
    t = np.asarray(tokens, dtype=np.float64)
    rows = t[F.FIRST_OBJECT_ROW:]
    if token_mask is not None:
        present = np.asarray(token_mask)[F.FIRST_OBJECT_ROW:] > 0.5
    else:
        present = rows[:, F.ROLE].sum(axis=1) > 0.5
    rows = rows[present]
    types = np.argmax(rows[:, F.ROLE.start + 3: F.ROLE.stop], axis=1)  # the 4 constraint columns
    assert F.ROLES[3:] == F.CONSTRAINT_TYPES
    return Scene(
        ee=t[F.EE_ROW, F.POSITION], ee_velocity=t[F.EE_ROW, F.VELOCITY],
        box=t[F.BOTTOM_ROW, F.POSITION], box_velocity=t[F.BOTTOM_ROW, F.VELOCITY],
        box_half=t[F.BOTTOM_ROW, F.HALF_EXTENTS],
        top=t[F.TOP_ROW, F.POSITION], top_half=t[F.TOP_ROW, F.HALF_EXTENTS],
        top_velocity=t[F.TOP_ROW, F.VELOCITY],
        objects=rows[:, F.POSITION], object_half=rows[:, F.HALF_EXTENTS], object_type=types,
        target=F.TARGETS[int(np.argmax(t[F.BOTTOM_ROW, F.TARGET]))],
    )


def under_top_box(scene: Scene, clearance: float) -> bool:
    """True while the top box still rests on the bottom box: their footprints are closer than
    ``clearance`` (m) and the top box is above the bottom box's upper face, not beside it."""
    gap = np.abs(scene.box[:2] - scene.top[:2]) - scene.box_half[:2] - scene.top_half[:2]
    above = scene.top[2] - scene.top_half[2] > scene.box[2] + scene.box_half[2] - 0.02
    return bool(gap.max() < clearance and above)


# --- obstacles and the cost-to-go field ------------------------------------------------------


class Obstacles(NamedTuple):
    """Obstacles in the box-centre plane: the box centre must stay out of each rectangle
    ``|p - centre| < reach`` (per axis) unless its centre is higher than ``pass_height`` (m), where
    the box's underside clears the object's top by the contact threshold (+inf for ``no_over``
    objects, which may never be passed over) or at most ``floor``. ``entry_cost`` is +inf for a
    rectangle the box may not enter; a finite value lets it in, slowly, at that extra relative
    path cost."""

    centre: np.ndarray  # (M, 2)
    reach: np.ndarray  # (M, 2)
    pass_height: np.ndarray  # (M,)
    floor: np.ndarray  # (M,) the rectangle blocks only box-centre heights above this (m; -inf: all)
    entry_cost: np.ndarray  # (M,)

    def subset(self, keep: np.ndarray) -> "Obstacles":
        return Obstacles(*(a[keep] for a in self))


def _top_box_reach(scene: Scene, config: PlannerConfig) -> np.ndarray:
    """Half-size (m) of the top box's rectangle; shrunk, if the box is already inside it, to just
    short of the box along the axis where the box is farthest out, so that moving away is free
    and moving closer is not (the fallen top box may lie against the bottom box)."""
    reach = scene.top_half[:2] + scene.box_half[:2] + config.top_box_margin
    offset = np.abs(scene.box[:2] - scene.top[:2])
    if (offset < reach).all():
        axis = int(np.argmax(offset / reach))
        reach = reach.copy()
        # rounded down to the clutter's quantum, so that the memoised field changes in steps
        reach[axis] = max(np.floor((offset[axis] - 0.002) / _OBJECT_QUANTUM) * _OBJECT_QUANTUM, 0.0)
    return reach


def obstacles_of(scene: Scene, include_top_box: bool, config: PlannerConfig = DEFAULT_CONFIG) -> Obstacles:
    """The rectangles the box centre must avoid, from the constrained clutter (and the top box).

    ``no_contact`` and ``no_over`` objects may not be entered; ``soft_contact`` and
    ``any_contact`` objects may, slowly, at ``soft_weight`` and ``push_weight`` extra cost.
    """
    types = scene.object_type
    centre = scene.objects[:, :2]
    reach = scene.object_half[:, :2] + scene.box_half[:2] + CONTACT_THRESHOLD + config.hard_margin
    pass_height = scene.objects[:, 2] + scene.object_half[:, 2] + CONTACT_THRESHOLD + scene.box_half[2]
    pass_height = np.where(types == _TYPE["no_over"], np.inf, pass_height)
    entry_cost = np.select([types == _TYPE["soft_contact"], types == _TYPE["any_contact"]],
                           [config.soft_weight, config.push_weight], np.inf)
    floor = np.full(len(centre), -np.inf)
    if include_top_box:
        centre = np.vstack([centre, scene.top[:2]])
        reach = np.vstack([reach, _top_box_reach(scene, config)])
        pass_height = np.append(pass_height, scene.top[2] + scene.top_half[2] + scene.box_half[2])
        entry_cost = np.append(entry_cost, np.inf)
        floor = np.append(floor, -np.inf)
        if not top_box_settled(scene):
            # a wider zone around it where the box may not lift: the top box may still lean on
            # the bottom box, and a lift would raise it
            lift_reach = scene.top_half[:2] + scene.box_half[:2] + config.top_box_lift_gap
            centre = np.vstack([centre, scene.top[:2]])
            reach = np.vstack([reach, lift_reach])
            pass_height = np.append(pass_height, np.inf)
            entry_cost = np.append(entry_cost, np.inf)
            floor = np.append(floor, scene.box_half[2] + 0.01)
    return Obstacles(centre, reach, pass_height, floor, entry_cost)


def top_box_settled(scene: Scene) -> bool:
    """True once the top box lies flat and still on the table: its box reaches down to the
    table, it is no taller than its own height (a tilted box is), and it has stopped."""
    on_table = scene.top[2] - scene.top_half[2] < 0.005
    flat = scene.top_half[2] < TOP_BOX_HALF[2] + 0.004
    still = float(np.linalg.norm(scene.top_velocity)) < 0.05
    return bool(on_table and flat and still)


def layer_heights(obstacles: Obstacles, table_height: float, config: PlannerConfig = DEFAULT_CONFIG) -> np.ndarray:
    """Box-centre heights (m) of the table, hover and cruise layers.

    Cruise clears every obstacle that can be passed over; it is at least a little above hover,
    so the three layers stay ordered even in a scene without tall objects.
    """
    liftable = obstacles.pass_height[np.isfinite(obstacles.pass_height)]
    cruise = max(config.hover_height + 0.03, float(liftable.max(initial=0.0)) + config.cruise_margin)
    return np.array([table_height, config.hover_height, cruise])


def layer_margins(config: PlannerConfig = DEFAULT_CONFIG) -> np.ndarray:
    """Height (m) each layer keeps above the pass height of the obstacles it flies over."""
    return np.array([0.0, config.hover_margin, config.cruise_margin])


_MOVES = tuple((0, di, dj) for di in (-1, 0, 1) for dj in (-1, 0, 1) if (di, dj) != (0, 0)) + ((1, 0, 0), (-1, 0, 0))
"""Neighbour offsets ``(layer, i, j)`` of a grid node: 8 in its layer, then up and down."""
_GRID_SHAPE = (N_LAYERS, len(GRID_X), len(GRID_Y))
_N_NODES = int(np.prod(_GRID_SHAPE))


def _neighbour_table() -> tuple[np.ndarray, np.ndarray]:
    """``(N_NODES, len(_MOVES))`` neighbour node of every node per move, and whether it exists.

    Every node gets one slot per move, so the graph's structure is fixed and only its weights
    change from scene to scene (a missing neighbour is a self-loop of infinite weight).
    """
    layer, i, j = np.indices(_GRID_SHAPE)
    node = np.arange(_N_NODES).reshape(_GRID_SHAPE)
    neighbour = np.empty(_GRID_SHAPE + (len(_MOVES),), dtype=np.int32)
    exists = np.empty(_GRID_SHAPE + (len(_MOVES),), dtype=bool)
    for m, (dl, di, dj) in enumerate(_MOVES):
        l2, i2, j2 = layer + dl, i + di, j + dj
        ok = (l2 >= 0) & (l2 < _GRID_SHAPE[0]) & (i2 >= 0) & (i2 < _GRID_SHAPE[1]) & (j2 >= 0) & (j2 < _GRID_SHAPE[2])
        neighbour[..., m] = np.where(ok, node[np.clip(l2, 0, _GRID_SHAPE[0] - 1), np.clip(i2, 0, _GRID_SHAPE[1] - 1),
                                              np.clip(j2, 0, _GRID_SHAPE[2] - 1)], node)
        exists[..., m] = ok
    return neighbour.reshape(_N_NODES, -1), exists.reshape(_N_NODES, -1)


_NEIGHBOUR, _NEIGHBOUR_EXISTS = _neighbour_table()
_INDPTR = np.arange(0, _N_NODES * len(_MOVES) + 1, len(_MOVES))
_HORIZONTAL_LENGTH = np.array([GRID_STEP * np.hypot(di, dj) for _, di, dj in _MOVES[:8]])


class Field(NamedTuple):
    """Cost-to-go of a scene on the layered grid (index ``[layer, i, j]`` for ``GRID_X[i], GRID_Y[j]``)."""

    heights: np.ndarray  # (3,) box-centre height of each layer (m)
    cost: np.ndarray  # (3, nx, ny) cost to the goal (m of path, +inf if unreachable)
    successor: np.ndarray  # (3*nx*ny,) next node toward the goal; negative at goal or unreachable nodes
    clearance: np.ndarray  # (3, nx, ny) distance (m) to the nearest rectangle blocking the layer; <= 0 blocked
    zone_clearance: np.ndarray  # (3, nx, ny) distance (m) to the nearest rectangle the box may enter slowly (0 inside)


def _rectangle_distance(obstacles: Obstacles) -> np.ndarray:
    """``(M, nx, ny)`` Euclidean distance (m) of each grid point outside each rectangle (0 inside)."""
    dx = np.maximum(np.abs(GRID_X[None, :] - obstacles.centre[:, :1]) - obstacles.reach[:, :1], 0.0)
    dy = np.maximum(np.abs(GRID_Y[None, :] - obstacles.centre[:, 1:]) - obstacles.reach[:, 1:], 0.0)
    return np.hypot(dx[:, :, None], dy[:, None, :])


def _goal_cells(target: str, config: PlannerConfig) -> np.ndarray:
    low, high = GOAL_REGIONS[target]
    inside_x = (GRID_X > low[0] + config.goal_inset) & (GRID_X < high[0] - config.goal_inset)
    inside_y = (GRID_Y > low[1] + config.goal_inset) & (GRID_Y < high[1] - config.goal_inset)
    return inside_x[:, None] & inside_y[None, :]


def cost_to_go(obstacles: Obstacles, table_height: float, target: str,
               config: PlannerConfig = DEFAULT_CONFIG) -> Field:
    """Shortest-path cost from every grid node to the goal region (Dijkstra from the goal cells).

    Horizontal edges cost their length, times up to ``1 + near_weight`` near a blocking
    obstacle (and ``tight_weight`` more inside the comfort margin, and the ``entry_cost`` of a
    rectangle that may be entered inside it); vertical edges cost
    ``vertical_weight`` times the height change, plus ``lift_penalty`` when they leave or reach
    the table. Goal cells lie ``goal_inset`` inside the
    goal region, in the layers low enough to count as inside it (table and hover).
    """
    heights = layer_heights(obstacles, table_height, config)
    distance = _rectangle_distance(obstacles)
    shape = (N_LAYERS, len(GRID_X), len(GRID_Y))
    clearance, zone_clearance = np.full(shape, np.inf), np.full(shape, np.inf)
    zone_cost = np.zeros(shape)
    for layer, (height, margin) in enumerate(zip(heights, layer_margins(config))):
        below = (obstacles.pass_height + margin > height + 1e-9) & (obstacles.floor < height)
        hard, zone = below & np.isinf(obstacles.entry_cost), below & np.isfinite(obstacles.entry_cost)
        if hard.any():
            clearance[layer] = distance[hard].min(axis=0)
        if zone.any():
            zone_clearance[layer] = distance[zone].min(axis=0)
            inside = distance[zone] <= 0.0
            zone_cost[layer] = (inside * obstacles.entry_cost[zone][:, None, None]).max(axis=0)
    clearance[clearance <= 0.0] = -1.0  # blocked: inside a rectangle, so "free" is clearance > 0
    free = (clearance > 0.0).ravel()
    penalty = (config.near_weight * np.clip(1.0 - clearance / config.near_range, 0.0, 1.0)
               + config.tight_weight * (clearance < config.comfort_margin)
               + zone_cost).ravel()
    weight = np.empty((_N_NODES, len(_MOVES)))
    # horizontal moves: length times the mean penalty factor of the two ends
    weight[:, :8] = _HORIZONTAL_LENGTH * (1.0 + 0.5 * (penalty[:, None] + penalty[_NEIGHBOUR[:, :8]]))
    # vertical moves: the height change, plus the lift penalty between the table and the hover layer
    steps = np.abs(np.diff(heights)) * config.vertical_weight + np.array([config.lift_penalty, 0.0])
    per_layer_up = np.append(steps, np.inf)  # from layer l up to l + 1
    per_layer_down = np.insert(steps, 0, np.inf)  # from layer l down to l - 1
    weight[:, 8] = np.repeat(per_layer_up, len(GRID_X) * len(GRID_Y))
    weight[:, 9] = np.repeat(per_layer_down, len(GRID_X) * len(GRID_Y))
    usable = _NEIGHBOUR_EXISTS & free[:, None] & free[_NEIGHBOUR]
    weight[~usable] = np.inf
    np.maximum(weight, 1e-6, out=weight)  # csgraph drops explicit zeros (equal layer heights)
    graph = csr_matrix((weight.ravel(), _NEIGHBOUR.ravel(), _INDPTR), shape=(_N_NODES, _N_NODES))

    goal = np.zeros(shape, dtype=bool)
    low_enough = heights + config.height_lead < _GOAL_TOP[target] - 0.002
    goal[low_enough] = _goal_cells(target, config)
    sources = np.flatnonzero(goal.ravel() & free)
    if len(sources) == 0:
        return Field(heights, np.full(shape, np.inf), np.full(_N_NODES, -1), clearance, zone_clearance)
    cost, successor, _ = dijkstra(graph, directed=True, indices=sources, return_predecessors=True,
                                  min_only=True)
    return Field(heights, cost.reshape(shape), successor, clearance, zone_clearance)


# Quanta (m) the field's inputs are rounded to, so that jitter of a millimetre or less (a box
# rocking, the top box settling) maps to the same memoised field. The hard margin covers the
# rounding: half a quantum at most, and the top box may be touched anyway.
_OBJECT_QUANTUM = 0.002
_BOX_HALF_QUANTUM = 0.005
_TOP_BOX_QUANTUM = 0.01


def _quantised(values: np.ndarray, quantum: float) -> np.ndarray:
    return np.rint(np.asarray(values) / quantum) * quantum


def _box_size(half: np.ndarray) -> np.ndarray:
    """The bottom box's half-extents on the ``_BOX_HALF_QUANTUM`` grid, rounded up unless within
    3 mm of the grid value below: the box rocks by up to 3 mm about its resting size (0.105,
    0.07, 0.03), and all of that must map to one size."""
    return np.ceil(np.asarray(half) / _BOX_HALF_QUANTUM - 0.6) * _BOX_HALF_QUANTUM


class _FieldRequest:
    """What a field is computed from (the obstacles of the quantised scene), hashed by value."""

    __slots__ = ("key", "obstacles", "table_height", "target")

    def __init__(self, scene: Scene, include_top_box: bool, config: PlannerConfig):
        quantised = scene._replace(
            box_half=_box_size(scene.box_half),
            objects=_quantised(scene.objects, _OBJECT_QUANTUM),
            object_half=_quantised(scene.object_half, _OBJECT_QUANTUM),
            top=_quantised(scene.top, _TOP_BOX_QUANTUM), top_half=_quantised(scene.top_half, _TOP_BOX_QUANTUM))
        self.obstacles = obstacles_of(quantised, include_top_box, config)
        self.table_height = float(quantised.box_half[2])
        self.target = scene.target
        self.key = (self.target, self.table_height, *(np.asarray(a).tobytes() for a in self.obstacles))

    def __hash__(self) -> int:
        return hash(self.key)

    def __eq__(self, other) -> bool:
        return isinstance(other, _FieldRequest) and self.key == other.key


@lru_cache(maxsize=FIELD_CACHE)
def _cached_field(request: _FieldRequest, config: PlannerConfig) -> Field:
    return cost_to_go(request.obstacles, request.table_height, request.target, config)


def scene_field(scene: Scene, include_top_box: bool,
                config: PlannerConfig = DEFAULT_CONFIG) -> tuple[Field, Obstacles]:
    """The (memoised) cost-to-go field of ``scene`` and the obstacles it was computed from.

    Both come from the scene's quantised box sizes, clutter and top box (see ``_FieldRequest``),
    so equal requests give identical fields whether or not the cache holds them.
    """
    request = _FieldRequest(scene, include_top_box, config)
    return _cached_field(request, config), request.obstacles


# --- following the field ---------------------------------------------------------------------


def _cell(xy: np.ndarray) -> tuple[int, int]:
    i = int(np.clip(np.rint((xy[0] - GRID_X[0]) / GRID_STEP), 0, len(GRID_X) - 1))
    j = int(np.clip(np.rint((xy[1] - GRID_Y[0]) / GRID_STEP), 0, len(GRID_Y) - 1))
    return i, j


def _node_position(field: Field, node: int) -> np.ndarray:
    layer, i, j = np.unravel_index(node, field.cost.shape)
    return np.array([GRID_X[i], GRID_Y[j], field.heights[layer]])


def current_layer(field: Field, height: float, config: PlannerConfig = DEFAULT_CONFIG) -> int:
    """The highest layer the box has reached (its height is at least the layer's, less a tolerance)."""
    tolerance = np.array([config.layer_tolerance, config.cruise_margin - 0.005])
    reached = np.flatnonzero(field.heights[1:] <= height + tolerance)
    return int(reached[-1]) + 1 if len(reached) else TABLE


def start_node(field: Field, box: np.ndarray, config: PlannerConfig = DEFAULT_CONFIG) -> int | None:
    """The grid node the box plans from: its own cell in its current layer, or, if that one is
    blocked, the reachable node of the same layer nearby (at most ``escape_radius``) that is
    cheapest to reach the goal through; ``None`` if there is none. Never a lower layer: the box
    may be above an object that the lower layer would run into."""
    layer = current_layer(field, float(box[2]), config)
    i, j = _cell(box[:2])
    if np.isfinite(field.cost[layer, i, j]):
        return int(np.ravel_multi_index((layer, i, j), field.cost.shape))
    r = int(np.ceil(config.escape_radius / GRID_STEP))
    i0, i1, j0, j1 = max(i - r, 0), min(i + r + 1, len(GRID_X)), max(j - r, 0), min(j + r + 1, len(GRID_Y))
    dist = np.hypot(GRID_X[i0:i1, None] - box[0], GRID_Y[None, j0:j1] - box[1])
    score = field.cost[layer, i0:i1, j0:j1] + 2.0 * dist  # moving there is off the planned path: pay twice
    if not np.isfinite(score).any():
        return None
    a, b = np.unravel_index(int(np.argmin(score)), score.shape)
    return int(np.ravel_multi_index((layer, i0 + a, j0 + b), field.cost.shape))


def planned_path(field: Field, node: int, max_nodes: int = 400) -> np.ndarray:
    """``(K, 3)`` box-centre waypoints (m) from ``node`` along the field to the goal (inclusive)."""
    nodes = [node]
    while len(nodes) < max_nodes and field.successor[nodes[-1]] >= 0:
        nodes.append(int(field.successor[nodes[-1]]))
    return np.stack([_node_position(field, n) for n in nodes])


def in_sight(start: np.ndarray, points: np.ndarray, obstacles: Obstacles, samples: int = 8) -> np.ndarray:
    """``(K,)`` True where the straight x-y segment from ``start`` to ``points[k]`` stays out of
    every rectangle of ``obstacles`` (checked at ``samples`` points per segment)."""
    t = np.linspace(0.0, 1.0, samples + 1)[1:]
    along = start + t[None, :, None] * (points[:, None, :] - start)  # (K, S, 2)
    inside = (np.abs(along[:, :, None, :] - obstacles.centre) < obstacles.reach).all(axis=-1)  # (K, S, M)
    return ~inside.any(axis=(1, 2))


def _steering(path: np.ndarray, here: np.ndarray, blocking: Obstacles, config: PlannerConfig):
    """Where to head along ``path``: ``(point (2,), stop, z_goal)``.

    The box heads for the farthest waypoint within ``lookahead`` of path length that it can see
    in a straight line, but no farther than the first place where the path climbs: there it must
    stop and lift before going on (``stop``; ``z_goal`` is then the top of the climb). It goes
    down only where the path descends at its own cell (farther descents are taken when it gets
    there: until then it may still be above something), and keeps moving while it does.
    """
    z_goal, layer_z = path[0, 2], path[0, 2]
    candidates, travelled, stop = [0], 0.0, False
    for k in range(1, len(path)):
        if path[k, 2] > layer_z + 1e-9:  # climbs here: lift in place to the top of the climb
            stop, z_goal = True, path[k, 2]
            while k + 1 < len(path) and path[k + 1, 2] > path[k, 2] + 1e-9:
                k += 1
                z_goal = path[k, 2]
            break
        if path[k, 2] < layer_z - 1e-9:  # descends: at once if it does so here, else keep the height
            if len(candidates) == 1:
                z_goal = path[k, 2]
            layer_z = path[k, 2]
            continue
        travelled += float(np.hypot(*(path[k, :2] - path[k - 1, :2])))
        candidates.append(k)
        if travelled >= config.lookahead:
            break
    points = path[candidates, :2]
    visible = in_sight(here, points, blocking)
    visible[0] = True  # the box's own cell is the fallback
    farthest = int(np.flatnonzero(visible)[-1])
    if farthest == 0 and len(candidates) > 1:
        farthest = 1  # out of sight of everything (inside a margin): head for the next waypoint
    reached_end = candidates[farthest] == candidates[-1]
    return points[farthest], stop and reached_end, z_goal


def _transfer_velocity(scene: Scene, field: Field, obstacles: Obstacles,
                       config: PlannerConfig) -> tuple[np.ndarray, bool]:
    """Desired box velocity (3,) (m/s) along the field, and whether to press down on the table."""
    layer = current_layer(field, float(scene.box[2]), config)
    node = start_node(field, scene.box, config)
    if node is None:  # no way to the goal from here: hold still (a timeout is safer than a guess)
        return np.zeros(3), layer == TABLE
    path = planned_path(field, node, max_nodes=int(3 * config.lookahead / GRID_STEP) + 4)
    here = scene.box[:2]
    escaping = node != int(np.ravel_multi_index((layer, *_cell(here)), field.cost.shape))
    margin = layer_margins(config)[layer]
    height = field.heights[layer]
    blocking = ((obstacles.pass_height + margin > height + 1e-9) & (obstacles.floor < height)
                & np.isinf(obstacles.entry_cost))
    point, stop, z_goal = _steering(path, here, obstacles.subset(blocking), config)
    i, j = _cell(here)
    clear = max(float(field.clearance[layer, i, j]), 0.0)
    zone_clear = float(field.zone_clearance[layer, i, j])
    speed = min(clear / config.clearance_time, config.soft_speed + zone_clear / config.clearance_time)
    speed = float(np.clip(speed, config.slow_speed, config.fast_speed))
    offset = point - here
    distance = float(np.hypot(*offset))
    if stop:  # approach the point where the box must stop and lift
        horizontal = offset / config.stop_time
        norm = float(np.hypot(*horizontal))
        horizontal *= min(1.0, speed / max(norm, 1e-9))
    else:
        horizontal = offset / max(distance, 1e-9) * speed if distance > 1e-6 else np.zeros(2)
    if escaping:  # leaving a blocked cell sideways: never downward, something may be below
        z_goal = max(z_goal, float(scene.box[2]))
    press = z_goal <= field.heights[TABLE] + 1e-9
    # moving up or down at something that may be touched: no faster than it may be touched
    goal_layer = int(np.argmin(np.abs(field.heights - z_goal)))
    nearest_zone = min(zone_clear, float(field.zone_clearance[goal_layer, i, j]))
    vertical_limit = min(config.vertical_speed, config.soft_speed + nearest_zone / config.clearance_time)
    vertical = np.clip((z_goal + config.height_lead - scene.box[2]) / config.vertical_time,
                       -vertical_limit, vertical_limit)
    return np.array([*horizontal, 0.0 if press else vertical]), press


# --- the pull-out --------------------------------------------------------------------------


def _release_distance(scene: Scene, directions: np.ndarray, clearance: float) -> np.ndarray:
    """Distance (m) along each unit direction (K, 2) until the box's footprint is ``clearance``
    clear of the top box's (via its −x face or a y face); +inf where the direction never frees it."""
    box, top, bh, th = scene.box[:2], scene.top[:2], scene.box_half[:2], scene.top_half[:2]
    need_x = (box[0] + bh[0]) - (top[0] - th[0] - clearance)  # how far to go along −x
    need_up = (top[1] + th[1] + clearance) - (box[1] - bh[1])  # along +y
    need_down = (box[1] + bh[1]) - (top[1] - th[1] - clearance)  # along −y
    dx, dy = directions[:, 0], directions[:, 1]
    with np.errstate(divide="ignore", invalid="ignore"):
        via_x = np.where(dx < -1e-9, max(need_x, 0.0) / -dx, np.inf)
        via_up = np.where(dy > 1e-9, max(need_up, 0.0) / dy, np.inf)
        via_down = np.where(dy < -1e-9, max(need_down, 0.0) / -dy, np.inf)
    return np.minimum(np.minimum(via_x, via_up), via_down)


def pull_direction(scene: Scene, field: Field, config: PlannerConfig = DEFAULT_CONFIG) -> np.ndarray | None:
    """Unit x-y direction of the pull-out, or ``None`` if every direction would hit something.

    Candidates fan from +y through −x to −y (and ``fan_overhang_deg`` beyond). A candidate is
    safe if the box's footprint, at 1 cm steps from here to its release point plus
    ``brake_distance``, keeps ``pull_margin`` beyond the contact threshold from every object it
    may not touch fast and its release point is within reach; the safe one with the lowest
    ``release distance + cost-to-go at the end + turn cost`` wins. If none is safe, the one that
    frees the box farthest (more than a grid step) before its first contact is taken.
    """
    angles = np.deg2rad(np.arange(90.0 - config.fan_overhang_deg, 270.0 + config.fan_overhang_deg + 1e-9,
                                  config.fan_step_deg))
    directions = np.stack([np.cos(angles), np.sin(angles)], axis=1)
    release = _release_distance(scene, directions, config.pull_clearance)
    run = release + config.brake_distance
    steps = np.arange(0.0, float(np.nanmax(np.where(np.isfinite(run), run, 0.0))) + GRID_STEP, GRID_STEP)
    along = np.minimum(steps[None, :], run[:, None])  # (K, S): samples past the end repeat the end
    points = scene.box[:2] + along[..., None] * directions[:, None, :]  # (K, S, 2)

    lo, hi = np.array([GRID_X[0], GRID_Y[0]]), np.array([GRID_X[-1], GRID_Y[-1]])
    freed_at = scene.box[:2] + np.where(np.isfinite(release), release, 0.0)[:, None] * directions
    outside = ((freed_at < lo - 1e-9) | (freed_at > hi + 1e-9)).any(axis=1)
    points = np.clip(points, lo, hi)  # the target stops at the workspace's edge, and so does the box
    keep = scene.object_type != _TYPE["any_contact"]
    reach = scene.object_half[keep, :2] + scene.box_half[:2] + CONTACT_THRESHOLD + config.pull_margin
    gap = (np.abs(points[:, :, None, :] - scene.objects[keep, :2]) - reach).max(axis=-1)  # (K, S, M)
    # An object already closer than the margin at the start only must not come any closer; a
    # soft one must be left behind within the first centimetres, before the box is fast (it is
    # touched while it is within the threshold, and touching is allowed only below 1 m/s).
    start_gap = (np.abs(scene.box[:2] - scene.objects[keep, :2]) - reach).max(axis=-1)
    allowed = np.broadcast_to(np.minimum(start_gap, 0.0) - 1e-4, gap.shape)
    soft = scene.object_type[keep] == _TYPE["soft_contact"]
    fast = (along > config.soft_pull_distance)[:, :, None] & soft
    allowed = np.where(fast, np.maximum(allowed, 0.0), allowed)
    hit_at = (gap < allowed).any(axis=2)  # (K, S)
    hits = hit_at.any(axis=1)
    first_hit = np.where(hits, along[np.arange(len(along)), np.argmax(hit_at, axis=1)], np.inf)

    end = points[:, -1]
    i = np.clip(np.rint((end[:, 0] - GRID_X[0]) / GRID_STEP).astype(int), 0, len(GRID_X) - 1)
    j = np.clip(np.rint((end[:, 1] - GRID_Y[0]) / GRID_STEP).astype(int), 0, len(GRID_Y) - 1)
    to_go = field.cost[TABLE, i, j]
    velocity = scene.box_velocity[:2]
    speed = float(np.hypot(*velocity))
    turn = speed * (1.0 - directions @ velocity / speed) if speed > 1e-6 else np.zeros(len(directions))
    score = release + to_go + config.pull_turn_weight * turn
    usable = ~outside & np.isfinite(release)
    score[hits | ~usable] = np.inf
    if np.isfinite(score).any():
        return directions[int(np.argmin(score))]
    # Nothing is safe through the braking distance: take the direction that frees the box with
    # the most room left to brake in, rather than stop with the top box hanging off the edge.
    room = np.where(usable, first_hit - release, -np.inf)
    if room.max() > GRID_STEP:
        return directions[int(np.argmax(room))]
    return None


# --- actions -------------------------------------------------------------------------------


def action_for_velocity(velocity: np.ndarray, ee_velocity: np.ndarray, press_down: bool) -> np.ndarray:
    """Target step (action in [−1, 1]³) that makes the end-effector move at ``velocity`` (m/s).

    In steady motion the target leads the end-effector by ``LAG_S * v``; so the next target is
    put at ``ee + (LAG_S + DT) v*`` from the estimated current one at ``ee + LAG_S v_ee``.
    ``press_down`` keeps the target at its lowest height (the box stays on the table).
    """
    step = ((LAG_S + DT) * np.asarray(velocity) - LAG_S * np.asarray(ee_velocity)) / ACTION_SCALE
    action = np.clip(step, -1.0, 1.0)
    if press_down:
        action[2] = -1.0
    return action.astype(np.float32)


def planner_action(tokens: np.ndarray, token_mask: np.ndarray | None = None,
                   config: PlannerConfig = DEFAULT_CONFIG) -> np.ndarray:
    """The planner's action (float32 (3,) in [−1, 1]) for one token matrix ``(N_TOKENS, N_FEATURES)``."""
    scene = scene_from_tokens(tokens, token_mask)
    if under_top_box(scene, config.pull_clearance):
        field, _ = scene_field(scene, include_top_box=False, config=config)
        direction = pull_direction(scene, field, config)
        if direction is None:  # every pull would hit something: stay put (safe timeout)
            return np.array([0.0, 0.0, -1.0], dtype=np.float32)
        return np.array([*(config.pull_speed * direction), -1.0], dtype=np.float32)
    field, obstacles = scene_field(scene, include_top_box=True, config=config)
    velocity, press = _transfer_velocity(scene, field, obstacles, config)
    return action_for_velocity(velocity, scene.ee_velocity, press)


class PlannerPolicy:
    """The ``planner`` method: :func:`planner_action` behind the stable-baselines3 ``predict``.

    Stateless (``state`` is passed through untouched), so one instance may serve many envs.
    """

    def __init__(self, config: PlannerConfig = DEFAULT_CONFIG):
        self.config = config

    def action(self, tokens: np.ndarray, token_mask: np.ndarray | None = None) -> np.ndarray:
        return planner_action(tokens, token_mask, self.config)

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        """Returns ``(action, state)``: ``(3,)`` for one observation, ``(B, 3)`` for batched tokens."""
        tokens = np.asarray(observation["tokens"])
        mask = observation.get("token_mask") if hasattr(observation, "get") else None
        mask = None if mask is None else np.asarray(mask)
        if tokens.ndim == 3:
            masks = [None] * len(tokens) if mask is None else mask
            return np.stack([self.action(t, m) for t, m in zip(tokens, masks)]), state
        return self.action(tokens, mask), state
