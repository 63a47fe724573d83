"""Hand-computed checks of the discounted reach-avoid backup."""
import math

import pytest
import torch

from vltsafe_bench.algos.backup import reach_avoid_target, state_value

INF = math.inf


def target(l, g, q, terminated, gamma):
    t = lambda x: torch.tensor([[float(x)]], dtype=torch.float64)  # noqa: E731
    return reach_avoid_target(t(l), t(g), t(q), t(terminated), gamma).item()


@pytest.mark.parametrize(
    "l, g, q, expected",
    [
        # (1-γ)·min(l, g) + γ·min(g, max(l, q)), γ = 0.9
        (-0.5, 0.2, 0.1, 0.1 * -0.5 + 0.9 * 0.1),  # q between l and g: bootstrap
        (-0.5, 0.2, 0.7, 0.1 * -0.5 + 0.9 * 0.2),  # future better than the safety margin now: capped by g
        (-0.1, 0.3, -0.4, 0.1 * -0.1 + 0.9 * -0.1),  # future worse than the target margin now: l
        (0.05, 0.3, -0.4, 0.1 * 0.05 + 0.9 * 0.05),  # inside the target (not terminated): l
        (-0.2, -0.1, 0.5, 0.1 * -0.2 + 0.9 * -0.1),  # violated now: capped by g
    ],
)
def test_bootstrapped_target_by_hand(l, g, q, expected):
    assert target(l, g, q, 0.0, 0.9) == pytest.approx(expected, abs=1e-12)


def test_truncated_transition_bootstraps_like_a_running_one():
    # A time-limit truncation reaches the backup with terminated = 0: same value as mid-episode.
    assert target(-0.5, 0.2, 0.1, terminated=0.0, gamma=0.99) == pytest.approx(0.01 * -0.5 + 0.99 * 0.1)


@pytest.mark.parametrize(
    "l, g, expected",
    [
        (0.03, 0.02, 0.02),  # success, safety margin the smaller
        (0.01, 0.02, 0.01),  # success, target margin the smaller
        (-0.3, -0.01, -0.3),  # violation
        (-0.4, 0.02, -0.4),  # out of bounds (terminated without a margin sign change)
    ],
)
@pytest.mark.parametrize("q", [5.0, -5.0, INF, -INF, math.nan])
def test_terminated_transition_is_min_of_the_margins_and_ignores_q(l, g, expected, q):
    assert target(l, g, q, terminated=1.0, gamma=0.99) == pytest.approx(expected, abs=1e-12)


@pytest.mark.parametrize(
    "l, g, q, gamma, expected",
    [
        (-0.5, INF, 0.1, 0.9, 0.1 * -0.5 + 0.9 * 0.1),  # no safety constraint active
        (INF, 0.2, 0.1, 0.9, 0.2),  # target margin unbounded: capped by g
        (INF, INF, 0.1, 0.9, INF),  # both unbounded: +inf, not NaN
        (-INF, 0.2, 0.1, 0.9, -INF),
        (-0.5, -INF, 0.1, 0.9, -INF),
        (-INF, 0.2, 0.1, 1.0, 0.1),  # γ = 1 drops the running term: no 0·inf
        (-0.5, INF, 0.1, 0.0, -0.5),  # γ = 0 drops the future term
        (INF, INF, -INF, 0.0, INF),
    ],
)
def test_infinite_margins(l, g, q, gamma, expected):
    got = target(l, g, q, 0.0, gamma)
    assert not math.isnan(got)
    assert got == pytest.approx(expected, abs=1e-12)


def test_terminated_with_infinite_margins():
    assert target(0.01, INF, math.nan, 1.0, 0.99) == pytest.approx(0.01)
    assert target(INF, -INF, 1.0, 1.0, 0.99) == -INF


def test_batched_rows_are_independent_and_shape_kept():
    l = torch.tensor([[-0.5], [0.03]])
    g = torch.tensor([[0.2], [0.02]])
    q = torch.tensor([[0.1], [float("nan")]])
    done = torch.tensor([[0.0], [1.0]])
    out = reach_avoid_target(l, g, q, done, 0.9)
    assert out.shape == (2, 1)
    torch.testing.assert_close(out, torch.tensor([[0.1 * -0.5 + 0.9 * 0.1], [0.02]]))


@pytest.mark.parametrize("gamma", [-0.1, 1.5])
def test_gamma_outside_unit_interval_is_rejected(gamma):
    with pytest.raises(ValueError, match="gamma"):
        state_value(torch.zeros(1), torch.zeros(1), torch.zeros(1), gamma)


def test_post_decision_fixed_point_equals_state_value_of_the_successor():
    """On a deterministic chain s0 -> s1 -> s2 -> s3 (s3 terminal, in the target), the fixed point of
    the post-decision backup (margins of s') is Q(s_k) = V(s_{k+1}), where V solves the reference
    equation with the margins of s itself."""
    gamma = 0.9
    l = torch.tensor([-3.0, -2.0, -1.0, 0.5], dtype=torch.float64)
    g = torch.tensor([1.0, 0.4, 1.0, 1.0], dtype=torch.float64)
    # Reference V with margins of s; the terminal state keeps min(l, g).
    v = torch.zeros(4, dtype=torch.float64)
    v[3] = torch.minimum(l[3], g[3])
    for k in (2, 1, 0):
        v[k] = state_value(l[k], g[k], v[k + 1], gamma)
    # Post-decision Q for the transitions k -> k+1, iterated to its fixed point.
    q = torch.zeros(3, dtype=torch.float64)
    for _ in range(10):
        q_next = torch.cat([q[1:], torch.zeros(1, dtype=torch.float64)])  # beyond s3: unused (terminated)
        done = torch.tensor([0.0, 0.0, 1.0], dtype=torch.float64)
        q = reach_avoid_target(l[1:], g[1:], q_next, done, gamma)
    torch.testing.assert_close(q, v[1:])
    # and V(s0) is one backup away from Q(s0, a)
    torch.testing.assert_close(state_value(l[0], g[0], q[0], gamma), v[0])
