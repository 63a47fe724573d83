"""Metric maths against hand-computed values (Wilson intervals, IQM, stratified bootstrap)."""
import numpy as np
import pytest
from scipy import stats

from vltsafe_bench.eval.metrics import (
    iqm,
    outcome_counts,
    outcome_rates,
    stratified_bootstrap,
    stratified_bootstrap_ci,
    wilson_interval,
)


@pytest.mark.parametrize(
    ("k", "n", "low", "high"),
    [
        # Hand-computed with z = 1.959964: centre = (p + z²/2n)/(1 + z²/n),
        # half = z·sqrt(p(1-p)/n + z²/4n²)/(1 + z²/n).
        (8, 10, 0.4902, 0.9433),
        (50, 100, 0.4038, 0.5962),
        (0, 10, 0.0, 0.2775),   # upper = (z²/n)/(1 + z²/n) = 0.38415/1.38415
        (10, 10, 0.7225, 1.0),
        (1, 200, 0.00088, 0.02774),
    ],
)
def test_wilson_interval_matches_hand_computed_values(k, n, low, high):
    lo, hi = wilson_interval(k, n)
    assert lo == pytest.approx(low, abs=1e-4)
    assert hi == pytest.approx(high, abs=1e-4)


def test_wilson_interval_edges_and_errors():
    assert wilson_interval(0, 5)[0] == 0.0
    assert wilson_interval(5, 5)[1] == 1.0
    assert all(np.isnan(wilson_interval(0, 0)))
    with pytest.raises(ValueError, match="0 <= k <= n"):
        wilson_interval(6, 5)


def test_outcome_rates_sum_to_100_and_carry_wilson_intervals():
    outcomes = ["success"] * 8 + ["stack_fail", "timeout"]
    rates = outcome_rates(outcomes)
    assert sum(r.percent for r in rates.values()) == pytest.approx(100.0)
    assert rates["SafeSucc"].percent == 80.0
    assert (rates["SafeSucc"].low, rates["SafeSucc"].high) == pytest.approx((49.02, 94.33), abs=0.01)
    assert rates["StackFail"].k == 1 and rates["ObjFail"].k == 0
    assert rates["SafeSucc"].format() == "80.0 [49.0, 94.3]"
    assert outcome_rates([])["SafeSucc"].format() == "—"
    with pytest.raises(ValueError, match="unknown outcome 'crash'"):
        outcome_counts(["crash"])


def test_iqm_of_known_arrays():
    assert iqm(np.arange(1, 9)) == pytest.approx(4.5)  # middle four of 1..8: 3, 4, 5, 6
    # The outliers at both ends are cut: middle of (0, 0, 1, 2, 3, 100, 100, 100) is 1, 2, 3, 100.
    assert iqm([100, 0, 3, 100, 1, 0, 2, 100]) == pytest.approx(26.5)
    assert iqm(np.array([[1.0, 2.0], [3.0, 4.0]])) == pytest.approx(2.5)  # 2-D: over all entries
    rng = np.random.default_rng(3)
    for size in (5, 7, 10, 13):
        x = rng.normal(size=size)
        assert iqm(x) == pytest.approx(stats.trim_mean(x, 0.25))
    with pytest.raises(ValueError, match="NaN"):
        iqm([1.0, np.nan])


def test_bootstrap_is_deterministic_for_a_fixed_random_state():
    scores = np.random.default_rng(0).uniform(0, 100, size=(5, 4))
    a = stratified_bootstrap(scores, reps=300, random_state=7)
    b = stratified_bootstrap(scores, reps=300, random_state=7)
    c = stratified_bootstrap(scores, reps=300, random_state=8)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    point, low, high = stratified_bootstrap_ci(scores, reps=300, random_state=7)
    assert point == pytest.approx(iqm(scores))
    assert low <= point <= high
    assert (low, high) == pytest.approx(tuple(np.percentile(a, [2.5, 97.5])))


def test_bootstrap_resamples_runs_within_each_cell():
    # Every cell has one value shared by all its runs: resampling runs inside a cell can never
    # change the array, so every replicate equals the point estimate. A bootstrap that mixed cells
    # would produce other values.
    scores = np.tile(np.array([0.0, 10.0, 20.0, 100.0]), (6, 1))
    replicates = stratified_bootstrap(scores, reps=200, random_state=0)
    np.testing.assert_allclose(replicates, iqm(scores))
    # A single run per cell leaves nothing to resample: the interval collapses to the point.
    one = np.array([[30.0, 60.0, 90.0]])
    assert stratified_bootstrap_ci(one, reps=50) == pytest.approx((60.0, 60.0, 60.0))


def test_bootstrap_matches_rliable_when_installed():
    rliable = pytest.importorskip("rliable.library")
    metrics = pytest.importorskip("rliable.metrics")
    scores = np.random.default_rng(1).uniform(0, 1, size=(10, 5))
    points, intervals = rliable.get_interval_estimates({"x": scores}, lambda s: np.array([metrics.aggregate_iqm(s)]),
                                                       reps=2000)
    point, low, high = stratified_bootstrap_ci(scores, reps=2000, random_state=0)
    assert point == pytest.approx(float(points["x"][0]))
    # Different random streams: the percentile ends agree to bootstrap noise.
    assert low == pytest.approx(float(intervals["x"][0, 0]), abs=0.03)
    assert high == pytest.approx(float(intervals["x"][1, 0]), abs=0.03)
