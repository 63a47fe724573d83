"""MLP: ReachAvoidDDPG with five-layer MLPs (width 256, ReLU) on the flattened observation.

The padded tokens and the token mask are concatenated (17 x 18 + 17 = 323 inputs), so the MLP
sees objects in slot order and cannot use more slots than it was built with. 281 k parameters
in the actor and 281 k in the critic (562 k; the paper says 540 k, the reference code has 434 k
because it was built for exactly 6 objects without padding).

- ``paper``: docs/reference.md §6 / App. Table 2 with the same hyperparameters as the transformers
  (the paper's claim; the reference's own MLP config used lr 1e-3). On 2 CPU cores one update
  costs 25-40 ms: 3 M updates take about a day.
- ``cpu``: demonstration-seeded (the recipe of ``vltsafe_bench.training.config.DEMO_SEEDED``, as
  for the transformers), full width, batch 128, one update per 2 env steps, 120 k env steps,
  actor and critic learning rate 1e-4 (the paper's) decaying to 1e-5.
- ``smoke``: a few hundred steps.

Run: ``vltsafe-bench train --method mlp --preset cpu --out runs/mlp-cpu-s0 --seed 0``.
"""
from vltsafe_bench.training.config import DEMO_SEEDED, TrainConfig, policy_of

METHOD = "mlp"
POLICY = policy_of(METHOD)  # the SB3 policy class, from the method table

PRESETS: dict[str, TrainConfig] = {
    "paper": TrainConfig(policy=POLICY),
    "cpu": TrainConfig(
        policy=POLICY,
        **DEMO_SEEDED,
        total_steps=120_000,
        batch_size=128,
        learning_rate=1e-4,
        min_learning_rate=1e-5,
        pretrain_learning_rate=3e-4,
        start_steps=0,
        update_after=1_000,
        update_every=50,
        updates_per_round=25,
        buffer_size=120_000,
        eval_every=20_000,
        eval_episodes=100,
        checkpoint_every=20_000,
        n_threads=1,  # 2 threads on a busy 2-core machine: 3-10x slower updates (measured)
    ),
    "smoke": TrainConfig(
        policy=POLICY,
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
