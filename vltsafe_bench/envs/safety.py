"""Safe-RL interfaces: the Safety-Gymnasium step API, a cost-penalised reward, named violations.

Constrained-RL code (Safety-Gymnasium, OmniSafe) learns from a per-step cost beside the reward.
The benchmark env reports it as ``info["cost"]`` (1.0 on a step whose safety margin ``g_x`` is
negative); made with ``on_violation="continue"`` it keeps going after a violation, so an episode
can hold many costly steps. This module only repackages that:

- :class:`SafetyGymnasiumWrapper`: ``step`` returns ``(obs, reward, cost, terminated, truncated,
  info)`` as Safety-Gymnasium's envs do; ``reset`` is unchanged. It is not a Gymnasium env any
  more (``check_env`` expects 5-tuples), so check the env it wraps.
- :func:`make_safety_env`: ``gym.make`` with ``on_violation="continue"``, wrapped.
- :class:`CostPenaltyWrapper`: reward ``r − λ·cost``, the simplest way to make a stock
  algorithm (SB3's SAC, PPO) cost-aware; ``examples/train_cost_penalty.py`` trains one.
- :func:`violations`: which constraints a step violates, and by how much, from its info.

    env = make_safety_env("VLTSafe/RandomConst-N6-v0")
    obs, info = env.reset(seed=0)
    obs, reward, cost, terminated, truncated, info = env.step(env.action_space.sample())

Nothing here imports MuJoCo: the wrappers only read ``info``.
"""
from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import gymnasium as gym

__all__ = ["SafetyGymnasiumWrapper", "CostPenaltyWrapper", "make_safety_env", "violations"]


class SafetyGymnasiumWrapper(gym.Wrapper):
    """Safety-Gymnasium's step API: ``(obs, reward, cost, terminated, truncated, info)``.

    ``cost = float(info["cost"])``; everything else is the wrapped env's own step, unchanged
    (``info`` still holds ``cost`` and the violation keys). Wrap an env made with
    ``on_violation="continue"`` for a cost on every violating step; under the default protocol
    the first violation ends the episode, so an episode's costs sum to 0 or 1.
    """

    def step(self, action):  # type: ignore[override] - six values, by design
        observation, reward, terminated, truncated, info = self.env.step(action)
        return observation, reward, float(info["cost"]), terminated, truncated, info


class CostPenaltyWrapper(gym.Wrapper):
    """Reward ``reward − penalty · info["cost"]``; a Gymnasium env, for stock RL algorithms.

    Args:
        env: an env whose info has ``cost`` (per step, 0 or 1).
        penalty: λ ≥ 0, in reward units per unit of cost. The env's reward ``min(l_x, g_x)`` is
            in metres and rarely below −1 per step, so λ ≈ 0.1–1 weighs a violating step like
            a large margin deficit.
    """

    def __init__(self, env: gym.Env, penalty: float):
        if not (isinstance(penalty, (int, float)) and math.isfinite(penalty) and penalty >= 0):
            raise ValueError(f"penalty must be a finite number >= 0, got {penalty!r}")
        super().__init__(env)
        self.penalty = float(penalty)

    def step(self, action):
        observation, reward, terminated, truncated, info = self.env.step(action)
        return observation, float(reward) - self.penalty * float(info["cost"]), terminated, truncated, info


def make_safety_env(env_id: str = "VLTSafe/RandomConst-N6-v0", **kwargs: Any) -> SafetyGymnasiumWrapper:
    """``gym.make(env_id, on_violation="continue", **kwargs)`` in a :class:`SafetyGymnasiumWrapper`.

    ``kwargs`` may set ``on_violation="terminate"`` to get the benchmark protocol instead.
    """
    kwargs.setdefault("on_violation", "continue")
    return SafetyGymnasiumWrapper(gym.make(env_id, **kwargs))


def violations(info: Mapping[str, Any]) -> dict[str, float]:
    """The constraints one step violates: ``"stack"`` and object names → amount (> 0).

    Amounts are the env's ``violation_stack`` and ``violation_objects`` (m; m/s of excess
    relative speed for a ``soft_contact`` object), in the order stack, then slot order. Empty
    on a step that violates nothing.
    """
    out = {"stack": float(info["violation_stack"])} if info["violation_stack"] > 0 else {}
    for name, amount in zip(info["object_names"], info["violation_objects"]):
        if amount > 0:
            out[name] = float(amount)
    return out
