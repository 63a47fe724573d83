"""Does a multi-mode actor head clone the planner's pull-out decision better than a single head?

    python scripts/clone_pullout.py RUN/openings --modes 1 4 --steps 4000

Clones a run's openings (the planner's first step from training-range reset states, collected by
every ``cpu`` run into ``<out>/openings/``) into the ``cpu`` preset's VLTSafe actor, once per
``--modes`` value, with the package's own cloning step (batch 256, the preset's pre-training
learning rate). Then, on ``--scenes`` held-out training-range reset states (seeds ``--first``
onwards: neither the openings' nor the published bank's), it prints the share where the actor's
pull is a safe pull by the planner's own test (``planner.pull.is_safe_pull``), the planner's own
share, and the median angle between the actor's and the planner's pull.
"""
from __future__ import annotations

import argparse
import sys
import time

import numpy as np


def angle_between(first: np.ndarray, second: np.ndarray) -> np.ndarray:
    """Unsigned angle (degrees) between the x-y parts of two ``(N, >=2)`` arrays of directions."""
    difference = np.arctan2(first[:, 1], first[:, 0]) - np.arctan2(second[:, 1], second[:, 0])
    return np.degrees(np.abs(np.angle(np.exp(1j * difference))))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("openings", help="a run's openings folder")
    parser.add_argument("--modes", type=int, nargs="+", default=[1, 4], help="actor head candidates to compare")
    parser.add_argument("--steps", type=int, default=4_000, help="cloning steps per actor")
    parser.add_argument("--scenes", type=int, default=200, help="held-out reset states")
    parser.add_argument("--first", type=int, default=120_000, help="first held-out reset seed (training range)")
    args = parser.parse_args(argv)

    import dataclasses

    import gymnasium as gym
    import torch
    from stable_baselines3.common.logger import configure

    from vltsafe_bench.algos.buffer import ReachAvoidReplayBuffer
    from vltsafe_bench.demonstrations import (
        CUT,
        OPENING_SEED_BASE,
        load_demonstrations,
        make_demonstrator,
        read_metadata,
    )
    from vltsafe_bench.eval.seeds import assert_not_training_seed
    from vltsafe_bench.planner.pull import is_safe_pull
    from vltsafe_bench.planner.scene import scene_from_tokens
    from vltsafe_bench.training.presets import get_preset
    from vltsafe_bench.training.run import make_model

    assert_not_training_seed(args.first + args.scenes - 1)
    meta = read_metadata(args.openings)
    openings = load_demonstrations(args.openings, meta["env_id"])
    if args.first < OPENING_SEED_BASE + len(openings.lengths) and OPENING_SEED_BASE < args.first + args.scenes:
        raise SystemExit(f"held-out seeds {args.first}.. overlap the openings' seeds {OPENING_SEED_BASE}..")
    torch.set_num_threads(1)
    env = gym.make(meta["env_id"])
    planner = make_demonstrator(meta["demonstrator"], tuple(sorted(meta["demonstrator_options"].items())))
    held_out = []
    for seed in range(args.first, args.first + args.scenes):
        obs, _ = env.reset(seed=seed)
        held_out.append((obs, np.asarray(planner.predict(obs, deterministic=True)[0], dtype=float)))
    scenes = [scene_from_tokens(obs["tokens"], obs["token_mask"]) for obs, _ in held_out]
    planner_pulls = np.array([pull for _, pull in held_out])
    observations = {key: torch.as_tensor(np.stack([obs[key] for obs, _ in held_out]))
                    for key in ("tokens", "token_mask")}
    rows = openings.transitions((CUT,))
    print(f"{meta['env_id']}: {len(rows['actions'])} openings from {args.openings}; "
          f"{args.scenes} held-out reset states from seed {args.first}")
    print(f"planner: safe pull in {np.mean([is_safe_pull(s, p) for s, p in zip(scenes, planner_pulls)]):.3f}")
    for modes in args.modes:
        config = get_preset("vltsafe", "cpu", env_id=meta["env_id"])
        config = dataclasses.replace(config, transformer=dataclasses.replace(config.transformer, actor_modes=modes))
        model = make_model(config, env)
        model.set_random_seed(0)
        model.set_logger(configure(None, []))
        model.set_demonstrations(ReachAvoidReplayBuffer.from_transitions(env.observation_space, env.action_space,
                                                                         device="cpu", **rows))
        start = time.perf_counter()
        model.pretrain_actor(args.steps, batch_size=256)
        with torch.no_grad():
            pulls = model.actor(observations).numpy().astype(float)
        safe = np.mean([is_safe_pull(scene, pull) for scene, pull in zip(scenes, pulls)])
        angle = float(np.median(angle_between(pulls, planner_pulls)))
        print(f"actor_modes {modes}: safe pull in {safe:.3f}, median angle to the planner's {angle:.1f}°, "
              f"{args.steps} cloning steps in {time.perf_counter() - start:.0f} s", flush=True)
    env.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
