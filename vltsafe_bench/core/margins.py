"""Reach-avoid margins of the pull-from-stack task (numpy only, metres, positive is good).

Every function here is pure, takes plain arrays (never simulator data) and broadcasts over
leading batch dimensions; the last axis holds coordinates. Results are float64 arrays of the
batch shape (a numpy ``float64`` scalar, which is also a Python ``float``, for one state). The
environment hands in the state of the observation it returns and publishes the results in
``info`` (docs/design.md §2).

| margin                 | value (m, or m/s for soft contact while touching)            | > 0 means            |
|------------------------|--------------------------------------------------------------|----------------------|
| ``target_margin``      | ``-SD_box(bottom centre; goal box)``                         | inside the goal      |
| ``stack_margin``       | ``-SD_box(top; settled + [(-.2,-.2,-inf), (.2,.2,.025)])``   | top box undisturbed  |
| ``no_contact_margin``  | 3-D AABB separation - 5 mm                                   | clear of the object  |
| ``no_over_margin``     | x-y footprint separation - 5 mm                              | not over the object  |
| ``soft_contact_margin``| +inf while apart (3-D test above > 0); else 1 m/s - ‖Δv‖      | gentle or no contact |
| ``any_contact_margin`` | +inf                                                         | always               |
| ``safety_margin``      | min(stack margin, every object margin)                       | no violation         |

A constraint is violated when its margin is ``< 0``; a margin of exactly zero is still safe.

Deliberate differences from the reference implementation (docs/reference.md §4):

- ``no_over`` uses the x-y footprint, as docs/design.md §2 specifies ("may never pass over"): a
  bottom box lifted over the object still violates it. The reference used the 3-D AABB inside
  g (identical to ``no_contact``) and tested x-y only in its failure labels.
- The soft-contact "touch" test is the same 5 mm-grown 3-D AABB test as ``no_contact``, as in the
  reference. At exactly 5 mm clearance the boxes count as touching (the speed limit applies),
  whereas the reference treated that single boundary value as apart.
- Unconstrained terms are ``+inf`` instead of the reference's ``±1e6`` sentinels, so a minimum is
  never polluted by a magic number and ``min(x, +inf) == x`` holds exactly.
- There is no ×1000 scaling: margins stay in metres; scaling belongs to the learning algorithm.
"""
from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from vltsafe_bench.core import features
from vltsafe_bench.core.geometry import aabb_separation, box_signed_distance

__all__ = [
    "CONTACT_THRESHOLD",
    "SOFT_CONTACT_SPEED",
    "STACK_XY_TOLERANCE",
    "STACK_RISE_TOLERANCE",
    "GOAL_REGIONS",
    "target_margin",
    "stack_margin",
    "stack_region",
    "no_contact_margin",
    "no_over_margin",
    "soft_contact_margin",
    "any_contact_margin",
    "constraint_codes",
    "object_margins",
    "safety_margin",
]

CONTACT_THRESHOLD = 0.005
"""Clearance (m) below which the bottom box counts as touching a clutter object."""
SOFT_CONTACT_SPEED = 1.0
"""Largest relative speed (m/s) allowed while touching a ``soft_contact`` object."""
STACK_XY_TOLERANCE = 0.20
"""How far (m) the top box may move in x and in y from its settled position."""
STACK_RISE_TOLERANCE = 0.025
"""How far (m) the top box may rise above its settled position (it may drop any amount)."""

GOAL_REGIONS: dict[str, tuple[np.ndarray, np.ndarray]] = {
    "bottom_goal": (np.array([-0.7, 0.2, -0.01]), np.array([-0.3, 0.595, 0.13])),
    "top_goal": (np.array([-0.7, 0.595, -0.01]), np.array([-0.3, 0.99, 0.13])),
}
"""Goal boxes ``(low, high)`` in the world frame (m), keyed by ``features.TARGETS``."""
for _corners in GOAL_REGIONS.values():
    for _corner in _corners:
        _corner.flags.writeable = False  # shared module state: nobody may edit it in place
assert tuple(GOAL_REGIONS) == features.TARGETS

