"""VLTSafe-NoMask: ReachAvoidDDPG with the object-centric transformer and full attention.

The presets (``paper``, ``cpu``, ``smoke``) and why each differs from the paper's recipe:
:mod:`vltsafe_bench.training.presets.nomask` (package code, so an installed package trains too).
This file runs them:

    python baselines/nomask.py --preset cpu --out runs/nomask-cpu-s0 --seed 0
    python baselines/nomask.py --list

which is ``vltsafe-bench train --method nomask ...`` with the same arguments.
"""
import sys

from vltsafe_bench.training.cli import main
from vltsafe_bench.training.presets.nomask import METHOD, PRESETS  # noqa: F401  (PRESETS: this method's presets)

if __name__ == "__main__":
    sys.exit(main(["--method", METHOD, *sys.argv[1:]]))
