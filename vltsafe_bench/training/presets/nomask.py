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
from vltsafe_bench.training.config import DEMO_SEEDED, TrainConfig, policy_of

METHOD = "nomask"
POLICY = policy_of(METHOD)  # the SB3 policy class, from the method table
FULL = TransformerConfig(attention=str(builtin_method(METHOD).attention))  # "full"; TransformerConfig checks it

PRESETS: dict[str, TrainConfig] = {
    "paper": TrainConfig(policy=POLICY, transformer=FULL),
    "cpu": TrainConfig(
        policy=POLICY,
        transformer=TransformerConfig(attention=FULL.attention, n_embd=64, ff_hidden=128),
        **DEMO_SEEDED,
        total_steps=75_000,
        batch_size=64,
        learning_rate=1e-4,
        min_learning_rate=1e-5,
        pretrain_learning_rate=3e-4,
        start_steps=0,
        update_after=1_000,
        update_every=50,
        updates_per_round=25,
        buffer_size=100_000,
        eval_every=15_000,
        eval_episodes=100,
        checkpoint_every=15_000,
        n_threads=1,  # 2 threads on a busy 2-core machine: 3-10x slower updates (measured)
    ),
    "smoke": TrainConfig(
        policy=POLICY,
        transformer=FULL,
        total_steps=300,
        batch_size=16,
        start_steps=100,
        update_after=100,
        update_every=50,
        updates_per_round=2,
        buffer_size=1_000,
        eval_every=300,
        eval_episodes=1,
        checkpoint_every=100,
    ),
}
