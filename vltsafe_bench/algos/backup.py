"""The discounted reach-avoid backup, as a pure function of tensors.

Sign convention (the "reach-avoid" one, as in the env's ``info``): ``l > 0`` means the state is
inside the target set, ``g < 0`` means a constraint is violated. Units are whatever the caller
uses for the margins (metres from the env, millimetres after ReachAvoidDDPG's ``margin_scale``).

The discounted reach-avoid Bellman equation (Hsu et al., RSS 2021; VLTSafe App. 8.1.3) is

    V(s) = (1 - gamma) * min(l(s), g(s)) + gamma * min(g(s), max(l(s), max_a V(f(s, a))))

Which state's margins enter the target
--------------------------------------
The env's ``info`` describes the state it returns, s'. ReachAvoidDDPG therefore learns the
*post-decision* value ``Q(s, a) := V(s')`` with ``s' = f(s, a)``. Substituting it into the equation
above gives a backup that needs only the margins of s', which arrive with the transition:

    Q(s, a) = (1 - gamma) * min(l(s'), g(s')) + gamma * min(g(s'), max(l(s'), Q(s', mu(s'))))

The greedy policy is unchanged: the reference's ``Q(s, a)`` (margins of s) is a non-decreasing
function of ``V(s')`` for a fixed s, so both have the same ``argmax_a``. ``V(s)`` itself is one
backup away: ``state_value(l(s), g(s), Q(s, mu(s)))`` (used by the toy check). This choice makes
episode ends exact (below) and keeps the replay buffer free of cross-step bookkeeping.

Episode ends
------------
- ``terminated`` (success, violation, out of bounds): s' is treated as absorbing with constant
  margins. The fixed point of the equation at such a state is ``min(l(s'), g(s'))``, so the target
  is that value and no bootstrap is taken.
- truncated (time limit): s' is an ordinary state; the target bootstraps as usual.

Infinite margins
----------------
Margins may be ``+inf`` (no constraint active) or ``-inf``. ``min``/``max`` already treat them as
extended reals; the only traps are ``0 * inf`` (at ``gamma`` 0 or 1), which the function avoids by
dropping a term whose coefficient is zero. The result is then the exact extended-real value:
finite whenever ``q_next`` and at least one margin of the pair are finite and neither is ``-inf``.
NaN inputs propagate (they are rejected where margins enter the replay buffer).
"""
from __future__ import annotations

import torch


def _weighted_sum(gamma: float, running: torch.Tensor, future: torch.Tensor) -> torch.Tensor:
    """``(1 - gamma) * running + gamma * future`` without ``0 * inf``."""
    if gamma == 0.0:
        return running
    if gamma == 1.0:
        return future
    return (1.0 - gamma) * running + gamma * future


def state_value(l: torch.Tensor, g: torch.Tensor, q_next: torch.Tensor, gamma: float) -> torch.Tensor:
    """One discounted reach-avoid backup ``(1-γ)·min(l, g) + γ·min(g, max(l, q_next))``.

    :param l: target margin of the state being valued, positive inside the target.
    :param g: safety margin of that state, negative when violated.
    :param q_next: value of the successor under the policy.
    :param gamma: discount in [0, 1].
    :return: the backed-up value, broadcast over the inputs' shapes.
    """
    if not 0.0 <= gamma <= 1.0:
        raise ValueError(f"gamma must lie in [0, 1], got {gamma!r}")
    return _weighted_sum(gamma, torch.minimum(l, g), torch.minimum(g, torch.maximum(l, q_next)))


def reach_avoid_target(
    l_next: torch.Tensor,
    g_next: torch.Tensor,
    q_next: torch.Tensor,
    terminated: torch.Tensor,
    gamma: float,
) -> torch.Tensor:
    """Critic target for a batch of transitions (s, a, s'), margins of s' (see module docstring).

    :param l_next: target margin of s', shape (B, 1).
    :param g_next: safety margin of s', shape (B, 1).
    :param q_next: target critic's ``Q'(s', mu'(s'))``, shape (B, 1); ignored where terminated.
    :param terminated: 1.0 where s' ended the episode by termination (not by the time limit).
    :param gamma: discount in [0, 1].
    :return: targets, shape (B, 1).
    """
    # A terminated row may carry any q_next (even inf/NaN from an untrained net): replace it before
    # the arithmetic so that it cannot leak through the masked-out branch.
    done = terminated.bool()
    q_next = torch.where(done, torch.zeros_like(q_next), q_next)
    bootstrapped = state_value(l_next, g_next, q_next, gamma)
    return torch.where(done, torch.minimum(l_next, g_next), bootstrapped)
