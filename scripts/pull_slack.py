"""How much slack the demonstrator's pull-out leaves a learner that imitates it only roughly.

    python scripts/pull_slack.py --env VLTSafe/AllFragileConst-N6-v0 --scenes 200

On training-range reset states (seeds ``--first`` onwards, never the published bank), each
demonstrator's first action is turned by ±θ in the table plane; printed is the share of scenes
where both turned pulls are still safe pulls by the planner's own test
(``planner.pull.is_safe_pull`` with the default margins). Compared: the planner with half its
lag feedback and no wide pull margin, and the ``cpu`` recipe's demonstrator
(``DEMO_SEEDED["demo_options"]``). A cloned actor's pull is typically 10-15° off the planner's.
"""
from __future__ import annotations

import argparse
import sys

import numpy as np


def turned(direction: np.ndarray, degrees: float) -> np.ndarray:
    """The x-y ``direction`` rotated by ``degrees`` in the table plane."""
    angle = np.deg2rad(degrees)
    c, s = np.cos(angle), np.sin(angle)
    return np.array([c * direction[0] - s * direction[1], s * direction[0] + c * direction[1]])


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", default="VLTSafe/AllFragileConst-N6-v0")
    parser.add_argument("--scenes", type=int, default=200)
    parser.add_argument("--first", type=int, default=120_000, help="first reset seed (training range)")
    parser.add_argument("--angles", type=float, nargs="+", default=[0.0, 8.0, 12.0, 16.0, 20.0])
    args = parser.parse_args(argv)

    import gymnasium as gym

    from vltsafe_bench.demonstrations import make_demonstrator
    from vltsafe_bench.eval.seeds import assert_not_training_seed
    from vltsafe_bench.planner.pull import is_safe_pull
    from vltsafe_bench.planner.scene import scene_from_tokens
    from vltsafe_bench.training.config import DEMO_SEEDED

    assert_not_training_seed(args.first + args.scenes - 1)
    demonstrators = {"planner, half lag feedback": make_demonstrator("planner", (("lag_feedback", 0.5),)),
                     "cpu recipe's demonstrator": make_demonstrator("planner", DEMO_SEEDED["demo_options"])}
    env = gym.make(args.env)
    safe = {name: np.zeros((args.scenes, len(args.angles)), dtype=bool) for name in demonstrators}
    for row, seed in enumerate(range(args.first, args.first + args.scenes)):
        obs, _ = env.reset(seed=seed)
        scene = scene_from_tokens(obs["tokens"], obs["token_mask"])
        for name, demonstrator in demonstrators.items():
            pull = np.asarray(demonstrator.predict(obs, deterministic=True)[0], dtype=float)[:2]
            safe[name][row] = [all(is_safe_pull(scene, turned(pull, sign * angle)) for sign in (1, -1))
                               for angle in args.angles]
    env.close()
    print(f"{args.env}, {args.scenes} reset states from seed {args.first}: share whose pull stays safe turned by ±θ")
    print(f"{'demonstrator':30s}" + "".join(f"{angle:>8.0f}°" for angle in args.angles))
    for name, table in safe.items():
        print(f"{name:30s}" + "".join(f"{share:9.3f}" for share in table.mean(axis=0)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
