"""Evaluate a policy on published seeds: one :class:`EpisodeRecord` per seed, and the run record.

The env is :mod:`~vltsafe_bench.eval.environments`' config, each episode
:func:`~vltsafe_bench.eval.episode.run_episode`, the workers :mod:`~vltsafe_bench.eval.pool`'s;
the names they define are re-exported here.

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

import os
import platform
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

from vltsafe_bench.eval.environments import DEFAULT_ENV_ID, EnvConfig, env_version, protocol_env, resolve_env
from vltsafe_bench.eval.episode import Policy, run_episode
from vltsafe_bench.eval.policies import PolicySpec
from vltsafe_bench.eval.pool import EvaluationPool, picklable, single_thread_torch
from vltsafe_bench.eval.protocols import DEFAULT_PROTOCOL
from vltsafe_bench.eval.records import (
    EPISODES_FILE,
    RUN_FILE,
    EpisodeRecord,
    RunRecord,
    software_versions,
    write_episodes_csv,
    write_json_atomic,
)
from vltsafe_bench.eval.seeds import BANK_NAME, eval_seeds, is_published_prefix

__all__ = ["DEFAULT_ENV_ID", "EnvConfig", "Evaluation", "EvaluationPool", "evaluate", "run_episode",
           "resolve_env", "protocol_env", "env_version", "source_revision"]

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
    if pool is None and todo and min(workers, len(todo)) > 1 and picklable(policy):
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
            local_policy = policy.load() if isinstance(policy, PolicySpec) else policy
            with single_thread_torch():  # after the load: loading may be what imports torch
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
