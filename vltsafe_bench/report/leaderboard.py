"""The leaderboard, generated from ``results/`` only (``vltsafe-bench leaderboard``).

Every stored evaluation is checked before it may enter:

1. its reset seeds are the published seeds of its cell (a prefix of ``eval_seeds(domain, n)``,
   in order), in the run record and in every episode row;
2. its env id is a registered benchmark id, made with no kwargs beyond ``domain`` and
   ``n_objects``, and its env version (run record and every row) is a registered env version
   (``vltsafe_bench.envs.ENV_VERSION``);
3. its method is a registered method, or an outside method whose run record says how to load
   it again (``factory``, ``"module:callable"``, and ``label``); one name stands for one method,
   so two outside methods of one name but different factories or labels are both rejected.

An entry that fails is rejected with a message naming the folder and the reason; by default one
rejection fails the whole generation (nothing is written), ``--skip-invalid`` leaves such entries
out and lists them at the end of the Markdown.

Output (``leaderboards/``):

* ``leaderboard.md`` / ``leaderboard.csv``: one row per policy (method, training domain, training
  n, preset; training seeds pooled; labelled by the method's label) and cell, sorted by cell then
  SafeSucc; every rate with its Wilson 95 % interval.
* ``aggregate.csv`` (and a section of the Markdown): per policy, the IQM of the per-run SafeSucc
  over its ``(runs x cells)`` array with a stratified-bootstrap 95 % interval (2000 replicates,
  ``random_state=0``). Only cells that every run of the policy has enter the array.
"""
from __future__ import annotations

import os
from collections import defaultdict
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from vltsafe_bench.cells import Cell
from vltsafe_bench.eval.metrics import METRICS
from vltsafe_bench.eval.seeds import cell_name, is_published_prefix
from vltsafe_bench.files import write_text_atomic
from vltsafe_bench.report.frames import across_seeds, evaluations_frame, pooled_rates
from vltsafe_bench.report.results import (
    Evaluated,
    load_evaluations,
    method_of,
    policy_identity,
)

__all__ = ["LeaderboardError", "Registry", "benchmark_registry", "check_entry", "leaderboard_rows", "name_clashes",
           "write_leaderboard"]

BOOTSTRAP_REPS = 2000
RANDOM_STATE = 0


class LeaderboardError(ValueError):
    """Some stored evaluations may not enter the leaderboard; the message lists each and why."""


@dataclass(frozen=True)
class Registry:
    """The env ids and env versions an entry may use."""

    ids: frozenset[str]
    versions: frozenset[str]


def benchmark_registry() -> Registry:
    """The benchmark's registered ids (``vltsafe_bench.envs.BENCHMARK_IDS`` and every ``VLTSafe/``
    id in gymnasium's registry) and the current env version."""
    import gymnasium as gym

    from vltsafe_bench.envs import BENCHMARK_IDS, ENV_VERSION

    ids = set(BENCHMARK_IDS) | {name for name in gym.registry if name.startswith("VLTSafe/")}
    return Registry(frozenset(ids), frozenset({str(ENV_VERSION)}))


def check_entry(entry: Evaluated, registry: Registry) -> list[str]:
    """Reasons ``entry`` may not enter the leaderboard (empty: it may)."""
    problems = []
    seeds = [r.seed for r in entry.records]
    if not is_published_prefix(entry.domain, entry.n_objects, seeds):
        problems.append(f"its seeds are not the published seeds of {cell_name(entry.domain, entry.n_objects)} "
                        "(the first k of vltsafe_bench/data/eval_seeds.json, in order)")
    env = entry.run.get("env", {})
    env_id = str(env.get("id", "")).rpartition(":")[2]
    if env_id not in registry.ids:
        problems.append(f"env id {env.get('id')!r} is not a registered benchmark id")
    extra = sorted(set(env.get("kwargs", {})) - {"domain", "n_objects"})
    if extra:
        problems.append(f"env kwargs {extra} change the benchmark task (only domain and n_objects may be given)")
    versions = {str(env.get("version"))} | {r.env_version for r in entry.records}
    bad = sorted(v for v in versions if v not in registry.versions)
    if bad:
        valid = sorted(registry.versions)
        problems.append(f"env version {', '.join(bad)} is not registered (registered: {', '.join(valid)})")
    if method_of(entry) is None:
        from vltsafe_bench.methods import method_names

        problems.append(f"method {entry.method!r} is unknown (valid: {', '.join(method_names())}; an outside "
                        "method's run record names its factory, 'module:callable', and label)")
    return problems


