"""Relabelling rounds (DAgger) between behaviour cloning and the critic's pre-training.

A cloned actor soon meets states its demonstrator never visited, and its errors there compound:
on its own rollouts its squared action error was 10-20x its error on the demonstrations.
DAgger (Ross et al., 2011) closes that gap cheaply: each round rolls the current actor on fresh
training-range scenes, labels every state it visits with the demonstrator's action, stores the
labelled transitions (with their margins) in the run's replay buffer, and then clones the labels
on batches drawn partly from the demonstrations and partly from those rollouts. The stored
transitions stay in the buffer, so the critic's pre-training and the first RL updates see the
learner's own successes and failures as well as the demonstrator's.

For an actor whose candidates are action chunks (the buffer's ``label_horizon`` > 1), each
stored transition also gets the labels of the next states of its episode, as they come.

With ``dagger_average_rounds`` the actor that leaves the rounds is the mean of the last rounds'
actors (:func:`mean_parameters`): each round moves the actor by a few cloning steps on a new
batch of its own states, and its SafeSucc moves with it by several points from one round to the
next; the mean of such nearby actors along one path is a policy too, meant as a steadier one
(for VLTSafe it was worse than the last round's actor: the preset's notes).

With ``dagger_retry_share`` a round also re-rolls the scenes that the previous round's fresh
rollouts failed (each once, with the actor one round further on): more of the data comes from the
scenes the actor has not yet learned.
"""
from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from vltsafe_bench.eval.periodic import step_in_lockstep

__all__ = ["DAGGER_SEED_RANGE", "JOINT_DRAW_ROUNDS", "ROLLOUT_ENVS", "RoundResult", "dagger_seeds", "unused_draw",
           "round_seeds", "failed_fresh_seeds", "noisy_actions", "store_transition", "take_own_actions_as_labels",
           "label_rollouts", "dagger_round",
           "mean_parameters"]

DAGGER_SEED_RANGE = (200_000, 900_000)
"""Reset seeds of the relabelling rollouts: training range, above the demonstrations' seeds
(``DEMO_SEED_BASE + i``) and below the periodic checks' (``EVAL_SEED_BASE + i``)."""


@dataclass(frozen=True)
class RoundResult:
    """One relabelling round: its rollouts' outcomes and the cloning that followed."""

    round: int
    episodes: int
    success_rate: float
    """SafeSucc of the round's rollouts (the actor before this round's cloning, with its noise)."""
    states: int
    cloning_loss: float
    """Mean cloning loss of the round's last 100 steps."""
    retried: int = 0
    """Episodes that re-rolled a scene the previous round failed (the first ones of the round)."""
    failed_fresh: tuple[int, ...] = ()
    """Reset seeds of the round's fresh scenes whose rollout was no success: the next round's retries."""


JOINT_DRAW_ROUNDS = 12
"""Rounds whose scenes are drawn in one go (as every recipe of up to 12 rounds has them); the
rounds after them are drawn one at a time, so that a run with more rounds repeats the first 12 of
a 12-round run and can go on from its checkpoint."""


def dagger_seeds(run_seed: int, rounds: int, episodes: int) -> np.ndarray:
    """``(rounds, episodes)`` distinct reset seeds for a run's rollouts, drawn from
    :data:`DAGGER_SEED_RANGE` by the run seed (another run seed sees other scenes). The first
    :data:`JOINT_DRAW_ROUNDS` rows do not depend on ``rounds`` beyond them."""
    low, high = DAGGER_SEED_RANGE
    if rounds * episodes > high - low:
        raise ValueError(f"{rounds} rounds of {episodes} episodes need more seeds than {DAGGER_SEED_RANGE} holds")
    joint = min(rounds, JOINT_DRAW_ROUNDS)
    drawn = np.random.default_rng([run_seed, 0xDA66E2]).choice(high - low, size=joint * episodes, replace=False)
    rows, used = [drawn.reshape(joint, episodes)], set(drawn.tolist())
    for index in range(joint, rounds):
        row = unused_draw(np.random.default_rng([run_seed, 0xDA66E2, index]), high - low, episodes, used)
        used.update(row.tolist())
        rows.append(row[None])
    return low + np.concatenate(rows)


