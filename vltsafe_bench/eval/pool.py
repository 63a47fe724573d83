"""A pool of worker processes that roll episodes of one policy, reused across cells.

Workers are started with the ``spawn`` method (safe with torch's thread pools and GL contexts,
unlike ``fork``); each loads the policy once (from a :class:`PolicySpec`, or a pickled policy)
and keeps one env per env config, reused across seeds. Torch runs single-threaded in them, as in
a serial evaluation, so that records are identical either way.
"""
from __future__ import annotations

import contextlib
import json
import os
import pickle
import sys
import warnings
from collections.abc import Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from typing import Any

from vltsafe_bench.eval.environments import EnvConfig
from vltsafe_bench.eval.episode import Policy, run_episode
from vltsafe_bench.eval.policies import PolicySpec
from vltsafe_bench.eval.records import EpisodeRecord, software_versions
from vltsafe_bench.processes import exit_with_parent

__all__ = ["EvaluationPool", "single_thread_torch", "picklable"]


@contextlib.contextmanager
def single_thread_torch() -> Iterator[None]:
    torch = sys.modules.get("torch")
    if torch is None:
        yield
        return
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        yield
    finally:
        torch.set_num_threads(before)


# --- worker side of the process pool -------------------------------------------------------
_WORKER: dict[str, Any] = {}


def _worker_init(policy_blob: bytes, sys_path: list[str]) -> None:
    exit_with_parent()
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    for entry in sys_path:  # the parent's import path (tests, editable installs)
        if entry not in sys.path:
            sys.path.append(entry)
    try:
        payload = pickle.loads(policy_blob)
        policy = payload.load() if isinstance(payload, PolicySpec) else payload
        torch = sys.modules.get("torch")
        if torch is not None:
            torch.set_num_threads(1)
        _WORKER.update(policy=policy, versions=software_versions(), env=None, env_key=None)
    except Exception as error:  # noqa: BLE001 - reported by the first task, not as a broken pool
        _WORKER["error"] = f"{type(error).__name__}: {error}"


def _env_key(env_config: EnvConfig) -> str:
    return json.dumps([env_config.id, dict(env_config.kwargs)], sort_keys=True, default=repr)


def _worker_episode(env_config: EnvConfig, seed: int) -> EpisodeRecord:
    if "error" in _WORKER:
        raise RuntimeError(f"evaluation worker could not start: {_WORKER['error']}")
    torch = sys.modules.get("torch")
    if torch is not None and torch.get_num_threads() != 1:
        torch.set_num_threads(1)
    key = _env_key(env_config)
    if _WORKER["env_key"] != key:  # one env per worker, remade when the cell changes
        if _WORKER["env"] is not None:
            _WORKER["env"].close()
        _WORKER.update(env=env_config.make(), env_key=key)
    return run_episode(_WORKER["env"], _WORKER["policy"], seed, versions=_WORKER["versions"],
                       env_id=env_config.id)


class EvaluationPool:
    """Worker processes holding one loaded policy, reused across evaluations (cells).

    Starting a worker (imports, env, policy) costs seconds; a sweep run evaluated on many cells
    starts its workers once::

        with EvaluationPool(PolicySpec("scripted"), workers=2) as pool:
            for env_id in ids:
                evaluate(PolicySpec("scripted"), env_id, pool=pool)

    ``policy`` must be picklable (a :class:`PolicySpec` always is).
    """

    def __init__(self, policy: Policy | PolicySpec, workers: int = 2):
        import multiprocessing

        if workers < 1:
            raise ValueError(f"workers must be >= 1, got {workers}")
        self.policy, self.workers = policy, int(workers)
        self._executor = ProcessPoolExecutor(
            max_workers=self.workers, mp_context=multiprocessing.get_context("spawn"),
            initializer=_worker_init, initargs=(pickle.dumps(policy), list(sys.path)))

    def run(self, env_config: EnvConfig, seeds: Sequence[int]) -> Iterator[EpisodeRecord]:
        """Records of ``seeds`` as they finish (not in seed order); fails fast on an error."""
        futures = [self._executor.submit(_worker_episode, env_config, seed) for seed in seeds]
        try:
            for future in as_completed(futures):
                yield future.result()
        except BaseException:
            for future in futures:  # do not roll out the remaining episodes before raising
                future.cancel()
            raise

    def close(self) -> None:
        self._executor.shutdown(wait=True, cancel_futures=True)

    def __enter__(self) -> "EvaluationPool":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def picklable(policy: Policy | PolicySpec) -> bool:
    try:
        pickle.dumps(policy)
    except Exception as error:  # noqa: BLE001 - any pickling failure means: run serially
        warnings.warn(
            f"policy {type(policy).__name__} cannot be sent to worker processes ({error}); "
            "evaluating serially. Pass a PolicySpec to use the pool.", RuntimeWarning, stacklevel=3)
        return False
    return True
