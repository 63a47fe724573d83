"""Observations other than tokens, derived from the token matrix (numpy only).

The env builds tokens every step (:func:`vltsafe_bench.core.tokens.build_tokens`); the other
observation modes are pure functions of them, so every mode shows the same state.

``state`` mode: one flat float32 vector of ``STATE_SIZE = 17 * 18 + 17 = 323`` entries, the
token matrix row by row (each row in the layout of :mod:`vltsafe_bench.core.features`), then
the token mask. Every feature is clipped into the finite bounds below, so the vector always
lies in its ``Box``:

| features      | bounds                                               | why                                                     |
|---------------|------------------------------------------------------|---------------------------------------------------------|
| POSITION      | x ∈ [−1.5, 1.5], y ∈ [−0.8, 2.0], z ∈ [−1.0, 1.5] m  | the table (x ∈ ±0.7, y ∈ [0.2, 1.0]) and the floor (z = −0.913) with room to spare; the EE and boxes end the episode at the workspace bounds long before, only clutter knocked off the table can reach them |
| VELOCITY      | ±5 m/s                                               | the EE moves at most 2 m/s (0.02 m per 10 ms step); faster bodies were thrown and read as ±5 |
| HALF_EXTENTS  | [0, 0.25] m                                          | the largest body of the pool has a half-diagonal of 0.17 m, which bounds its rotated box |
| ROLE, TARGET  | [0, 1]                                               | one-hots                                                 |
| mask          | [0, 1]                                               | 1.0 real token, 0.0 padding                              |

``rgb`` mode keeps the part of the tokens a camera cannot show: :func:`token_one_hots`, the role /
constraint one-hot and the target one-hot of every token row.
"""
from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from vltsafe_bench.core import features as F

__all__ = ["FEATURE_LOW", "FEATURE_HIGH", "STATE_SIZE", "STATE_LOW", "STATE_HIGH", "N_ONE_HOTS",
           "state_vector", "token_one_hots"]


def _feature_bounds() -> tuple[np.ndarray, np.ndarray]:
    low = np.zeros(F.N_FEATURES, dtype=np.float32)
    high = np.ones(F.N_FEATURES, dtype=np.float32)
    low[F.POSITION], high[F.POSITION] = (-1.5, -0.8, -1.0), (1.5, 2.0, 1.5)
    low[F.VELOCITY], high[F.VELOCITY] = -5.0, 5.0
    low[F.HALF_EXTENTS], high[F.HALF_EXTENTS] = 0.0, 0.25
    low.flags.writeable = high.flags.writeable = False
    return low, high


FEATURE_LOW, FEATURE_HIGH = _feature_bounds()
"""Per-feature bounds (float32 ``(N_FEATURES,)``) of a token row in ``state`` mode (table above)."""

_N_TOKEN_ENTRIES = F.N_TOKENS * F.N_FEATURES
STATE_SIZE = _N_TOKEN_ENTRIES + F.N_TOKENS
STATE_LOW = np.concatenate([np.tile(FEATURE_LOW, F.N_TOKENS), np.zeros(F.N_TOKENS, np.float32)])
"""Lower bounds of the ``state`` vector, float32 ``(STATE_SIZE,)``."""
STATE_HIGH = np.concatenate([np.tile(FEATURE_HIGH, F.N_TOKENS), np.ones(F.N_TOKENS, np.float32)])
"""Upper bounds of the ``state`` vector, float32 ``(STATE_SIZE,)``."""
STATE_LOW.flags.writeable = STATE_HIGH.flags.writeable = False

# ROLE and TARGET are adjacent, so one slice of each row holds every one-hot.
assert F.ROLE.stop == F.TARGET.start
_ONE_HOTS = slice(F.ROLE.start, F.TARGET.stop)
N_ONE_HOTS = _ONE_HOTS.stop - _ONE_HOTS.start


def state_vector(tokens: ArrayLike, token_mask: ArrayLike) -> np.ndarray:
    """The flat ``state`` observation: clipped tokens row by row, then the mask.

    Args:
        tokens: ``(N_TOKENS, N_FEATURES)`` token matrix (m, m/s, one-hots).
        token_mask: ``(N_TOKENS,)``.

    Returns:
        float32 ``(STATE_SIZE,)``; ``out[:N_TOKENS * N_FEATURES].reshape(N_TOKENS, N_FEATURES)``
        are the tokens, each feature clipped into ``[FEATURE_LOW, FEATURE_HIGH]``, and
        ``out[N_TOKENS * N_FEATURES:]`` is the mask. A NaN feature stays NaN (the env ends
        such an episode as ``sim_unstable`` and never returns one).
    """
    out = np.empty(STATE_SIZE, dtype=np.float32)
    rows = out[:_N_TOKEN_ENTRIES].reshape(F.N_TOKENS, F.N_FEATURES)
    # minimum/maximum rather than np.clip: the same result, without clip's dispatch overhead
    np.minimum(np.maximum(tokens, FEATURE_LOW), FEATURE_HIGH, out=rows)
    out[_N_TOKEN_ENTRIES:] = token_mask
    return out


def token_one_hots(tokens: ArrayLike) -> np.ndarray:
    """Role / constraint one-hot and target one-hot of every token row.

    Args:
        tokens: ``(..., N_TOKENS, N_FEATURES)`` token matrix.

    Returns:
        float32 ``(..., N_TOKENS, N_ONE_HOTS)``: columns ``ROLES`` then ``TARGETS`` (token
        features ``ROLE`` and ``TARGET``); all zero on padding rows. A copy.
    """
    return np.array(np.asarray(tokens)[..., _ONE_HOTS], dtype=np.float32)
