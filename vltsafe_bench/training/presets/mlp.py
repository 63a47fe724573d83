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
from vltsafe_bench.training.config import CPU_SCHEDULE, DEMO_SEEDED, SMOKE, TrainConfig, policy_of

METHOD = "mlp"
POLICY = policy_of(METHOD)  # the SB3 policy class, from the method table

PRESETS: dict[str, TrainConfig] = {
    "paper": TrainConfig(policy=POLICY),
    "cpu": TrainConfig(
        policy=POLICY,
        **DEMO_SEEDED,
        **CPU_SCHEDULE,
        total_steps=120_000,
        batch_size=128,
        buffer_size=250_000,
        eval_every=20_000,
        checkpoint_every=20_000,
    ),
    "smoke": TrainConfig(
        policy=POLICY,
        **SMOKE,
    ),
}