def unused_draw(rng: np.random.Generator, population: int, size: int, used: set[int]) -> np.ndarray:
    """``size`` distinct integers of ``range(population)`` outside ``used``, in the order ``rng``
    draws them (a draw that meets ``used`` or an earlier draw is replaced by further draws)."""
    kept: list[int] = []
    while len(kept) < size:
        taken = used.union(kept)  # one draw is distinct in itself; earlier draws are excluded here
        kept += [value for value in rng.choice(population, size=size, replace=False).tolist() if value not in taken]
    return np.asarray(kept[:size], dtype=np.int64)


def round_seeds(fresh: np.ndarray, retries: Sequence[int], retry_share: float) -> tuple[np.ndarray, int]:
    """A round's reset seeds: up to ``retry_share`` of ``len(fresh)`` scenes from ``retries`` first,
    then fresh ones up to the round's size. Returns the seeds and how many are retries."""
    retried = min(len(retries), int(retry_share * len(fresh)))
    seeds = np.concatenate([np.asarray(retries[:retried], dtype=fresh.dtype), fresh[: len(fresh) - retried]])
    return seeds, retried


def failed_fresh_seeds(seeds: Sequence[int], outcomes: Sequence[str], retried: int) -> tuple[int, ...]:
    """The seeds after the first ``retried`` (the fresh scenes) whose outcome is no success; a
    retried scene is not retried again (it may be one the demonstrator cannot solve either)."""
    return tuple(int(seed) for seed, outcome in zip(seeds[retried:], outcomes[retried:]) if outcome != "success")


def noisy_actions(actions: np.ndarray, noise: float, rng: np.random.Generator, low, high) -> np.ndarray:
    """``actions`` plus Gaussian noise of std ``noise``, clipped to the action bounds: the rounds'
    exploration around the deterministic actor."""
    return np.clip(actions + noise * rng.standard_normal(actions.shape), low, high)


def store_transition(buffer, obs: dict, next_obs: dict, action: np.ndarray, reward: float, terminated: bool,
                     truncated: bool, info: dict[str, Any], label: np.ndarray) -> None:
    """Add one transition of a single (unvectorised) env to a one-env replay buffer, its state
    labelled with ``label``. A time-limit end is stored as SB3's VecEnv reports it (done, and
    ``TimeLimit.truncated`` in the info), so that the backup bootstraps through it."""
    info = dict(info)
    if truncated and not terminated:
        info["TimeLimit.truncated"] = True
    buffer.pending_expert_actions = np.asarray(label, dtype=np.float32).reshape(1, -1)
    buffer.add({k: np.asarray(v)[None] for k, v in obs.items()}, {k: np.asarray(v)[None] for k, v in next_obs.items()},
               np.asarray(action, dtype=np.float32).reshape(1, -1), np.array([reward], dtype=np.float32),
               np.array([terminated or truncated]), [info])


ROLLOUT_ENVS = 16
"""Envs a round rolls side by side: the actor acts on all of them in one batched forward pass
(one observation at a time, its call overhead was about half of a round's time)."""


def take_own_actions_as_labels(buffer, rows: Sequence[int]) -> None:
    """Label the states of ``rows`` (one episode of a one-env buffer) with the actions taken there:
    self-imitation of a rollout that succeeded, noise included (the noise that worked is kept)."""
    index = np.asarray(rows, dtype=int)
    buffer.expert_actions[index, 0] = buffer.actions[index, 0]