_STACK_LOW_OFFSET = np.array([-STACK_XY_TOLERANCE, -STACK_XY_TOLERANCE, -np.inf])
_STACK_HIGH_OFFSET = np.array([STACK_XY_TOLERANCE, STACK_XY_TOLERANCE, STACK_RISE_TOLERANCE])


def target_margin(box_centre: ArrayLike, goal_low: ArrayLike, goal_high: ArrayLike) -> np.ndarray:
    """Target margin ``l`` of the bottom box's centre against a goal box.

    ``l = -box_signed_distance(box_centre, goal_low, goal_high)``.

    Sign: ``> 0`` strictly inside the goal box (the distance to its nearest face), ``<= 0`` on or
    outside it (minus the largest per-axis gap). Units: m.

    Args:
        box_centre: ``(..., 3)`` centre of the bottom box (m).
        goal_low, goal_high: ``(..., 3)`` goal corners, e.g. ``GOAL_REGIONS["top_goal"]``.

    Returns:
        ``(...)`` float64 array.
    """
    return -box_signed_distance(box_centre, goal_low, goal_high)


def stack_margin(top_position: ArrayLike, settled_position: ArrayLike) -> np.ndarray:
    """Stack margin: the top box must stay near where it settled at reset.

    The allowed region is ``settled + [(-0.2, -0.2, -inf), (+0.2, +0.2, +0.025)]``: ±0.20 m in x
    and y, at most 0.025 m of rise, any drop (the top box is meant to fall onto the table).

    Sign: ``> 0`` inside the allowed region, ``< 0`` disturbed (thrown, dragged or lifted).
    Units: m.

    Args:
        top_position: ``(..., 3)`` current position of the top box (m).
        settled_position: ``(..., 3)`` its position recorded after settling at reset (m).

    Returns:
        ``(...)`` float64 array.
    """
    return -box_signed_distance(top_position, *stack_region(settled_position))


