"""Per-step cost of the privileged planner, and its outcomes, on training-range seeds.

    nice -n 19 python scripts/bench_planner.py --envs AllFragileConst-N6 RandomConst-N6 --episodes 30

Prints, per env, the planner's CPU time per step (mean, median, 99th percentile), how often a step
had to compute a new cost-to-go field (a memo miss), the cost of one uncached field, and the
outcomes. Seeds start at 300 000 (training range), never the published evaluation seeds.
"""
from __future__ import annotations

import argparse
import collections
import time

import gymnasium as gym
import numpy as np

import vltsafe_bench  # noqa: F401 - registers the envs
from vltsafe_bench import planner

FIRST_SEED = 300_000


def bench(env_name: str, episodes: int) -> str:
    env = gym.make(f"VLTSafe/{env_name}-v0")
    policy = planner.PlannerPolicy()
    planner._cached_field.cache_clear()
    seconds, outcomes = [], collections.Counter()
    for seed in range(FIRST_SEED, FIRST_SEED + episodes):
        observation, info = env.reset(seed=seed)
        for _ in range(300):
            start = time.process_time()
            action, _ = policy.predict(observation)
            seconds.append(time.process_time() - start)
            observation, _, terminated, truncated, info = env.step(action)
            if terminated or truncated:
                break
        outcomes[info["outcome"] if terminated else "timeout"] += 1
    env.close()
    misses = planner._cached_field.cache_info().misses
    scene = planner.scene_from_tokens(observation["tokens"], observation["token_mask"])
    obstacles = planner.obstacles_of(scene, include_top_box=True)
    start = time.process_time()
    for _ in range(10):
        planner.cost_to_go(obstacles, float(scene.box_half[2]), scene.target)
    field_ms = (time.process_time() - start) / 10 * 1e3
    ms = np.array(seconds) * 1e3
    return (f"{env_name}: {len(ms)} steps, planner {ms.mean():.2f} ms/step (median {np.median(ms):.2f}, "
            f"p99 {np.percentile(ms, 99):.1f}); new field on {misses / len(ms):.0%} of steps, "
            f"{field_ms:.1f} ms each; outcomes {dict(outcomes)}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--envs", nargs="+", default=["AllFragileConst-N6", "RandomConst-N6"],
                        help="cells as Domain-N<n>")
    parser.add_argument("--episodes", type=int, default=30)
    args = parser.parse_args()
    for env_name in args.envs:
        print(bench(env_name, args.episodes), flush=True)


if __name__ == "__main__":
    main()
