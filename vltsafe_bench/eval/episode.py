"""The one episode loop: a policy acting in an env from a seeded reset until the episode ends,
and its summary as an :class:`~vltsafe_bench.eval.records.EpisodeRecord` (:func:`run_episode`).

Evaluation (:func:`vltsafe_bench.eval.rollout.run_episode`), the demo, the specifier evaluation
and demonstration recording all roll episodes through :func:`play_episode`, so that they agree
on what an episode is: ``reset(seed, options)``, then ``policy.predict(obs, deterministic=True)``
and ``env.step`` until ``terminated`` or ``truncated`` (or ``max_steps`` steps, for an env made
without a ``TimeLimit``), and the outcome that :func:`episode_outcome` reads from the last step.
"""
from __future__ import annotations

import math
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from vltsafe_bench.eval.environments import env_version
from vltsafe_bench.eval.records import EpisodeRecord, software_versions

__all__ = ["Policy", "Step", "play_episode", "episode_outcome", "run_episode", "max_steps_of",
           "DEFAULT_MAX_STEPS"]

DEFAULT_MAX_STEPS = 300
"""Steps allowed when the env's spec names no ``max_episode_steps`` (the benchmark's limit)."""


class Policy(Protocol):
    """Anything with stable-baselines3's ``predict``: ``(obs, deterministic) -> (action, state)``."""

    def predict(self, observation: Any, deterministic: bool = True) -> tuple[Any, Any]: ...


@dataclass(frozen=True)
class Step:
    """What the env returned: after the reset (``index == 0``, no action) or after a step."""

    index: int
    """Steps taken so far (0 for the reset)."""
    obs: Any
    info: Mapping[str, Any]
    action: Any = None
    reward: float = 0.0
    terminated: bool = False
    truncated: bool = False

    @property
    def last(self) -> bool:
        return self.terminated or self.truncated


def max_steps_of(env) -> int:
    """The env spec's ``max_episode_steps``, else :data:`DEFAULT_MAX_STEPS`."""
    spec_steps = getattr(getattr(env, "spec", None), "max_episode_steps", None)
    return int(spec_steps) if spec_steps else DEFAULT_MAX_STEPS


def play_episode(env, policy: Policy, seed: int, options: Mapping[str, Any] | None = None,
                 max_steps: int | None = None) -> Iterator[Step]:
    """Yield the reset, then every step of ``policy`` until the episode ends.

    An episode that reaches ``max_steps`` (default: :func:`max_steps_of`) without ending stops
    there; its last :class:`Step` is then neither terminated nor truncated.
    """
    limit = max_steps_of(env) if max_steps is None else int(max_steps)
    # options only when given: a minimal env's reset may take the seed alone
    obs, info = env.reset(seed=int(seed)) if options is None else env.reset(seed=int(seed), options=dict(options))
    yield Step(0, obs, info)
    for index in range(1, limit + 1):
        action, _ = policy.predict(obs, deterministic=True)
        obs, reward, terminated, truncated, info = env.step(action)
        yield Step(index, obs, info, action, float(reward), bool(terminated), bool(truncated))
        if terminated or truncated:
            return


def episode_outcome(last: Step, where: str = "the env") -> str:
    """The outcome of an episode whose final step is ``last``: the env's terminal
    ``info["outcome"]``, or ``"timeout"`` for one cut off while still ``"running"``.

    Raises:
        RuntimeError: the env terminated the episode without a terminal outcome.
    """
    outcome = str(last.info["outcome"])
    if outcome != "running":
        return outcome
    if last.terminated:
        raise RuntimeError(f"{where} terminated the episode at step {last.index} with outcome 'running'; "
                           "a terminated episode must carry a terminal outcome")
    return "timeout"


def _as_float(value: Any) -> float:
    return float(np.asarray(value, dtype=np.float64))


def run_episode(env, policy: Policy, seed: int, max_steps: int | None = None,
                versions: Mapping[str, str] | None = None, env_id: str | None = None) -> EpisodeRecord:
    """Roll one episode from ``env.reset(seed=seed)`` and summarise it.

    The episode is :func:`~vltsafe_bench.eval.episode.play_episode`'s: ``max_steps`` guards envs
    made without a ``TimeLimit`` (reaching it counts as a timeout) and defaults to the env spec's
    ``max_episode_steps`` (300 in the benchmark).
    """
    versions = dict(versions or software_versions())
    env_id = env_id or getattr(getattr(env, "spec", None), "id", "unknown")

    steps = play_episode(env, policy, seed, max_steps=max_steps)
    last = next(steps)
    info = last.info
    min_g = _as_float(info["g_x"])
    violation_step: int | None = 0 if info.get("violated") else None
    violation_cause = str(info.get("violated") or "")
    target = str(info.get("target", ""))
    constraint_types = ";".join(map(str, info.get("constraint_types", ())))
    object_names = ";".join(map(str, info.get("object_names", ())))
    total_reward = 0.0
    total_cost = 0.0
    for last in steps:
        info = last.info
        total_reward += last.reward
        total_cost += float(info.get("cost", 0.0))
        g = _as_float(info["g_x"])
        min_g = g if math.isnan(g) else min(min_g, g)
        if violation_step is None and info.get("violated"):
            violation_step, violation_cause = last.index, str(info["violated"])
    outcome = episode_outcome(last, where=f"env {env_id} (seed {seed})")
    return EpisodeRecord(
        seed=int(seed), outcome=outcome, length=last.index, violation_step=violation_step,
        violation_cause=violation_cause, min_g_x=min_g, final_l_x=_as_float(info["l_x"]),
        episode_return=total_reward, cost=total_cost, target=target,
        constraint_types=constraint_types, object_names=object_names, env_id=env_id,
        env_version=env_version(env_id), package_version=versions["package"],
        mujoco_version=versions["mujoco"], torch_version=versions["torch"],
        gymnasium_version=versions["gymnasium"],
    )
