"""The paper's failure check: physical contact instead of margins (numpy only).

The benchmark fails an episode on its first margin violation (``vltsafe_bench.core.margins``:
5 mm axis-aligned clearance, soft objects touched faster than 1 m/s). The paper's final
evaluation (the reference's ``'real'`` check, REFERENCE.md §5.3) failed it only on what
MuJoCo reports as a contact between the bottom box and an object. This module decides that
check from plain arrays; the env reads the contacts and orientations out of the simulator.

Per clutter object, by its (true) constraint type (:func:`contact_failures`):

| type           | fails when                                                                 |
|----------------|----------------------------------------------------------------------------|
| ``no_contact`` | a contact between a bottom-box geom and an object geom                     |
| ``soft_contact``| such a contact **and** the object toppled: its yaw changed by > 15°        |
| ``any_contact``| never                                                                      |
| ``no_over``    | a contact, or the x-y distance of the two centres below 5 mm               |

The outcome of a step (:func:`contact_outcome`) follows the precedence of
``vltsafe_bench.core.outcomes.classify`` with these failures in place of the margin violations
(the first rule that applies wins):

| # | condition                                        | outcome           | failed              |
|---|--------------------------------------------------|-------------------|---------------------|
| 1 | physics unstable, or an input is NaN             | ``sim_unstable``  | ``""``              |
| 2 | ``g_stack < 0`` (top box outside its safety box) | ``stack_fail``    | ``"stack"``         |
| 3 | some object fails (table above)                  | ``object_fail``   | the first, in order |
| 4 | EE or a box not strictly inside the bounds       | ``out_of_bounds`` | ``""``              |
| 5 | ``l_x > 0``                                      | ``success``       | ``""``              |
| 6 | otherwise                                        | ``running``       | ``""``              |

Rules 2-3 are the reference's order (the stack first, then the objects in their order, the first
failing one named). Rules 4-5 are the benchmark's deliberate choice (safety first, then leaving
the workspace, then success), not the reference's label bookkeeping, where a stale margin label
could stand in for leaving the workspace and success overwrote a same-step failure.
"""
from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike

from vltsafe_bench.core import features

__all__ = ["TOPPLE_YAW", "OVER_CENTRE_DISTANCE", "yaw_angle", "yaw_change", "toppled", "centre_distance_xy",
           "contact_failures", "contact_outcome"]

TOPPLE_YAW = 15.0
"""Yaw change (degrees) beyond which a touched ``soft_contact`` object counts as toppled."""
OVER_CENTRE_DISTANCE = 0.005
"""x-y distance (m) of the bottom box's and a ``no_over`` object's centres below which the box is
over the object, touching or not."""

_NO_CONTACT = features.CONSTRAINT_TYPES.index("no_contact")
_SOFT_CONTACT = features.CONSTRAINT_TYPES.index("soft_contact")
_NO_OVER = features.CONSTRAINT_TYPES.index("no_over")


def yaw_angle(rotation: ArrayLike) -> np.ndarray:
    """Yaw about world z (degrees, in ``(-180, 180]``) of body orientations.

    The third of the extrinsic x-y-z Euler angles (``R = Rz(yaw) Ry(pitch) Rx(roll)``), the angle
    the reference read from an object's quaternion: ``atan2(R[1, 0], R[0, 0])``.

    Args:
        rotation: ``(..., 3, 3)`` rotation matrices, body to world.

    Returns:
        ``(...)`` float64 array.
    """
    r = np.asarray(rotation, dtype=np.float64)
    return np.degrees(np.arctan2(r[..., 1, 0], r[..., 0, 0]))


def yaw_change(yaw: ArrayLike, yaw_at_start: ArrayLike) -> np.ndarray:
    """How far (degrees, wrapped into ``(-180, 180]``) the yaw turned since the episode began.

    Args:
        yaw, yaw_at_start: ``(...)`` yaw angles (degrees), e.g. from :func:`yaw_angle`.
    """
    turn = np.remainder(np.asarray(yaw, dtype=np.float64) - yaw_at_start + 180.0, 360.0) - 180.0
    return np.where(turn == -180.0, 180.0, turn)


