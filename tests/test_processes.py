"""Worker processes end with their parent: kill -9 the parent, the workers are gone soon after."""
import os
import signal
import subprocess
import sys
import textwrap
import time

import pytest

GONE_WITHIN_S = 5.0


def alive(pid: int) -> bool:
    """Running (a zombie, dead but not yet reaped, counts as gone)."""
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().rpartition(")")[2].split()[0] != "Z"
    except FileNotFoundError:
        return False
    except OSError:  # no /proc: ask the kernel
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return False
        return True


def workers_outlive_a_killed_parent(parent_code: str, timeout: float = 120.0) -> list[int]:
    """Run ``parent_code`` (it prints its workers' pids on one line, then waits), kill -9 it, and
    return the pids still alive GONE_WITHIN_S seconds later (killing them)."""
    parent = subprocess.Popen([sys.executable, "-c", textwrap.dedent(parent_code)], stdin=subprocess.PIPE,
                              stdout=subprocess.PIPE, text=True, cwd=os.getcwd(),
                              env={**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)})
    try:
        line = parent.stdout.readline()  # blocks until the workers are up (bounded by the timeout below)
        pids = [int(p) for p in line.split()]
        assert pids, f"the parent printed no worker pids: {line!r}"
        assert all(alive(pid) for pid in pids)
    finally:
        parent.kill()
        parent.wait(timeout=timeout)
    deadline = time.monotonic() + GONE_WITHIN_S
    while time.monotonic() < deadline and any(alive(pid) for pid in pids):
        time.sleep(0.05)
    survivors = [pid for pid in pids if alive(pid)]
    for pid in survivors:  # do not leave them behind for the rest of the suite
        os.kill(pid, signal.SIGKILL)
    return survivors


@pytest.mark.parametrize("context", ["fork", "spawn"])
def test_sliced_vector_env_workers_die_with_their_parent(context):
    survivors = workers_outlive_a_killed_parent(f"""
        import sys, gymnasium as gym
        from vltsafe_bench.envs.vector import SlicedVectorEnv
        envs = SlicedVectorEnv([lambda: gym.make("CartPole-v1")] * 3, n_processes=3, context={context!r})
        envs.reset(seed=0)
        print(" ".join(str(p.pid) for p in envs._processes), flush=True)
        sys.stdin.read()  # until killed
    """)
    assert survivors == [], f"workers {survivors} outlived their killed parent"


def test_pool_workers_with_the_guard_die_with_their_parent():
    # The initializer the evaluation pool, the periodic checker and the demonstration recorder
    # give their spawn pools runs exit_with_parent first; this is that pool, bare.
    survivors = workers_outlive_a_killed_parent("""
        import multiprocessing, os, sys
        from concurrent.futures import ProcessPoolExecutor
        from vltsafe_bench.processes import exit_with_parent
        if __name__ == "__main__":
            pool = ProcessPoolExecutor(2, mp_context=multiprocessing.get_context("spawn"),
                                       initializer=exit_with_parent)
            pids = {pool.submit(os.getpid).result() for _ in range(8)}
            print(" ".join(map(str, pids)), flush=True)
            sys.stdin.read()
    """)
    assert survivors == [], f"pool workers {survivors} outlived their killed parent"


def test_the_guard_leaves_a_worker_alone_while_its_parent_lives():
    child = subprocess.run(
        [sys.executable, "-c", "import time; from vltsafe_bench.processes import exit_with_parent; "
                               "exit_with_parent(0.01); time.sleep(0.3); print('still here')"],
        capture_output=True, text=True, timeout=60, env={**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)})
    assert child.returncode == 0 and "still here" in child.stdout


class GuardCalled(BaseException):  # BaseException: no initializer's "except Exception" swallows it
    pass


@pytest.mark.parametrize("module, args", [
    ("vltsafe_bench.eval.pool", (b"not a pickle", [])),
    ("vltsafe_bench.eval.periodic", ("NoSuchEnv-v0", [])),
    ("vltsafe_bench.demonstrations", ("scripted", (), "NoSuchEnv-v0", [])),
    ("vltsafe_bench.runs.local", ()),
])
def test_every_pool_initializer_starts_with_the_guard(module, args, monkeypatch):
    import importlib

    target = importlib.import_module(module)

    def guard(*_args, **_kwargs):
        raise GuardCalled

    monkeypatch.setattr(target, "exit_with_parent", guard)
    with pytest.raises(GuardCalled):  # before the initializer does anything with its arguments
        target._worker_init(*args)
