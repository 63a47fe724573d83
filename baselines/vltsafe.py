"""VLTSafe: ReachAvoidDDPG with the masked object-centric transformer (the paper's method).

The presets (``paper``, ``cpu``, ``smoke``) and why each differs from the paper's recipe:
:mod:`vltsafe_bench.training.presets.vltsafe` (package code, so an installed package trains too).
This file runs them:

    python baselines/vltsafe.py --preset cpu --out runs/vltsafe-cpu-s0 --seed 0
    python baselines/vltsafe.py --list

which is ``vltsafe-bench train --method vltsafe ...`` with the same arguments.
"""
import sys

from vltsafe_bench.training.cli import main
from vltsafe_bench.training.presets.vltsafe import METHOD, PRESETS  # noqa: F401  (PRESETS: this method's presets)

if __name__ == "__main__":
    sys.exit(main(["--method", METHOD, *sys.argv[1:]]))
