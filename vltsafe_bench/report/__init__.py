"""Reporting: Table 1, Figs. 3 and 4, the leaderboards and the claims report, from ``results/``.

It reads what :mod:`vltsafe_bench.eval` wrote and never runs a policy. Public API (matplotlib is
imported only when figures are drawn):

- :func:`load_evaluations`: the results tree, read and validated
- :func:`write_table1`, :func:`write_figures`, :func:`write_leaderboard`, :func:`write_claims`
"""
from vltsafe_bench.report.results import load_evaluations

__all__ = ["load_evaluations", "write_claims", "write_figures", "write_leaderboard", "write_table1"]


def __getattr__(name):
    writers = {"write_table1": "tables", "write_figures": "figures", "write_leaderboard": "leaderboard",
               "write_claims": "claims"}
    if name in writers:
        import importlib

        return getattr(importlib.import_module(f"vltsafe_bench.report.{writers[name]}"), name)
    raise AttributeError(name)
