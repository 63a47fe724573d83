"""A vector env that splits its envs between this process and worker processes, a slice each.

Gymnasium's ``AsyncVectorEnv`` gives every env its own process, exchanges one message per env
per step, and leaves the calling process idle while the workers step. On the project's 2-core
VM one env step takes about 1.3 ms, and each exchange with a sleeping worker adds about 1 ms
(the parent's per-env work and the wake-up of an idle virtual CPU; scripts/bench_env.py), so
two worker processes gave only 1.3-1.7x one.

:class:`SlicedVectorEnv` instead

- steps the first slice of envs in the calling process while the workers step theirs, so
  ``n_processes=2`` uses exactly two processes for two cores;
- sends one message per worker per step, however many envs the slice holds;
- batches each slice's results in its own process, in parallel (gymnasium's ``_add_info``
  costs ~25 us per env), and sends them packed as bytes and lists (:func:`pack`), because
  pickling a small numpy array costs ~15-20 us and a slice's batch holds about 30 of them. The
  calling process only joins the slices (:func:`merge_batched_infos`).

What one slice does in its process (:class:`EnvSlice`, the batching and packing helpers) is in
:mod:`vltsafe_bench.envs.slices`, re-exported here; this module holds the processes and pipes.

Waiting processes block; they do not spin. Polling for the next message looked like a way to
skip the VM's ~0.4 ms wake-up, but here a spinning process slows the other one's work: in a
ping-pong of 2.5 ms pure-Python jobs, two processes ran 1.1-1.5x one when the waiter spun and
1.6-1.75x when it blocked (measured).

Semantics are those of one :class:`gymnasium.vector.SyncVectorEnv` over all the envs: the same
observations, rewards, terminations, infos (``"_key"`` masks included) and autoreset mode
(``NEXT_STEP`` or ``SAME_STEP``; ``DISABLED`` needs partial resets, which this class does not
offer); ``reset(seed=s)`` seeds env ``i`` with ``s + i``. ``tests/envs/test_vector.py`` checks this
against a ``SyncVectorEnv`` of the same envs.

    envs = SlicedVectorEnv([lambda: gym.make("VLTSafe/RandomConst-N6-v0")] * 16, n_processes=2)

Errors never leave a reply behind for a later call: every worker's reply is read before a call
returns or raises. Actions that no env could step (a wrong count or shape, NaN or infinite
entries) are refused before any env steps, and the vector env goes on as if the call had not
happened. An env that raises during ``step`` or ``reset`` (here or in a worker) leaves the envs
out of step, so the error is raised and ``step`` is refused until ``reset`` succeeds. A worker
that dies closes the vector env: every later call raises, saying why. Workers end within
0.2 s of a killed parent (:mod:`vltsafe_bench.processes`).

Many envs per process pay off: the ~1 ms exchange is paid once per slice, so 16 envs on two
processes ran 1.40-1.70x as fast as on one (as fast as two independent processes with 8 envs
each, at the same moment), 2 envs 0.9-1.3x (scripts/bench_env.py).
"""
from __future__ import annotations

import multiprocessing as mp
import traceback
from typing import Any, Callable, Sequence

import cloudpickle
import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import batch_space

from vltsafe_bench.envs.slices import (
    EnvSlice,
    batch_infos,
    concatenate_batches,
    merge_batched_infos,
    pack,
    split_evenly,
    unpack,
)
from vltsafe_bench.processes import exit_with_parent

__all__ = ["EnvSlice", "SlicedVectorEnv", "batch_infos", "concatenate_batches", "merge_batched_infos", "pack",
           "split_evenly", "unpack"]

SUPPORTED_AUTORESET = (AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP)


# ------------------------------------------------------------------------------------------------
# worker


