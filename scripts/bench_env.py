"""Env steps per second against the raw physics bound, on one core, and on two processes.

    python scripts/bench_env.py [--steps 3000] [--objects 2 6 10 14] [--repeats 3] [--skip-vector]

The raw bound is the time MuJoCo itself spends stepping the same model along the same
trajectory (5 substeps per env step); the ratio says how much the Python layer (action
checks, read-out, margins, tokens, info) costs. Both use this process's CPU time, so other
load on the machine does not bias them. Resets are excluded from both.

The two-process table compares 1 and 2 processes for three runners: independent processes
(the machine's own bound: on a VM the host may take CPU away, which the steal figure shows;
with 8 envs each, the bound for the working set of a 16-env vector env, since two busy cores
slow each other more when each process holds more envs),
:class:`~vltsafe_bench.envs.vector.SlicedVectorEnv` and gymnasium's ``AsyncVectorEnv``. It
needs an otherwise idle machine.
"""
from __future__ import annotations

import argparse
import multiprocessing as mp
import os
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")

import gymnasium as gym
import mujoco
import numpy as np

import vltsafe_bench  # noqa: F401  (registers the ids)
from vltsafe_bench.envs.vector import SlicedVectorEnv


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


def _plain_rate(steps: int, n_objects: int, n_envs: int = 1, barrier=None) -> float:
    """Wall-clock steps/s of ``n_envs`` envs stepped in turn in this process, resets included
    (like the vector envs), with no vector env around them."""
    envs = [gym.make(f"VLTSafe/RandomConst-N{n_objects}-v0") for _ in range(n_envs)]
    for i, env in enumerate(envs):
        env.reset(seed=i)
    rounds = max(steps // n_envs, 1)
    actions = np.repeat(_actions(rounds)[:, None], n_envs, axis=1)
    if barrier is not None:
        barrier.wait()  # the processes of a bound start together
    start = time.perf_counter()
    for round_actions in actions:
        for env, action in zip(envs, round_actions):
            _, _, terminated, truncated, _ = env.step(action)
            if terminated or truncated:
                env.reset()
    rate = rounds * n_envs / (time.perf_counter() - start)
    for env in envs:
        env.close()
    return rate


def _independent_rate(n_processes: int, steps: int, n_objects: int, n_envs: int = 1) -> float:
    """Summed steps/s of ``n_processes`` processes each stepping its own ``n_envs`` envs, nothing
    shared: what the machine's cores allow at that moment for that working set (a host that
    takes CPU away, or a cache that two busy cores share, shows here)."""
    if n_processes == 1:
        return _plain_rate(steps, n_objects, n_envs)
    ctx = mp.get_context("fork")
    barrier, results = ctx.Barrier(n_processes), ctx.Queue()
    workers = [ctx.Process(target=lambda: results.put(_plain_rate(steps, n_objects, n_envs, barrier)))
               for _ in range(n_processes)]
    for worker in workers:
        worker.start()
    total = sum(results.get() for _ in workers)
    for worker in workers:
        worker.join()
    return float(total)


def _vector_rate(make_vector, steps: int) -> float:
    envs = make_vector()
    envs.reset(seed=0)
    actions = np.repeat(_actions(steps)[:, None], envs.num_envs, axis=1)
    start = time.perf_counter()  # wall time: this figure is about using both cores
    for action in actions:
        envs.step(action)
    rate = steps * envs.num_envs / (time.perf_counter() - start)
    envs.close()
    return rate


def _cpu_times() -> np.ndarray | None:
    """(busy+idle total, steal) jiffies of all CPUs, or None off Linux."""
    try:
        with open("/proc/stat") as f:
            fields = np.array(f.readline().split()[1:9], dtype=np.int64)
    except (OSError, ValueError):
        return None
    return np.array([fields.sum(), fields[7]])


BOUND = "independent processes, 1 env each (the machine's bound)"
BOUND_8 = "independent processes, 8 envs each (the bound for 8 envs per process)"
SLICED_16 = "SlicedVectorEnv, 16 envs (8 per process)"


def two_core_table(steps: int, n_objects: int, repeats: int = 3) -> None:
    """1 vs 2 processes for independent envs, SlicedVectorEnv and AsyncVectorEnv (wall time)."""
    make = lambda: gym.make(f"VLTSafe/RandomConst-N{n_objects}-v0")  # noqa: E731
    sliced = lambda n_envs, n_processes: lambda: SlicedVectorEnv([make] * n_envs, n_processes=n_processes)  # noqa: E731
    rounds = lambda n_envs: max(steps // n_envs, 1)  # noqa: E731  (every figure: ~steps env steps)
    runners = {
        BOUND: (lambda: _independent_rate(1, steps, n_objects), lambda: _independent_rate(2, steps, n_objects)),
        BOUND_8: (lambda: _independent_rate(1, steps, n_objects, 8), lambda: _independent_rate(2, steps, n_objects, 8)),
        SLICED_16: (lambda: _vector_rate(sliced(16, 1), rounds(16)), lambda: _vector_rate(sliced(16, 2), rounds(16))),
        "SlicedVectorEnv, 32 envs (16 per process)": (lambda: _vector_rate(sliced(32, 1), rounds(32)),
                                                      lambda: _vector_rate(sliced(32, 2), rounds(32))),
        "SlicedVectorEnv, 2 envs": (lambda: _vector_rate(sliced(2, 1), rounds(2)),
                                    lambda: _vector_rate(sliced(2, 2), rounds(2))),
        "gymnasium AsyncVectorEnv, 1 env per process": (
            lambda: _vector_rate(lambda: gym.vector.AsyncVectorEnv([make]), rounds(1)),
            lambda: _vector_rate(lambda: gym.vector.AsyncVectorEnv([make] * 2), rounds(2))),
    }
    before = _cpu_times()
    rates = {name: ([], []) for name in runners}
    for _ in range(repeats):  # alternate, so that a change in the host's load hits every runner alike
        for name, (one, two) in runners.items():
            rates[name][0].append(one())
            rates[name][1].append(two())
    after = _cpu_times()
    stolen = None if before is None else 100 * (after[1] - before[1]) / max(after[0] - before[0], 1)
    steal = "" if stolen is None else f"; the host took {stolen:.0f} % of the CPU time (steal)"
    print(f"\nTwo processes, n_objects={n_objects}, resets included, wall time, median of {repeats}{steal}")
    print("| runner | 1 process steps/s | 2 processes steps/s | speed-up (runs) |")
    print("|---|---|---|---|")
    medians = {}
    for name, (one, two) in rates.items():
        a, b = float(np.median(one)), float(np.median(two))
        medians[name] = (a, b)
        runs = ", ".join(f"{y / x:.2f}" for x, y in zip(one, two))
        print(f"| {name} | {a:,.0f} | {b:,.0f} | {b / a:.2f}x ({runs}) |")
    plain = medians[BOUND][0]
    one, two = medians[SLICED_16]
    bound_one, bound_two = medians[BOUND_8]
    print(f"SlicedVectorEnv, 16 envs on 2 processes: {two / plain:.2f}x one plain env in one process; its speed-up "
          f"is {(two / one) / (bound_two / bound_one):.0%} of the bound for 8 envs per process")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=3000)
    parser.add_argument("--objects", type=int, nargs="+", default=[2, 6, 10, 14])
    parser.add_argument("--vector-steps", type=int, default=3000, help="env steps per two-process figure")
    parser.add_argument("--repeats", type=int, default=3, help="runs per two-process figure (the median is shown)")
    parser.add_argument("--skip-vector", action="store_true", help="only the one-core table")
    args = parser.parse_args()
    print(f"MuJoCo {mujoco.__version__}, {args.steps} steps per figure, one core")
    print("| n_objects | env steps/s | raw bound steps/s | env / raw |")
    print("|---|---|---|---|")
    for n in args.objects:
        env, raw = rates(n, args.steps)
        print(f"| {n} | {env:,.0f} | {raw:,.0f} | {env / raw:.2f} |")
    if not args.skip_vector:
        two_core_table(args.vector_steps, 6, args.repeats)


if __name__ == "__main__":
    main()
