"""SafeSucc of checkpoints on training-range scenes, as the relabelling rounds and checks roll them.

    python scripts/check_scenes.py --env VLTSafe/RandomConst-N6-v0 A/best.zip B/best.zip
    python scripts/check_scenes.py --env VLTSafe/RandomConst-N6-v0 A/best.zip --noise 0.05 --noise-seeds 2

Each checkpoint acts deterministically (the argmax candidate) in ``--scenes`` training-range
scenes from reset seed ``--first`` on (neither the demonstrations', the rounds', the periodic
checks' nor the published bank's), on 16 envs stepped in lockstep with one batched forward pass
a step (:func:`vltsafe_bench.eval.periodic.roll_batch`, as ``scripts/clone_offline.py`` checks).
With ``--noise STD`` each checkpoint is rolled again with Gaussian noise of that std on its
actions (clipped to the action bounds), once per noise seed, and the scenes that it turns from
success to failure or back are counted: how close to the edge of success the policy runs.
With ``--choose-by-critic`` a multi-mode actor is rolled once more taking, in every state, the
candidate its critic values most instead of the best-scored one: whether the critic ranks the
actor's own candidates (a critic that cannot is no guide for the RL phase either).
"""
from __future__ import annotations

import argparse
from pathlib import Path


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("checkpoints", nargs="+", type=Path, help="ReachAvoidDDPG checkpoints (best.zip)")
    parser.add_argument("--env", default="VLTSafe/AllFragileConst-N6-v0")
    parser.add_argument("--scenes", type=int, default=200, help="episodes per checkpoint")
    parser.add_argument("--first", type=int, default=780_000, help="first reset seed (training range)")
    parser.add_argument("--noise", type=float, default=0.0, help="std of the action noise of the extra rollouts")
    parser.add_argument("--noise-seeds", type=int, default=2, help="noisy rollouts per checkpoint")
    parser.add_argument("--choose-by-critic", action="store_true",
                        help="also roll each (multi-mode) actor taking the candidate its critic values most")
    args = parser.parse_args(argv)
    if args.noise < 0:
        parser.error(f"--noise must be >= 0, got {args.noise}")
    for path in args.checkpoints:
        if not path.is_file():
            parser.error(f"{path} does not exist: give ReachAvoidDDPG checkpoints (best.zip)")

    import gymnasium as gym
    import numpy as np
    import torch

    from vltsafe_bench.algos import ReachAvoidDDPG
    from vltsafe_bench.eval.metrics import outcome_counts
    from vltsafe_bench.eval.periodic import roll_batch
    from vltsafe_bench.eval.seeds import assert_not_training_seed
    from vltsafe_bench.training.dagger import ROLLOUT_ENVS, noisy_actions

    assert_not_training_seed(args.first + args.scenes - 1)
    torch.set_num_threads(1)
    envs = [gym.make(args.env) for _ in range(ROLLOUT_ENVS)]
    low, high = envs[0].action_space.low, envs[0].action_space.high
    seeds = list(range(args.first, args.first + args.scenes))
    print(f"{args.env}: {args.scenes} scenes from seed {args.first}")

    class Noisy:
        """The policy's deterministic actions plus the rounds' clipped Gaussian noise."""

        def __init__(self, policy, rng: np.random.Generator):
            self.policy, self.rng = policy, rng

        def predict(self, batch, deterministic: bool = True):
            actions = np.asarray(self.policy.predict(batch, deterministic=True)[0])
            return noisy_actions(actions, args.noise, self.rng, low, high), None

    class CriticChoice:
        """The candidate that the model's critic values most (:meth:`ReachAvoidDDPG.critic_choice`)."""

        def __init__(self, model):
            self.model = model

        def predict(self, batch, deterministic: bool = True):
            observations, _ = self.model.policy.obs_to_tensor(batch)
            return self.model.critic_choice(observations).cpu().numpy(), None

    for path in args.checkpoints:
        model = ReachAvoidDDPG.load(path, device="cpu")
        policy = model.policy
        policy.set_training_mode(False)
        outcomes, _, _ = roll_batch(envs, policy, seeds)
        counts = {o: n for o, n in outcome_counts(outcomes).items() if n}
        print(f"{path}: SafeSucc {counts.get('success', 0)}/{len(outcomes)} {counts}", flush=True)
        for noise_seed in range(args.noise_seeds if args.noise else 0):
            noisy, _, _ = roll_batch(envs, Noisy(policy, np.random.default_rng(noise_seed)), seeds)
            changed = sum((a == "success") != (b == "success") for a, b in zip(outcomes, noisy))
            print(f"  noise {args.noise} (seed {noise_seed}): SafeSucc {noisy.count('success')}/{len(noisy)}, "
                  f"{changed} scenes turn between success and failure", flush=True)
        if args.choose_by_critic:
            chosen, _, _ = roll_batch(envs, CriticChoice(model), seeds)
            counts = {o: n for o, n in outcome_counts(chosen).items() if n}
            print(f"  choosing by the critic: SafeSucc {counts.get('success', 0)}/{len(chosen)} {counts}", flush=True)
    for env in envs:
        env.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
