"""The local backend of sweeps: runs in this process, or in a pool of worker processes."""
from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

from vltsafe_bench.processes import exit_with_parent
from vltsafe_bench.runs.execution import execute_run
from vltsafe_bench.runs.sweep_file import Run

__all__ = ["run_local"]


def _worker_init() -> None:
    """Initializer of the local backend's run processes: they end with the sweep that started them."""
    exit_with_parent()


def run_local(runs: Sequence[Run], results_root: str, checkpoints_root: str, jobs: int,
              train_fn: Callable | str | None, policy_loader: str | None, force: bool, progress: bool,
              bar) -> dict[str, dict[str, Any]]:
    """Run ``runs`` on this machine: in this process when there is one job (or one run), else in
    a pool of ``jobs`` spawned processes that end with this one. Returns status dicts by run id."""
    statuses: dict[str, dict] = {}
    if jobs == 1 or len(runs) == 1:
        eval_workers = jobs if len(runs) == 1 else 1  # one run: spend the cores on its episodes
        for run in runs:
            statuses[run.run_id] = execute_run(run, results_root, checkpoints_root, train_fn=train_fn,
                                               policy_loader=policy_loader, workers=eval_workers, force=force,
                                               progress=progress)
            bar.update(1)
    else:
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor, as_completed

        context = multiprocessing.get_context("spawn")
        with ProcessPoolExecutor(max_workers=min(jobs, len(runs)), mp_context=context,
                                 initializer=_worker_init) as pool:
            futures = {pool.submit(execute_run, run, results_root, checkpoints_root, train_fn=train_fn,
                                   policy_loader=policy_loader, workers=1, force=force): run.run_id
                       for run in runs}
            try:
                for future in as_completed(futures):
                    try:
                        statuses[futures[future]] = future.result()
                    except Exception as error:  # noqa: BLE001 - e.g. the worker died
                        statuses[futures[future]] = {"run_id": futures[future], "status": "failed",
                                                     "cells": {}, "error": f"{type(error).__name__}: {error}"}
                    bar.update(1)
            except BaseException:
                # Ctrl-C: start nothing new; runs in progress keep their partial files.
                pool.shutdown(wait=False, cancel_futures=True)
                raise
    return statuses
