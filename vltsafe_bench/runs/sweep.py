"""Sweeps: a file of grids expanded into runs, run locally or on Ray, resumable.

The pieces, in the order data flows: :mod:`~vltsafe_bench.runs.sweep_file` (the file format,
validation and expansion into runs), :mod:`~vltsafe_bench.runs.execution` (one run: training,
evaluation, resumption), and the backends :mod:`~vltsafe_bench.runs.local` and
:mod:`~vltsafe_bench.runs.ray_backend`. This module checks a sweep before it starts and
hands its runs to a backend; it re-exports the public names of the others.
"""
from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

from vltsafe_bench.cells import Cell
from vltsafe_bench.eval.policies import resolve_callable
from vltsafe_bench.runs.execution import (
    PARTIAL_FILE,
    TRAIN_FILE,
    default_train,
    describe_runs,
    execute_run,
)
from vltsafe_bench.runs.local import run_local
from vltsafe_bench.runs.ray_backend import run_on_ray
from vltsafe_bench.runs.sweep_file import (
    Run,
    SweepError,
    SweepFile,
    TrainRequest,
    checkpoint_run_id,
    expand,
    load_sweep,
    recipe_label,
)

__all__ = ["SweepError", "TrainRequest", "Run", "SweepFile", "load_sweep", "expand", "run_sweep", "preflight",
           "execute_run", "default_train", "checkpoint_run_id", "describe_runs", "recipe_label", "PARTIAL_FILE",
           "TRAIN_FILE"]


def preflight(runs: Sequence[Run], train_fn: Callable | str | None) -> None:
    """Refuse, before any run starts, what would only fail hours into a sweep: an env id that is
    not registered (a wrong version, say) and, for the default trainer, a preset that does not exist."""
    import gymnasium as gym

    for run in runs:
        trained_on = ((run.train.domain, run.train.n_objects),) if run.train else ()
        for domain, n in run.cells + run.paper_cells + trained_on:
            env_id = run.env_id(domain, n)
            if ":" not in env_id and env_id not in gym.registry:
                raise SweepError(f"run {run.run_id}: env id {env_id!r} is not registered "
                                 f"(registered ids look like {Cell('RandomConst', 6).env_id})")
        if run.factory is not None:
            try:
                resolve_callable(run.factory)
            except ValueError as error:
                raise SweepError(f"run {run.run_id}: {error}") from None
        if run.train is not None and train_fn is None:
            from vltsafe_bench.training.presets import load_presets

            presets = load_presets(run.method)
            if run.train.preset not in presets:
                raise SweepError(f"run {run.run_id}: unknown preset {run.train.preset!r} for method "
                                 f"{run.method!r}; choose one of {sorted(presets)}")


def run_sweep(sweep: SweepFile, *, backend: str = "local", jobs: int = 2, address: str | None = None,
              train_fn: Callable | str | None = None, policy_loader: str | None = None,
              force: bool = False, progress: bool = True, results: str | None = None,
              checkpoints: str | None = None) -> list[dict[str, Any]]:
    """Run every run of ``sweep``; returns their status dicts in sweep order.

    ``train_fn`` may be a callable (local backend) or a ``"module:function"`` string (any backend;
    resolved inside the worker).
    """
    if backend not in ("local", "ray"):
        raise ValueError(f"unknown backend {backend!r}; choose 'local' or 'ray'")
    if jobs < 1:
        raise ValueError(f"jobs must be >= 1, got {jobs}")
    results_root = str(results or sweep.results)
    checkpoints_root = str(checkpoints or sweep.checkpoints)
    runs = list(sweep.runs)
    preflight(runs, train_fn)
    from tqdm.auto import tqdm

    bar = tqdm(total=len(runs), desc=f"sweep {sweep.name}", unit="run", disable=not progress)
    statuses: dict[str, dict] = {}
    try:
        if backend == "ray":
            statuses = run_on_ray(runs, results_root, checkpoints_root, address, jobs, train_fn,
                                  policy_loader, force, bar)
        else:
            statuses = run_local(runs, results_root, checkpoints_root, jobs, train_fn, policy_loader, force,
                                 progress, bar)
    finally:
        bar.close()
    return [statuses[run.run_id] for run in runs]
