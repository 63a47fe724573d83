"""Registration of the benchmark's environment ids (string entry points: nothing heavy is
imported until ``gym.make``)."""
from __future__ import annotations

import gymnasium as gym

from vltsafe_bench.core.features import MAX_OBJECTS, MIN_OBJECTS
from vltsafe_bench.domains import DOMAINS
from vltsafe_bench.envs.time_limit import TIMEOUT_OUTCOME_SPEC

ENV_VERSION = "v0"
MAX_EPISODE_STEPS = 300
ENTRY_POINT = "vltsafe_bench.envs.pull_from_stack:PullFromStackEnv"
BASE_ID = f"VLTSafe/PullFromStack-{ENV_VERSION}"


def env_id(domain: str, n_objects: int) -> str:
    """The registered id of one benchmark cell, e.g. ``VLTSafe/RandomConst-N6-v0``."""
    return f"VLTSafe/{domain}-N{n_objects}-{ENV_VERSION}"


# Every cell of the benchmark (domain × number of clutter objects), like dm_control's BENCHMARKING.
BENCHMARK_IDS: tuple[str, ...] = tuple(
    env_id(domain, n) for domain in DOMAINS for n in range(MIN_OBJECTS, MAX_OBJECTS + 1)
)


def register_envs() -> None:
    """Register every id, each with ``max_episode_steps=300`` (gymnasium's ``TimeLimit``) and,
    outside it, ``TimeoutOutcome`` (the truncated step's info says ``outcome == "timeout"``)."""
    if BASE_ID in gym.registry:
        return
    wrappers = (TIMEOUT_OUTCOME_SPEC,)
    gym.register(id=BASE_ID, entry_point=ENTRY_POINT, max_episode_steps=MAX_EPISODE_STEPS,
                 additional_wrappers=wrappers)
    for domain in DOMAINS:
        for n in range(MIN_OBJECTS, MAX_OBJECTS + 1):
            gym.register(id=env_id(domain, n), entry_point=ENTRY_POINT, max_episode_steps=MAX_EPISODE_STEPS,
                         kwargs={"domain": domain, "n_objects": n}, additional_wrappers=wrappers)