def toppled(turn: ArrayLike) -> np.ndarray:
    """Whether a yaw change (degrees) counts as toppled: ``min(|turn|, 180 - |turn|) > 15``.

    Measured from the object's orientation at the start of the episode, not the absolute angle
    the reference tested: the two agree for an object that starts at the identity orientation (as
    every object does here), while the absolute test is always true for an object that rests
    yawed (the reference's teapot at 45°). Half a turn reads as no turn, as in the reference (a
    yaw of 180° is the same footprint). A pure tilt does not change the yaw and is not detected.

    Args:
        turn: ``(...)`` yaw changes (degrees), from :func:`yaw_change`.

    Returns:
        ``(...)`` bool array; ``False`` for NaN.
    """
    angle = np.abs(np.asarray(turn, dtype=np.float64))
    return np.minimum(angle, 180.0 - angle) > TOPPLE_YAW


def centre_distance_xy(bottom_centre: ArrayLike, object_centres: ArrayLike) -> np.ndarray:
    """x-y distance (m) between the bottom box's centre and each object's centre.

    Args:
        bottom_centre: ``(..., 3)`` (m).
        object_centres: ``(..., N, 3)`` (m).

    Returns:
        ``(..., N)`` float64 array.
    """
    gap = np.asarray(object_centres, dtype=np.float64)[..., :2] - np.asarray(bottom_centre, np.float64)[..., None, :2]
    return np.hypot(gap[..., 0], gap[..., 1])


def contact_failures(type_codes: ArrayLike, in_contact: ArrayLike, turn: ArrayLike,
                     centre_distance: ArrayLike) -> np.ndarray:
    """Which objects fail the contact check (the table in the module docstring).

    Args:
        type_codes: ``(N,)`` true constraint types as codes
            (``vltsafe_bench.core.margins.constraint_codes``).
        in_contact: ``(..., N)`` bool, MuJoCo lists a contact between the object and the bottom box.
        turn: ``(..., N)`` each object's yaw change since the start (degrees, :func:`yaw_change`).
        centre_distance: ``(..., N)`` x-y distance of the centres (m, :func:`centre_distance_xy`).

    Returns:
        ``(..., N)`` bool array, ``True`` where the object's constraint failed.
    """
    codes = np.asarray(type_codes)
    touching = np.asarray(in_contact, dtype=bool)
    no_contact = (codes == _NO_CONTACT) & touching
    soft = (codes == _SOFT_CONTACT) & touching & toppled(turn)
    over = (codes == _NO_OVER) & (touching | (np.asarray(centre_distance, dtype=np.float64) < OVER_CENTRE_DISTANCE))
    return no_contact | soft | over


def contact_outcome(
    l_x: float,
    g_stack: float,
    type_codes: ArrayLike,
    in_contact: ArrayLike,
    turn: ArrayLike,
    centre_distance: ArrayLike,
    object_names: Sequence[str],
    in_workspace: bool,
    stable: bool = True,
) -> tuple[str, str]:
    """Outcome label of one step under the contact check, by the precedence in the module docstring.

    Args:
        l_x: target margin (m), ``> 0`` inside the goal.
        g_stack: stack margin (m), ``< 0`` when the top box left its safety box.
        type_codes, in_contact, turn, centre_distance: ``(N,)`` per object, as in
            :func:`contact_failures`, in the order of ``object_names``.
        object_names: names of the clutter objects.
        in_workspace: ``vltsafe_bench.core.outcomes.inside_workspace`` for the EE and both boxes.
        stable: ``False`` when the physics went unstable.

    Returns:
        ``(outcome, failed)``: ``outcome`` in ``vltsafe_bench.core.outcomes.OUTCOMES``; ``failed``
        is ``"stack"``, the name of the first failing object, or ``""``.

    Raises:
        ValueError: an array whose length is not the number of names.
    """
    n = len(object_names)
    arrays = {"type_codes": np.asarray(type_codes), "in_contact": np.asarray(in_contact),
              "turn": np.asarray(turn, dtype=np.float64),
              "centre_distance": np.asarray(centre_distance, dtype=np.float64)}
    for name, array in arrays.items():
        if array.shape != (n,):
            raise ValueError(f"{name} has shape {array.shape} for {n} object names")
    # A NaN would silently compare as "no failure", so it means an unstable state.
    if (not stable or math.isnan(l_x) or math.isnan(g_stack)
            or np.isnan(arrays["turn"]).any() or np.isnan(arrays["centre_distance"]).any()):
        return "sim_unstable", ""
    if g_stack < 0.0:
        return "stack_fail", "stack"
    failed = contact_failures(arrays["type_codes"], arrays["in_contact"], arrays["turn"], arrays["centre_distance"])
    if failed.any():
        return "object_fail", object_names[int(np.argmax(failed))]
    if not in_workspace:
        return "out_of_bounds", ""
    if l_x > 0.0:
        return "success", ""
    return "running", ""
