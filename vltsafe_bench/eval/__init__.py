"""Measurement: rolling policies on seeded episodes and recording what happened.

The lowest of the three evaluation layers. :mod:`vltsafe_bench.report` (tables, figures,
leaderboard, claims) reads what it writes, and :mod:`vltsafe_bench.runs` (sweeps, the evaluation
commands) drives both; nothing here imports either of them.

Public API (torch is imported only when a learned policy is loaded):

- rollouts: :func:`evaluate`, :func:`run_episode`, :class:`EnvConfig`, :class:`Evaluation`,
  :class:`EvaluationPool`
- policies: :func:`load_policy`, :class:`PolicySpec`; the methods themselves are
  :mod:`vltsafe_bench.methods` (``METHODS`` here: the names of the registered ones)
- seeds: :func:`eval_seeds` (the published bank), :func:`is_published_prefix`
- records: :class:`EpisodeRecord`, :data:`EPISODE_OUTCOMES`, :func:`read_episodes_csv`
- metrics: :func:`wilson_interval`, :func:`outcome_rates`, :func:`iqm`,
  :func:`stratified_bootstrap_ci`
- protocols: :data:`PROTOCOLS` (``"benchmark"``, the default, and ``"paper"``)
- video: :func:`record_rollout`

Reading results and building tables is :mod:`vltsafe_bench.report` (:func:`load_evaluations`,
:func:`write_table1`, ...); sweeps are :mod:`vltsafe_bench.runs` (:func:`load_sweep`,
:func:`run_sweep`).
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
from vltsafe_bench.eval.rollout import EnvConfig, Evaluation, EvaluationPool, evaluate, run_episode
from vltsafe_bench.eval.seeds import eval_seeds, is_published_prefix

__all__ = [
    "EPISODE_OUTCOMES", "METHODS", "METRICS", "EnvConfig", "EpisodeRecord", "Evaluation", "EvaluationPool",
    "PROTOCOLS", "PolicySpec",
    "eval_seeds", "evaluate", "iqm", "is_published_prefix", "load_policy",
    "outcome_counts", "outcome_rates", "read_episodes_csv", "record_rollout", "run_episode",
    "stratified_bootstrap", "stratified_bootstrap_ci", "wilson_interval",
]


def __getattr__(name):
    if name == "METHODS":  # read when asked: installed entry points may add methods
        from vltsafe_bench.methods import method_names

        return method_names()
    if name == "record_rollout":  # imageio and the renderer load only for videos
        from vltsafe_bench.eval.video import record_rollout

        return record_rollout
    raise AttributeError(name)
