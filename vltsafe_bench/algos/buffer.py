"""Replay buffer that also stores the reach-avoid margins of each transition.

SB3's ``DictReplayBuffer`` with two more fields, filled from ``info["l_x"]`` and ``info["g_x"]``
of each step. Those describe s', the state the step returned (for a finished episode SB3 stores
``info["terminal_observation"]`` as s', and the step's info describes that same state), which is
what the post-decision backup of :mod:`vltsafe_bench.algos.backup` needs. Margins are stored in
the env's units (metres); scaling is the algorithm's business.

A transition may carry an expert's label for its state (``expert_actions``) and, for an actor
whose candidates are action chunks (``label_horizon`` > 1), the labels of the next
``label_horizon - 1`` states of its episode (``expert_future``; NaN past the episode's end).
"""
from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np
import torch as th
from stable_baselines3.common.buffers import DictReplayBuffer
from stable_baselines3.common.vec_env import VecNormalize

MARGIN_KEYS = ("l_x", "g_x")


class ReachAvoidReplayBufferSamples(NamedTuple):
    observations: dict[str, th.Tensor]
    actions: th.Tensor
    next_observations: dict[str, th.Tensor]
    dones: th.Tensor  # 1.0 where s' terminated the episode (time-limit truncations are 0.0)
    rewards: th.Tensor
    l_next: th.Tensor  # target margin of s', (B, 1)
    g_next: th.Tensor  # safety margin of s', (B, 1)
    expert_actions: th.Tensor  # an expert's action at s, (B, A); NaN where the row has no label
    expert_future: th.Tensor  # its labels of the next states of the episode, (B, F, A); NaN where none


def later_labels(labels: np.ndarray, lengths, steps: int) -> np.ndarray:
    """``(N, steps, A)``: for each of ``N`` rows of consecutive episodes (``lengths`` rows each, in
    order) the labels of the ``steps`` rows after it in its episode; NaN past the episode's end."""
    labels = np.asarray(labels, dtype=np.float32)
    out = np.full((len(labels), steps, labels.shape[1]), np.nan, dtype=np.float32)
    start = 0
    for length in lengths:
        for k in range(1, min(steps, length - 1) + 1):
            out[start : start + length - k, k - 1] = labels[start + k : start + length]
        start += length
    if start != len(labels):
        raise ValueError(f"the episode lengths add up to {start} rows, but {len(labels)} were given")
    return out


def margins_from_infos(infos: list[dict[str, Any]]) -> np.ndarray:
    """(n_envs, 2) float32 array of ``(l_x, g_x)`` read from a VecEnv step's infos.

    Raises ``ValueError`` when a key is missing or a margin is NaN (+-inf is allowed).
    """
    out = np.empty((len(infos), 2), dtype=np.float32)
    for i, info in enumerate(infos):
        for j, key in enumerate(MARGIN_KEYS):
            if key not in info:
                raise ValueError(
                    f"env {i}: info has no {key!r} (keys: {sorted(info)}); ReachAvoidDDPG needs "
                    f"the margins {MARGIN_KEYS} in every step's info"
                )
            out[i, j] = info[key]
    if np.isnan(out).any():
        raise ValueError(f"NaN margin in step infos: {out.tolist()} (columns {MARGIN_KEYS})")
    return out


