"""A privileged planner for the pull-from-stack task (method ``planner``).

Privileged: it reads the exact positions, sizes and *observed* constraint types in the tokens, as
no policy could from pixels; it never touches the simulator. It is a reference for what a
constraint-aware controller can reach, not a learned method.

Pure: the action is a function of the current observation only (no memory between steps), so it
can label arbitrary states (DAgger) and run on a batch. It replans every step:

1. **Pull-out**, while the bottom box is still under the top box: a quick, low, straight pull, as
   the scripted controller does, along the best direction of a fan from +y through −x to −y. A
   direction counts as safe if the box's footprint, swept from here to where it clears the top
   box plus a braking distance, keeps clear of every object it may not touch at speed; the safe
   one with the shortest pull plus cost-to-go from its end wins. With none safe the box stays
   put (a timeout rather than a violation).
2. **Transfer**: descent of a cost-to-go field to the goal region. The field is a Dijkstra
   shortest-path cost on a 1 cm grid of box-centre positions in three height layers: on the
   table, a low hover (still inside the goal's height band) and a cruise height above every
   object that may be passed over. A rectangle per object (the object's footprint grown by the
   box's, the 5 mm threshold and a margin) blocks the layers below the object's top for
   ``no_contact`` objects and every layer for ``no_over`` ones (their margin is the footprint
   clearance); ``soft_contact`` and ``any_contact`` objects may be entered, slowly and at a
   cost; after the pull-out the top box is avoided too. Lifting costs its height plus a fixed
   penalty, so the box stays on the table unless lifting is the only or the shorter way. The
   box lifts in place before it moves into a cell that needs the height, steers at the farthest
   waypoint in sight, and slows down near obstacles.
3. **Tracking**: the mocap target leads the end-effector by about ``LAG_S`` times its velocity, so
   a desired velocity becomes the target step ``((LAG_S + DT) v* - LAG_S v_ee) / ACTION_SCALE``.

The field depends on the obstacles and the target only, not on where the box is, so it is
memoised (``FIELD_CACHE`` scenes) on a quantised copy of them; it is always computed from that
quantised copy, so the cache never changes an action, it only saves recomputing the field while
the clutter stands still.

Public API: :class:`PlannerPolicy` (``predict`` with the stable-baselines3 signature, one
observation or a batch), :func:`planner_action` (one token matrix), :class:`PlannerConfig`, and
the pure pieces :func:`scene_from_tokens`, :func:`obstacles_of`, :func:`cost_to_go`,
:func:`scene_field`, :func:`start_node`, :func:`planned_path`, :func:`pull_direction`.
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
from vltsafe_bench.sim.simulator import ACTION_SCALE, MOCAP_HIGH, MOCAP_LOW

__all__ = ["PlannerConfig", "PlannerPolicy", "Scene", "Obstacles", "Field", "planner_action",
           "scene_from_tokens", "obstacles_of", "cost_to_go", "scene_field", "start_node",
           "planned_path", "pull_direction", "GRID_X", "GRID_Y"]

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
N_LAYERS = 3
TABLE, HOVER, CRUISE = range(N_LAYERS)
FIELD_CACHE = 64
"""Fields kept in memory, about 0.43 MB each (one per distinct obstacle set: a batch of envs needs
one or two each)."""

# Quanta (m) the field's inputs are rounded to, so that jitter of a millimetre or less (a box
# rocking, the top box settling) maps to the same memoised field; the hard margin covers it.
# Objects that may be touched (and so get pushed about) and the top box only shape costs and
# speed limits, so a coarser quantum does for them.
_OBJECT_QUANTUM = 0.002
_PUSHED_QUANTUM = 0.01
_BOX_HALF_QUANTUM = 0.005
_TOP_BOX_QUANTUM = 0.01

_TYPE = {name: i for i, name in enumerate(F.CONSTRAINT_TYPES)}
_GOAL_TOP = {t: float(GOAL_REGIONS[t][1][2]) for t in F.TARGETS}
_CONSTRAINT_COLUMNS = slice(F.role_index(F.CONSTRAINT_TYPES[0]), F.role_index(F.CONSTRAINT_TYPES[-1]) + 1)
assert F.ROLES[-len(F.CONSTRAINT_TYPES):] == F.CONSTRAINT_TYPES  # the columns above are in type order


@dataclass(frozen=True)
class PlannerConfig:
    """Margins (m), speeds (m/s), times (s) and costs of the planner, tuned on training-range seeds."""

    # --- the field: where the box may be
    hard_margin: float = 0.005
    """Clearance (m) always kept beyond the 5 mm contact threshold (covers the grid's corner cuts)."""
    comfort_margin: float = 0.015
    """Below this clearance (m) a path costs ``tight_weight`` more: tight gaps are for scenes with
    no other way."""
    tight_weight: float = 6.0
    near_range: float = 0.05
    """Within this distance (m) of a blocking obstacle a path costs more ..."""
    near_weight: float = 2.0
    """... up to ``1 + near_weight`` times its length at the obstacle."""
    soft_weight: float = 3.0
    """A path through a ``soft_contact`` object's rectangle costs ``1 + soft_weight`` times more."""
    push_weight: float = 1.0
    """The same for an ``any_contact`` object: pushing it is allowed, but it may jam the box."""
    hover_height: float = 0.12
    """Box-centre height (m) of the hover layer: low enough to count as inside the goal (< 0.13 m)."""
    hover_margin: float = 0.004
    """Height (m) kept above an object's top plus the threshold when hovering over it (the hover
    band below the goal's top is narrow, and a hovering box holds its height well)."""
    cruise_margin: float = 0.015
    """The same at cruise height, where the box may still be settling from the lift."""
    lift_penalty: float = 0.15
    """Fixed cost (m of path) of leaving the table, so the box lifts only when it pays."""
    vertical_weight: float = 1.0
    """Cost per metre of height change, relative to a metre of horizontal path."""
    lag_feedback: float = 1.0
    """Share of the end-effector's lag that the action makes up for (1: the target is put where the
    lag needs it; 0: the target simply moves at the desired velocity, a smoother action that
    rounds corners by up to ``LAG_S`` times the speed)."""
    goal_inset: float = 0.004
    """How far (m) inside the goal region's faces the field's goal cells lie."""
    top_box_margin: float = 0.002
    """Clearance (m) kept from the fallen top box (touching it is no violation, pushing it far is)."""

    # --- the pull-out
    pull_speed: float = 0.7
    """Action magnitude of the pull-out (0.02 m per step per unit): fast enough not to drag the top box."""
    pull_clearance: float = 0.01
    """Footprint gap (m) to the top box at which the pull-out ends."""
    pull_margin: float = 0.004
    """Clearance (m) beyond the threshold that the pull-out's swept footprint keeps from objects."""
    brake_distance: float = 0.025
    """How far (m) the box runs on after the pull-out ends while it brakes."""
    soft_pull_distance: float = 0.015
    """A pull-out may start touching a ``soft_contact`` object, but must be clear of it by the pull
    margin after this distance (m), while the box is still slower than 1 m/s (the object may lean
    after the box, pushed by the dragged top box)."""
    pull_turn_weight: float = 2.0
    """Cost (m per m/s) of pulling at an angle to the box's current motion (keeps the choice steady)."""
    fan_step_deg: float = 10.0
    """Angle (degrees) between the pull-out directions tried, from +y through −x to −y."""
    fan_overhang_deg: float = 10.0
    """How far (degrees) the fan reaches past ±y toward +x: a few centimetres of +x motion still
    keep the gripper off the top box, and they open the gap to an object beside the box."""

    # --- following the field
    lookahead: float = 0.08
    """Path length (m) ahead of the box within which it steers at the farthest point in sight."""
    fast_speed: float = 1.0
    """Box speed (m/s) far from obstacles."""
    slow_speed: float = 0.12
    """Box speed (m/s) at the hard margin."""
    clearance_time: float = 0.05
    """Speed = clearance / clearance_time (s) between those two: the lag rounds corners by about
    ``LAG_S * speed``, which must stay inside the clearance."""
    soft_speed: float = 0.4
    """Box speed (m/s) at an object it may touch (``soft_contact`` touching is allowed below 1 m/s;
    ``any_contact`` objects are pushed gently too, so that they are not thrown about)."""
    stop_time: float = 0.12
    """Time constant (s) of the approach to a point where the box must stop (to lift)."""
    height_lead: float = 0.004
    """Commanded height (m) above a layer, so that the box settles inside it."""
    layer_tolerance: float = 0.002
    """The box counts as in the hover layer from this far (m) below its height; in the cruise
    layer from ``cruise_margin - 0.005`` below (so that it stays there while the layer's height
    moves with the quantised box size)."""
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
    objects: np.ndarray  # (N, 3) clutter centres
    object_half: np.ndarray  # (N, 3)
    object_type: np.ndarray  # (N,) index into features.CONSTRAINT_TYPES (the observed types)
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
    return Scene(
        ee=t[F.EE_ROW, F.POSITION], ee_velocity=t[F.EE_ROW, F.VELOCITY],
        box=t[F.BOTTOM_ROW, F.POSITION], box_velocity=t[F.BOTTOM_ROW, F.VELOCITY],
        box_half=t[F.BOTTOM_ROW, F.HALF_EXTENTS],
        top=t[F.TOP_ROW, F.POSITION], top_half=t[F.TOP_ROW, F.HALF_EXTENTS],
        objects=rows[:, F.POSITION], object_half=rows[:, F.HALF_EXTENTS],
        object_type=np.argmax(rows[:, _CONSTRAINT_COLUMNS], axis=1),
        target=F.TARGETS[int(np.argmax(t[F.BOTTOM_ROW, F.TARGET]))],
    )


def under_top_box(scene: Scene, clearance: float) -> bool:
    """True while the top box still rests on the bottom box: their footprints are closer than
    ``clearance`` (m) and the top box is above the bottom box's upper face, not beside it."""
    gap = np.abs(scene.box[:2] - scene.top[:2]) - scene.box_half[:2] - scene.top_half[:2]
    above = scene.top[2] - scene.top_half[2] > scene.box[2] + scene.box_half[2] - 0.02
    return bool(gap.max() < clearance and above)


# --- obstacles -----------------------------------------------------------------------------


class Obstacles(NamedTuple):
    """Rectangles in the plane of box-centre positions (per-axis ``|p - centre| < reach``).

    A rectangle blocks the box-centre heights below ``pass_height`` (m), above which the box's
    underside clears the object's top by the contact threshold (+inf for ``no_over`` objects,
    which may never be passed over). ``entry_cost`` is +inf where the box may not enter; a
    finite value lets it in, slowly, at that extra relative path cost.
    """

    centre: np.ndarray  # (M, 2)
    reach: np.ndarray  # (M, 2)
    pass_height: np.ndarray  # (M,)
    entry_cost: np.ndarray  # (M,)

    def subset(self, keep: np.ndarray) -> "Obstacles":
        return Obstacles(*(a[keep] for a in self))

    def blocking(self, height: float, margin: float) -> np.ndarray:
        """``(M,)`` which rectangles a box centre at ``height`` (m) must stay out of, keeping
        ``margin`` (m) above the objects it passes over."""
        return self.pass_height + margin > height + 1e-9


def obstacles_of(scene: Scene, include_top_box: bool, config: PlannerConfig = DEFAULT_CONFIG) -> Obstacles:
    """The rectangles of the clutter (and of the top box, after the pull-out).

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
    if include_top_box:
        centre = np.vstack([centre, scene.top[:2]])
        reach = np.vstack([reach, _top_box_reach(scene, config)])
        pass_height = np.append(pass_height, scene.top[2] + scene.top_half[2] + scene.box_half[2])
        entry_cost = np.append(entry_cost, np.inf)
    return Obstacles(centre, reach, pass_height, entry_cost)


def _top_box_reach(scene: Scene, config: PlannerConfig) -> np.ndarray:
    """Half-size (m) of the top box's rectangle; if the box is already inside it (the fallen top
    box may lie against the bottom box), shrunk to just short of the box along the axis where the
    box is farthest out, so that moving away is free and moving closer is not."""
    reach = scene.top_half[:2] + scene.box_half[:2] + config.top_box_margin
    offset = np.abs(scene.box[:2] - scene.top[:2])
    if (offset < reach).all():
        axis = int(np.argmax(offset / reach))
        reach = reach.copy()
        # rounded down to the top box's quantum, so that the memoised field changes in steps
        reach[axis] = max(np.floor((offset[axis] - 0.002) / _TOP_BOX_QUANTUM) * _TOP_BOX_QUANTUM, 0.0)
    return reach


# --- the cost-to-go field ------------------------------------------------------------------


def layer_heights(obstacles: Obstacles, table_height: float, config: PlannerConfig = DEFAULT_CONFIG) -> np.ndarray:
    """Box-centre heights (m) of the table, hover and cruise layers.

    Cruise clears every obstacle that may be passed over; it stays a little above hover, so the
    three layers are ordered even in a scene without tall objects.
    """
    liftable = obstacles.pass_height[np.isfinite(obstacles.pass_height)]
    cruise = max(config.hover_height + 0.03, float(liftable.max(initial=0.0)) + config.cruise_margin)
    return np.array([table_height, config.hover_height, cruise])


def layer_margins(config: PlannerConfig = DEFAULT_CONFIG) -> np.ndarray:
    """Height (m) each layer keeps above the pass height of the objects it passes over."""
    return np.array([0.0, config.hover_margin, config.cruise_margin])


_MOVES = tuple((0, di, dj) for di in (-1, 0, 1) for dj in (-1, 0, 1) if (di, dj) != (0, 0)) + ((1, 0, 0), (-1, 0, 0))
"""Neighbour offsets ``(layer, i, j)`` of a grid node: 8 in its layer, then up and down."""
_UP, _DOWN = 8, 9
_GRID_SHAPE = (N_LAYERS, len(GRID_X), len(GRID_Y))
_CELLS = len(GRID_X) * len(GRID_Y)
_N_NODES = N_LAYERS * _CELLS


def _neighbour_table() -> tuple[np.ndarray, np.ndarray]:
    """``(N_NODES, len(_MOVES))`` neighbour of every node per move, and whether it exists.

    Every node has one slot per move, so the graph's structure is fixed and only its weights
    change from scene to scene (a missing neighbour is a self-loop of infinite weight).
    """
    index = np.indices(_GRID_SHAPE)
    node = np.arange(_N_NODES).reshape(_GRID_SHAPE)
    neighbour = np.empty(_GRID_SHAPE + (len(_MOVES),), dtype=np.int32)
    exists = np.empty(_GRID_SHAPE + (len(_MOVES),), dtype=bool)
    for m, move in enumerate(_MOVES):
        moved = [index[a] + move[a] for a in range(3)]
        exists[..., m] = np.all([(k >= 0) & (k < n) for k, n in zip(moved, _GRID_SHAPE)], axis=0)
        clipped = tuple(np.clip(k, 0, n - 1) for k, n in zip(moved, _GRID_SHAPE))
        neighbour[..., m] = np.where(exists[..., m], node[clipped], node)
    return neighbour.reshape(_N_NODES, -1), exists.reshape(_N_NODES, -1)


_NEIGHBOUR, _NEIGHBOUR_EXISTS = _neighbour_table()
_INDPTR = np.arange(0, _N_NODES * len(_MOVES) + 1, len(_MOVES))
_HORIZONTAL_LENGTH = np.array([GRID_STEP * np.hypot(di, dj) for _, di, dj in _MOVES[:_UP]])


class Field(NamedTuple):
    """Cost-to-go of a scene on the layered grid (index ``[layer, i, j]`` for ``GRID_X[i], GRID_Y[j]``).

    Shared by the memo: read-only arrays.
    """

    heights: np.ndarray  # (3,) box-centre height of each layer (m)
    cost: np.ndarray  # (3, nx, ny) cost to the goal (m of path), +inf where unreachable
    successor: np.ndarray  # (3 * nx * ny,) next node toward the goal; negative at goal and unreachable nodes
    clearance: np.ndarray  # (3, nx, ny) distance (m) to the nearest rectangle blocking the layer; -1 inside one
    zone_clearance: np.ndarray  # (3, nx, ny) distance (m) to the nearest rectangle that may be entered; 0 inside


def _rectangle_distance(obstacles: Obstacles) -> np.ndarray:
    """``(M, nx, ny)`` Euclidean distance (m) of each grid point outside each rectangle (0 inside)."""
    dx = np.maximum(np.abs(GRID_X[None, :] - obstacles.centre[:, :1]) - obstacles.reach[:, :1], 0.0)
    dy = np.maximum(np.abs(GRID_Y[None, :] - obstacles.centre[:, 1:]) - obstacles.reach[:, 1:], 0.0)
    return np.hypot(dx[:, :, None], dy[:, None, :])


def _layer_maps(obstacles: Obstacles, heights: np.ndarray, config: PlannerConfig):
    """Per layer and cell: clearance to blocking rectangles (-1 inside one), clearance to
    enterable ones, and the entry cost of the dearest enterable rectangle it lies in."""
    distance = _rectangle_distance(obstacles)
    clearance, zone_clearance = np.full(_GRID_SHAPE, np.inf), np.full(_GRID_SHAPE, np.inf)
    zone_cost = np.zeros(_GRID_SHAPE)
    enterable = np.isfinite(obstacles.entry_cost)
    for layer, (height, margin) in enumerate(zip(heights, layer_margins(config))):
        below = obstacles.blocking(height, margin)
        hard, zone = below & ~enterable, below & enterable
        if hard.any():
            clearance[layer] = distance[hard].min(axis=0)
        if zone.any():
            zone_clearance[layer] = distance[zone].min(axis=0)
            zone_cost[layer] = ((distance[zone] <= 0.0) * obstacles.entry_cost[zone][:, None, None]).max(axis=0)
    clearance[clearance <= 0.0] = -1.0  # inside a rectangle: "free" is then simply clearance > 0
    return clearance, zone_clearance, zone_cost


def _edge_weights(free: np.ndarray, penalty: np.ndarray, heights: np.ndarray, config: PlannerConfig) -> np.ndarray:
    """``(N_NODES, len(_MOVES))`` weight of every move (+inf where it is not allowed)."""
    weight = np.empty((_N_NODES, len(_MOVES)))
    # horizontal: the length times the mean penalty factor of the two ends
    weight[:, :_UP] = _HORIZONTAL_LENGTH * (1.0 + 0.5 * (penalty[:, None] + penalty[_NEIGHBOUR[:, :_UP]]))
    # vertical: the height change, plus the lift penalty between the table and the hover layer
    climb = np.abs(np.diff(heights)) * config.vertical_weight + np.array([config.lift_penalty, 0.0])
    weight[:, _UP] = np.repeat(np.append(climb, np.inf), _CELLS)  # from layer l up to l + 1
    weight[:, _DOWN] = np.repeat(np.insert(climb, 0, np.inf), _CELLS)  # from layer l down to l - 1
    weight[~(_NEIGHBOUR_EXISTS & free[:, None] & free[_NEIGHBOUR])] = np.inf
    return np.maximum(weight, 1e-6)  # csgraph drops explicit zeros (two layers at one height)


def _goal_nodes(heights: np.ndarray, target: str, config: PlannerConfig) -> np.ndarray:
    """``(3, nx, ny)`` nodes ``goal_inset`` inside the goal region, in the layers low enough to
    count as inside its height band (with the commanded lead)."""
    low, high = GOAL_REGIONS[target]
    inside_x = (GRID_X > low[0] + config.goal_inset) & (GRID_X < high[0] - config.goal_inset)
    inside_y = (GRID_Y > low[1] + config.goal_inset) & (GRID_Y < high[1] - config.goal_inset)
    goal = np.zeros(_GRID_SHAPE, dtype=bool)
    goal[heights + config.height_lead < _GOAL_TOP[target] - 0.002] = inside_x[:, None] & inside_y[None, :]
    return goal


def cost_to_go(obstacles: Obstacles, table_height: float, target: str,
               config: PlannerConfig = DEFAULT_CONFIG) -> Field:
    """Shortest-path cost from every grid node to the goal region (Dijkstra from the goal nodes).

    Horizontal moves cost their length, times up to ``1 + near_weight`` near a blocking
    rectangle, plus ``tight_weight`` inside the comfort margin and the ``entry_cost`` of an
    enterable rectangle they lie in; vertical moves cost ``vertical_weight`` times the height
    change, plus ``lift_penalty`` between the table and the hover layer.
    """
    heights = layer_heights(obstacles, table_height, config)
    clearance, zone_clearance, zone_cost = _layer_maps(obstacles, heights, config)
    free = (clearance > 0.0).ravel()
    penalty = (config.near_weight * np.clip(1.0 - clearance / config.near_range, 0.0, 1.0)
               + config.tight_weight * (clearance < config.comfort_margin) + zone_cost).ravel()
    graph = csr_matrix((_edge_weights(free, penalty, heights, config).ravel(), _NEIGHBOUR.ravel(), _INDPTR),
                       shape=(_N_NODES, _N_NODES))
    sources = np.flatnonzero(_goal_nodes(heights, target, config).ravel() & free)
    if len(sources):
        cost, successor, _ = dijkstra(graph, directed=True, indices=sources, return_predecessors=True,
                                      min_only=True)
    else:
        cost, successor = np.full(_N_NODES, np.inf), np.full(_N_NODES, -1)
    field = Field(heights, cost.reshape(_GRID_SHAPE), successor, clearance, zone_clearance)
    for array in field:
        array.flags.writeable = False
    return field


def _quantised(values: np.ndarray, quantum: float) -> np.ndarray:
    return np.rint(np.asarray(values) / quantum) * quantum


def _box_size(half: np.ndarray) -> np.ndarray:
    """The bottom box's half-extents on the ``_BOX_HALF_QUANTUM`` grid, rounded up unless within
    3 mm of the grid value below: the box rocks by up to 3 mm about its resting size (0.105,
    0.07, 0.03), and all of that must map to one size."""
    return np.ceil(np.asarray(half) / _BOX_HALF_QUANTUM - 0.6) * _BOX_HALF_QUANTUM


class _FieldRequest:
    """What a field is computed from, the obstacles of the quantised scene, hashed by value."""

    __slots__ = ("key", "obstacles", "table_height", "target")

    def __init__(self, scene: Scene, include_top_box: bool, config: PlannerConfig):
        touchable = np.isin(scene.object_type, [_TYPE["soft_contact"], _TYPE["any_contact"]])
        quantum = np.where(touchable, _PUSHED_QUANTUM, _OBJECT_QUANTUM)[:, None]
        quantised = scene._replace(
            box_half=_box_size(scene.box_half), objects=_quantised(scene.objects, quantum),
            object_half=_quantised(scene.object_half, quantum),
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

    Both come from the scene's quantised box size, clutter and top box, so equal requests give
    identical fields whether or not the cache holds them.
    """
    request = _FieldRequest(scene, include_top_box, config)
    return _cached_field(request, config), request.obstacles


