"""Roll a policy out on published seeds and turn each episode into an :class:`EpisodeRecord`.

:func:`evaluate` runs one episode per reset seed with the deterministic policy
(``predict(obs, deterministic=True)``). Episodes are independent given their seed (the env
contract: ``reset(seed=s)`` fixes the whole episode), so they are spread over a process pool
(2 workers by default, one per core of the reference machine) and the records come back in seed
order, identical to a serial run. To keep that true bit for bit, torch runs single-threaded
during the rollouts in both cases (thread count can change float rounding, and the physics can
amplify a rounding difference into a different outcome).

Workers are started with the ``spawn`` method (safe with torch's thread pools and GL contexts,
unlike ``fork``), each loads the policy once (from a :class:`PolicySpec`, or a pickled policy)
and makes one env that it reuses across seeds. As with any spawn pool, a script that calls
:func:`evaluate` with ``workers > 1`` must guard its entry point with
``if __name__ == "__main__":``. A policy that cannot be pickled is evaluated serially, with a
warning.

Outcome of an episode: the env's ``info["outcome"]`` of the last step; an episode truncated by
the ``TimeLimit`` while still ``"running"`` is ``"timeout"``. Which failure check decides it is the
evaluation's protocol (:mod:`vltsafe_bench.eval.protocols`): the benchmark's margins by default,
the paper's contacts with ``protocol="paper"``.
"""
from __future__ import annotations

import contextlib
import importlib
import json
import math
import os
import pickle
import platform
import re
import sys
import time
import warnings
from collections.abc import Iterator, Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field, replace
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import numpy as np

from vltsafe_bench.cells import ENV_VERSION
from vltsafe_bench.eval.episode import episode_outcome, play_episode
from vltsafe_bench.eval.policies import Policy, PolicySpec
from vltsafe_bench.eval.protocols import DEFAULT_PROTOCOL, FAILURE_CHECK, check_protocol
from vltsafe_bench.eval.records import (
    EPISODES_FILE,
    RUN_FILE,
    EpisodeRecord,
    RunRecord,
    software_versions,
    write_episodes_csv,
    write_json_atomic,
)
from vltsafe_bench.eval.seeds import BANK_NAME, cell_name, eval_seeds, is_published_prefix
from vltsafe_bench.processes import exit_with_parent

__all__ = ["DEFAULT_ENV_ID", "EnvConfig", "Evaluation", "EvaluationPool", "evaluate", "run_episode",
           "resolve_env", "protocol_env"]

DEFAULT_ENV_ID = "VLTSafe/PullFromStack-v0"


@dataclass(frozen=True)
class EnvConfig:
    """An env id and the kwargs for ``gym.make``, with the cell they define."""

    id: str
    kwargs: Mapping[str, Any] = field(default_factory=dict)
    domain: str | None = None
    n_objects: int | None = None

    @property
    def cell(self) -> str | None:
        if self.domain is None or self.n_objects is None:
            return None
        return cell_name(self.domain, self.n_objects)

    def make(self, **extra: Any):
        import gymnasium as gym

        _import_registrations()
        return gym.make(self.id, **{**dict(self.kwargs), **extra})

    def describe(self) -> dict[str, Any]:
        return {"id": self.id, "kwargs": dict(self.kwargs), "domain": self.domain,
                "n_objects": self.n_objects, "cell": self.cell, "version": env_version(self.id)}


def _import_registrations() -> None:
    # ``import vltsafe_bench`` registers the benchmark ids (once the envs package exists).
    importlib.import_module("vltsafe_bench")
    with contextlib.suppress(ImportError):
        importlib.import_module("vltsafe_bench.envs")


def _registered_kwargs(env_id: str) -> dict[str, Any]:
    import gymnasium as gym

    _import_registrations()
    module, _, name = env_id.rpartition(":")
    if module:
        importlib.import_module(module)
    try:
        return dict(gym.spec(name).kwargs)
    except gym.error.Error as error:
        raise ValueError(f"env id {env_id!r} is not registered: {error}") from error


def _entry_point_defaults(env_id: str) -> dict[str, Any]:
    """``domain`` / ``n_objects`` defaults of the env class (``VLTSafe/PullFromStack-v0`` without
    kwargs is RandomConst with 6 objects)."""
    import inspect

    import gymnasium as gym
    from gymnasium.envs.registration import load_env_creator

    name = env_id.rpartition(":")[2]
    try:
        entry = gym.spec(name).entry_point
        creator = load_env_creator(entry) if isinstance(entry, str) else entry
        parameters = inspect.signature(creator).parameters
    except (gym.error.Error, ImportError, AttributeError, TypeError, ValueError):
        return {}
    return {key: parameters[key].default for key in ("domain", "n_objects")
            if key in parameters and parameters[key].default is not inspect.Parameter.empty}


def env_version(env_id: str) -> str:
    """The env version a record is tied to.

    For the benchmark's ids this is ``vltsafe_bench.envs.ENV_VERSION`` (the version of the
    dynamics and margins, bumped with any change that can move a number); for any other id, the
    id's own ``-vN`` suffix.
    """
    name = env_id.rpartition(":")[2]
    if name.startswith("VLTSafe/"):
        return ENV_VERSION
    match = re.search(r"-v(\d+)$", name)
    return f"v{match.group(1)}" if match else "unversioned"


