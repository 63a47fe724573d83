"""A vector env that splits its envs between this process and worker processes, a slice each.

Gymnasium's ``AsyncVectorEnv`` gives every env its own process, exchanges one message per env
per step, and leaves the calling process idle while the workers step. On the project's 2-core
VM one env step takes about 1.3 ms, and each exchange with a sleeping worker adds about 1 ms
(the parent's per-env work and the wake-up of an idle virtual CPU; scripts/bench_env.py), so
two worker processes gave only 1.3-1.7x one.

:class:`SlicedVectorEnv` instead

- steps the first slice of envs in the calling process while the workers step theirs, so
  ``n_processes=2`` uses exactly two processes for two cores;
- sends one message per worker per step, however many envs the slice holds.

Waiting processes block; they do not spin. Polling for the next message looked like a way to
skip the VM's ~0.4 ms wake-up, but here a spinning process slows the other one's work: in a
ping-pong of 2.5 ms pure-Python jobs, two processes ran 1.1-1.5x one when the waiter spun and
1.6-1.75x when it blocked (measured).

Semantics are those of one :class:`gymnasium.vector.SyncVectorEnv` over all the envs: the same
observations, rewards, terminations, infos (``"_key"`` masks included) and autoreset mode
(``NEXT_STEP`` or ``SAME_STEP``; ``DISABLED`` needs partial resets, which this class does not
offer); ``reset(seed=s)`` seeds env ``i`` with ``s + i``. ``tests/test_vector.py`` checks this
against a ``SyncVectorEnv`` of the same envs.

    envs = SlicedVectorEnv([lambda: gym.make("VLTSafe/RandomConst-N6-v0")] * 16, n_processes=2)

Many envs per process pay off: the ~1 ms exchange is paid once per slice, so 16 envs on two
processes ran 1.49-1.70x as fast as on one, 2 envs only 1.3x (scripts/bench_env.py).
"""
from __future__ import annotations

import multiprocessing as mp
import traceback
from typing import Any, Callable, Sequence

import cloudpickle
import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import batch_space, concatenate, create_empty_array

__all__ = ["EnvSlice", "SlicedVectorEnv", "split_evenly"]

SUPPORTED_AUTORESET = (AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP)


# ------------------------------------------------------------------------------------------------
# pure helpers


def split_evenly(n_items: int, n_parts: int) -> list[slice]:
    """``n_parts`` contiguous slices covering ``range(n_items)``; sizes differ by at most one."""
    if n_parts < 1 or n_parts > n_items:
        raise ValueError(f"n_processes must be between 1 and the number of envs ({n_items}), got {n_parts}")
    bounds = np.linspace(0, n_items, n_parts + 1).round().astype(int)
    return [slice(int(a), int(b)) for a, b in zip(bounds[:-1], bounds[1:])]


# ------------------------------------------------------------------------------------------------
# one process's envs


class EnvSlice:
    """Some envs of the vector env, stepped in one process with ``SyncVectorEnv``'s autoreset.

    Results stay per env (observation, reward, terminated, truncated and the info dicts in the
    order ``SyncVectorEnv`` would add them), so that the vector env batches every slice's
    results once, in one place, exactly as ``SyncVectorEnv`` does.
    """

    def __init__(self, env_fns: Sequence[Callable[[], gym.Env]], autoreset_mode: AutoresetMode):
        self.envs = [fn() for fn in env_fns]
        self.autoreset_mode = autoreset_mode
        self.needs_reset = [False] * len(self.envs)

    def reset(self, seeds: Sequence[int | None], options: dict | None) -> list[tuple]:
        self.needs_reset = [False] * len(self.envs)
        return [env.reset(seed=seed, options=options) for env, seed in zip(self.envs, seeds)]

    def step(self, actions) -> list[tuple]:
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
        return results

    def close(self) -> None:
        for env in self.envs:
            env.close()


# ------------------------------------------------------------------------------------------------
# worker


def _worker(conn, pickled_fns: bytes, autoreset_mode: AutoresetMode) -> None:
    envs = None
    try:
        envs = EnvSlice(cloudpickle.loads(pickled_fns), autoreset_mode)
        conn.send(("ok", (envs.envs[0].observation_space, envs.envs[0].action_space)))
        while True:
            command, payload = conn.recv()
            if command == "step":
                conn.send(("ok", envs.step(payload)))
            elif command == "reset":
                conn.send(("ok", envs.reset(*payload)))
            elif command == "close":
                conn.send(("ok", None))
                break
            else:
                raise ValueError(f"unknown worker command {command!r}")
    except (KeyboardInterrupt, EOFError):
        pass
    except Exception:  # reported to the parent, which raises it
        conn.send(("error", traceback.format_exc()))
    finally:
        if envs is not None:
            envs.close()
        conn.close()


# ------------------------------------------------------------------------------------------------
# the vector env


