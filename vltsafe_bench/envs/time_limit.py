"""The last step of a truncated episode says so: ``info["outcome"] == "timeout"``.

Gymnasium's ``TimeLimit`` truncates an episode without touching its info, so the final info of
an episode that ran out of time read ``"running"`` and only the evaluation records said
``"timeout"``. The registered ids add :class:`TimeoutOutcome` outside the ``TimeLimit``
(``additional_wrappers``), so it follows whatever limit the env was made with
(``gym.make(id, max_episode_steps=k)``; 300 by default) and leaves ``truncated`` and the rest of
the step as the ``TimeLimit`` made them.
"""
from __future__ import annotations

import gymnasium as gym
from gymnasium.envs.registration import WrapperSpec

from vltsafe_bench.core.outcomes import TIMEOUT

__all__ = ["TimeoutOutcome", "TIMEOUT_OUTCOME_SPEC"]


class TimeoutOutcome(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """On a step that is truncated, not terminated, and still ``"running"``, report ``outcome``
    ``"timeout"`` (in a copy of the info; every other step passes through untouched)."""

    def __init__(self, env: gym.Env):
        gym.utils.RecordConstructorArgs.__init__(self)
        gym.Wrapper.__init__(self, env)

    def step(self, action):
        observation, reward, terminated, truncated, info = self.env.step(action)
        if truncated and not terminated and info.get("outcome") == "running":
            info = {**info, "outcome": TIMEOUT}
        return observation, reward, terminated, truncated, info


TIMEOUT_OUTCOME_SPEC = WrapperSpec("TimeoutOutcome", "vltsafe_bench.envs.time_limit:TimeoutOutcome", {})
"""How the registrations name :class:`TimeoutOutcome` (a string entry point: nothing heavy)."""
