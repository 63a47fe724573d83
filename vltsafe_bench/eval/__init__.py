"""Evaluation, result records, the paper's tables and figures, leaderboard and sweeps.

Public API (heavy pieces such as matplotlib, Ray and torch are imported only when used):

- rollouts: :func:`evaluate`, :func:`run_episode`, :class:`EnvConfig`, :class:`Evaluation`,
  :class:`EvaluationPool`
- policies: :func:`load_policy`, :class:`PolicySpec`; the methods themselves are
  :mod:`vltsafe_bench.methods` (``METHODS`` here: the names of the registered ones)
- seeds: :func:`eval_seeds` (the published bank), :func:`is_published_prefix`
- records: :class:`EpisodeRecord`, :data:`EPISODE_OUTCOMES`, :func:`read_episodes_csv`
- metrics: :func:`wilson_interval`, :func:`outcome_rates`, :func:`iqm`,
  :func:`stratified_bootstrap_ci`
- protocols: :data:`PROTOCOLS` (``"benchmark"``, the default, and ``"paper"``)
- results: :func:`load_evaluations`
- generators: :func:`write_table1`, :func:`write_figures`, :func:`write_leaderboard`
- sweeps: :func:`load_sweep`, :func:`run_sweep`
- video: :func:`record_rollout`
"""
from vltsafe_bench.eval.metrics import (
    METRICS,
    iqm,
    outcome_counts,
    outcome_rates,
    stratified_bootstrap,
    stratified_bootstrap_ci,
    wilson_interval,
)
from vltsafe_bench.eval.policies import PolicySpec, load_policy
from vltsafe_bench.eval.protocols import PROTOCOLS
from vltsafe_bench.eval.records import EPISODE_OUTCOMES, EpisodeRecord, read_episodes_csv
from vltsafe_bench.eval.results import load_evaluations
from vltsafe_bench.eval.rollout import EnvConfig, Evaluation, EvaluationPool, evaluate, run_episode
from vltsafe_bench.eval.seeds import eval_seeds, is_published_prefix

__all__ = [
    "EPISODE_OUTCOMES", "METHODS", "METRICS", "EnvConfig", "EpisodeRecord", "Evaluation", "EvaluationPool",
    "PROTOCOLS", "PolicySpec",
    "eval_seeds", "evaluate", "iqm", "is_published_prefix", "load_evaluations", "load_policy",
    "load_sweep", "outcome_counts", "outcome_rates", "read_episodes_csv", "record_rollout", "run_episode",
    "run_sweep", "stratified_bootstrap", "stratified_bootstrap_ci", "wilson_interval", "write_figures",
    "write_leaderboard", "write_table1",
]


def __getattr__(name):
    if name == "METHODS":  # read when asked: installed entry points may add methods
        from vltsafe_bench.methods import method_names

        return method_names()
    lazy = {
        "write_table1": "vltsafe_bench.eval.tables",
        "write_figures": "vltsafe_bench.eval.figures",
        "write_leaderboard": "vltsafe_bench.eval.leaderboard",
        "load_sweep": "vltsafe_bench.eval.sweep",
        "run_sweep": "vltsafe_bench.eval.sweep",
        "record_rollout": "vltsafe_bench.eval.video",
    }
    if name in lazy:
        import importlib

        return getattr(importlib.import_module(lazy[name]), name)
    raise AttributeError(name)
