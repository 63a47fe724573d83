"""The one episode loop: what it yields, where it stops, and the outcome it reads."""
import pytest

from vltsafe_bench.eval.episode import DEFAULT_MAX_STEPS, Step, episode_outcome, max_steps_of, play_episode


class CountingEnv:
    """Ends (``outcome``) at step ``end`` with ``terminated`` or ``truncated``; records its calls."""

    def __init__(self, end: int = 3, outcome: str = "success", truncate: bool = False):
        self.end, self.outcome, self.truncate = end, outcome, truncate
        self.calls: list = []

    def reset(self, seed=None, options=None):
        self.calls.append(("reset", seed, options))
        self.t = 0
        return 0, {"outcome": "running"}

    def step(self, action):
        self.calls.append(("step", action))
        self.t += 1
        done = self.t >= self.end
        info = {"outcome": self.outcome if done else "running"}
        return self.t, 1.5, done and not self.truncate, done and self.truncate, info


class EchoPolicy:
    def __init__(self):
        self.deterministic = []

    def predict(self, observation, deterministic=False):
        self.deterministic.append(deterministic)
        return observation * 10, None


def test_it_yields_the_reset_then_every_step_until_the_end():
    env, policy = CountingEnv(end=3), EchoPolicy()
    steps = list(play_episode(env, policy, seed=7, options={"target": "x"}))
    assert [s.index for s in steps] == [0, 1, 2, 3]
    assert steps[0] == Step(0, 0, {"outcome": "running"})
    assert [s.action for s in steps[1:]] == [0, 10, 20]  # each action answers the previous observation
    assert [s.reward for s in steps[1:]] == [1.5] * 3 and steps[-1].terminated and steps[-1].last
    assert env.calls[0] == ("reset", 7, {"target": "x"})
    assert policy.deterministic == [True] * 3
    assert episode_outcome(steps[-1]) == "success"


def test_max_steps_cuts_an_endless_episode_into_a_timeout():
    env = CountingEnv(end=10**9)
    steps = list(play_episode(env, EchoPolicy(), seed=0, max_steps=5))
    assert steps[-1].index == 5 and not steps[-1].last
    assert episode_outcome(steps[-1]) == "timeout"


def test_a_truncated_running_episode_is_a_timeout():
    *_, last = play_episode(CountingEnv(end=2, outcome="running", truncate=True), EchoPolicy(), seed=0)
    assert last.truncated and episode_outcome(last) == "timeout"


def test_a_terminated_episode_must_carry_a_terminal_outcome():
    *_, last = play_episode(CountingEnv(end=2, outcome="running"), EchoPolicy(), seed=0)
    with pytest.raises(RuntimeError, match="terminated the episode at step 2 with outcome 'running'"):
        episode_outcome(last, where="env E")


def test_the_step_limit_comes_from_the_spec():
    class Spec:
        max_episode_steps = 40

    env = CountingEnv()
    assert max_steps_of(env) == DEFAULT_MAX_STEPS
    env.spec = Spec()
    assert max_steps_of(env) == 40
