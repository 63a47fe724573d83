"""Signed distances of points and axis-aligned boxes (numpy only).

Both functions reduce over the last axis (the coordinates) and broadcast over every leading
axis, so one call handles a single state or a batch of states. Units are those of the inputs
(metres in this benchmark). Sign convention: positive means *outside / apart*, zero or negative
means *inside / overlapping*. The margins in :mod:`vltsafe_bench.core.margins` negate or shift
these so that positive is good there.

Distances are per-axis (L-infinity style), as in the reference system: they are cheap, exact on
the faces, and their zero level set is exactly the box surface.
"""
from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

__all__ = ["box_signed_distance", "aabb_separation"]


def box_signed_distance(point: ArrayLike, low: ArrayLike, high: ArrayLike) -> np.ndarray:
    """Per-axis signed distance of ``point`` to the box ``[low, high]``.

    ``SD(p) = max_i max(low_i - p_i, p_i - high_i)`` over the last axis.

    Sign: ``> 0`` outside (the largest per-axis gap to the box, i.e. the Chebyshev distance to
    it), ``== 0`` on the surface, ``< 0`` inside (minus the distance to the nearest face).
    Units: those of the inputs (m).

    Args:
        point: ``(..., D)`` coordinates.
        low, high: ``(..., D)`` box corners, broadcast against ``point``; infinite entries are
            allowed (``low_z = -inf`` leaves the box open below) and never bind.

    Returns:
        ``(...)`` float64 array (a numpy ``float64`` scalar for a single point).
    """
    p = np.asarray(point, dtype=np.float64)
    gap = np.maximum(np.asarray(low, dtype=np.float64) - p, p - np.asarray(high, dtype=np.float64))
    return np.maximum.reduce(gap, axis=-1)


def aabb_separation(
    centre_a: ArrayLike, half_a: ArrayLike, centre_b: ArrayLike, half_b: ArrayLike
) -> np.ndarray:
    """Signed per-axis separation of two axis-aligned boxes.

    ``sep = max_i (|c_a - c_b|_i - (h_a + h_b)_i)`` over the last axis, which may hold 3-D
    coordinates or a 2-D (x, y) footprint alike.

    Sign: ``> 0`` apart (the value is the largest per-axis gap); ``== 0`` touching; ``< 0``
    overlapping on every axis (the value is minus the smallest penetration depth, i.e. how far
    one box must move along one axis to separate). Units: those of the inputs (m).

    Args:
        centre_a, half_a: ``(..., D)`` centre and non-negative half-extents of box a.
        centre_b, half_b: ``(..., D)`` the same for box b; everything broadcasts.

    Returns:
        ``(...)`` float64 array (a numpy ``float64`` scalar for a single pair).
    """
    ca = np.asarray(centre_a, dtype=np.float64)
    cb = np.asarray(centre_b, dtype=np.float64)
    reach = np.asarray(half_a, dtype=np.float64) + np.asarray(half_b, dtype=np.float64)
    return np.maximum.reduce(np.abs(ca - cb) - reach, axis=-1)
