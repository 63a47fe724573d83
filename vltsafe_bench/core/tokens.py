"""Observation tokens from plain state arrays (numpy only).

:func:`build_tokens` writes the ``(N_TOKENS, N_FEATURES)`` float32 token matrix and its mask in
the layout of :mod:`vltsafe_bench.core.features` (see the table there); it runs every env step,
so it preallocates once and slice-assigns, with no Python loop over features or rows.
:func:`observed_types_from_tokens` reads the observed constraint types back out.
"""
from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike

from vltsafe_bench.core import features as F

__all__ = ["build_tokens", "observed_types_from_tokens"]

# The boxes' rows are written as one slice; the layout guarantees they are adjacent.
assert F.TOP_ROW == F.BOTTOM_ROW + 1
_BOX_ROWS = slice(F.BOTTOM_ROW, F.TOP_ROW + 1)
_OBJECT_ROWS = np.arange(F.FIRST_OBJECT_ROW, F.N_TOKENS)
_TYPE_COL = {t: F.role_index(t) for t in F.CONSTRAINT_TYPES}
_TARGET_COL = {t: F.target_index(t) for t in F.TARGETS}
_COL_TYPE = {col: t for t, col in _TYPE_COL.items()}


def _stack_template(target: str) -> np.ndarray:
    """All-zero tokens except the stack rows' role and target one-hots (copied every step)."""
    template = np.zeros((F.N_TOKENS, F.N_FEATURES), dtype=np.float32)
    for row, role in ((F.EE_ROW, "ee"), (F.BOTTOM_ROW, "bottom_box"), (F.TOP_ROW, "top_box")):
        template[row, F.role_index(role)] = 1.0
        template[row, F.target_index(target)] = 1.0
    return template


_TEMPLATES = {t: _stack_template(t) for t in F.TARGETS}
_MASKS = np.tril(np.ones((F.MAX_OBJECTS + 1, F.N_TOKENS), dtype=np.float32), k=F.N_STACK_TOKENS - 1)
"""``_MASKS[n]`` is the token mask with ``n`` objects: ones on the first ``3 + n`` rows."""


def build_tokens(
    ee_position: ArrayLike,
    ee_velocity: ArrayLike,
    box_centres: ArrayLike,
    box_velocities: ArrayLike,
    box_halves: ArrayLike,
    object_centres: ArrayLike,
    object_velocities: ArrayLike,
    object_halves: ArrayLike,
    observed_types: Sequence[str],
    target: str,
) -> tuple[np.ndarray, np.ndarray]:
    """Token matrix and mask of one observation.

    Rows: ``EE_ROW`` end-effector (half-extents zero, role ``ee``), ``BOTTOM_ROW`` and
    ``TOP_ROW`` the boxes (roles ``bottom_box`` / ``top_box``), ``FIRST_OBJECT_ROW..`` the
    clutter objects with the one-hot of their *observed* constraint type; the target one-hot on
    every real row. Padding rows are all zero and masked 0.0.

    Args:
        ee_position, ee_velocity: ``(3,)`` end-effector position (m) and velocity (m/s).
        box_centres, box_velocities, box_halves: ``(2, 3)``; row 0 bottom box, row 1 top box
            (m, m/s, m).
        object_centres, object_velocities, object_halves: ``(N, 3)``, ``N <= MAX_OBJECTS``.
        observed_types: ``N`` strings from ``features.CONSTRAINT_TYPES``.
        target: one of ``features.TARGETS``.

    Returns:
        ``(tokens, token_mask)``: float32 ``(N_TOKENS, N_FEATURES)`` and float32 ``(N_TOKENS,)``.

    Raises:
        ValueError: too many objects, a type count that does not match them, an unknown
            constraint type or an unknown target.
    """
    n = len(observed_types)
    if n > F.MAX_OBJECTS:
        raise ValueError(f"{n} objects exceed MAX_OBJECTS = {F.MAX_OBJECTS}")
    rows = len(object_centres)  # type: ignore[arg-type]  # an (N, 3) array or a sequence of N rows
    if rows != n:
        raise ValueError(f"{rows} object rows but {n} observed types")
    try:
        type_cols = [_TYPE_COL[t] for t in observed_types]
        tokens = _TEMPLATES[target].copy()
    except (KeyError, TypeError):
        bad_types = [t for t in observed_types if t not in _TYPE_COL]
        if bad_types:
            raise ValueError(
                f"unknown constraint type(s) {bad_types!r}; valid choices are {F.CONSTRAINT_TYPES}"
            ) from None
        raise ValueError(f"unknown target {target!r}; valid choices are {F.TARGETS}") from None

    tokens[F.EE_ROW, F.POSITION] = ee_position
    tokens[F.EE_ROW, F.VELOCITY] = ee_velocity
    tokens[_BOX_ROWS, F.POSITION] = box_centres
    tokens[_BOX_ROWS, F.VELOCITY] = box_velocities
    tokens[_BOX_ROWS, F.HALF_EXTENTS] = box_halves
    if n:
        objects = slice(F.FIRST_OBJECT_ROW, F.FIRST_OBJECT_ROW + n)
        tokens[objects, F.POSITION] = object_centres
        tokens[objects, F.VELOCITY] = object_velocities
        tokens[objects, F.HALF_EXTENTS] = object_halves
        tokens[_OBJECT_ROWS[:n], type_cols] = 1.0
        tokens[objects, _TARGET_COL[target]] = 1.0
    mask = _MASKS[n].copy()
    return tokens, mask


def observed_types_from_tokens(tokens: ArrayLike, token_mask: ArrayLike) -> tuple[str, ...]:
    """Observed constraint types of the real object rows of one token matrix.

    The inverse of :func:`build_tokens` for its ``observed_types`` argument: the argmax of the
    role one-hot of every object row whose mask is set, in row order.

    Args:
        tokens: ``(N_TOKENS, N_FEATURES)`` token matrix.
        token_mask: ``(N_TOKENS,)`` mask, ``> 0.5`` for real rows.

    Returns:
        Tuple of strings from ``features.CONSTRAINT_TYPES``.

    Raises:
        ValueError: a real object row whose role one-hot is not a constraint type.
    """
    t = np.asarray(tokens)
    real = np.asarray(token_mask)[F.FIRST_OBJECT_ROW:] > 0.5
    cols = F.ROLE.start + np.argmax(t[F.FIRST_OBJECT_ROW:][real, F.ROLE], axis=-1)
    try:
        return tuple(_COL_TYPE[int(c)] for c in cols)
    except KeyError:
        raise ValueError(
            f"an object row carries a non-constraint role; roles are {F.ROLES}"
        ) from None
