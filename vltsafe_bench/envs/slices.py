"""One slice of a :class:`~vltsafe_bench.envs.vector.SlicedVectorEnv`: its envs stepped in one
process (:class:`EnvSlice`), and the pure helpers that split the envs into slices, batch a
slice's results, pack them for the pipe and join the slices' batches again.

Together they return what gymnasium's ``SyncVectorEnv`` returns for the same envs
(``tests/envs/test_vector.py`` compares them). This module starts no processes.
"""
from __future__ import annotations

from typing import Any, Callable, Sequence

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import concatenate, create_empty_array, iterate

__all__ = ["EnvSlice", "batch_infos", "concatenate_batches", "merge_batched_infos", "pack", "split_evenly",
           "unpack"]


# ------------------------------------------------------------------------------------------------
# pure helpers


def split_evenly(n_items: int, n_parts: int) -> list[slice]:
    """``n_parts`` contiguous slices covering ``range(n_items)``; sizes differ by at most one."""
    if n_parts < 1 or n_parts > n_items:
        raise ValueError(f"n_processes must be between 1 and the number of envs ({n_items}), got {n_parts}")
    bounds = np.linspace(0, n_items, n_parts + 1).round().astype(int)
    return [slice(int(a), int(b)) for a, b in zip(bounds[:-1], bounds[1:])]


class _InfoBatch:
    """gymnasium's own ``VectorEnv._add_info``, for a batch of ``num_envs`` envs (one slice)."""

    _add_info = gym.vector.VectorEnv._add_info

    def __init__(self, num_envs: int):
        self.num_envs = num_envs


def batch_infos(per_env_infos: Sequence[Sequence[dict]]) -> dict[str, Any]:
    """The infos of a few envs batched as ``SyncVectorEnv`` batches them; env ``i`` adds its dicts in order."""
    batch, infos = _InfoBatch(len(per_env_infos)), {}
    for i, env_infos in enumerate(per_env_infos):
        for info in env_infos:
            infos = batch._add_info(infos, info, i)
    return infos


def merge_batched_infos(parts: Sequence[tuple[int, dict]], num_envs: int) -> dict[str, Any]:
    """One info dict for ``num_envs`` envs from slices batched by :func:`batch_infos`.

    ``parts`` holds ``(offset of the slice's first env, its batched infos)`` in env order. The
    result equals batching every env's infos at once: each key takes the array type of the first
    slice that has it, rows of envs without the key hold gymnasium's fill (0, or None for
    objects), and ``"_key"`` masks mark the envs that have it. Like gymnasium's batching, it
    assumes that a key's values have one type across envs.
    """
    pieces: dict[str, list[tuple[int, Any, np.ndarray]]] = {}
    for offset, infos in parts:
        for key, value in infos.items():
            if f"_{key}" in infos:  # a data key; its mask is "_key" (a mask itself has no mask)
                pieces.setdefault(key, []).append((offset, value, infos[f"_{key}"]))
    merged: dict[str, Any] = {}
    for key, key_pieces in pieces.items():
        first = key_pieces[0][1]
        if _covers_every_env(key_pieces, num_envs):  # the common case: one plain concatenation
            merged[key] = np.concatenate([value for _, value, _ in key_pieces])
            merged[f"_{key}"] = np.ones(num_envs, np.bool_)
            continue
        mask = np.zeros(num_envs, dtype=np.bool_)
        if isinstance(first, dict):
            array = merge_batched_infos([(offset, value) for offset, value, _ in key_pieces], num_envs)
        elif first.dtype == object:
            array = np.full((num_envs, *first.shape[1:]), None, dtype=object)
        else:
            array = np.zeros((num_envs, *first.shape[1:]), dtype=first.dtype)
        for offset, value, part_mask in key_pieces:
            rows = np.flatnonzero(part_mask)
            mask[offset + rows] = True
            if not isinstance(array, dict):
                array[offset + rows] = value[rows]
        merged[key], merged[f"_{key}"] = array, mask
    return merged


def _covers_every_env(pieces: Sequence[tuple[int, Any, np.ndarray]], num_envs: int) -> bool:
    """Every env has the key, in arrays of one type: joining them is a concatenation."""
    first = pieces[0][1]
    if not isinstance(first, np.ndarray):
        return False
    covered = 0
    for _, value, mask in pieces:
        if not (isinstance(value, np.ndarray) and value.dtype == first.dtype and value.shape[1:] == first.shape[1:]):
            return False
        covered += np.count_nonzero(mask)  # much cheaper than mask.all() on a few elements
    return covered == num_envs


