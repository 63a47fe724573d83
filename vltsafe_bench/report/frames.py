"""Results as pandas frames: one row per stored evaluation, the shape every report groups.

:func:`evaluations_frame` flattens :class:`~vltsafe_bench.report.results.Evaluated` entries
into columns (the policy key, the training seed, the cell, the protocol and the count of each
outcome); :func:`pooled_rates` pools episodes over groups of rows into percentages with Wilson
intervals; :func:`across_seeds` keeps one score per training seed and summarises them by their
IQM with a stratified bootstrap interval (the runs are resampled within each cell).
"""
from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pandas as pd

from vltsafe_bench.cells import Cell
from vltsafe_bench.eval.metrics import METRIC_OUTCOME, METRICS, Rate, stratified_bootstrap_ci
from vltsafe_bench.eval.records import EPISODE_OUTCOMES
from vltsafe_bench.report.results import Evaluated, method_label, policy_key

__all__ = ["EVALUATION_COLUMNS", "evaluations_frame", "pooled_rates", "across_seeds"]

EVALUATION_COLUMNS = ("run_id", "method", "label", "train_domain", "train_n_objects", "preset", "train_seed",
                      "domain", "n_objects", "cell", "protocol", "episodes", *EPISODE_OUTCOMES,
                      "env_versions", "package_versions")
"""The frame's columns: an outcome's column counts the evaluation's episodes with it; the
versions are the sets its episodes were rolled with."""


def evaluations_frame(evaluations: Sequence[Evaluated]) -> pd.DataFrame:
    """One row per evaluation, in the given order (columns :data:`EVALUATION_COLUMNS`)."""
    rows = []
    for entry in evaluations:
        method, train_domain, train_n, preset = policy_key(entry)
        outcomes = pd.Series([record.outcome for record in entry.records], dtype=object).value_counts()
        train = entry.train or {}
        rows.append({"run_id": entry.run_id, "method": method, "label": method_label(entry),
                     "train_domain": train_domain, "train_n_objects": train_n, "preset": preset,
                     "train_seed": train.get("seed"), "domain": entry.domain, "n_objects": entry.n_objects,
                     "cell": Cell(entry.domain, entry.n_objects).name, "protocol": entry.protocol,
                     "episodes": len(entry.records),
                     **{outcome: int(outcomes.get(outcome, 0)) for outcome in EPISODE_OUTCOMES},
                     "env_versions": frozenset(r.env_version for r in entry.records),
                     "package_versions": frozenset(r.package_version for r in entry.records)})
    # object columns keep a missing training count or seed as None beside integers (not NaN floats)
    frame = pd.DataFrame(rows, columns=list(EVALUATION_COLUMNS), dtype=object)
    return frame.astype({column: int for column in ("n_objects", "episodes", *EPISODE_OUTCOMES)})


def pooled_rates(frame: pd.DataFrame, by: list[str]) -> pd.DataFrame:
    """Episodes pooled within each group of ``by``: per metric ``k``, ``n``, ``percent`` and its
    Wilson 95 % ``low`` / ``high``, and ``runs`` (distinct run ids). One row per group and metric."""
    columns = [*by, "metric", "k", "n", "percent", "low", "high", "runs"]
    if frame.empty:
        return pd.DataFrame(columns=columns)
    groups = frame.groupby(by, sort=False, dropna=False)
    totals = groups[["episodes", *EPISODE_OUTCOMES]].sum()
    runs = groups["run_id"].nunique()
    rows = []
    for key, total in totals.iterrows():
        key = key if isinstance(key, tuple) else (key,)
        n = int(total["episodes"])
        for metric in METRICS:
            k = int(total[METRIC_OUTCOME[metric]])
            rate = Rate.of(k, n)
            rows.append({**dict(zip(by, key)), "metric": metric, "k": k, "n": n, "percent": rate.percent,
                         "low": rate.low, "high": rate.high,
                         "runs": int(runs[key if len(key) > 1 else key[0]])})
    return pd.DataFrame(rows, columns=columns)


def across_seeds(frame: pd.DataFrame, by: list[str], metric: str = "SafeSucc", reps: int = 2000,
                 random_state: int = 0) -> pd.DataFrame:
    """One score per training run and cell (``metric`` in percent), then per group of ``by``: the
    ``cells`` every run of the group was evaluated on (in cell order; the others are left out),
    the runs' ``seeds`` and mean ``scores`` over those cells (runs in id order), their ``iqm``
    and its stratified bootstrap 95 % interval ``low`` / ``high`` (the cells are the strata)."""
    if metric not in METRICS:
        raise ValueError(f"unknown metric {metric!r}; valid metrics are {list(METRICS)}")
    columns = [*by, "runs", "cells", "seeds", "scores", "iqm", "low", "high"]
    if frame.empty:
        return pd.DataFrame(columns=columns)
    per_run = frame.groupby([*by, "run_id", "cell"], sort=False, dropna=False).agg(
        k=(METRIC_OUTCOME[metric], "sum"), n=("episodes", "sum"), seed=("train_seed", "first")).reset_index()
    per_run["score"] = 100.0 * per_run["k"] / per_run["n"]
    rows = []
    for key, group in per_run.groupby(by, sort=False, dropna=False):
        key = key if isinstance(key, tuple) else (key,)
        table = group.pivot_table(index="run_id", columns="cell", values="score", sort=True)
        table = table.dropna(axis=1)  # a stratum needs a score of every run
        if table.empty:
            continue
        table = table[sorted(table.columns, key=lambda name: Cell.from_name(name))]
        point, low, high = stratified_bootstrap_ci(table.to_numpy(), reps=reps, random_state=random_state)
        seeds = group.drop_duplicates("run_id").set_index("run_id").loc[table.index, "seed"]
        rows.append({**dict(zip(by, key)), "runs": len(table), "cells": list(table.columns),
                     "seeds": [_seed(s) for s in seeds], "scores": [float(np.mean(row)) for row in table.to_numpy()],
                     "iqm": point, "low": low, "high": high})
    return pd.DataFrame(rows, columns=columns)


def _seed(value) -> int | None:
    return None if value is None or (isinstance(value, float) and np.isnan(value)) else int(value)
