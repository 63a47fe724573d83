"""Bring your own method: a policy written outside the package, evaluated and ranked like ours.

Any object with the stable-baselines3 signature ``predict(obs, deterministic=True) -> (action,
state)`` is a policy; a callable that returns one (here :func:`make_policy`) is what
``vltsafe-bench evaluate --policy`` takes (README, "Bring your own method")::

    cd examples
    python go_to_goal.py                                 # one episode by hand
    vltsafe-bench evaluate --policy go_to_goal:make_policy --name GoToGoal \\
        --env VLTSafe/RandomConst-N6-v0 --episodes 20 --results ../runs/byom
    vltsafe-bench leaderboard --results ../runs/byom

``GoToGoal`` reads only the observation: it drives the bottom box's centre straight at the
centre of its goal region at full speed, pressed down onto the table. It ignores the top box
and the clutter, so it is a starting point, not a safe policy.
"""
import gymnasium as gym
import numpy as np

from vltsafe_bench.core.features import BOTTOM_ROW, POSITION, TARGET, TARGETS
from vltsafe_bench.core.margins import GOAL_REGIONS


class GoToGoal:
    """Full speed from the bottom box's centre towards its goal region's centre."""

    def predict(self, observation, deterministic=True):
        box = observation["tokens"][BOTTOM_ROW]
        low, high = GOAL_REGIONS[TARGETS[int(np.argmax(box[TARGET]))]]
        towards = ((low + high) / 2 - box[POSITION])[:2]
        direction = towards / max(float(np.abs(towards).max()), 1e-6)  # the larger component is 1
        return np.array([*direction, -1.0], dtype=np.float32), None  # z = -1: keep the box on the table


def make_policy():
    """What ``--policy go_to_goal:make_policy`` calls, with no arguments."""
    return GoToGoal()


if __name__ == "__main__":  # one episode by hand: what `evaluate` does on every published seed
    env = gym.make("vltsafe_bench:VLTSafe/RandomConst-N6-v0")
    obs, info = env.reset(seed=0)
    policy, done = make_policy(), False
    while not done:
        action, _ = policy.predict(obs, deterministic=True)
        obs, reward, terminated, truncated, info = env.step(action)
        done = terminated or truncated
    print(info["outcome"])