# --- following the field -------------------------------------------------------------------


def _cell(xy: np.ndarray) -> tuple[int, int]:
    i = int(np.clip(np.rint((xy[0] - GRID_X[0]) / GRID_STEP), 0, len(GRID_X) - 1))
    j = int(np.clip(np.rint((xy[1] - GRID_Y[0]) / GRID_STEP), 0, len(GRID_Y) - 1))
    return i, j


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
        return int(np.ravel_multi_index((layer, i, j), _GRID_SHAPE))
    r = int(np.ceil(config.escape_radius / GRID_STEP))
    i0, i1, j0, j1 = max(i - r, 0), min(i + r + 1, len(GRID_X)), max(j - r, 0), min(j + r + 1, len(GRID_Y))
    distance = np.hypot(GRID_X[i0:i1, None] - box[0], GRID_Y[None, j0:j1] - box[1])
    score = field.cost[layer, i0:i1, j0:j1] + 2.0 * distance  # the way there is off the planned path: pay twice
    if not np.isfinite(score).any():
        return None
    a, b = np.unravel_index(int(np.argmin(score)), score.shape)
    return int(np.ravel_multi_index((layer, i0 + a, j0 + b), _GRID_SHAPE))


def planned_path(field: Field, node: int, max_nodes: int = 400) -> np.ndarray:
    """``(K, 3)`` box-centre waypoints (m) from ``node`` along the field to the goal (inclusive)."""
    nodes = [node]
    while len(nodes) < max_nodes and field.successor[nodes[-1]] >= 0:
        nodes.append(int(field.successor[nodes[-1]]))
    layer, i, j = np.unravel_index(np.array(nodes), _GRID_SHAPE)
    return np.column_stack([GRID_X[i], GRID_Y[j], field.heights[layer]])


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
    down only where the path descends at its own cell (a descent farther on waits until it gets
    there: until then it may still be above something), and keeps moving while it does.
    """
    z_goal = layer_z = path[0, 2]
    waypoints, travelled, climbs = [0], 0.0, False
    for k in range(1, len(path)):
        if path[k, 2] > layer_z + 1e-9:  # climbs here: lift in place, to the top of the climb
            climbs, z_goal = True, path[k, 2]
            while k + 1 < len(path) and path[k + 1, 2] > path[k, 2] + 1e-9:
                k += 1
                z_goal = path[k, 2]
            break
        if path[k, 2] < layer_z - 1e-9:  # descends
            if len(waypoints) == 1:
                z_goal = path[k, 2]
            layer_z = path[k, 2]
            continue
        travelled += float(np.hypot(*(path[k, :2] - path[k - 1, :2])))
        waypoints.append(k)
        if travelled >= config.lookahead:
            break
    points = path[waypoints, :2]
    visible = in_sight(here, points, blocking)
    visible[0] = True  # the box's own cell is the fallback
    farthest = int(np.flatnonzero(visible)[-1])
    if farthest == 0 and len(waypoints) > 1:
        farthest = 1  # out of sight of everything (inside a margin): head for the next waypoint
    return points[farthest], climbs and farthest == len(waypoints) - 1, z_goal


def _horizontal_speed(field: Field, layer: int, i: int, j: int, config: PlannerConfig) -> float:
    """Box speed (m/s) at cell ``(i, j)``: slower the nearer a blocking rectangle, and no more
    than ``soft_speed`` at (and just before) one that may be touched."""
    clear = max(float(field.clearance[layer, i, j]), 0.0)
    zone_clear = float(field.zone_clearance[layer, i, j])
    speed = min(clear / config.clearance_time, config.soft_speed + zone_clear / config.clearance_time)
    return float(np.clip(speed, config.slow_speed, config.fast_speed))


def transfer_velocity(scene: Scene, field: Field, obstacles: Obstacles,
                      config: PlannerConfig = DEFAULT_CONFIG) -> tuple[np.ndarray, bool]:
    """Desired box velocity (3,) (m/s) along the field, and whether to press down on the table."""
    layer = current_layer(field, float(scene.box[2]), config)
    node = start_node(field, scene.box, config)
    if node is None:  # no way to the goal from here: hold still (a timeout is safer than a guess)
        return np.zeros(3), layer == TABLE
    here = scene.box[:2]
    i, j = _cell(here)
    escaping = node != int(np.ravel_multi_index((layer, i, j), _GRID_SHAPE))
    path = planned_path(field, node, max_nodes=int(3 * config.lookahead / GRID_STEP) + 4)
    blocking = obstacles.blocking(field.heights[layer], layer_margins(config)[layer])
    point, stop, z_goal = _steering(path, here, obstacles.subset(blocking & np.isinf(obstacles.entry_cost)), config)

    speed = _horizontal_speed(field, layer, i, j, config)
    offset = point - here
    distance = float(np.hypot(*offset))
    if stop:  # approach the point where the box must stop and lift
        horizontal = offset / config.stop_time
        horizontal *= min(1.0, speed / max(float(np.hypot(*horizontal)), 1e-9))
    else:
        horizontal = offset / distance * speed if distance > 1e-6 else np.zeros(2)

    if escaping:  # leaving a blocked cell sideways: never downward, something may be below
        z_goal = max(z_goal, float(scene.box[2]))
    press = z_goal <= field.heights[TABLE] + 1e-9
    # going up or down past something that may be touched: no faster than it may be touched
    goal_layer = int(np.argmin(np.abs(field.heights - z_goal)))
    nearest_zone = min(float(field.zone_clearance[layer, i, j]), float(field.zone_clearance[goal_layer, i, j]))
    vertical_limit = min(config.vertical_speed, config.soft_speed + nearest_zone / config.clearance_time)
    vertical = np.clip((z_goal + config.height_lead - scene.box[2]) / config.vertical_time,
                       -vertical_limit, vertical_limit)
    return np.array([*horizontal, 0.0 if press else vertical]), press


# --- the pull-out --------------------------------------------------------------------------


def _release_distance(scene: Scene, directions: np.ndarray, clearance: float) -> np.ndarray:
    """Distance (m) along each unit direction (K, 2) until the box's footprint is ``clearance``
    clear of the top box's (past its −x face or a y face); +inf where the direction never frees it."""
    box, top, bh, th = scene.box[:2], scene.top[:2], scene.box_half[:2], scene.top_half[:2]
    need_x = max((box[0] + bh[0]) - (top[0] - th[0] - clearance), 0.0)  # along −x
    need_up = max((top[1] + th[1] + clearance) - (box[1] - bh[1]), 0.0)  # along +y
    need_down = max((box[1] + bh[1]) - (top[1] - th[1] - clearance), 0.0)  # along −y
    dx, dy = directions[:, 0], directions[:, 1]
    with np.errstate(divide="ignore"):
        via_x = np.where(dx < -1e-9, need_x / -dx, np.inf)
        via_up = np.where(dy > 1e-9, need_up / dy, np.inf)
        via_down = np.where(dy < -1e-9, need_down / -dy, np.inf)
    return np.minimum(np.minimum(via_x, via_up), via_down)