def label_rollouts(envs, policy, expert, seeds, noise: float, rng: np.random.Generator,
                   buffer, success_labels: bool = False) -> tuple[list[str], int]:
    """Roll ``policy`` (deterministic, plus Gaussian ``noise`` on its actions) once from each reset
    seed; store every transition in ``buffer`` labelled with ``expert``'s action for its state.

    ``envs`` is one env or a list of them, stepped in lockstep (:func:`step_in_lockstep`: the policy
    acts on all running ones in one batch). Returns the episodes' ``info["outcome"]`` (in the order
    of ``seeds``) and the number of transitions stored. A buffer with ``label_horizon`` > 1 also
    gets each state's label as the later label of the episode's previous transitions. With
    ``success_labels`` the states of an episode that ends in success are labelled with the actions
    it took instead (:func:`take_own_actions_as_labels`; not for action chunks)."""
    envs = list(envs) if isinstance(envs, (list, tuple)) else [envs]
    low, high = envs[0].action_space.low, envs[0].action_space.high
    horizon = getattr(buffer, "label_horizon", 1)
    if success_labels and horizon > 1:
        raise ValueError(f"success_labels takes one-step labels only; this buffer's label_horizon is {horizon}")
    recent_rows: dict[int, deque[int]] = {}  # episode -> its last rows in the buffer, most recent last
    episode_rows: dict[int, list[int]] = {}  # episode -> all its rows, kept only for success_labels

    def act(batch, n: int) -> np.ndarray:
        actions = np.asarray(policy.predict(batch, deterministic=True)[0]).reshape(n, -1)
        return noisy_actions(actions, noise, rng, low, high)

    def store(episode, obs, action, next_obs, reward, terminated, truncated, info) -> None:
        label, _ = expert.predict(obs, deterministic=True)
        store_transition(buffer, obs, next_obs, action, float(reward), terminated, truncated, info, label)
        if horizon > 1:
            rows = recent_rows.setdefault(episode, deque(maxlen=horizon - 1))
            buffer.label_earlier_rows(rows, label)  # this state's label is a later one of theirs
            rows.append(buffer.last_row)
            if terminated or truncated:
                del recent_rows[episode]
        if success_labels:
            episode_rows.setdefault(episode, []).append(buffer.last_row)
            if terminated or truncated:
                taken = episode_rows.pop(episode)
                if info.get("outcome") == "success":
                    take_own_actions_as_labels(buffer, taken)

    last_infos, lengths = step_in_lockstep(envs, seeds, act, store)
    return [str(info.get("outcome")) for info in last_infos], sum(lengths)


def dagger_round(model, envs, expert, index: int, seeds, cloning_steps: int, batch_size: int, demo_share: float,
                 noise: float, rng: np.random.Generator, retried: int = 0,
                 success_labels: bool = False) -> RoundResult:
    """One round: relabelled rollouts (on ``envs``, one env or a list) into ``model.replay_buffer``,
    then ``cloning_steps`` of :meth:`~vltsafe_bench.algos.ReachAvoidDDPG.clone_step`. The first
    ``retried`` of ``seeds`` are retries (:func:`round_seeds`); ``success_labels``: see
    :func:`label_rollouts`."""
    model.policy.set_training_mode(False)
    outcomes, stored = label_rollouts(envs, model.policy, expert, seeds, noise, rng, model.replay_buffer,
                                      success_labels)
    losses = [model.clone_step(batch_size, demo_share) for _ in range(cloning_steps)]
    return RoundResult(round=index, episodes=len(outcomes), success_rate=outcomes.count("success") / len(outcomes),
                       states=stored, cloning_loss=float(np.mean(losses[-100:])) if losses else float("nan"),
                       retried=retried, failed_fresh=failed_fresh_seeds(seeds, outcomes, retried))


def mean_parameters(states: Sequence[dict]) -> dict:
    """The parameter-wise mean of state dicts of one network (tensors under the same keys);
    entries that are not floating-point tensors (counters) are the first state's."""
    import torch

    if not states:
        raise ValueError("mean_parameters needs at least one state dict")
    keys = set(states[0])
    for state in states[1:]:
        if set(state) != keys:
            raise ValueError(f"the state dicts hold different entries: {sorted(keys ^ set(state))}")
    return {key: torch.stack([state[key] for state in states]).mean(dim=0)
            if torch.is_tensor(value) and value.is_floating_point() else value
            for key, value in states[0].items()}