def name_clashes(entries: Iterable[Evaluated]) -> dict[Path, str]:
    """``{folder: reason}`` for outside methods whose name also stands for another factory or label."""
    identities: dict[str, set[str]] = defaultdict(set)
    outside = [e for e in entries if e.run["policy"].get("factory") and not e.run["policy"].get("checkpoint_sha256")]
    for entry in outside:
        identities[entry.method].add(policy_identity(entry))
    return {entry.path: f"method name {entry.method!r} stands for {len(identities[entry.method])} different "
                        f"policies ({', '.join(sorted(identities[entry.method]))}); evaluate each under its own --name"
            for entry in outside if len(identities[entry.method]) > 1}


def _policy_label(key: tuple, labels: dict[str, str]) -> str:
    method, train_domain, train_n, preset = key
    label = labels.get(method, method)
    if train_domain == "—":
        return label
    return f"{label} [{train_domain}-N{train_n}, {preset}]"


_KEY = ["method", "train_domain", "train_n_objects", "preset"]
"""What results are pooled over training seeds by (:func:`~vltsafe_bench.report.results.policy_key`)."""


def leaderboard_rows(entries: Iterable[Evaluated]) -> tuple[list[dict], list[dict]]:
    """``(rows, aggregate)`` from accepted entries (see the module docstring)."""
    frame = evaluations_frame(list(entries))
    labels = frame.groupby("method", sort=False)["label"].last().to_dict()
    frame["policy"] = [_policy_label(key, labels) for key in frame[_KEY].itertuples(index=False, name=None)]
    # "" for an untrained method's training count: a group key must not be missing
    frame["train_n_objects"] = ["" if n is None else n for n in frame["train_n_objects"]]
    by = [*_KEY, "policy", "cell"]
    rates = pooled_rates(frame, by).set_index([*by, "metric"])
    groups = frame.groupby(by, sort=False, dropna=False)
    versions = groups[["env_versions", "package_versions"]].agg(lambda sets: ";".join(sorted(frozenset().union(*sets))))

    rows = []
    for key, group in groups:
        method, train_domain, train_n, preset, policy, cell = key
        row = {"cell": cell, "policy": policy, "method": method, "train_domain": train_domain,
               "train_n_objects": train_n, "preset": preset,
               "runs": group["run_id"].nunique(), "episodes": int(group["episodes"].sum())}
        for metric in METRICS:
            rate = rates.loc[(*key, metric)]
            row[metric] = round(float(rate["percent"]), 2)
            row[f"{metric}_low"] = round(float(rate["low"]), 2)
            row[f"{metric}_high"] = round(float(rate["high"]), 2)
        row["env_version"] = versions.loc[key, "env_versions"]
        row["package_version"] = versions.loc[key, "package_versions"]
        rows.append(row)
    rows.sort(key=lambda r: (Cell.from_name(r["cell"]), -r["SafeSucc"], r["policy"]))

    aggregate = [{"policy": agg.policy, "method": agg.method, "runs": agg.runs, "cells": len(agg.cells),
                  "cell_list": ";".join(agg.cells), "SafeSucc_IQM": round(agg.iqm, 2),
                  "low": round(agg.low, 2), "high": round(agg.high, 2)}
                 for agg in across_seeds(frame, [*_KEY, "policy"], reps=BOOTSTRAP_REPS,
                                         random_state=RANDOM_STATE).itertuples(index=False)]
    aggregate.sort(key=lambda r: (-r["SafeSucc_IQM"], r["policy"]))
    return rows, aggregate


def _csv(rows: list[dict], fields: list[str]) -> str:
    return pd.DataFrame(rows, columns=fields, dtype=object).to_csv(index=False, lineterminator="\n")