class SlicedVectorEnv(gym.vector.VectorEnv):
    """``num_envs = len(env_fns)`` envs split into ``n_processes`` contiguous slices.

    The first slice is stepped in the calling process, each other slice by a worker process.

    Args:
        env_fns: functions that each create one env (all with the same spaces).
        n_processes: processes that step envs, the calling one included (1 to ``len(env_fns)``;
            1 steps every env here, like ``SyncVectorEnv``). Default 2, the project machine's cores.
        autoreset_mode: ``NEXT_STEP`` (default) or ``SAME_STEP``, as for gymnasium's vector envs.
        context: multiprocessing start method (``None``: the platform's default).
    """

    def __init__(
        self,
        env_fns: Sequence[Callable[[], gym.Env]],
        n_processes: int = 2,
        autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
        context: str | None = None,
    ):
        env_fns = list(env_fns)
        if not env_fns:
            raise ValueError("env_fns is empty: give at least one env factory")
        self.slices = split_evenly(len(env_fns), n_processes)
        self.sizes = [s.stop - s.start for s in self.slices]
        self.num_envs = len(env_fns)
        self.autoreset_mode = AutoresetMode(autoreset_mode)
        if self.autoreset_mode not in SUPPORTED_AUTORESET:
            raise ValueError(f"autoreset_mode {self.autoreset_mode.value!r} is not supported; choose one of "
                             f"{[m.value for m in SUPPORTED_AUTORESET]}")
        self.closed = False
        ctx = mp.get_context(context)
        self._conns, self._processes = [], []
        for part in self.slices[1:]:  # workers first: they need not inherit this process's envs
            parent, child = ctx.Pipe()
            process = ctx.Process(target=_worker, daemon=True,
                                  args=(child, cloudpickle.dumps(env_fns[part]), self.autoreset_mode))
            process.start()
            child.close()
            self._conns.append(parent)
            self._processes.append(process)
        try:
            self._local = EnvSlice(env_fns[self.slices[0]], self.autoreset_mode)
        except Exception:
            self.close(terminate=True)
            raise
        self.single_observation_space = self._local.envs[0].observation_space
        self.single_action_space = self._local.envs[0].action_space
        for part, spaces in zip(self.slices[1:], self._receive_all()):  # the workers' envs are built
            if spaces != (self.single_observation_space, self.single_action_space):
                self.close()
                raise ValueError(f"envs {part.start}-{part.stop - 1} have other spaces than env 0: {spaces}")
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.metadata = {**self._local.envs[0].metadata, "autoreset_mode": self.autoreset_mode}
        self.render_mode = None

    def _receive_all(self) -> list[Any]:
        results, error = [], None
        for index, conn in enumerate(self._conns, start=1):
            try:
                status, payload = conn.recv()
            except EOFError:
                status, payload = "error", "the worker process died without a message"
            if status == "error" and error is None:
                part = self.slices[index]
                error = f"worker for envs {part.start}-{part.stop - 1} failed:\n{payload}"
            results.append(payload)
        if error is not None:
            self.close(terminate=True)
            raise RuntimeError(error)
        return results

    def reset(self, *, seed: int | Sequence[int | None] | None = None, options: dict | None = None):
        if seed is None:
            seeds = [None] * self.num_envs
        elif isinstance(seed, (int, np.integer)):
            seeds = [int(seed) + i for i in range(self.num_envs)]
        else:
            seeds = list(seed)
            if len(seeds) != self.num_envs:
                raise ValueError(f"got {len(seeds)} seeds for {self.num_envs} envs")
        for conn, part in zip(self._conns, self.slices[1:]):
            conn.send(("reset", (seeds[part], options)))
        results = self._local.reset(seeds[self.slices[0]], options)
        for worker_results in self._receive_all():
            results.extend(worker_results)
        infos: dict[str, Any] = {}
        for i, (_, info) in enumerate(results):
            infos = self._add_info(infos, info, i)
        return self._batch_observations([r[0] for r in results]), infos

    def step(self, actions):
        actions = np.asarray(actions)
        if len(actions) != self.num_envs:
            raise ValueError(f"got {len(actions)} actions for {self.num_envs} envs")
        for conn, part in zip(self._conns, self.slices[1:]):
            conn.send(("step", actions[part]))
        results = self._local.step(actions[self.slices[0]])
        for worker_results in self._receive_all():
            results.extend(worker_results)
        infos: dict[str, Any] = {}
        for i, result in enumerate(results):
            for info in result[4]:
                infos = self._add_info(infos, info, i)
        rewards = np.array([r[1] for r in results], dtype=np.float64)
        terminations = np.array([r[2] for r in results], dtype=np.bool_)
        truncations = np.array([r[3] for r in results], dtype=np.bool_)
        return self._batch_observations([r[0] for r in results]), rewards, terminations, truncations, infos

    def _batch_observations(self, observations: list) -> Any:
        out = create_empty_array(self.single_observation_space, self.num_envs)
        return concatenate(self.single_observation_space, observations, out)

    def close_extras(self, terminate: bool = False, **kwargs) -> None:
        for conn in self._conns:
            if not terminate:
                try:
                    conn.send(("close", None))
                    conn.recv()
                except (BrokenPipeError, EOFError, OSError):
                    pass
            conn.close()
        for process in self._processes:
            process.join(timeout=5)
            if process.is_alive():
                process.terminate()
                process.join()
        if getattr(self, "_local", None) is not None:
            self._local.close()

    def close(self, **kwargs) -> None:
        if self.closed:
            return
        self.close_extras(**kwargs)
        self.closed = True
