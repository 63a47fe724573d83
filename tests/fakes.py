"""A tiny stand-in env and policies for testing the evaluation tools without MuJoCo or torch.

``FakePullEnv`` speaks the benchmark's ``info`` contract (``l_x``, ``g_x``, ``g_stack``,
``g_objects``, ``cost``, ``is_success``, ``outcome``, ``violated``, ``object_names``,
``constraint_types``, ``observed_constraint_types``, ``target``) but its dynamics are a scripted
draw: at reset the seed picks an outcome and the step at which it happens. A policy whose first
action coordinate is large (``>= 0.5``) turns failures into successes, so the tests can tell a
good policy from a bad one. ``timeout`` episodes simply run into the ``TimeLimit``. With
``failure_check="contact"`` (the paper's protocol) a drawn ``object_fail`` is a near miss that
touches nothing: the episode succeeds instead, so the two protocols give different numbers.

Importing this module registers ``VLTSafeFake/PullFromStack-v0`` (kwargs ``domain``,
``n_objects``) and ``VLTSafeFake/<Domain>-N<n>-v0`` with ``max_episode_steps=40``; use the id
with the module prefix, ``"tests.fakes:VLTSafeFake/RandomConst-N6-v0"``, so that
worker processes register it too.
"""
from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

__all__ = ["FakePullEnv", "ConstantPolicy", "FAKE_ID", "FAKE_MAX_STEPS", "fake_cell_id"]

FAKE_MAX_STEPS = 40
FAKE_ID = "tests.fakes:VLTSafeFake/PullFromStack-v0"
_DRAWN = ("success", "stack_fail", "object_fail", "out_of_bounds", "timeout", "sim_unstable")
_PROBS = (0.45, 0.2, 0.15, 0.08, 0.08, 0.04)


def fake_cell_id(domain: str, n_objects: int) -> str:
    return f"tests.fakes:VLTSafeFake/{domain}-N{n_objects}-v0"


class FakePullEnv(gym.Env):
    metadata = {"render_modes": ["rgb_array"], "render_fps": 20}

    def __init__(self, domain: str = "RandomConst", n_objects: int = 6, render_mode: str | None = None,
                 failure_check: str = "margin"):
        if failure_check not in ("margin", "contact"):
            raise ValueError(f"unknown failure_check {failure_check!r}; valid choices: margin, contact")
        self.domain, self.n_objects, self.render_mode = domain, int(n_objects), render_mode
        self.failure_check = failure_check
        self.observation_space = spaces.Box(-np.inf, np.inf, (4,), np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, (3,), np.float32)
        self._names = tuple(f"object_{i}" for i in range(self.n_objects))
        self._t = 0
        self._outcome = "timeout"
        self._end = FAKE_MAX_STEPS + 1

    def _info(self, outcome: str, violated: str) -> dict[str, Any]:
        failed = outcome in ("stack_fail", "object_fail")
        g_x = -0.01 if failed else 0.05 - 0.001 * self._t
        l_x = 0.02 if outcome == "success" else -0.3 + 0.001 * self._t
        g_objects = np.full(14, np.inf, np.float32)
        g_objects[: self.n_objects] = 0.1
        return {"l_x": l_x, "g_x": g_x, "g_stack": -0.01 if outcome == "stack_fail" else 0.1,
                "g_objects": g_objects, "cost": 1.0 if g_x < 0 else 0.0,
                "is_success": outcome == "success", "outcome": outcome, "violated": violated,
                "object_names": self._names, "constraint_types": self._types,
                "observed_constraint_types": self._types, "target": self._target,
                "failure_check": self.failure_check, "failed": violated}

    def _obs(self) -> np.ndarray:
        return np.array([self._t, self._u, self._end, self.n_objects], np.float32)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self._t = 0
        self._u = float(self.np_random.random())
        self._outcome = str(self.np_random.choice(_DRAWN, p=_PROBS))
        if self._outcome == "object_fail" and self.failure_check == "contact":
            self._outcome = "success"  # drawn after the choice: both checks draw the same episodes
        self._end = int(self.np_random.integers(3, 30))
        self._target = str(self.np_random.choice(["bottom_goal", "top_goal"]))
        self._types = tuple(str(t) for t in self.np_random.choice(
            ["no_contact", "soft_contact", "any_contact", "no_over"], size=self.n_objects))
        self._good = True
        return self._obs(), self._info("running", "")

    def step(self, action):
        action = np.asarray(action, dtype=np.float64)
        self._good = self._good and action[0] >= 0.5
        self._t += 1
        outcome, violated = "running", ""
        if self._t >= self._end and self._outcome != "timeout":
            outcome = "success" if self._good else self._outcome
            violated = {"stack_fail": "stack", "object_fail": self._names[0]}.get(outcome, "")
        info = self._info(outcome, violated)
        reward = min(info["l_x"], info["g_x"])
        return self._obs(), reward, outcome != "running", False, info

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        frame = np.zeros((32, 48, 3), np.uint8)
        frame[:, : min(48, self._t), 0] = 255
        frame[..., 1] = int(255 * self._u)
        return frame


