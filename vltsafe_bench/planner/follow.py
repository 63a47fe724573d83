"""Following the field: the desired box velocity of the transfer, from the box's cell to the goal.

The box lifts in place before it moves into a cell that needs the height, steers at the farthest
waypoint in sight, and slows down near obstacles.
"""
from __future__ import annotations

import numpy as np

from vltsafe_bench.planner.config import DEFAULT_CONFIG, PlannerConfig
from vltsafe_bench.planner.field import GRID_SHAPE, GRID_STEP, GRID_X, GRID_Y, TABLE, Field, layer_margins
from vltsafe_bench.planner.scene import Obstacles, Scene


def _cell(xy: np.ndarray) -> tuple[int, int]:
    """Indices ``(i, j)`` of the grid cell nearest to the x-y point ``xy`` (clipped to the grid)."""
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
        return int(np.ravel_multi_index((layer, i, j), GRID_SHAPE))
    r = int(np.ceil(config.escape_radius / GRID_STEP))
    i0, i1, j0, j1 = max(i - r, 0), min(i + r + 1, len(GRID_X)), max(j - r, 0), min(j + r + 1, len(GRID_Y))
    distance = np.hypot(GRID_X[i0:i1, None] - box[0], GRID_Y[None, j0:j1] - box[1])
    score = field.cost[layer, i0:i1, j0:j1] + 2.0 * distance  # the way there is off the planned path: pay twice
    if not np.isfinite(score).any():
        return None
    a, b = np.unravel_index(int(np.argmin(score)), score.shape)
    return int(np.ravel_multi_index((layer, i0 + a, j0 + b), GRID_SHAPE))


def planned_path(field: Field, node: int, max_nodes: int = 400) -> np.ndarray:
    """``(K, 3)`` box-centre waypoints (m) from ``node`` along the field to the goal (inclusive)."""
    nodes = [node]
    while len(nodes) < max_nodes and field.successor[nodes[-1]] >= 0:
        nodes.append(int(field.successor[nodes[-1]]))
    layer, i, j = np.unravel_index(np.array(nodes), GRID_SHAPE)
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
    there: until then it may still be above something, unless that is the next cell and the box is
    within ``descent_capture`` of it), and keeps moving while it does; with
    ``stop_to_descend`` it stops there as it does to climb (at its own cell too: the descent may
    be one cell wide, and a box that moves on while it descends can leave it and turn back).
    """
    z_goal = layer_z = path[0, 2]
    waypoints, travelled, stops = [0], 0.0, False
    for k in range(1, len(path)):
        if path[k, 2] > layer_z + 1e-9:  # climbs here: lift in place, to the top of the climb
            stops, z_goal = True, path[k, 2]
            while k + 1 < len(path) and path[k + 1, 2] > path[k, 2] + 1e-9:
                k += 1
                z_goal = path[k, 2]
            break
        if path[k, 2] < layer_z - 1e-9:  # descends
            next_cell_at_hand = (len(waypoints) == 2
                                 and float(np.hypot(*(path[waypoints[-1], :2] - here))) <= config.descent_capture)
            if len(waypoints) == 1 or next_cell_at_hand:
                z_goal = path[k, 2]
            if config.stop_to_descend:  # a descent is a stop: the cell beyond may be blocked below
                stops = True
                break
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
    return points[farthest], stops and farthest == len(waypoints) - 1, z_goal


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
    escaping = node != int(np.ravel_multi_index((layer, i, j), GRID_SHAPE))
    path = planned_path(field, node, max_nodes=int(3 * config.lookahead / GRID_STEP) + 4)
    blocking = obstacles.blocking(field.heights[layer], layer_margins(config)[layer])
    point, stop, z_goal = _steering(path, here, obstacles.subset(blocking & np.isinf(obstacles.entry_cost)), config)

    speed = _horizontal_speed(field, layer, i, j, config)
    offset = point - here
    distance = float(np.hypot(*offset))
    settle = config.settle_on_own_cell and bool(np.allclose(point, path[0, :2]))
    if stop or settle:  # approach the point where the box must stop and lift (or change height here)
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
