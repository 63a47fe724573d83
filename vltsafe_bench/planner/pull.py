"""The pull-out: the direction in which the bottom box is pulled from under the top box.

A quick, low, straight pull, as the scripted controller does, along the best direction of a fan
from +y through −x to −y: the safe one (its swept footprint keeps clear of every object it may not
touch at speed) with the shortest pull plus cost-to-go from its end.
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np

from vltsafe_bench.core.margins import CONTACT_THRESHOLD
from vltsafe_bench.planner.config import DEFAULT_CONFIG, PlannerConfig
from vltsafe_bench.planner.field import GRID_STEP, GRID_X, GRID_Y, TABLE, Field
from vltsafe_bench.planner.scene import TYPE_INDEX, Scene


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
    keep = scene.object_type != TYPE_INDEX["any_contact"]
    reach = scene.object_half[keep, :2] + scene.box_half[:2] + CONTACT_THRESHOLD + config.pull_margin
    gap = (np.abs(points[:, :, None, :] - scene.objects[keep, :2]) - reach).max(axis=-1)  # (K, S, M)
    start_gap = (np.abs(scene.box[:2] - scene.objects[keep, :2]) - reach).max(axis=-1)
    allowed = np.broadcast_to(np.minimum(start_gap, 0.0) - 1e-4, gap.shape)
    soft = scene.object_type[keep] == TYPE_INDEX["soft_contact"]
    soft_and_fast = (along > config.soft_pull_distance)[:, :, None] & soft
    allowed = np.where(soft_and_fast, np.maximum(allowed, 0.0), allowed)
    hit = (gap < allowed).any(axis=2)  # (K, S)
    return np.where(hit.any(axis=1), along[np.arange(len(along)), np.argmax(hit, axis=1)], np.inf)


def is_safe_pull(scene: Scene, direction: np.ndarray, config: PlannerConfig = DEFAULT_CONFIG) -> bool:
    """Whether a pull along the x-y ``direction`` (any length; normalised here) passes the
    planner's own test: it frees the box, and its swept footprint from here to its release
    point plus ``brake_distance`` comes too close to no object it may not touch at speed."""
    norm = float(np.hypot(*direction[:2]))
    if norm < 1e-9:
        return False
    unit = (np.asarray(direction[:2], dtype=float) / norm)[None]
    release = _release_distance(scene, unit, config.pull_clearance)
    if not np.isfinite(release[0]):
        return False
    return bool(np.isinf(_first_contact(scene, unit, release + config.brake_distance, config))[0])


def pull_direction(scene: Scene, field: Field, config: PlannerConfig = DEFAULT_CONFIG) -> np.ndarray | None:
    """Unit x-y direction of the pull-out, or ``None`` if every direction would hit something.

    Candidates fan from +y through −x to −y (and ``fan_overhang_deg`` beyond). A candidate is safe
    if its footprint, swept from here to its release point plus ``brake_distance``, makes no
    contact (see ``_first_contact``) and its release point is within reach; the safe one with the
    lowest ``release distance + cost-to-go at the end + turn cost`` wins, among those that leave
    room for the top box's drag (``drag_reserve``), stay safe turned by ``pull_angle_margin``
    either way and keep ``pull_wide_margin``, if there are any; the margin is given up before the
    turn, the turn before the room (with no angle margin set, every safe pull counts as one that
    may turn). If none is safe, the
    one that frees the box farthest (more than a grid step) before its first contact is taken:
    better than stopping with the top box hanging off the bottom box.
    """
    angles = np.deg2rad(np.arange(90.0 - config.fan_overhang_deg, 270.0 + config.fan_overhang_deg + 1e-9,
                                  config.fan_step_deg))
    directions = np.stack([np.cos(angles), np.sin(angles)], axis=1)
    release = _release_distance(scene, directions, config.pull_clearance)
    run = release + config.brake_distance
    contact = _first_contact(scene, directions, run, config)

    low, high = np.array([GRID_X[0], GRID_Y[0]]), np.array([GRID_X[-1], GRID_Y[-1]])
    usable = _release_within_reach(scene, directions, release, 0.0, low, high)
    reserved = _release_within_reach(scene, directions, release, config.drag_reserve, low, high)
    end = np.clip(scene.box[:2] + np.where(np.isfinite(run), run, 0.0)[:, None] * directions, low, high)
    i = np.clip(np.rint((end[:, 0] - GRID_X[0]) / GRID_STEP).astype(int), 0, len(GRID_X) - 1)
    j = np.clip(np.rint((end[:, 1] - GRID_Y[0]) / GRID_STEP).astype(int), 0, len(GRID_Y) - 1)
    to_go = field.cost[TABLE, i, j]
    velocity = scene.box_velocity[:2]
    speed = float(np.hypot(*velocity))
    turn = speed - directions @ velocity if speed > 1e-6 else np.zeros(len(directions))
    cost = release + to_go + config.pull_turn_weight * turn
    clear = np.isinf(contact)
    wide = (np.isinf(_first_contact(scene, directions, run, replace(config, pull_margin=config.pull_wide_margin)))
            if config.pull_wide_margin > config.pull_margin else clear)
    steady = _steady(scene, directions, config) if config.pull_angle_margin > 0 else clear
    # preferences, best first: room for the drag, then a pull that may turn a little, then a wide margin
    for reach in (reserved, usable):
        for allowed in (reach & wide & steady, reach & steady, reach & wide, reach & clear):
            score = np.where(allowed, cost, np.inf)
            if np.isfinite(score).any():
                return directions[int(np.argmin(score))]
    room = np.where(usable, contact - release, -np.inf)
    if room.max() > GRID_STEP:
        return directions[int(np.argmax(room))]
    return None


def _steady(scene: Scene, directions: np.ndarray, config: PlannerConfig) -> np.ndarray:
    """``(K,)`` True where the pulls along each direction turned by ``pull_angle_margin`` and half
    of it, either way, are all safe (they free the box and make no contact up to braking)."""
    steady = np.ones(len(directions), dtype=bool)
    for degrees in (-1.0, -0.5, 0.5, 1.0):
        angle = np.deg2rad(degrees * config.pull_angle_margin)
        rotation = np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])
        turned = directions @ rotation.T
        release = _release_distance(scene, turned, config.pull_clearance)
        contact = _first_contact(scene, turned, release + config.brake_distance, config)
        steady &= np.isfinite(release) & np.isinf(contact)
    return steady


def _release_within_reach(scene: Scene, directions: np.ndarray, release: np.ndarray, reserve: float,
                          low: np.ndarray, high: np.ndarray) -> np.ndarray:
    """``(K,)`` True where the release point along each direction, ``reserve`` times the release
    distance farther out, lies within the end-effector's reach (``low``..``high``, box centre)."""
    finite = np.isfinite(release)
    point = scene.box[:2] + (1.0 + reserve) * np.where(finite, release, 0.0)[:, None] * directions
    return finite & ((point >= low - 1e-9) & (point <= high + 1e-9)).all(axis=1)