class ConstantPolicy:
    """Always the same action; picklable, SB3-style ``predict``."""

    def __init__(self, action=(0.0, 0.0, 0.0), method: str = "constant"):
        self.action = np.asarray(action, np.float32)
        self.method = method

    def predict(self, observation, deterministic: bool = True):
        return self.action.copy(), None


def _register() -> None:
    entry = "tests.fakes:FakePullEnv"
    if "VLTSafeFake/PullFromStack-v0" not in gym.registry:
        gym.register("VLTSafeFake/PullFromStack-v0", entry_point=entry, max_episode_steps=FAKE_MAX_STEPS)
    for domain in ("AllFragileConst", "FixedConst", "RandomConst"):
        for n in range(2, 15):
            env_id = f"VLTSafeFake/{domain}-N{n}-v0"
            if env_id not in gym.registry:
                gym.register(env_id, entry_point=entry, max_episode_steps=FAKE_MAX_STEPS,
                             kwargs={"domain": domain, "n_objects": n})


_register()


def fake_train(request) -> tuple[str, dict]:
    """A stand-in ``train_fn`` for sweeps: "trains" a :class:`ConstantPolicy` (vltsafe: the good
    action, other methods: a bad one) and pickles it as the checkpoint."""
    import pickle
    from pathlib import Path

    out = Path(request.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    action = (1.0, 0.0, 0.0) if request.method == "vltsafe" else (0.0, 0.0, 0.0)
    path = out / "model.pkl"
    policy = ConstantPolicy(action, method=request.method)
    policy.training_seed = request.seed  # runs of different seeds are different checkpoints
    path.write_bytes(pickle.dumps(policy))
    return str(path), {"preset": request.preset, "seed": request.seed, "fake": True}


def failing_train(request) -> tuple[str, dict]:
    """A ``train_fn`` that always fails (to test that failures are reported, not raised)."""
    raise RuntimeError(f"training of {request.method} failed on purpose")


def load_fake_policy(method: str, checkpoint: str | None, device: str = "cpu"):
    """A policy loader for the fake env: untrained (and outside) methods are a constant good action;
    learned methods unpickle the checkpoint written by :func:`fake_train`."""
    import pickle
    from pathlib import Path

    from vltsafe_bench.methods import registered_methods

    registered = registered_methods().get(method)
    if registered is None or not registered.trainable:
        return ConstantPolicy((1.0, 0.0, 0.0), method=method)
    return pickle.loads(Path(checkpoint).read_bytes())


class _DyingPolicy:
    """Wraps a policy; the process ends (``os._exit(9)``, no clean-up, like SIGKILL) at the
    ``die_after``-th call of ``predict``."""

    def __init__(self, policy, die_after: int):
        self.policy, self.die_after, self.calls = policy, die_after, 0

    def predict(self, observation, deterministic: bool = True):
        import os

        self.calls += 1
        if self.calls >= self.die_after:
            os._exit(9)
        return self.policy.predict(observation, deterministic=deterministic)


THREADS_SEEN: list[int] = []
"""Torch's thread count at each ``predict`` of a :func:`load_torch_probe_policy` policy."""


class _ThreadProbe(ConstantPolicy):
    def predict(self, observation, deterministic: bool = True):
        import torch

        THREADS_SEEN.append(torch.get_num_threads())
        return super().predict(observation, deterministic)


def load_torch_probe_policy(method: str, checkpoint: str | None, device: str = "cpu"):
    """A constant good policy whose loading imports torch, as the learned methods' loaders do;
    it records the thread count it acts with in :data:`THREADS_SEEN`."""
    import torch  # noqa: F401

    return _ThreadProbe((1.0, 0.0, 0.0), method=method)


def load_fake_policy_that_may_die(method: str, checkpoint: str | None, device: str = "cpu"):
    """:func:`load_fake_policy`, killed mid-evaluation when ``VLTSAFE_TEST_DIE_AFTER`` is set
    (the number of ``predict`` calls it survives): a sweep killed mid-cell, for fault tests."""
    import os

    policy = load_fake_policy(method, checkpoint, device)
    die_after = os.environ.get("VLTSAFE_TEST_DIE_AFTER")
    return _DyingPolicy(policy, int(die_after)) if die_after else policy
