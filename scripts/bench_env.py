"""Env steps per second against the raw physics bound, on one core, and a 2-process vector env.

    python scripts/bench_env.py [--steps 3000] [--objects 2 6 10 14]

The raw bound is the time MuJoCo itself spends stepping the same model along the same
trajectory (5 substeps per env step); the ratio says how much the Python layer (action
checks, read-out, margins, tokens, info) costs. Both use this process's CPU time, so other
load on the machine does not bias them. Resets are excluded from both.
"""
from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")

import gymnasium as gym
import mujoco
import numpy as np

import vltsafe_bench  # noqa: F401  (registers the ids)


def _actions(n: int, seed: int = 0) -> np.ndarray:
    # Small random actions keep episodes long (a full-speed random walk fails the stack fast).
    return np.random.default_rng(seed).uniform(-0.05, 0.05, size=(n, 3)).astype(np.float32)


def rates(n_objects: int, steps: int) -> tuple[float, float]:
    """(env steps/s, raw bound steps/s) along one trajectory.

    The raw bound is the time spent inside ``mj_step`` (5 substeps per env step) on the very
    same states, measured around the simulator call: physics with no Python around it. CPU
    time of this process is used, so other load on the machine does not enter either figure.
    """
    env = gym.make("VLTSafe/PullFromStack-v0", n_objects=n_objects, domain="RandomConst")
    env.reset(seed=0)
    sim = env.unwrapped.sim
    model, data = sim.model, sim.data
    physics_time = 0.0

    def timed_physics():
        nonlocal physics_time
        sim._arm_ctrl[:] = sim._arm_bias
        start = time.process_time()
        mujoco.mj_step(model, data, 5)
        physics_time += time.process_time() - start

    sim.step_physics = timed_physics
    elapsed = 0.0
    for action in _actions(steps):
        start = time.process_time()
        _, _, terminated, truncated, _ = env.step(action)
        elapsed += time.process_time() - start
        if terminated or truncated:
            del sim.step_physics  # resets use the plain method and are not timed
            physics_before = physics_time
            env.reset()
            physics_time = physics_before
            sim = env.unwrapped.sim
            model, data = sim.model, sim.data
            sim.step_physics = timed_physics
    env.close()
    return steps / elapsed, steps / physics_time


def _vector_rate(n_envs: int, steps: int, n_objects: int) -> float:
    envs = gym.vector.AsyncVectorEnv(
        [lambda: gym.make("VLTSafe/PullFromStack-v0", n_objects=n_objects) for _ in range(n_envs)],
        autoreset_mode=gym.vector.AutoresetMode.NEXT_STEP,
    )
    envs.reset(seed=0)
    actions = np.repeat(_actions(steps)[:, None], n_envs, axis=1)
    start = time.perf_counter()  # wall time: this figure is about using both cores
    for action in actions:
        envs.step(action)
    rate = steps * n_envs / (time.perf_counter() - start)
    envs.close()
    return rate


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=3000)
    parser.add_argument("--objects", type=int, nargs="+", default=[2, 6, 10, 14])
    args = parser.parse_args()
    print(f"MuJoCo {mujoco.__version__}, {args.steps} steps per figure, one core")
    print("| n_objects | env steps/s | raw bound steps/s | env / raw |")
    print("|---|---|---|---|")
    for n in args.objects:
        env, raw = rates(n, args.steps)
        print(f"| {n} | {env:,.0f} | {raw:,.0f} | {env / raw:.2f} |")
    # Vector envs include resets (autoreset), so compare them with each other only. Wall time,
    # alternating 1 and 2 processes three times and keeping the medians: this figure is noisy
    # and needs an otherwise idle machine.
    one, two = [], []
    for _ in range(3):
        one.append(_vector_rate(1, args.steps, 6))
        two.append(_vector_rate(2, args.steps, 6))
    one_rate, two_rate = float(np.median(one)), float(np.median(two))
    print(f"\nAsyncVectorEnv, n_objects=6, resets included, median of 3: 1 process {one_rate:,.0f} steps/s, "
          f"2 processes {two_rate:,.0f} steps/s, speed-up {two_rate / one_rate:.2f}x "
          f"(runs: {', '.join(f'{b / a:.2f}' for a, b in zip(one, two))})")


if __name__ == "__main__":
    main()
