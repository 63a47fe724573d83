"""The task's two failure modes and its solution exist in simulation (docs/design.md §2 Physics).

Each check runs 50 seeded episodes with every clutter object ``any_contact``, so only the
stack and the goal decide the outcome.
"""
import collections

import gymnasium as gym
import numpy as np
import pytest

import vltsafe_bench  # noqa: F401
from vltsafe_bench.scripted import ScriptedPullController

EPISODES = 50


def outcomes(policy, n_objects=6, seeds=range(5000, 5000 + EPISODES)):
    env = gym.make("VLTSafe/PullFromStack-v0", domain="RandomConst", n_objects=n_objects)
    counts = collections.Counter()
    for seed in seeds:
        obs, info = env.reset(seed=seed, options={"constraint_types": ["any_contact"] * n_objects})
        terminated = truncated = False
        while not (terminated or truncated):
            obs, _, terminated, truncated, info = env.step(policy(obs))
        counts[info["outcome"] if terminated else "timeout"] += 1
    env.close()
    return counts


@pytest.mark.slow
def test_slow_pull_drags_the_top_box_along():
    # 0.2 m/s toward the goals: action 0.1 moves the target 2 mm per 10 ms step.
    counts = outcomes(lambda obs: np.array([-0.1, 0.0, 0.0]))
    assert counts["stack_fail"] >= 0.8 * EPISODES, counts


@pytest.mark.slow
def test_lift_throws_the_top_box():
    counts = outcomes(lambda obs: np.array([0.0, 0.0, 1.0]))
    assert counts["stack_fail"] >= 0.8 * EPISODES, counts


@pytest.mark.slow
def test_scripted_quick_low_pull_succeeds():
    controller = ScriptedPullController()
    counts = outcomes(lambda obs: controller.predict(obs)[0])
    assert counts["success"] >= 0.8 * EPISODES, counts
