"""Workspace test and the per-step outcome label (numpy only).

The outcome of a step is decided by :func:`classify` from the margins of the state the
environment returns, in this precedence (the first rule that applies wins):

| # | condition                                   | outcome           | violated            |
|---|---------------------------------------------|-------------------|---------------------|
| 1 | physics unstable, or a margin is NaN        | ``sim_unstable``  | ``""``              |
| 2 | ``g_stack < 0``                             | ``stack_fail``    | ``"stack"``         |
| 3 | some ``g_objects[i] < 0``                   | ``object_fail``   | name with least g   |
| 4 | EE or a box not strictly inside the bounds  | ``out_of_bounds`` | ``""``              |
| 5 | ``l_x > 0``                                 | ``success``       | ``""``              |
| 6 | otherwise                                   | ``running``       | ``""``              |

Differences from the reference (docs/reference.md §5.2), both deliberate: a violation on the same step
as reaching the goal counts as the violation (safety first; the reference let ``success``
overwrite it), and a violation outranks leaving the workspace. As in the reference, the stack
failure wins when the stack and an object fail together.

Whether a step ends the episode is :func:`episode_ends`: under the benchmark protocol
(``on_violation="terminate"``) every outcome but ``running`` does; with
``on_violation="continue"`` a violation alone does not (``stack_fail`` / ``object_fail`` then
label the step, not the episode), while success, leaving the workspace (even on a violating
step) and an instability still do.

What counts as a failure is the env's ``failure_check`` (:data:`FAILURE_CHECKS`): ``"margin"``,
the benchmark's margins through :func:`classify`, or ``"contact"``, the paper's physical-contact
check (``vltsafe_bench.core.contacts.contact_outcome``, same labels and the same precedence).
:func:`episode_ends` takes either outcome: under ``"contact"`` a margin violation alone never
labels or ends a step, whatever ``on_violation`` says; ``on_violation`` then says what a contact
failure does.
"""
from __future__ import annotations

from collections.abc import Sequence

import math

import numpy as np
from numpy.typing import ArrayLike

__all__ = ["ENV_BOUNDS_LOW", "ENV_BOUNDS_HIGH", "OUTCOMES", "ON_VIOLATION", "FAILURE_CHECKS", "TIMEOUT", "VIOLATION_OUTCOMES",
           "inside_workspace", "classify", "episode_ends"]

ENV_BOUNDS_LOW = np.array([-0.69, 0.2, -0.2])
"""Lower corner (m, world frame) of the workspace the EE and both boxes must stay in."""
ENV_BOUNDS_HIGH = np.array([0.69, 0.99, 1.0])
"""Upper corner (m, world frame) of the workspace."""
ENV_BOUNDS_LOW.flags.writeable = False
ENV_BOUNDS_HIGH.flags.writeable = False

OUTCOMES: tuple[str, ...] = (
    "running", "success", "stack_fail", "object_fail", "out_of_bounds", "sim_unstable"
)
TIMEOUT = "timeout"
"""Not a step outcome of :func:`classify`: the registered envs report it on the step their time
limit truncates while the episode is still ``running`` (``vltsafe_bench.envs.time_limit``)."""
VIOLATION_OUTCOMES: tuple[str, ...] = ("stack_fail", "object_fail")
ON_VIOLATION: tuple[str, ...] = ("terminate", "continue")
"""What a violation does to the episode: end it (the benchmark protocol) or not (cost mode)."""
FAILURE_CHECKS: tuple[str, ...] = ("margin", "contact")
"""What fails a step: a margin violation (the benchmark) or a physical contact (the paper's
final evaluation, ``vltsafe_bench.core.contacts``)."""


def inside_workspace(points: ArrayLike) -> bool:
    """Whether every point lies strictly inside ``(ENV_BOUNDS_LOW, ENV_BOUNDS_HIGH)``.

    A point on a bound counts as out, as in the reference (out iff a coordinate is ``<= low``
    or ``>= high``). A NaN coordinate counts as out.

    Args:
        points: ``(..., 3)`` positions (m), e.g. the EE and both boxes stacked as ``(3, 3)``.

    Returns:
        ``True`` iff all points are inside on every coordinate (reduces over all points).
    """
    p = np.asarray(points, dtype=np.float64)
    return bool(((p > ENV_BOUNDS_LOW) & (p < ENV_BOUNDS_HIGH)).all())


def classify(
    l_x: float,
    g_stack: float,
    g_objects: ArrayLike,
    object_names: Sequence[str],
    in_workspace: bool,
    stable: bool,
) -> tuple[str, str]:
    """Outcome label of one step, by the precedence in the module docstring.

    Args:
        l_x: target margin (m), ``> 0`` inside the goal.
        g_stack: stack margin (m), ``< 0`` violated.
        g_objects: per-object margins, ``< 0`` violated; entry ``i`` belongs to
            ``object_names[i]``. It may be longer than ``object_names`` only by ``+inf``
            padding (the env's fixed 14 slots).
        object_names: names of the clutter objects, in the order of ``g_objects``.
        in_workspace: result of :func:`inside_workspace` for the EE and both boxes.
        stable: ``False`` when the physics went unstable (NaN state, solver warning).

    Returns:
        ``(outcome, violated)``: ``outcome`` in ``OUTCOMES``; ``violated`` is ``"stack"``, the
        name of the object with the smallest (most violated) margin, or ``""``. Ties go to the
        first such object.

    Raises:
        ValueError: ``g_objects`` shorter than ``object_names``, or padding that is not ``+inf``.
    """
    g = np.asarray(g_objects, dtype=np.float64).reshape(-1)
    n = len(object_names)
    if g.shape[0] != n:
        if g.shape[0] < n:
            raise ValueError(f"g_objects has {g.shape[0]} entries for {n} object names")
        padding = g[n:]
        if not np.all(padding == np.inf):
            raise ValueError(f"g_objects beyond the {n} named objects must be +inf padding, got {padding}")
        g = g[:n]
    g_min = float(g.min()) if n else np.inf

    # A NaN margin would silently compare as "not violated", so it means an unstable state.
    if not stable or math.isnan(l_x) or math.isnan(g_stack) or math.isnan(g_min):
        return "sim_unstable", ""
    if g_stack < 0.0:
        return "stack_fail", "stack"
    if g_min < 0.0:
        return "object_fail", object_names[int(np.argmin(g))]
    if not in_workspace:
        return "out_of_bounds", ""
    if l_x > 0.0:
        return "success", ""
    return "running", ""


def episode_ends(outcome: str, in_workspace: bool, on_violation: str = "terminate") -> bool:
    """Whether a step with this :func:`classify` outcome ends (``terminated``) the episode.

    Args:
        outcome: the step's outcome, an entry of ``OUTCOMES``.
        in_workspace: result of :func:`inside_workspace` for the step (a violating step hides
            leaving the workspace in its outcome, by the precedence above).
        on_violation: ``"terminate"`` (every outcome but ``running`` ends the episode) or
            ``"continue"`` (``stack_fail`` and ``object_fail`` end it only outside the
            workspace).
    """
    if on_violation == "terminate":
        return outcome != "running"
    if on_violation != "continue":
        raise ValueError(f"unknown on_violation {on_violation!r}; valid choices: {', '.join(ON_VIOLATION)}")
    if outcome in VIOLATION_OUTCOMES:
        return not in_workspace
    return outcome != "running"
