"""The Gymnasium environments of the benchmark.

Public API: ``PullFromStackEnv`` (imported lazily: it loads MuJoCo), ``BENCHMARK_IDS``,
``ENV_VERSION``, ``env_id``, ``MAX_EPISODE_STEPS``.
"""
from vltsafe_bench.envs.registration import (
    BASE_ID, BENCHMARK_IDS, DOMAINS, ENV_VERSION, MAX_EPISODE_STEPS, env_id, register_envs,
)

__all__ = ["PullFromStackEnv", "BASE_ID", "BENCHMARK_IDS", "DOMAINS", "ENV_VERSION",
           "MAX_EPISODE_STEPS", "env_id", "register_envs"]


def __getattr__(name):
    if name == "PullFromStackEnv":
        from vltsafe_bench.envs.pull_from_stack import PullFromStackEnv
        return PullFromStackEnv
    raise AttributeError(name)
