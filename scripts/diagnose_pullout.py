"""Where a learned policy fails the pull-out: its direction against the planner's, scene by scene.

    python scripts/diagnose_pullout.py results/checkpoints/vltsafe-AllFragileConst-N6-s0-cpu-466e37/best.zip

For each training-range scene (reset seeds ``--first`` onwards, never the published bank) the
policy acts for up to ``--steps`` steps; on every observation it meets, the planner (the
``cpu`` recipe's demonstrator, ``DEMO_SEEDED["demo_options"]``) is asked what it would do. Printed per scene: how
the episode ended within those steps (``-`` for still running), and the mean direction in the
table plane (degrees, 180 = straight back from the top box) of the first five actions of each.
The summary counts the scenes that ended in an object failure within the steps, the mean
angle between the two directions in those scenes and in the others, and the scenes whose first
action is a safe pull by the planner's own test (``planner.pull.is_safe_pull``: it frees the box
and its swept footprint keeps the planner's margin from every object it may not touch), for
the policy and for the planner.
"""
from __future__ import annotations

import argparse
import sys

import numpy as np


def planar_angle(action: np.ndarray) -> float:
    """Direction of an action in the table plane, in degrees from +x."""
    return float(np.degrees(np.arctan2(action[1], action[0])))


def angle_between(a: float, b: float) -> float:
    """Absolute difference of two directions in degrees, in 0..180."""
    return abs((a - b + 180.0) % 360.0 - 180.0)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("checkpoint")
    parser.add_argument("--method", default="vltsafe")
    parser.add_argument("--env", default="VLTSafe/AllFragileConst-N6-v0")
    parser.add_argument("--scenes", type=int, default=40)
    parser.add_argument("--first", type=int, default=700_000, help="first reset seed (training range)")
    parser.add_argument("--steps", type=int, default=25)
    args = parser.parse_args(argv)

    import gymnasium as gym
    import torch

    from vltsafe_bench.demonstrations import make_demonstrator
    from vltsafe_bench.eval.policies import load_policy
    from vltsafe_bench.eval.seeds import assert_not_training_seed
    from vltsafe_bench.planner.pull import is_safe_pull
    from vltsafe_bench.planner.scene import scene_from_tokens

    assert_not_training_seed(args.first + args.scenes - 1)
    torch.set_num_threads(1)
    policy = load_policy(args.method, args.checkpoint)
    from vltsafe_bench.training.config import DEMO_SEEDED

    planner = make_demonstrator("planner", DEMO_SEEDED["demo_options"])
    env = gym.make(args.env)
    failed, gaps, safe_first = [], [], []
    for seed in range(args.first, args.first + args.scenes):
        obs, _ = env.reset(seed=seed)
        scene = scene_from_tokens(obs["tokens"], obs["token_mask"])
        mine, theirs, ended = [], [], "-"
        for _ in range(args.steps):
            action, _ = policy.predict(obs, deterministic=True)
            mine.append(np.asarray(action, dtype=float))
            theirs.append(np.asarray(planner.predict(obs, deterministic=True)[0], dtype=float))
            obs, _, terminated, truncated, info = env.step(action)
            if terminated or truncated:
                ended = str(info["outcome"])
                break
        safe_first.append([is_safe_pull(scene, first[0], planner.config) for first in (mine, theirs)])
        own, planned = planar_angle(np.mean(mine[:5], axis=0)), planar_angle(np.mean(theirs[:5], axis=0))
        failed.append(ended == "object_fail")
        gaps.append(angle_between(own, planned))
        print(f"seed {seed}: {ended:12s} policy {own:7.1f}°  planner {planned:7.1f}°")
    failed_mask, gap = np.array(failed), np.array(gaps)
    print(f"\n{failed_mask.sum()} of {len(gaps)} scenes: object failure within {args.steps} steps")
    for name, mask in (("those", failed_mask), ("the others", ~failed_mask)):
        if mask.any():
            print(f"mean angle between the policy's and the planner's pull-out, {name}: {gap[mask].mean():.0f}°")
    own_safe, planner_safe = np.array(safe_first).sum(axis=0)
    print(f"first action a safe pull: policy {own_safe} of {len(gaps)}, planner {planner_safe} of {len(gaps)}")
    env.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