class ReachAvoidReplayBuffer(DictReplayBuffer):
    """``DictReplayBuffer`` plus ``l_next``/``g_next`` (margins of s', metres) per transition."""

    def __init__(self, buffer_size: int, observation_space, action_space, *args, label_horizon: int = 1,
                 **kwargs):
        if label_horizon < 1:
            raise ValueError(f"label_horizon must be >= 1, got {label_horizon}")
        super().__init__(buffer_size, observation_space, action_space, *args, **kwargs)
        self.label_horizon = int(label_horizon)
        self.margins = np.zeros((self.buffer_size, self.n_envs, 2), dtype=np.float32)
        self.expert_actions = np.full((self.buffer_size, self.n_envs, self.action_dim), np.nan, dtype=np.float32)
        self.expert_future = np.full((self.buffer_size, self.n_envs, self.label_horizon - 1, self.action_dim),
                                     np.nan, dtype=np.float32)
        self.pending_expert_actions: np.ndarray | None = None
        """Set just before :meth:`add` to label that transition's state with an expert's action."""

    _ARRAYS = ("actions", "rewards", "dones", "timeouts", "margins", "expert_actions", "expert_future")
    _DICTS = ("observations", "next_observations")

    def __getstate__(self) -> dict:
        # A buffer that is not full pickles only its filled rows (SB3 pickles the whole
        # preallocated capacity: 2.6 GB for 1e6 token transitions, also for a nearly empty one).
        state = self.__dict__.copy()
        if not self.full:
            for key in self._ARRAYS:
                state[key] = state[key][: self.pos]
            for key in self._DICTS:
                state[key] = {k: v[: self.pos] for k, v in state[key].items()}
        return state

    def __setstate__(self, state: dict) -> None:
        if "expert_actions" not in state:  # a buffer saved before expert labels existed
            state["expert_actions"] = np.full_like(state["actions"], np.nan)
            state["pending_expert_actions"] = None
        if "expert_future" not in state:  # a buffer saved before action chunks existed
            state["label_horizon"] = 1
            state["expert_future"] = np.full((*state["actions"].shape[:2], 0, state["actions"].shape[2]), np.nan,
                                             dtype=np.float32)
        if not state["full"]:
            def grow(a: np.ndarray) -> np.ndarray:
                out = np.zeros((state["buffer_size"], *a.shape[1:]), dtype=a.dtype)
                out[: len(a)] = a
                return out

            for key in self._ARRAYS:
                state[key] = grow(state[key])
            for key in self._DICTS:
                state[key] = {k: grow(v) for k, v in state[key].items()}
        self.__dict__.update(state)

    @classmethod
    def from_transitions(cls, observation_space, action_space, observations: dict[str, np.ndarray],
                         next_observations: dict[str, np.ndarray], actions: np.ndarray, l_next: np.ndarray,
                         g_next: np.ndarray, terminated: np.ndarray, device="auto",
                         later_actions: np.ndarray | None = None) -> "ReachAvoidReplayBuffer":
        """A full buffer holding exactly these transitions (one env; rows are transitions).

        Rewards are stored as ``min(l_next, g_next)``, as the env would give them; a
        ``terminated`` row is a true episode end (never a time-limit truncation).
        ``later_actions`` (N, F, A): the demonstrator's actions of the next F steps of each
        row's episode (:func:`later_labels`), for an actor with action chunks of F + 1 steps.
        """
        n = len(actions)
        if n == 0:
            raise ValueError("no transitions given")
        horizon = 1 if later_actions is None else 1 + np.shape(later_actions)[1]
        buffer = cls(n, observation_space, action_space, device=device, n_envs=1, label_horizon=horizon)
        for key in buffer.observations:
            buffer.observations[key][:, 0] = observations[key]
            buffer.next_observations[key][:, 0] = next_observations[key]
        buffer.actions[:, 0] = actions
        buffer.expert_actions[:, 0] = actions  # the demonstrator's actions are its own labels
        if later_actions is not None:
            buffer.expert_future[:, 0] = later_actions
        buffer.margins[:, 0, 0], buffer.margins[:, 0, 1] = l_next, g_next
        buffer.rewards[:, 0] = np.minimum(l_next, g_next)
        buffer.dones[:, 0] = terminated
        buffer.timeouts[:, 0] = 0.0
        buffer.pos, buffer.full = 0, True
        return buffer

    def add(self, obs, next_obs, action, reward, done, infos) -> None:  # type: ignore[override]
        self.margins[self.pos] = margins_from_infos(infos)  # before super() moves pos on
        labels, self.pending_expert_actions = self.pending_expert_actions, None
        self.expert_actions[self.pos] = np.nan if labels is None else labels
        self.expert_future[self.pos] = np.nan  # filled in later by label_earlier_rows, if at all
        super().add(obs, next_obs, action, reward, done, infos)

    @property
    def last_row(self) -> int:
        """The row that the last :meth:`add` wrote."""
        return (self.pos - 1) % self.buffer_size

    def label_earlier_rows(self, rows, label) -> None:
        """Give ``label`` (the expert's action at the state after ``rows[-1]``) to the earlier rows
        of the same episode as their label ``k + 1`` steps on: ``rows[-1 - k]`` (most recent last,
        at most ``label_horizon - 1`` of them; a one-env buffer)."""
        if self.label_horizon == 1:
            return
        recent = list(rows)[-(self.label_horizon - 1):]
        for k, row in enumerate(reversed(recent)):
            self.expert_future[row, 0, k] = label

    def _get_samples(  # type: ignore[override]
        self, batch_inds: np.ndarray, env: VecNormalize | None = None
    ) -> ReachAvoidReplayBufferSamples:
        if env is not None:
            raise ValueError("ReachAvoidReplayBuffer does not support VecNormalize: margins are not rewards")
        env_indices = np.random.randint(0, high=self.n_envs, size=(len(batch_inds),))
        margins = self.margins[batch_inds, env_indices]
        terminated = self.dones[batch_inds, env_indices] * (1 - self.timeouts[batch_inds, env_indices])
        return ReachAvoidReplayBufferSamples(
            observations={k: self.to_torch(v[batch_inds, env_indices]) for k, v in self.observations.items()},
            actions=self.to_torch(self.actions[batch_inds, env_indices]),
            next_observations={
                k: self.to_torch(v[batch_inds, env_indices]) for k, v in self.next_observations.items()
            },
            dones=self.to_torch(terminated).reshape(-1, 1),
            rewards=self.to_torch(self.rewards[batch_inds, env_indices]).reshape(-1, 1),
            l_next=self.to_torch(margins[:, 0]).reshape(-1, 1),
            g_next=self.to_torch(margins[:, 1]).reshape(-1, 1),
            expert_actions=self.to_torch(self.expert_actions[batch_inds, env_indices]),
            expert_future=self.to_torch(self.expert_future[batch_inds, env_indices]),
        )
