"""VLTSafe-NoMask: ReachAvoidDDPG with the object-centric transformer and full attention.

The same networks as :mod:`~vltsafe_bench.training.presets.vltsafe`; every real token attends
to every real token (padding is never attended). The ablation of the paper's attention mask
(Table 1, Fig. 3).

Presets mirror VLTSafe's so that the two differ only in the mask:

- ``paper``: docs/reference.md §6 / App. Table 2; needs a GPU (about a week on 2 CPU cores).
- ``cpu``: demonstration-seeded, under two hours on 2 CPU cores; VLTSafe's ``cpu`` preset with
  full attention, derived from it here so that the two cannot drift apart (see
  :mod:`vltsafe_bench.training.presets.vltsafe`).
- ``smoke``: a few hundred steps.

Run: ``vltsafe-bench train --method nomask --preset cpu --out runs/nomask-cpu-s0 --seed 0``.
"""
import dataclasses

from vltsafe_bench.methods import builtin_method
from vltsafe_bench.policies.transformer import TransformerConfig
from vltsafe_bench.training.config import SMOKE, TrainConfig, policy_of
from vltsafe_bench.training.presets.vltsafe import PRESETS as VLTSAFE_PRESETS

METHOD = "nomask"
POLICY = policy_of(METHOD)  # the SB3 policy class, from the method table
FULL = TransformerConfig(attention=str(builtin_method(METHOD).attention))  # "full"; TransformerConfig checks it
VLTSAFE_CPU = VLTSAFE_PRESETS["cpu"]

PRESETS: dict[str, TrainConfig] = {
    "paper": TrainConfig(policy=POLICY, transformer=FULL),
    "cpu": dataclasses.replace(
        VLTSAFE_CPU, policy=POLICY, transformer=dataclasses.replace(VLTSAFE_CPU.transformer, attention=FULL.attention)),
    "smoke": TrainConfig(
        policy=POLICY,
        transformer=FULL,
        **SMOKE,
    ),
}
