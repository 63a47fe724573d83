"""``vltsafe-bench demo``: the scripted controller on a few seeded episodes, a picture, and the
same seeds for the privileged planner and the shipped learned policy.

    vltsafe-bench demo [--episodes 5] [--domain RandomConst] [--n-objects 6] [--seed 0]
                       [--image demo_scene.png] [--no-compare]

Each seed runs twice for the scripted controller: once with the domain's constraints in force,
and once with every clutter object ``any_contact``. The scripted controller ignores clutter, so
the second run shows that the pull itself is solved and the first shows what safety adds to the
task. Then the privileged planner and the VLTSafe policy shipped in ``results/checkpoints/``
(when the demo runs in a clone of the repository) run the same seeds with the constraints in
force.
"""
from __future__ import annotations

import argparse
import collections
from pathlib import Path

import numpy as np
from tqdm import tqdm

from vltsafe_bench.cells import N_OBJECTS
from vltsafe_bench.domains import DOMAINS
from vltsafe_bench.eval.episode import episode_outcome, play_episode
from vltsafe_bench.files import write_file_atomic


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="vltsafe-bench demo", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--episodes", type=int, default=5)
    parser.add_argument("--domain", default="RandomConst", choices=DOMAINS)
    from vltsafe_bench.arguments import Renamed

    parser.add_argument("--n-objects", "--objects", dest="objects", type=int, default=6, action=Renamed,
                        deprecated=["--objects"], help=f"clutter objects, {N_OBJECTS[0]}..{N_OBJECTS[-1]}")
    parser.add_argument("--seed", type=int, default=0, help="reset seed of the first episode")
    parser.add_argument("--image", default="demo_scene.png", help="where to write the scene picture")
    parser.add_argument("--no-compare", dest="compare", action="store_false",
                        help="skip the planner and the shipped learned policy")
    return parser


SHIPPED_POLICY = ("vltsafe", "results/checkpoints/vltsafe-RandomConst-N6-s0-cpu-ad6cd9/best.zip")
"""The learned policy the demo compares: method and checkpoint, relative to the repository root."""


def _comparisons(root: Path) -> list[tuple[str, object]]:
    """The planner, and the shipped learned policy when its checkpoint is there."""
    from vltsafe_bench.eval.policies import load_policy
    from vltsafe_bench.methods import builtin_method

    policies: list[tuple[str, object]] = [(builtin_method("planner").label, load_policy("planner"))]
    method, checkpoint = SHIPPED_POLICY
    path = root / checkpoint
    if path.is_file():
        policies.append((f"{builtin_method(method).label} ({path.parent.name})", load_policy(method, path)))
    else:
        print(f"(no shipped checkpoint at {path}: run the demo in a clone of the repository to compare it)")
    return policies


def _run_episode(env, controller, seed: int, options: dict | None):
    """``(outcome, steps, final info)`` of one episode."""
    *_, last = play_episode(env, controller, seed, options)
    return episode_outcome(last), last.index, last.info


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    if args.episodes < 1:
        raise SystemExit(f"vltsafe-bench demo: --episodes must be at least 1, got {args.episodes}")
    import gymnasium as gym
    import imageio.v3 as iio

    from vltsafe_bench.scripted import ScriptedPullController

    env = gym.make("VLTSafe/PullFromStack-v0", domain=args.domain, n_objects=args.objects,
                   render_mode="rgb_array")
    controller = ScriptedPullController()
    settings = {"constraints in force": None,
                "all objects any_contact": {"constraint_types": ["any_contact"] * args.objects}}
    counts = {name: collections.Counter() for name in settings}
    for episode in tqdm(range(args.episodes), desc="episodes", unit="ep"):
        seed = args.seed + episode
        for name, options in settings.items():
            outcome, steps, info = _run_episode(env, controller, seed, options)
            counts[name][outcome] += 1
            cause = f" ({info['violated']})" if info["violated"] else ""
            tqdm.write(f"seed {seed}, {name}: {outcome}{cause} after {steps} steps, target {info['target']}")
    # The picture: start and end of the first seed with its constraints in force.
    env.reset(seed=args.seed)
    start = env.render()
    _run_episode(env, controller, args.seed, None)
    picture = np.concatenate([start, env.render()], axis=1)
    write_file_atomic(args.image, lambda tmp: iio.imwrite(tmp, picture))
    print(f"\nScripted controller, {args.domain}, {args.objects} objects, {args.episodes} seeds:")
    for name, counter in counts.items():
        summary = ", ".join(f"{outcome} {count}" for outcome, count in counter.most_common())
        print(f"  {name:<24} {summary}")
    print(f"scene of seed {args.seed} (start | end) written to {args.image}")
    if args.compare:
        _compare(env, args)
    env.close()
    return 0


def _compare(env, args) -> None:
    seeds = range(args.seed, args.seed + args.episodes)
    print(f"\nThe same {args.episodes} seeds, constraints in force:")
    for label, policy in _comparisons(Path(__file__).resolve().parents[1]):
        counter = collections.Counter(_run_episode(env, policy, seed, None)[0] for seed in seeds)
        print(f"  {label:<48} {', '.join(f'{o} {c}' for o, c in counter.most_common())}")
