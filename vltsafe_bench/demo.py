"""``vltsafe-bench demo``: the scripted controller on a few seeded episodes, and a picture.

    vltsafe-bench demo [--episodes 5] [--domain RandomConst] [--objects 6] [--seed 0]
                       [--image demo_scene.png]

Clutter constraints are in force, so the scripted controller (which ignores them) also
shows what an unsafe-but-capable policy scores.
"""
from __future__ import annotations

import argparse
import collections

import numpy as np
from tqdm import tqdm

from vltsafe_bench.domains import DOMAINS


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="vltsafe-bench demo", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--episodes", type=int, default=5)
    parser.add_argument("--domain", default="RandomConst", choices=DOMAINS)
    parser.add_argument("--objects", type=int, default=6, help="clutter objects, 2..14")
    parser.add_argument("--seed", type=int, default=0, help="reset seed of the first episode")
    parser.add_argument("--image", default="demo_scene.png", help="where to write the scene picture")
    return parser


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    import gymnasium as gym
    import imageio.v3 as iio

    import vltsafe_bench  # noqa: F401
    from vltsafe_bench.scripted import ScriptedPullController

    env = gym.make("VLTSafe/PullFromStack-v0", domain=args.domain, n_objects=args.objects,
                   render_mode="rgb_array")
    controller = ScriptedPullController()
    counts: collections.Counter = collections.Counter()
    frames = []
    for episode in tqdm(range(args.episodes), desc="episodes", unit="ep"):
        obs, info = env.reset(seed=args.seed + episode)
        if episode == 0:
            frames.append(env.render())
        terminated = truncated = False
        steps = 0
        while not (terminated or truncated):
            obs, _, terminated, truncated, info = env.step(controller.predict(obs)[0])
            steps += 1
        outcome = info["outcome"] if terminated else "timeout"
        counts[outcome] += 1
        if episode == 0:
            frames.append(env.render())
        cause = f" ({info['violated']})" if info["violated"] else ""
        tqdm.write(f"seed {args.seed + episode}: {outcome}{cause} after {steps} steps, "
                   f"target {info['target']}, objects {', '.join(info['object_names'])}")
    image = np.concatenate(frames, axis=1)
    iio.imwrite(args.image, image)
    env.close()
    print(f"\n{args.domain}, {args.objects} objects, {args.episodes} episodes of the scripted controller:")
    for outcome, count in counts.most_common():
        print(f"  {outcome:<14} {count}")
    print(f"scene of seed {args.seed} (start | end) written to {args.image}")
    return 0
