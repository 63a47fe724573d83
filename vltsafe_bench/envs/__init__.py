"""The Gymnasium environments of the benchmark.

Public API: ``PullFromStackEnv`` (imported lazily: it loads MuJoCo), ``SlicedVectorEnv`` (a vector
env for several processes, lazily too), ``BENCHMARK_IDS``, ``ENV_VERSION``, ``env_id``,
``MAX_EPISODE_STEPS``, and the safe-RL interfaces of ``vltsafe_bench.envs.safety``
(``SafetyGymnasiumWrapper``, ``CostPenaltyWrapper``, ``make_safety_env``, ``violations``).
"""
from vltsafe_bench.domains import DOMAINS
from vltsafe_bench.envs.registration import (
    BASE_ID,
    BENCHMARK_IDS,
    ENV_VERSION,
    MAX_EPISODE_STEPS,
    env_id,
    register_envs,
)
from vltsafe_bench.envs.safety import CostPenaltyWrapper, SafetyGymnasiumWrapper, make_safety_env, violations

__all__ = ["PullFromStackEnv", "SlicedVectorEnv", "BASE_ID", "BENCHMARK_IDS", "DOMAINS", "ENV_VERSION",
           "MAX_EPISODE_STEPS", "env_id", "register_envs", "SafetyGymnasiumWrapper", "CostPenaltyWrapper",
           "make_safety_env", "violations"]


def __getattr__(name):
    if name == "PullFromStackEnv":
        from vltsafe_bench.envs.pull_from_stack import PullFromStackEnv
        return PullFromStackEnv
    if name == "SlicedVectorEnv":
        from vltsafe_bench.envs.vector import SlicedVectorEnv
        return SlicedVectorEnv
    raise AttributeError(name)