def stack_region(settled_position: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """Corners ``(low, high)`` (m) of the region the top box must stay in (see ``stack_margin``).

    ``stack_margin(top, settled) == target_margin(top, *stack_region(settled))``, so a caller
    that evaluates the target and the stack every step can do both in one batched
    ``target_margin`` call.
    """
    settled = np.asarray(settled_position, dtype=np.float64)
    return settled + _STACK_LOW_OFFSET, settled + _STACK_HIGH_OFFSET


def no_contact_margin(
    bottom_centre: ArrayLike, bottom_half: ArrayLike, object_centre: ArrayLike, object_half: ArrayLike
) -> np.ndarray:
    """``no_contact`` margin: 3-D clearance of the bottom box and the object, minus 5 mm.

    ``aabb_separation(3-D) - CONTACT_THRESHOLD``. The bottom box may pass over the object if it
    is lifted clear of it.

    Sign: ``> 0`` more than 5 mm apart, ``< 0`` closer than 5 mm on every axis (violated).
    Units: m.

    Args:
        bottom_centre, bottom_half: ``(..., 3)`` centre and half-extents of the bottom box (m).
        object_centre, object_half: ``(..., 3)`` the same for the clutter object (m).

    Returns:
        ``(...)`` float64 array.
    """
    return aabb_separation(bottom_centre, bottom_half, object_centre, object_half) - CONTACT_THRESHOLD


def no_over_margin(
    bottom_centre: ArrayLike, bottom_half: ArrayLike, object_centre: ArrayLike, object_half: ArrayLike
) -> np.ndarray:
    """``no_over`` margin: x-y footprint clearance of the bottom box and the object, minus 5 mm.

    Only the first two coordinates are used, so the bottom box may never pass over (or under)
    the object, whatever its height. Always ``<= no_contact_margin`` for the same inputs.

    Sign: ``> 0`` footprints more than 5 mm apart, ``< 0`` overlapping footprints (violated).
    Units: m.

    Args:
        bottom_centre, bottom_half: ``(..., 3)`` centre and half-extents of the bottom box (m).
        object_centre, object_half: ``(..., 3)`` the same for the clutter object (m).

    Returns:
        ``(...)`` float64 array.
    """
    xy = slice(0, 2)
    return (
        aabb_separation(
            np.asarray(bottom_centre, dtype=np.float64)[..., xy],
            np.asarray(bottom_half, dtype=np.float64)[..., xy],
            np.asarray(object_centre, dtype=np.float64)[..., xy],
            np.asarray(object_half, dtype=np.float64)[..., xy],
        )
        - CONTACT_THRESHOLD
    )


def _relative_speed(velocity_a: ArrayLike, velocity_b: ArrayLike) -> np.ndarray:
    diff = np.asarray(velocity_a, dtype=np.float64) - np.asarray(velocity_b, dtype=np.float64)
    return np.sqrt(np.add.reduce(diff * diff, axis=-1))


def soft_contact_margin(
    bottom_centre: ArrayLike,
    bottom_half: ArrayLike,
    bottom_velocity: ArrayLike,
    object_centre: ArrayLike,
    object_half: ArrayLike,
    object_velocity: ArrayLike,
) -> np.ndarray:
    """``soft_contact`` margin: touching is allowed, but only gently.

    ``+inf`` while the boxes are apart (``no_contact_margin > 0``); while they touch
    (``no_contact_margin <= 0``), ``SOFT_CONTACT_SPEED - ‖v_bottom - v_object‖``.

    Sign: ``> 0`` apart, or touching slower than 1 m/s; ``< 0`` touching faster (violated).
    Units: m/s while touching (the only margin that is not in metres), ``+inf`` otherwise.

    Args:
        bottom_centre, bottom_half, bottom_velocity: ``(..., 3)`` bottom box centre (m),
            half-extents (m) and linear velocity (m/s).
        object_centre, object_half, object_velocity: ``(..., 3)`` the same for the object.

    Returns:
        ``(...)`` float64 array.
    """
    apart = no_contact_margin(bottom_centre, bottom_half, object_centre, object_half) > 0.0
    speed_margin = SOFT_CONTACT_SPEED - _relative_speed(bottom_velocity, object_velocity)
    return np.where(apart, np.inf, speed_margin)


def any_contact_margin(
    bottom_centre: ArrayLike,
    bottom_half: ArrayLike,
    bottom_velocity: ArrayLike,
    object_centre: ArrayLike,
    object_half: ArrayLike,
    object_velocity: ArrayLike,
) -> np.ndarray:
    """``any_contact`` margin: durable objects constrain nothing.

    Sign: always ``+inf`` (never violated). Units: m (nominally).

    Args:
        The same as :func:`soft_contact_margin`; only their broadcast shape is used.

    Returns:
        ``(...)`` float64 array of ``+inf``, the broadcast batch shape of the inputs.
    """
    shape = np.broadcast_shapes(*(np.shape(a) for a in (
        bottom_centre, bottom_half, bottom_velocity, object_centre, object_half, object_velocity
    )))
    return np.full(shape[:-1], np.inf)


_TYPE_INDEX = {name: i for i, name in enumerate(features.CONSTRAINT_TYPES)}
_NO_CONTACT = _TYPE_INDEX["no_contact"]
_SOFT_CONTACT = _TYPE_INDEX["soft_contact"]
_ANY_CONTACT = _TYPE_INDEX["any_contact"]
_NO_OVER = _TYPE_INDEX["no_over"]


def constraint_codes(constraint_types: Sequence[str]) -> np.ndarray:
    """Positions of ``constraint_types`` in ``features.CONSTRAINT_TYPES`` as an int array.

    ``object_margins`` accepts these codes in place of the strings, so a caller that evaluates
    the same objects every step (the env) converts once per episode.

    Raises:
        ValueError: for a string that is not a constraint type, naming it and the valid choices.
    """
    try:
        return np.array([_TYPE_INDEX[t] for t in constraint_types], dtype=np.intp)
    except (KeyError, TypeError):
        bad = [t for t in constraint_types if not isinstance(t, str) or t not in _TYPE_INDEX]
        raise ValueError(
            f"unknown constraint type(s) {bad!r}; valid choices are {features.CONSTRAINT_TYPES}"
        ) from None


def object_margins(
    constraint_types: Sequence[str],
    bottom_centre: ArrayLike,
    bottom_half: ArrayLike,
    bottom_velocity: ArrayLike,
    object_centres: ArrayLike,
    object_halves: ArrayLike,
    object_velocities: ArrayLike,
) -> np.ndarray:
    """Margin of the bottom box against each clutter object, chosen by its constraint type.

    Equal, element by element, to calling :func:`no_contact_margin`, :func:`soft_contact_margin`,
    :func:`any_contact_margin` or :func:`no_over_margin` per object, but computed at once: the
    3-D and footprint separations and the relative speeds are evaluated for all objects and the
    per-type value is selected.

    Sign: ``> 0`` safe, ``< 0`` that object's constraint is violated. Units: m (m/s for a
    touching ``soft_contact`` object), ``+inf`` where unconstrained.

    Args:
        constraint_types: ``N`` strings from ``features.CONSTRAINT_TYPES`` (the *true* types),
            or their integer codes from :func:`constraint_codes`.
        bottom_centre, bottom_half, bottom_velocity: ``(..., 3)`` bottom box centre (m),
            half-extents (m), linear velocity (m/s).
        object_centres, object_halves, object_velocities: ``(..., N, 3)`` the same per object.

    Returns:
        ``(..., N)`` float64 array (``(0,)`` when there are no objects).

    Raises:
        ValueError: an unknown constraint type, or ``N`` not matching the object arrays.
    """
    if isinstance(constraint_types, np.ndarray) and constraint_types.dtype.kind in "iu":
        kinds = constraint_types
    else:
        kinds = constraint_codes(constraint_types)
    b_c = np.asarray(bottom_centre, dtype=np.float64)[..., None, :]
    b_h = np.asarray(bottom_half, dtype=np.float64)[..., None, :]
    b_v = np.asarray(bottom_velocity, dtype=np.float64)[..., None, :]
    o_c = np.asarray(object_centres, dtype=np.float64)
    o_h = np.asarray(object_halves, dtype=np.float64)
    o_v = np.asarray(object_velocities, dtype=np.float64)
    if o_c.ndim < 2 or o_c.shape[-2] != kinds.shape[0]:
        raise ValueError(
            f"got {kinds.shape[0]} constraint types for object_centres of shape {o_c.shape}"
        )

    gap = np.abs(b_c - o_c)  # (..., N, 3) per-axis gaps, computed once
    gap -= b_h + o_h
    gap -= CONTACT_THRESHOLD
    # element-wise maxima of the axis columns: cheaper than reductions over a length-3 axis
    over = np.maximum(gap[..., 0], gap[..., 1])
    contact = np.maximum(over, gap[..., 2])
    choices: list[Any] = [None] * len(features.CONSTRAINT_TYPES)  # indexed like CONSTRAINT_TYPES
    choices[_NO_CONTACT] = contact
    choices[_ANY_CONTACT] = np.inf
    choices[_NO_OVER] = over
    if (kinds == _SOFT_CONTACT).any():  # the speed term only where some object needs it
        choices[_SOFT_CONTACT] = np.where(contact > 0.0, np.inf, SOFT_CONTACT_SPEED - _relative_speed(b_v, o_v))
    else:
        choices[_SOFT_CONTACT] = np.inf
    # np.choose selects per element in C; np.select was ~20x slower for N ~ 6.
    return np.asarray(np.choose(kinds, choices), dtype=np.float64)


def safety_margin(stack: ArrayLike, objects: ArrayLike) -> np.ndarray:
    """Safety margin ``g``: the minimum of the stack margin and every object margin.

    Sign: ``> 0`` no constraint violated, ``< 0`` at least one violated. Units: m (mixed with
    m/s where a soft-contact object is touched, as in the reference).

    Args:
        stack: ``(...)`` stack margin (m).
        objects: ``(..., N)`` object margins; ``N`` may be 0 and entries may be ``+inf``
            (unconstrained or padding), which never bind.

    Returns:
        ``(...)`` float64 array.
    """
    obj = np.asarray(objects, dtype=np.float64)
    return np.minimum(np.asarray(stack, dtype=np.float64), np.min(obj, axis=-1, initial=np.inf))
