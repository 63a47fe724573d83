"""Seeded rejection sampling of the initial stack and clutter positions (numpy only).

Follows the reference's samplers (docs/reference.md §2.1–2.2): the bottom box uniform in its
range, the top box dropped 2 cm onto it with a small +x offset, then each clutter object
uniform on the table, shrunk by its radius, rejected if its centre is within the sum of radii
of any placed body, or if the bottom box would already violate the object's constraint.
A body's "radius" is the larger of its footprint half-extents (the reference used the x
half-extent, which is the larger one for every training body).
"""
from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from vltsafe_bench.core.margins import GOAL_REGIONS, object_margins

BOTTOM_RANGE_LOW = np.array([0.0, 0.45])
BOTTOM_RANGE_HIGH = np.array([0.5, 0.75])
TOP_OFFSET_X = (0.03, 0.04)  # m, top-box centre ahead of the bottom-box centre
TOP_DROP = 0.02  # m, the top box starts this far above the bottom box's top face
OBJECT_RANGE_LOW = np.array([-0.65, 0.3])
OBJECT_RANGE_HIGH = np.array([0.7, 0.9])
OBJECT_DROP = 0.001  # m, clearance above the table at placement
TRIES_PER_OBJECT = 5000
RESTARTS = 20


class PlacementError(RuntimeError):
    """No valid placement was found; the scene is too crowded for its table."""


def _uniform_within(rng, low, high, radius) -> np.ndarray:
    lo, hi = low + radius, high - radius
    if np.any(lo > hi):
        raise PlacementError(f"an object of radius {radius:.3f} m does not fit its range {low}..{high}")
    return rng.uniform(lo, hi)


def _crowds_the_stack(xy, half, bottom_xy, bottom_half) -> bool:
    """Reference ``reset_uncrowded`` (a): inside the room the box needs to slide toward −x."""
    low = bottom_xy + np.array([-3 * bottom_half[0], -1.5 * bottom_half[1]]) - half[:2] - 0.005
    high = bottom_xy + np.array([bottom_half[0], 1.5 * bottom_half[1]]) + half[:2] + 0.005
    return bool(np.all(xy > low) and np.all(xy < high))


def _inside_goal(xy, target: str) -> bool:
    low, high = GOAL_REGIONS[target]
    return bool(np.all(xy > low[:2]) and np.all(xy < high[:2]))


def sample_placement(
    rng: np.random.Generator,
    box_halves: np.ndarray,
    object_halves: np.ndarray,
    object_lifts: np.ndarray,
    constraint_types: Sequence[str],
    target: str,
    uncrowded: bool = False,
) -> tuple[np.ndarray, np.ndarray]:
    """Resting positions of the two box centres (2, 3) and the clutter body origins (N, 3).

    box_halves: (2, 3) half-extents of bottom and top box (m).
    object_halves: (N, 3) resting AABB half-extents of the clutter objects (m).
    object_lifts: (N,) height of each object's body origin above its lowest point (m).
    constraint_types: the episode's true types; the bottom box must not start in violation.
    uncrowded: also apply the reference's ``reset_uncrowded`` tests (keep the slide path free,
        no object inside the chosen goal).
    """
    object_halves = np.asarray(object_halves, float).reshape(-1, 3)
    radii = object_halves[:, :2].max(axis=1)
    box_radii = box_halves[:, :2].max(axis=1)
    for _ in range(RESTARTS):
        bottom_xy = _uniform_within(rng, BOTTOM_RANGE_LOW, BOTTOM_RANGE_HIGH, box_radii[0])
        top_xy = bottom_xy + np.array([rng.uniform(*TOP_OFFSET_X), 0.0])
        bottom = np.array([*bottom_xy, box_halves[0, 2]])
        top = np.array([*top_xy, 2 * box_halves[0, 2] + box_halves[1, 2] + TOP_DROP])
        if uncrowded and _inside_goal(bottom_xy, target):
            continue
        placed_xy = [bottom_xy, top_xy]
        placed_r = [box_radii[0], box_radii[1]]
        positions = np.zeros((len(radii), 3))
        ok = True
        for i, radius in enumerate(radii):
            for _ in range(TRIES_PER_OBJECT):
                xy = _uniform_within(rng, OBJECT_RANGE_LOW, OBJECT_RANGE_HIGH, radius)
                gaps = np.linalg.norm(np.asarray(placed_xy) - xy, axis=1) - np.asarray(placed_r)
                if np.any(gaps <= radius):
                    continue
                centre = np.array([*xy, object_halves[i, 2]])
                margin = object_margins([constraint_types[i]], bottom, box_halves[0], np.zeros(3),
                                        centre[None], object_halves[i][None], np.zeros((1, 3)))
                if margin[0] < 0:
                    continue
                if uncrowded and (_crowds_the_stack(xy, object_halves[i], bottom_xy, box_halves[0])
                                  or _inside_goal(xy, target)):
                    continue
                positions[i] = (*xy, object_lifts[i] + OBJECT_DROP)
                placed_xy.append(xy)
                placed_r.append(radius)
                break
            else:
                ok = False
                break
        if ok:
            return np.stack([bottom, top]), positions
    raise PlacementError(
        f"could not place {len(radii)} objects after {RESTARTS} restarts of {TRIES_PER_OBJECT} "
        "tries each; use fewer or smaller objects"
    )
