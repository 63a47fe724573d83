"""Metrics computed from episode records only (never from training logs).

Per cell (a set of episodes of one policy on one domain x n_objects), each metric is the
percentage of episodes with one terminal outcome, counted once per episode as in the reference
(docs/reference.md §5.4; ObjFail is *per episode*, not per object):

=============  ==================  =========
metric         outcome             direction
=============  ==================  =========
SafeSucc       ``success``         higher
StackFail      ``stack_fail``      lower
ObjFail        ``object_fail``     lower
OutOfBounds    ``out_of_bounds``   lower
Timeout        ``timeout``         lower
SimUnstable    ``sim_unstable``    lower
=============  ==================  =========

The six sum to 100 %. Each rate comes with a Wilson score interval (:func:`wilson_interval`).

Across cells and training seeds, scores are aggregated the way rliable does it: a
``(runs x cells)`` array of per-run rates, the interquartile mean (:func:`iqm`) as the point
estimate, and a percentile interval from the stratified bootstrap
(:func:`stratified_bootstrap_ci`), which resamples runs with replacement independently inside
each cell, with a fixed ``random_state``.
"""
from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass

import numpy as np

from vltsafe_bench.eval.records import EPISODE_OUTCOMES, EpisodeRecord

__all__ = [
    "METRICS",
    "METRIC_OUTCOME",
    "Rate",
    "wilson_interval",
    "outcome_counts",
    "outcome_rates",
    "iqm",
    "stratified_bootstrap",
    "stratified_bootstrap_ci",
]

METRIC_OUTCOME: dict[str, str] = {
    "SafeSucc": "success",
    "StackFail": "stack_fail",
    "ObjFail": "object_fail",
    "OutOfBounds": "out_of_bounds",
    "Timeout": "timeout",
    "SimUnstable": "sim_unstable",
}
METRICS: tuple[str, ...] = tuple(METRIC_OUTCOME)

_Z95 = 1.959963984540054  # two-sided 95 % normal quantile


@dataclass(frozen=True)
class Rate:
    """A proportion ``k / n`` with its Wilson interval, all in percent."""

    k: int
    n: int
    percent: float
    low: float
    high: float

    @classmethod
    def of(cls, k: int, n: int) -> "Rate":
        """``k`` of ``n`` with its Wilson interval (percent NaN for ``n = 0``)."""
        low, high = wilson_interval(k, n)
        return cls(k=int(k), n=int(n), percent=100.0 * k / n if n else float("nan"),
                   low=100.0 * low, high=100.0 * high)

    def format(self, digits: int = 1) -> str:
        """``"82.0 [76.1, 86.7]"``; ``"—"`` for an empty cell."""
        if self.n == 0:
            return "—"
        return f"{self.percent:.{digits}f} [{self.low:.{digits}f}, {self.high:.{digits}f}]"