def _first_contact(scene: Scene, directions: np.ndarray, run: np.ndarray, config: PlannerConfig) -> np.ndarray:
    """``(K,)`` distance (m) along each direction at which the swept footprint first comes too
    close to an object it may not touch at speed (+inf if it never does within ``run``).

    The footprint is checked at 1 cm steps, clipped to the reach of the end-effector (the box
    stops at the workspace's edge). An object already closer than the margin at the start only
    must not come any closer; a soft one must be left by the margin within
    ``soft_pull_distance``, before the box is fast (it counts as touched while within the
    threshold, and touching is allowed only below 1 m/s).
    """
    steps = np.arange(0.0, float(np.max(np.where(np.isfinite(run), run, 0.0))) + GRID_STEP, GRID_STEP)
    along = np.minimum(steps[None, :], run[:, None])  # (K, S): samples past the end repeat the end
    low, high = np.array([GRID_X[0], GRID_Y[0]]), np.array([GRID_X[-1], GRID_Y[-1]])
    points = np.clip(scene.box[:2] + along[..., None] * directions[:, None, :], low, high)  # (K, S, 2)
    keep = scene.object_type != _TYPE["any_contact"]
    reach = scene.object_half[keep, :2] + scene.box_half[:2] + CONTACT_THRESHOLD + config.pull_margin
    gap = (np.abs(points[:, :, None, :] - scene.objects[keep, :2]) - reach).max(axis=-1)  # (K, S, M)
    start_gap = (np.abs(scene.box[:2] - scene.objects[keep, :2]) - reach).max(axis=-1)
    allowed = np.broadcast_to(np.minimum(start_gap, 0.0) - 1e-4, gap.shape)
    soft_and_fast = (along > config.soft_pull_distance)[:, :, None] & (scene.object_type[keep] == _TYPE["soft_contact"])
    allowed = np.where(soft_and_fast, np.maximum(allowed, 0.0), allowed)
    hit = (gap < allowed).any(axis=2)  # (K, S)
    return np.where(hit.any(axis=1), along[np.arange(len(along)), np.argmax(hit, axis=1)], np.inf)


