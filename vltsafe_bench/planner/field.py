"""The cost-to-go field: a Dijkstra shortest-path cost to the goal on a layered grid, memoised.

The grid holds box-centre positions 1 cm apart in three height layers (on the table, a low hover
inside the goal's height band, and a cruise height above every object that may be passed over).
The field depends on the obstacles and the target only, not on where the box is, so it is
memoised (``FIELD_CACHE`` scenes) on the scene's quantised copy; it is always computed from that
copy, so the cache never changes an action.
"""
from __future__ import annotations

from functools import lru_cache
from typing import NamedTuple

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from vltsafe_bench.core import features as F
from vltsafe_bench.core.margins import GOAL_REGIONS
from vltsafe_bench.planner.config import DEFAULT_CONFIG, PlannerConfig
from vltsafe_bench.planner.scene import Obstacles, Scene, obstacles_of, quantised_scene
from vltsafe_bench.sim.simulator import MOCAP_HIGH, MOCAP_LOW

SUCTION_OFFSET_X = 0.08
"""The box centre sits this far (m) along +x from the end-effector (the suction point)."""
GRID_STEP = 0.01
"""Grid spacing (m) of box-centre positions."""
# Box-centre positions the end-effector can reach: the mocap workspace shifted by the suction offset.
GRID_X = np.arange(MOCAP_LOW[0] + SUCTION_OFFSET_X, MOCAP_HIGH[0] + SUCTION_OFFSET_X + 1e-9, GRID_STEP)
GRID_Y = np.arange(MOCAP_LOW[1], MOCAP_HIGH[1] + 1e-9, GRID_STEP)
N_LAYERS = 3
TABLE, HOVER, CRUISE = range(N_LAYERS)
GRID_SHAPE = (N_LAYERS, len(GRID_X), len(GRID_Y))
"""Shape of the grid's arrays, indexed ``[layer, i, j]`` for ``GRID_X[i], GRID_Y[j]``."""

_GOAL_TOP = {t: float(GOAL_REGIONS[t][1][2]) for t in F.TARGETS}


# --- the layered grid graph -----------------------------------------------------------------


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
_CELLS = len(GRID_X) * len(GRID_Y)
_N_NODES = N_LAYERS * _CELLS


def _neighbour_table() -> tuple[np.ndarray, np.ndarray]:
    """``(N_NODES, len(_MOVES))`` neighbour of every node per move, and whether it exists.

    Every node has one slot per move, so the graph's structure is fixed and only its weights
    change from scene to scene (a missing neighbour is a self-loop of infinite weight).
    """
    index = np.indices(GRID_SHAPE)
    node = np.arange(_N_NODES).reshape(GRID_SHAPE)
    neighbour = np.empty(GRID_SHAPE + (len(_MOVES),), dtype=np.int32)
    exists = np.empty(GRID_SHAPE + (len(_MOVES),), dtype=bool)
    for m, move in enumerate(_MOVES):
        moved = [index[a] + move[a] for a in range(3)]
        exists[..., m] = np.all([(k >= 0) & (k < n) for k, n in zip(moved, GRID_SHAPE)], axis=0)
        clipped = tuple(np.clip(k, 0, n - 1) for k, n in zip(moved, GRID_SHAPE))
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
    clearance, zone_clearance = np.full(GRID_SHAPE, np.inf), np.full(GRID_SHAPE, np.inf)
    zone_cost = np.zeros(GRID_SHAPE)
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
    goal = np.zeros(GRID_SHAPE, dtype=bool)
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
    field = Field(heights, cost.reshape(GRID_SHAPE), successor, clearance, zone_clearance)
    for array in field:
        array.flags.writeable = False
    return field


# --- the memo ------------------------------------------------------------------------------

FIELD_CACHE = 64
"""Fields kept in memory, about 0.43 MB each (one per distinct obstacle set: a batch of envs needs
one or two each)."""


class _FieldRequest:
    """What a field is computed from, the obstacles of the quantised scene, hashed by value."""

    __slots__ = ("key", "obstacles", "table_height", "target")

    def __init__(self, scene: Scene, include_top_box: bool, config: PlannerConfig):
        quantised = quantised_scene(scene)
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