def wilson_interval(k: int, n: int, z: float = _Z95) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion, as fractions in ``[0, 1]``.

    ``centre = (p + z²/2n) / (1 + z²/n)``, ``half = z·sqrt(p(1−p)/n + z²/4n²) / (1 + z²/n)``
    with ``p = k/n``. Unlike the normal interval it stays inside ``[0, 1]`` and is not empty at
    ``k = 0`` or ``k = n``, which matters for rare failure modes. ``n = 0`` gives ``(nan, nan)``.
    """
    k, n = int(k), int(n)
    if n < 0 or not 0 <= k <= max(n, 0):
        raise ValueError(f"need 0 <= k <= n, got k={k}, n={n}")
    if n == 0:
        return float("nan"), float("nan")
    p = k / n
    z2 = z * z
    denom = 1.0 + z2 / n
    centre = (p + z2 / (2 * n)) / denom
    half = z * np.sqrt(p * (1 - p) / n + z2 / (4 * n * n)) / denom
    # Exact ends: floating error must not put 0 or 1 outside the interval.
    low = 0.0 if k == 0 else max(0.0, centre - half)
    high = 1.0 if k == n else min(1.0, centre + half)
    return float(low), float(high)


def outcome_counts(records: Iterable[EpisodeRecord] | Iterable[str]) -> dict[str, int]:
    """Episodes per outcome (every outcome of :data:`EPISODE_OUTCOMES` present, maybe 0)."""
    counts = dict.fromkeys(EPISODE_OUTCOMES, 0)
    for item in records:
        outcome = item if isinstance(item, str) else item.outcome
        if outcome not in counts:
            raise ValueError(f"unknown outcome {outcome!r}; valid outcomes are {list(EPISODE_OUTCOMES)}")
        counts[outcome] += 1
    return counts


def outcome_rates(records: Iterable[EpisodeRecord] | Iterable[str]) -> dict[str, Rate]:
    """Every metric of :data:`METRICS` as a :class:`Rate` (percent with its Wilson interval)."""
    counts = outcome_counts(records)
    n = sum(counts.values())
    return {metric: Rate.of(counts[outcome], n) for metric, outcome in METRIC_OUTCOME.items()}


def iqm(scores: np.ndarray | Sequence[float]) -> float:
    """Interquartile mean of all entries: the mean of the middle 50 % after sorting.

    ``floor(0.25 * n)`` entries are cut from each end, as ``scipy.stats.trim_mean(x, 0.25)``
    and rliable's ``aggregate_iqm`` do (so for ``n`` not divisible by 4 it is a trimmed mean of
    the same kind, not an interpolated one). NaN entries are an error: a missing run must be
    dealt with before aggregating.
    """
    x = np.sort(np.asarray(scores, dtype=np.float64).ravel())
    if x.size == 0:
        raise ValueError("iqm of an empty array")
    if np.isnan(x).any():
        raise ValueError("iqm: scores contain NaN (a missing run or cell); fill or drop it first")
    cut = int(0.25 * x.size)
    return float(x[cut: x.size - cut].mean())


def stratified_bootstrap(
    scores: np.ndarray,
    statistic: Callable[[np.ndarray], float] = iqm,
    reps: int = 2000,
    random_state: int | np.random.Generator = 0,
) -> np.ndarray:
    """Bootstrap replicates of ``statistic`` over a ``(runs x cells)`` score array.

    Each replicate draws, for every cell (column) independently, ``runs`` row indices with
    replacement and applies ``statistic`` to the resampled ``(runs x cells)`` array: the cells
    are the strata, as in rliable's ``StratifiedBootstrap``. ``random_state`` fixes the draw.
    """
    scores = np.asarray(scores, dtype=np.float64)
    if scores.ndim != 2 or scores.size == 0:
        raise ValueError(f"scores must be a non-empty (runs x cells) array, got shape {scores.shape}")
    if reps < 1:
        raise ValueError(f"reps must be >= 1, got {reps}")
    rng = random_state if isinstance(random_state, np.random.Generator) else np.random.default_rng(random_state)
    runs, cells = scores.shape
    columns = np.arange(cells)
    out = np.empty(reps)
    for r in range(reps):
        rows = rng.integers(0, runs, size=(runs, cells))
        out[r] = statistic(scores[rows, columns])
    return out


def stratified_bootstrap_ci(
    scores: np.ndarray,
    statistic: Callable[[np.ndarray], float] = iqm,
    reps: int = 2000,
    confidence: float = 0.95,
    random_state: int | np.random.Generator = 0,
) -> tuple[float, float, float]:
    """``(point, low, high)``: ``statistic`` of ``scores`` and its percentile bootstrap interval.

    With a single run per cell every replicate equals the point estimate, so the interval
    collapses to it: there is no between-seed variability to estimate. Report the number of runs
    beside it.
    """
    if not 0 < confidence < 1:
        raise ValueError(f"confidence must be in (0, 1), got {confidence}")
    point = statistic(np.asarray(scores, dtype=np.float64))
    reps_values = stratified_bootstrap(scores, statistic, reps=reps, random_state=random_state)
    alpha = (1.0 - confidence) / 2.0
    low, high = np.percentile(reps_values, [100 * alpha, 100 * (1 - alpha)])
    return float(point), float(low), float(high)