def resolve_env(env: str | Mapping[str, Any] | EnvConfig) -> EnvConfig:
    """An :class:`EnvConfig` from an id (``"VLTSafe/RandomConst-N6-v0"``) or a kwargs mapping
    (``{"id": ..., "domain": ..., "n_objects": ...}``; ``id`` defaults to
    ``VLTSafe/PullFromStack-v0``). The cell is read from the registered kwargs, the given kwargs,
    in that order of precedence (given over registered): the id itself is never parsed."""
    if isinstance(env, EnvConfig):
        return env
    if isinstance(env, str):
        env_id, kwargs = env, {}
    elif isinstance(env, Mapping):
        kwargs = dict(env)
        env_id = str(kwargs.pop("id", DEFAULT_ENV_ID))
    else:
        raise TypeError(f"env must be an id string, a kwargs mapping or an EnvConfig, got {type(env).__name__}")
    merged = {**_entry_point_defaults(env_id), **_registered_kwargs(env_id), **kwargs}
    domain, n = merged.get("domain"), merged.get("n_objects")
    return EnvConfig(id=env_id, kwargs=kwargs, domain=domain, n_objects=None if n is None else int(n))


def protocol_env(env_config: EnvConfig, protocol: str = DEFAULT_PROTOCOL) -> EnvConfig:
    """The env an evaluation under ``protocol`` runs: ``env_config`` with the protocol's
    ``failure_check``. The benchmark's is the env default and is left out of the kwargs (a
    benchmark record looks as it did before the option existed).

    Raises:
        ValueError: an unknown protocol, or kwargs whose ``failure_check`` is another protocol's.
    """
    check_protocol(protocol)
    kwargs = dict(env_config.kwargs)
    given = kwargs.pop("failure_check", FAILURE_CHECK[protocol])
    if given != FAILURE_CHECK[protocol]:
        implied = [p for p, check in FAILURE_CHECK.items() if check == given]
        raise ValueError(f"env kwargs failure_check={given!r} contradict protocol {protocol!r} (which runs "
                         f"failure_check={FAILURE_CHECK[protocol]!r})"
                         + (f"; pass protocol={implied[0]!r} instead" if implied else ""))
    if protocol != DEFAULT_PROTOCOL:
        kwargs["failure_check"] = FAILURE_CHECK[protocol]
    return replace(env_config, kwargs=kwargs)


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


@contextlib.contextmanager
def _single_thread_torch() -> Iterator[None]:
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


@dataclass
class Evaluation:
    """The records of one evaluation and its run record (see :mod:`vltsafe_bench.eval.records`)."""

    records: list[EpisodeRecord]
    run: RunRecord

    def __post_init__(self) -> None:
        if not isinstance(self.run, RunRecord):  # a plain mapping is taken as the record it spells
            self.run = RunRecord(self.run)

    def save(self, directory: str | os.PathLike) -> Path:
        """Write ``episodes.csv`` and ``run.json`` into ``directory`` as one unit
        (:func:`~vltsafe_bench.eval.records.replace_folder`): a folder never holds the episodes of
        one evaluation beside the run record of another. ``run.json`` is written last."""
        from vltsafe_bench.eval.records import replace_folder

        def fill(path: Path) -> None:
            write_episodes_csv(path / EPISODES_FILE, self.records)
            write_json_atomic(path / RUN_FILE, self.run.as_dict())

        return replace_folder(directory, fill)


def _picklable(policy: Policy | PolicySpec) -> bool:
    try:
        pickle.dumps(policy)
    except Exception as error:  # noqa: BLE001 - any pickling failure means: run serially
        warnings.warn(
            f"policy {type(policy).__name__} cannot be sent to worker processes ({error}); "
            "evaluating serially. Pass a PolicySpec to use the pool.", RuntimeWarning, stacklevel=3)
        return False
    return True


