"""Periodic checks of a policy during training: many episodes, on worker processes, batched.

A check rolls ``episodes`` deterministic episodes with reset seeds ``seed_base + i`` (training
range, never the published bank) and reports SafeSucc and the other outcome rates with Wilson
95 % intervals. It must be cheap enough to run with ≥ 100 episodes every few tens of thousands
of env steps, so:

- the policy (an SB3 actor, a few hundred kB) is pickled once per check and sent to worker
  processes that stay alive across checks (they import torch and MuJoCo once);
- each worker steps a batch of envs in lockstep and calls the policy once per step on the
  whole batch: batch-1 forward passes of a transformer cost about as much as a batch of 16.

Episodes are the same as :func:`vltsafe_bench.eval.rollout.run_episode` would roll (same seeds,
same deterministic actions); only the bookkeeping is lighter.
"""
from __future__ import annotations

import multiprocessing
import pickle
import sys
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from typing import Any

import numpy as np

from vltsafe_bench.eval.metrics import outcome_counts, wilson_interval
from vltsafe_bench.processes import exit_with_parent

__all__ = ["PeriodicChecker", "roll_batch", "step_in_lockstep", "summarise_outcomes"]

BATCH_ENVS = 16
"""Envs stepped in lockstep per worker (more only adds memory: the forward pass is already cheap)."""


def summarise_outcomes(outcomes: Sequence[str], actions_at_bound: float) -> dict[str, Any]:
    """Outcome rates with Wilson 95 % intervals (``rates``, ``intervals``) for a list of outcomes."""
    n = len(outcomes)
    counts = outcome_counts(outcomes)
    return {
        "episodes": n,
        "counts": counts,
        "rates": {k: v / n for k, v in counts.items()},
        "intervals": {k: list(wilson_interval(v, n)) for k, v in counts.items()},
        "actions_at_bound": actions_at_bound,
    }


def step_in_lockstep(envs: list, seeds: Sequence[int], act: Callable[[Any, int], np.ndarray],
                     on_step: Callable[..., None] | None = None) -> tuple[list[dict], list[int]]:
    """One episode per reset seed on ``envs`` in lockstep: each env takes the next seed when its
    episode ends, and ``act(batch, n)`` gives the actions of all ``n`` running envs, ``(n, A)``,
    from one stacked batch of their observations (one forward pass instead of ``n``).
    ``on_step(episode, obs, action, next_obs, reward, terminated, truncated, info)`` sees every
    transition, ``episode`` being the seed's index.

    :return: each episode's last ``info`` and its length, in seed order.
    """
    queue = list(enumerate(seeds))
    last_infos: list[dict] = [{}] * len(seeds)
    lengths = [0] * len(seeds)
    running: dict[int, tuple[int, Any]] = {}  # env index -> (episode, observation)

    def start(env_index: int) -> None:
        if queue:
            episode, seed = queue.pop(0)
            running[env_index] = (episode, envs[env_index].reset(seed=int(seed))[0])

    for env_index in range(min(len(envs), len(seeds))):
        start(env_index)
    while running:
        order = sorted(running)
        actions = np.asarray(act(stack_observations([running[i][1] for i in order]), len(order)), dtype=np.float32)
        for env_index, action in zip(order, actions.reshape(len(order), -1)):
            episode, obs = running.pop(env_index)
            next_obs, reward, terminated, truncated, info = envs[env_index].step(action)
            lengths[episode] += 1
            if on_step is not None:
                on_step(episode, obs, action, next_obs, reward, terminated, truncated, info)
            if terminated or truncated:
                last_infos[episode] = info
                start(env_index)
            else:
                running[env_index] = (episode, next_obs)
    return last_infos, lengths


def roll_batch(envs: list, policy, seeds: Sequence[int]) -> tuple[list[str], list[int], float]:
    """Deterministic episodes of ``policy`` for ``seeds`` on ``envs`` (:func:`step_in_lockstep`).

    :return: outcomes and lengths in seed order, and the share of action entries at the bound.
    """
    from vltsafe_bench.algos.demo_losses import SATURATION_BOUND

    counted = {"at_bound": 0, "total": 0}

    def act(batch, n: int) -> np.ndarray:
        actions, _ = policy.predict(batch, deterministic=True)
        actions = np.asarray(actions, dtype=np.float32)
        counted["at_bound"] += int((np.abs(actions) > SATURATION_BOUND).sum())
        counted["total"] += actions.size
        return actions

    last_infos, lengths = step_in_lockstep(envs, seeds, act)
    outcomes = [str(info["outcome"]) for info in last_infos]
    outcomes = ["timeout" if outcome == "running" else outcome for outcome in outcomes]
    return outcomes, lengths, counted["at_bound"] / max(counted["total"], 1)


def stack_observations(observations: list) -> Any:
    """One batch from a list of observations (dicts key by key, arrays along a new first axis)."""
    if isinstance(observations[0], dict):
        return {key: np.stack([o[key] for o in observations]) for key in observations[0]}
    return np.stack(observations)


_WORKER: dict[str, Any] = {}


def _worker_init(env_spec, sys_path: list[str]) -> None:
    exit_with_parent()
    for entry in sys_path:
        if entry not in sys.path:
            sys.path.append(entry)
    import gymnasium as gym
    import torch

    torch.set_num_threads(1)
    _WORKER["envs"] = [gym.make(env_spec) for _ in range(BATCH_ENVS)]


def _worker_check(policy_blob: bytes, seeds: list[int]) -> tuple[list[str], list[int], float]:
    policy = pickle.loads(policy_blob)
    return roll_batch(_WORKER["envs"], policy, seeds)


class PeriodicChecker:
    """Runs checks of pickled policies on ``workers`` processes (started on the first check)."""

    def __init__(self, env_id: str, episodes: int, seed_base: int, workers: int = 2):
        from vltsafe_bench.eval.seeds import assert_not_training_seed

        if episodes < 1 or workers < 1:
            raise ValueError(f"episodes and workers must be >= 1, got {episodes} and {workers}")
        for seed in (seed_base, seed_base + episodes - 1):
            assert_not_training_seed(seed)
        self.env_id, self.episodes, self.seed_base, self.workers = env_id, episodes, seed_base, workers
        self._pool: ProcessPoolExecutor | None = None

    def check(self, policy) -> dict[str, Any]:
        """Roll the episodes with ``policy`` (picklable, SB3 ``predict``) and summarise them."""
        if self._pool is None:
            import gymnasium as gym

            # The spec, not the id: the workers then need no registration of their own (test envs).
            spec = gym.spec(self.env_id)
            self._pool = ProcessPoolExecutor(self.workers, mp_context=multiprocessing.get_context("spawn"),
                                             initializer=_worker_init, initargs=(spec, list(sys.path)))
        blob = pickle.dumps(policy)
        seeds = [self.seed_base + i for i in range(self.episodes)]
        chunks = [seeds[i::self.workers] for i in range(self.workers)]
        results = list(self._pool.map(_worker_check, [blob] * len(chunks), chunks))
        outcomes = [o for chunk_outcomes, _, _ in results for o in chunk_outcomes]
        lengths = [n for _, chunk_lengths, _ in results for n in chunk_lengths]
        shares = [share for _, _, share in results]
        summary = summarise_outcomes(outcomes, float(np.mean(shares)))
        summary["mean_length"] = float(np.mean(lengths))
        return summary

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None
