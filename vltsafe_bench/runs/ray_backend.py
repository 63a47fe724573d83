"""The Ray backend of sweeps.

Backends: ``local`` (a process pool, ``jobs`` processes, default 2) and ``ray`` (one Ray task
per run, ``num_cpus=1``; ``ray.init(address)`` joins a cluster, ``address=None`` starts a
single-node Ray on this machine with ``jobs`` CPUs: the "local mode" CI uses, since Ray 2.40+
removed the in-process ``local_mode``). Each Ray task evaluates its episodes serially. On a
cluster every node needs this package installed (the driver's import path is passed only to a
Ray instance started here), and ``results`` / ``checkpoints`` must be on a shared filesystem.
"""
from __future__ import annotations

import os
import sys
from typing import Any

from vltsafe_bench.runs.execution import execute_run

__all__ = ["run_on_ray"]


def run_on_ray(runs, results_root, checkpoints_root, address, jobs, train_fn, policy_loader, force, bar):
    """Run ``runs`` as Ray tasks (one CPU each) on the cluster at ``address``, or on a
    single-node Ray started here with ``jobs`` CPUs. Returns status dicts by run id."""
    try:
        import ray
    except ImportError as error:
        raise RuntimeError('backend "ray" needs ray: pip install "vltsafe-bench[ray]"') from error
    if train_fn is not None and not isinstance(train_fn, str):
        raise ValueError("with backend 'ray', give train_fn as a 'module:function' string")
    started_here = not ray.is_initialized()
    if started_here:
        kwargs: dict[str, Any] = {"address": address, "include_dashboard": False, "log_to_driver": False,
                                  "configure_logging": False}
        if address is None:
            # A local single-node instance (Ray >= 2.40 has no in-process "local_mode"): as many
            # CPUs as jobs, a small object store (runs return only status dicts), and the
            # driver's import path so tasks import this package as the driver does.
            kwargs.update(num_cpus=jobs, object_store_memory=100 * 1024 * 1024,
                          runtime_env={"env_vars": {"PYTHONPATH": os.pathsep.join(p for p in sys.path if p)}})
        ray.init(**kwargs)
    try:
        remote = ray.remote(num_cpus=1, max_retries=0)(execute_run)
        refs = {remote.remote(run, results_root, checkpoints_root, train_fn=train_fn, policy_loader=policy_loader,
                              workers=1, force=force): run.run_id for run in runs}
        statuses = {}
        pending = list(refs)
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            for ref in done:
                try:
                    statuses[refs[ref]] = ray.get(ref)
                except Exception as error:  # noqa: BLE001 - a task that died
                    statuses[refs[ref]] = {"run_id": refs[ref], "status": "failed", "cells": {},
                                           "error": f"{type(error).__name__}: {error}"}
                bar.update(1)
        return statuses
    finally:
        if started_here:
            ray.shutdown()