ROW_FIELDS = (["cell", "policy", "method", "train_domain", "train_n_objects", "preset", "runs", "episodes"]
              + [f"{m}{s}" for m in METRICS for s in ("", "_low", "_high")] + ["env_version", "package_version"])
AGG_FIELDS = ["policy", "method", "runs", "cells", "cell_list", "SafeSucc_IQM", "low", "high"]


def _cell_text(text: str) -> str:
    return text.replace("|", "\\|")  # an outside method's label may hold one


def render_markdown(rows: list[dict], aggregate: list[dict], rejected: list[str]) -> str:
    lines = ["# vltsafe-bench leaderboard", "",
             "Generated by `vltsafe-bench leaderboard` from `results/raw/` only; do not edit by hand.",
             "Percent of episodes with Wilson 95 % intervals; training seeds pooled. Only evaluations on the "
             "published seeds of a registered env version are listed.", ""]
    if not rows:
        lines += ["No accepted results yet.", ""]
    current = None
    for row in rows:
        if row["cell"] != current:
            current = row["cell"]
            lines += ["", f"## {current}", "",
                      "| # | Policy | Runs | Episodes | SafeSucc ↑ | StackFail ↓ | ObjFail ↓ | OutOfBounds | Timeout "
                      "| SimUnstable | Env |",
                      "|---:|---|---:|---:|---:|---:|---:|---:|---:|---:|---|"]
            rank = 0
        rank += 1
        rates = " | ".join(f"{row[m]:.1f} [{row[m + '_low']:.1f}, {row[m + '_high']:.1f}]" for m in METRICS)
        lines.append(f"| {rank} | {_cell_text(row['policy'])} | {row['runs']} | {row['episodes']} | {rates} "
                     f"| {row['env_version']} |")
    if aggregate:
        lines += ["", "## Aggregate: IQM of per-run SafeSucc across cells and training seeds", "",
                  f"Stratified bootstrap, {BOOTSTRAP_REPS} replicates, random_state={RANDOM_STATE}; "
                  "with one run per cell the interval collapses to the point.", "",
                  "| Policy | Runs | Cells | IQM SafeSucc | 95 % interval |", "|---|---:|---:|---:|---|"]
        for agg in aggregate:
            lines.append(f"| {_cell_text(agg['policy'])} | {agg['runs']} | {agg['cells']} "
                         f"| {agg['SafeSucc_IQM']:.1f} | [{agg['low']:.1f}, {agg['high']:.1f}] |")
    if rejected:
        lines += ["", "## Rejected entries", "", *[f"- {r}" for r in rejected]]
    return "\n".join(lines) + "\n"


def write_leaderboard(results_root: str | os.PathLike, out_dir: str | os.PathLike = "leaderboards",
                      skip_invalid: bool = False, registry: Registry | None = None) -> list[Path]:
    """Check every stored evaluation and write the leaderboard files.

    Raises:
        LeaderboardError: some entry is invalid and ``skip_invalid`` is false (nothing written).
    """
    registry = registry if registry is not None else benchmark_registry()
    accepted, rejected = [], []
    unreadable: list[str] = []
    entries = load_evaluations(results_root, invalid=unreadable if skip_invalid else None)
    clashes = name_clashes(entries)
    for entry in entries:
        problems = check_entry(entry, registry) + ([clashes[entry.path]] if entry.path in clashes else [])
        if problems:
            rejected.append(f"{entry.path}: " + "; ".join(problems))
        else:
            accepted.append(entry)
    rejected += unreadable
    if rejected and not skip_invalid:
        raise LeaderboardError("rejected results (fix them, or pass --skip-invalid to leave them out):\n  "
                               + "\n  ".join(rejected))
    rows, aggregate = leaderboard_rows(accepted)
    out = Path(out_dir)
    return [write_text_atomic(out / "leaderboard.md", render_markdown(rows, aggregate, rejected)),
            write_text_atomic(out / "leaderboard.csv", _csv(rows, ROW_FIELDS)),
            write_text_atomic(out / "aggregate.csv", _csv(aggregate, AGG_FIELDS))]