def _worker(conn, pickled_fns: bytes, autoreset_mode: AutoresetMode) -> None:
    exit_with_parent()  # a worker outlives a killed parent by at most PARENT_POLL_S
    envs = None
    try:
        try:
            envs = EnvSlice(cloudpickle.loads(pickled_fns), autoreset_mode)
        except Exception:  # reported to the parent, which raises it; nothing to serve
            conn.send(("error", traceback.format_exc()))
            return
        conn.send(("ok", (envs.envs[0].observation_space, envs.envs[0].action_space)))
        while True:
            command, payload = conn.recv()
            if command == "close":
                conn.send(("ok", None))
                break
            try:
                if command == "step":
                    reply = ("ok", pack(envs.step(payload)))
                elif command == "reset":
                    reply = ("ok", pack(envs.reset(*payload)))
                else:
                    raise ValueError(f"unknown worker command {command!r}")
            except Exception:  # an env fault: reported, and the worker keeps serving (see reset)
                reply = ("error", traceback.format_exc())
            conn.send(reply)
    except (KeyboardInterrupt, EOFError, BrokenPipeError):
        pass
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
        self._closed_because = ""  # why this env closed itself after an error, for later calls
        self._reset_needed: str | None = "no reset() yet"  # why step() is refused, or None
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
        spaces_of_workers, error = self._receive_all("__init__")  # the workers' envs are built
        if error is not None:
            self.close(terminate=True)
            raise RuntimeError(error)
        for part, spaces in zip(self.slices[1:], spaces_of_workers):
            if spaces != (self.single_observation_space, self.single_action_space):
                self.close()
                raise ValueError(f"envs {part.start}-{part.stop - 1} have other spaces than env 0: {spaces}")
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.metadata = {**self._local.envs[0].metadata, "autoreset_mode": self.autoreset_mode}
        self.render_mode = None

    # -- talking to the workers -------------------------------------------------------------
    #
    # Every command goes to every worker and every reply is read before a call returns or
    # raises, so no reply is ever left in a pipe for a later call to mistake for its own. An
    # env that raises leaves its slice part-stepped: ``step`` is then refused until ``reset``
    # puts every env back in step. A worker that dies closes the vector env.

    def _receive_all(self, command: str) -> tuple[list[Any], str | None]:
        """Each worker's reply to ``command``, and the first worker's error message (or None)."""
        payloads, error, died = [], None, None
        try:
            for part, conn, process in zip(self.slices[1:], self._conns, self._processes):
                try:
                    status, payload = conn.recv()
                except (EOFError, OSError):
                    process.join(timeout=1)
                    status, payload = "died", (f"the worker process died without a message "
                                               f"(exit code {process.exitcode})")
                if status != "ok":
                    where = f" in {command}()" if command != "__init__" else ""
                    message = f"worker for envs {part.start}-{part.stop - 1} failed{where}: {payload}"
                    if status == "died":
                        died = died or message
                    error = error or message.replace(": ", ":\n", 1)
                payloads.append(payload)
        except BaseException:  # interrupted while replies are outstanding: they cannot be matched
            self._close_broken(f"it was interrupted while waiting for the workers' {command}() replies")
            raise
        if died is not None:
            self._close_broken(died)
            raise RuntimeError(died)
        return payloads, error

    def _run(self, command: str, payloads: Sequence[Any], local_call: Callable[[], Any]) -> list[Any]:
        """Send ``command`` to the workers, run the local slice meanwhile; every slice's result."""
        for part, conn, process, payload in zip(self.slices[1:], self._conns, self._processes, payloads):
            try:
                conn.send((command, payload))
            except (BrokenPipeError, OSError):
                process.join(timeout=1)
                message = (f"worker for envs {part.start}-{part.stop - 1} died before {command}() "
                           f"(exit code {process.exitcode})")
                self._close_broken(message)
                raise RuntimeError(message) from None
        self._reset_needed = f"{command}() was interrupted"  # until it completes
        try:
            local, local_error = local_call(), None
        except BaseException as error:  # noqa: BLE001 - re-raised once the workers have replied
            local, local_error = None, error
        replies, worker_error = self._receive_all(command)
        if local_error is not None or worker_error is not None:
            reason = (f"{type(local_error).__name__}: {local_error}" if local_error is not None
                      else worker_error.strip().splitlines()[-1])
            self._reset_needed = f"an earlier {command}() failed ({reason}), so the envs are out of step"
            if local_error is not None:
                raise local_error
            raise RuntimeError(worker_error)
        self._reset_needed = None
        return [local, *map(unpack, replies)]

    def _check_open(self) -> None:
        if self.closed:
            raise RuntimeError(f"this SlicedVectorEnv is closed{self._closed_because}; make a new one")

    def _close_broken(self, reason: str) -> None:
        self._closed_because = f" because {reason}"
        self.close(terminate=True)

    def _checked_actions(self, actions) -> np.ndarray:
        """The batch of actions, refused before any env steps if it cannot be stepped."""
        actions = np.asarray(actions)
        if actions.ndim == 0 or len(actions) != self.num_envs:
            raise ValueError(f"got {len(actions) if actions.ndim else 'no batch of'} actions for {self.num_envs} envs")
        space = self.single_action_space
        if isinstance(space, gym.spaces.Box):
            if actions.shape[1:] != space.shape:
                raise ValueError(f"expected actions of shape {(self.num_envs, *space.shape)}, got {actions.shape}")
            if actions.dtype.kind in "fc":
                finite = np.isfinite(actions).reshape(self.num_envs, -1).all(axis=1)
                if not finite.all():
                    raise ValueError(f"actions of envs {np.flatnonzero(~finite).tolist()} are not finite; "
                                     f"no env was stepped")
        return actions

    # -- the VectorEnv API ------------------------------------------------------------------

    def reset(self, *, seed: int | Sequence[int | None] | None = None, options: dict | None = None):
        self._check_open()
        if seed is None:
            seeds = [None] * self.num_envs
        elif isinstance(seed, (int, np.integer)):
            seeds = [int(seed) + i for i in range(self.num_envs)]
        else:
            seeds = list(seed)
            if len(seeds) != self.num_envs:
                raise ValueError(f"got {len(seeds)} seeds for {self.num_envs} envs")
        parts = self._run("reset", [(seeds[part], options) for part in self.slices[1:]],
                          lambda: self._local.reset(seeds[self.slices[0]], options))
        return self._join([p[0] for p in parts]), self._join_infos([p[1] for p in parts])

    def step(self, actions):
        self._check_open()
        if self._reset_needed is not None:
            raise RuntimeError(f"{self._reset_needed}; call reset() before step()")
        actions = self._checked_actions(actions)
        parts = self._run("step", [actions[part] for part in self.slices[1:]],
                          lambda: self._local.step(actions[self.slices[0]]))
        observations, rewards, terminations, truncations, infos = zip(*parts)
        return (self._join(observations), np.concatenate(rewards), np.concatenate(terminations),
                np.concatenate(truncations), self._join_infos(infos))

    def _join(self, observations: Sequence[Any]) -> Any:
        if len(observations) == 1:
            return observations[0]
        return concatenate_batches(self.single_observation_space, observations)

    def _join_infos(self, infos: Sequence[dict]) -> dict:
        if len(infos) == 1:
            return infos[0]
        return merge_batched_infos([(part.start, info) for part, info in zip(self.slices, infos)], self.num_envs)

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