def evaluate(
    policy: Policy | PolicySpec,
    env: str | Mapping[str, Any] | EnvConfig,
    seeds: Sequence[int] | None = None,
    *,
    episodes: int | None = None,
    workers: int = 2,
    progress: bool = False,
    policy_info: Mapping[str, Any] | None = None,
    config: Mapping[str, Any] | None = None,
    skip_records: Sequence[EpisodeRecord] = (),
    on_record: Any = None,
    pool: "EvaluationPool | None" = None,
    protocol: str = DEFAULT_PROTOCOL,
) -> Evaluation:
    """Evaluate ``policy`` on ``env`` with one episode per reset seed.

    Args:
        policy: an object with ``predict(obs, deterministic=True)``, or a :class:`PolicySpec`
            (loaded once per worker; the way to use the pool with any checkpoint).
        env: an env id, a kwargs mapping with optional ``"id"``, or an :class:`EnvConfig`.
        seeds: reset seeds; default: the published bank of the env's cell (first ``episodes``).
        workers: worker processes (``<= 1``: in this process). Records are identical either way.
        progress: show a tqdm bar.
        policy_info: extra provenance for the run record (e.g. the training config).
        config: the resolved configuration that produced this evaluation (stored as-is).
        skip_records: records already computed for some of the seeds (an interrupted run being
            resumed); their seeds are not rolled out again.
        on_record: called with each new :class:`EpisodeRecord` as it completes (for progress
            files); records may arrive out of seed order.
        pool: an :class:`EvaluationPool` already holding ``policy`` (reused across cells);
            ``workers`` is then ignored.
        protocol: ``"benchmark"`` (default: an episode fails on a margin violation) or
            ``"paper"`` (on a physical contact, the paper's final evaluation); see
            :mod:`vltsafe_bench.eval.protocols`. Stored in the run record.

    Returns:
        an :class:`Evaluation`: records in the order of ``seeds`` and the run record.
    """
    env_config = protocol_env(resolve_env(env), protocol)
    if env_config.kwargs.get("on_violation", "terminate") != "terminate":
        # Records score the episode by its last outcome, which in cost mode labels only a step.
        raise ValueError(f"evaluation ends an episode on its first failure (under either protocol), "
                         f"on_violation='terminate'; "
                         f"got on_violation={env_config.kwargs['on_violation']!r}")
    if seeds is None:
        if env_config.domain is None or env_config.n_objects is None:
            raise ValueError(f"env {env_config.id!r} defines no cell (domain, n_objects); pass seeds explicitly")
        seeds = eval_seeds(env_config.domain, env_config.n_objects, episodes)
    elif episodes is not None:
        seeds = list(seeds)[: int(episodes)]
    seeds = [int(s) for s in seeds]
    if not seeds:
        raise ValueError("no seeds to evaluate")
    if len(set(seeds)) != len(seeds):
        raise ValueError("seeds contain duplicates")

    # Provenance first: a missing checkpoint fails here, with its path, not inside a worker.
    info = dict(PolicySpec.describe(policy) if isinstance(policy, PolicySpec)
                else {"method": getattr(policy, "method", type(policy).__name__), "checkpoint": None,
                      "checkpoint_sha256": None})
    info.update(policy_info or {})

    done = {r.seed: r for r in skip_records if r.seed in set(seeds)}
    todo = [s for s in seeds if s not in done]
    started = time.time()
    versions = software_versions()
    own_pool = None
    if pool is None and todo and min(workers, len(todo)) > 1 and _picklable(policy):
        own_pool = pool = EvaluationPool(policy, min(workers, len(todo)))
    bar = _progress_bar(len(seeds), len(done), env_config, progress)
    results: dict[int, EpisodeRecord] = dict(done)

    def keep(record: EpisodeRecord) -> None:
        results[record.seed] = record
        if on_record is not None:
            on_record(record)
        bar.update(1)

    try:
        if pool is None:
            with _single_thread_torch():
                local_policy = policy.load() if isinstance(policy, PolicySpec) else policy
                env_instance = env_config.make() if todo else None
                try:
                    for seed in todo:
                        keep(run_episode(env_instance, local_policy, seed, versions=versions, env_id=env_config.id))
                finally:
                    if env_instance is not None:
                        env_instance.close()
        elif todo:
            for record in pool.run(env_config, todo):
                keep(record)
    finally:
        bar.close()
        if own_pool is not None:
            own_pool.close()

    finished = time.time()
    published = (env_config.domain is not None and env_config.n_objects is not None
                 and is_published_prefix(env_config.domain, env_config.n_objects, seeds))
    run = RunRecord({
        "schema": 1,
        "kind": "evaluation",
        "protocol": protocol,
        "policy": info,
        "env": env_config.describe(),
        "seeds": {"bank": BANK_NAME if published else "custom", "published_prefix": published,
                  "count": len(seeds), "list": seeds},
        "workers": pool.workers if pool is not None else 1,
        "resumed_episodes": len(done),
        "versions": {**versions, "package_source": source_revision()},
        "host": {"node": platform.node(), "machine": platform.machine(), "cpus": os.cpu_count()},
        "started_utc": datetime.fromtimestamp(started, timezone.utc).isoformat(timespec="seconds"),
        "wall_s": round(finished - started, 3),
        "config": dict(config or {}),
    })
    return Evaluation(records=[results[s] for s in seeds], run=run)


def source_revision() -> str:
    """``git describe``-like revision of the package source (``<sha>`` or ``<sha>-dirty``), or
    ``"unknown"`` outside a git checkout: the package version alone does not pin the code of an
    editable install."""
    import subprocess

    root = Path(__file__).resolve().parents[2]
    try:
        sha = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True, text=True,
                             timeout=10, check=True).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no", "--",
                                "vltsafe_bench"], capture_output=True, text=True, timeout=10, check=True).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return f"{sha}-dirty" if dirty else sha


def _progress_bar(total: int, initial: int, env_config: EnvConfig, enabled: bool):
    from tqdm.auto import tqdm

    return tqdm(total=total, initial=initial, desc=f"evaluate {env_config.cell or env_config.id}",
                unit="ep", disable=not enabled, leave=False)