def pull_direction(scene: Scene, field: Field, config: PlannerConfig = DEFAULT_CONFIG) -> np.ndarray | None:
    """Unit x-y direction of the pull-out, or ``None`` if every direction would hit something.

    Candidates fan from +y through −x to −y (and ``fan_overhang_deg`` beyond). A candidate is safe
    if its footprint, swept from here to its release point plus ``brake_distance``, makes no
    contact (see ``_first_contact``) and its release point is within reach; the safe one with the
    lowest ``release distance + cost-to-go at the end + turn cost`` wins. If none is safe, the one
    that frees the box farthest (more than a grid step) before its first contact is taken: better
    than stopping with the top box hanging off the bottom box.
    """
    angles = np.deg2rad(np.arange(90.0 - config.fan_overhang_deg, 270.0 + config.fan_overhang_deg + 1e-9,
                                  config.fan_step_deg))
    directions = np.stack([np.cos(angles), np.sin(angles)], axis=1)
    release = _release_distance(scene, directions, config.pull_clearance)
    run = release + config.brake_distance
    contact = _first_contact(scene, directions, run, config)

    low, high = np.array([GRID_X[0], GRID_Y[0]]), np.array([GRID_X[-1], GRID_Y[-1]])
    freed_at = scene.box[:2] + np.where(np.isfinite(release), release, 0.0)[:, None] * directions
    usable = np.isfinite(release) & ((freed_at >= low - 1e-9) & (freed_at <= high + 1e-9)).all(axis=1)
    end = np.clip(scene.box[:2] + np.where(np.isfinite(run), run, 0.0)[:, None] * directions, low, high)
    i = np.clip(np.rint((end[:, 0] - GRID_X[0]) / GRID_STEP).astype(int), 0, len(GRID_X) - 1)
    j = np.clip(np.rint((end[:, 1] - GRID_Y[0]) / GRID_STEP).astype(int), 0, len(GRID_Y) - 1)
    to_go = field.cost[TABLE, i, j]
    velocity = scene.box_velocity[:2]
    speed = float(np.hypot(*velocity))
    turn = speed - directions @ velocity if speed > 1e-6 else np.zeros(len(directions))
    score = np.where(usable & np.isinf(contact), release + to_go + config.pull_turn_weight * turn, np.inf)
    if np.isfinite(score).any():
        return directions[int(np.argmin(score))]
    room = np.where(usable, contact - release, -np.inf)
    if room.max() > GRID_STEP:
        return directions[int(np.argmax(room))]
    return None


# --- actions -------------------------------------------------------------------------------


def action_for_velocity(velocity: np.ndarray, ee_velocity: np.ndarray, press_down: bool,
                        lag_feedback: float = 1.0) -> np.ndarray:
    """Target step (action in [−1, 1]³) that makes the end-effector move at ``velocity`` (m/s).

    In steady motion the target leads the end-effector by ``LAG_S * v``; so the next target is
    put at ``ee + (LAG_S + DT) v*`` from the estimated current one at ``ee + LAG_S v_ee``.
    ``press_down`` keeps the target at its lowest height (the box stays on the table).
    """
    lag = lag_feedback * LAG_S
    step = ((lag + DT) * np.asarray(velocity) - lag * np.asarray(ee_velocity)) / ACTION_SCALE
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
        if direction is None:  # every pull would hit something: stay put
            return np.array([0.0, 0.0, -1.0], dtype=np.float32)
        return np.array([*(config.pull_speed * direction), -1.0], dtype=np.float32)
    field, obstacles = scene_field(scene, include_top_box=True, config=config)
    velocity, press = transfer_velocity(scene, field, obstacles, config)
    return action_for_velocity(velocity, scene.ee_velocity, press, config.lag_feedback)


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
