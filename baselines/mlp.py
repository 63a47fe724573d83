"""MLP: ReachAvoidDDPG with five-layer MLPs (width 256, ReLU) on the flattened observation.

The presets (``paper``, ``cpu``, ``smoke``) and why each differs from the paper's recipe:
:mod:`vltsafe_bench.training.presets.mlp` (package code, so an installed package trains too).
This file runs them:

    python baselines/mlp.py --preset cpu --out runs/mlp-cpu-s0 --seed 0
    python baselines/mlp.py --list

which is ``vltsafe-bench train --method mlp ...`` with the same arguments.
"""
import sys

from vltsafe_bench.training.cli import main
from vltsafe_bench.training.presets.mlp import METHOD, PRESETS  # noqa: F401  (PRESETS: this method's presets)

if __name__ == "__main__":
    sys.exit(main(["--method", METHOD, *sys.argv[1:]]))
