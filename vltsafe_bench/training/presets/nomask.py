"""VLTSafe-NoMask: ReachAvoidDDPG with the object-centric transformer and full attention.

The same networks as :mod:`~vltsafe_bench.training.presets.vltsafe`; every real token attends
to every real token (padding is never attended). The ablation of the paper's attention mask
(Table 1, Fig. 3).

Presets mirror VLTSafe's so that the two differ only in the mask:

- ``paper``: docs/reference.md §6 / App. Table 2; needs a GPU (about a week on 2 CPU cores).
- ``cpu``: demonstration-seeded, under two hours on 2 CPU cores; the same recipe as VLTSafe's
  ``cpu`` preset (see :mod:`vltsafe_bench.training.presets.vltsafe`).
- ``smoke``: a few hundred steps.

Run: ``vltsafe-bench train --method nomask --preset cpu --out runs/nomask-cpu-s0 --seed 0``.
"""
from vltsafe_bench.methods import builtin_method
from vltsafe_bench.policies.transformer import TransformerConfig
from vltsafe_bench.training.config import CPU_SCHEDULE, DEMO_SEEDED, SMOKE, TrainConfig, policy_of

METHOD = "nomask"
POLICY = policy_of(METHOD)  # the SB3 policy class, from the method table
FULL = TransformerConfig(attention=str(builtin_method(METHOD).attention))  # "full"; TransformerConfig checks it

PRESETS: dict[str, TrainConfig] = {
    "paper": TrainConfig(policy=POLICY, transformer=FULL),
    "cpu": TrainConfig(
        policy=POLICY,
        transformer=TransformerConfig(attention=FULL.attention, n_embd=64, ff_hidden=128, actor_modes=4),
        **DEMO_SEEDED,
        **CPU_SCHEDULE,
        total_steps=30_000,
        batch_size=64,
        buffer_size=250_000,
        eval_every=15_000,
        checkpoint_every=15_000,
    ),
    "smoke": TrainConfig(
        policy=POLICY,
        transformer=FULL,
        **SMOKE,
    ),
}
