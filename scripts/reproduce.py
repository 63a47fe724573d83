"""Regenerate every published artefact from the committed results (CORL-style, one command).

    python scripts/reproduce.py                 # tables, figures, claims, leaderboard from results/
    python scripts/reproduce.py --run sweeps/scripted-reference.toml   # first (re)run sweeps

Sweeps skip what is already complete, so ``--run`` after an interruption resumes.
"""
from __future__ import annotations

import argparse
import sys

from vltsafe_bench.runs.commands import main as command


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--run", nargs="*", default=[], metavar="SWEEP", help="sweep files to run first")
    parser.add_argument("--backend", choices=("local", "ray"), default="local")
    parser.add_argument("--results", default="results")
    parser.add_argument("--leaderboards", default="leaderboards")
    args = parser.parse_args(argv)
    for sweep in args.run:
        code = command(["sweep", sweep, "--backend", args.backend, "--results", args.results])
        if code:
            return code
    steps = [["table", "--results", args.results],
             ["plot", "--results", args.results],
             ["claims", "--results", args.results],
             ["leaderboard", "--results", args.results, "--out", args.leaderboards]]
    for step in steps:
        code = command(step)
        if code:
            return code
    return 0


if __name__ == "__main__":
    sys.exit(main())
