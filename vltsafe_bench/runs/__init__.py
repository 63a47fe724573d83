"""Orchestration: sweeps of training and evaluation runs, and the evaluation commands.

The top of the evaluation layers: it drives :mod:`vltsafe_bench.training`, :mod:`vltsafe_bench.eval`
and :mod:`vltsafe_bench.report`, and nothing below imports it. Public API: :func:`load_sweep`,
:func:`run_sweep`.
"""
from vltsafe_bench.runs.sweep import load_sweep, run_sweep

__all__ = ["load_sweep", "run_sweep"]