def pack(tree: Any) -> tuple:
    """A batch (nested dicts and tuples of arrays) as plain tuples of bytes and lists.

    Pickling a small numpy array costs ~15-20 us (its generic reduction), a bytes object well
    under 1 us; a slice's batch holds about 30 small arrays, so the worker sends them packed.
    """
    if isinstance(tree, dict):
        return ("dict", [(key, pack(value)) for key, value in tree.items()])
    if isinstance(tree, tuple):
        return ("tuple", [pack(value) for value in tree])
    if isinstance(tree, np.ndarray):
        if tree.dtype == object:
            if tree.ndim == 1:
                return ("objects", tree.tolist())
        else:
            return ("array", tree.dtype.str, tree.shape, tree.tobytes())
    return ("value", tree)


def unpack(packed: tuple) -> Any:
    """The batch that :func:`pack` packed (arrays come back read-only; joining copies them)."""
    kind = packed[0]
    if kind == "dict":
        return {key: unpack(value) for key, value in packed[1]}
    if kind == "tuple":
        return tuple(unpack(value) for value in packed[1])
    if kind == "array":
        return np.frombuffer(packed[3], dtype=np.dtype(packed[1])).reshape(packed[2])
    if kind == "objects":
        array = np.empty(len(packed[1]), dtype=object)
        for i, value in enumerate(packed[1]):  # one by one: a list of tuples would become 2-D
            array[i] = value
        return array
    return packed[1]


def concatenate_batches(space: gym.Space, batches: Sequence[Any]) -> Any:
    """Batches of ``space`` (one per slice, in order) joined into one batch."""
    if isinstance(space, gym.spaces.Dict):
        return {key: concatenate_batches(sub, [b[key] for b in batches]) for key, sub in space.spaces.items()}
    if isinstance(space, gym.spaces.Tuple):
        return tuple(concatenate_batches(sub, [b[i] for b in batches]) for i, sub in enumerate(space.spaces))
    if all(isinstance(b, np.ndarray) for b in batches):
        return np.concatenate(batches, axis=0)
    if all(isinstance(b, tuple) for b in batches):  # Text, Graph, Sequence...: a batch is a tuple of items
        return tuple(item for b in batches for item in b)
    items = [item for b in batches for item in iterate(space, b)]
    return concatenate(space, items, create_empty_array(space, len(items)))


# ------------------------------------------------------------------------------------------------
# one process's envs


class EnvSlice:
    """Some envs of the vector env, stepped in one process with ``SyncVectorEnv``'s autoreset.

    Each call returns the slice's results already batched (observations, rewards, terminations,
    truncations, infos), so that a worker sends a few arrays, not one pickled dict per env, and
    the batching runs in every process at once. The vector env only joins the slices.
    """

    def __init__(self, env_fns: Sequence[Callable[[], gym.Env]], autoreset_mode: AutoresetMode):
        self.envs = [fn() for fn in env_fns]
        self.autoreset_mode = autoreset_mode
        self.needs_reset = [False] * len(self.envs)
        self.observation_space = self.envs[0].observation_space

    def _batch_observations(self, observations: list) -> Any:
        out = create_empty_array(self.observation_space, len(observations))
        return concatenate(self.observation_space, observations, out)

    def reset(self, seeds: Sequence[int | None], options: dict | None) -> tuple[Any, dict]:
        self.needs_reset = [False] * len(self.envs)
        results = [env.reset(seed=seed, options=options) for env, seed in zip(self.envs, seeds)]
        return self._batch_observations([r[0] for r in results]), batch_infos([[r[1]] for r in results])

    def step(self, actions) -> tuple[Any, np.ndarray, np.ndarray, np.ndarray, dict]:
        results = []
        for i, (env, action) in enumerate(zip(self.envs, actions)):
            if self.autoreset_mode == AutoresetMode.NEXT_STEP and self.needs_reset[i]:
                observation, info = env.reset()
                results.append((observation, 0.0, False, False, [info]))
                self.needs_reset[i] = False
                continue
            observation, reward, terminated, truncated, info = env.step(action)
            infos = [info]
            if self.autoreset_mode == AutoresetMode.SAME_STEP and (terminated or truncated):
                infos = [{"final_obs": observation, "final_info": info}]
                observation, info = env.reset()
                infos.append(info)
            else:
                self.needs_reset[i] = bool(terminated or truncated)
            results.append((observation, reward, terminated, truncated, infos))
        return (self._batch_observations([r[0] for r in results]),
                np.array([r[1] for r in results], dtype=np.float64),
                np.array([r[2] for r in results], dtype=np.bool_),
                np.array([r[3] for r in results], dtype=np.bool_),
                batch_infos([r[4] for r in results]))

    def close(self) -> None:
        for env in self.envs:
            env.close()
