"""Registration of the benchmark's environment ids (string entry points: nothing heavy is
imported until ``gym.make``)."""
from __future__ import annotations

import gymnasium as gym

from vltsafe_bench.cells import CELLS, ENV_VERSION, Cell
from vltsafe_bench.envs.time_limit import TIMEOUT_OUTCOME_SPEC

MAX_EPISODE_STEPS = 300
ENTRY_POINT = "vltsafe_bench.envs.pull_from_stack:PullFromStackEnv"
BASE_ID = f"VLTSafe/PullFromStack-{ENV_VERSION}"


def env_id(domain: str, n_objects: int) -> str:
    """The registered id of one benchmark cell, e.g. ``VLTSafe/RandomConst-N6-v0``."""
    return Cell(domain, n_objects).env_id


# Every cell of the benchmark (domain × number of clutter objects), like dm_control's BENCHMARKING.
BENCHMARK_IDS: tuple[str, ...] = tuple(cell.env_id for cell in CELLS)


def register_envs() -> None:
    """Register every id, each with ``max_episode_steps=300`` (gymnasium's ``TimeLimit``) and,
    outside it, ``TimeoutOutcome`` (the truncated step's info says ``outcome == "timeout"``)."""
    if BASE_ID in gym.registry:
        return
    wrappers = (TIMEOUT_OUTCOME_SPEC,)
    gym.register(id=BASE_ID, entry_point=ENTRY_POINT, max_episode_steps=MAX_EPISODE_STEPS,
                 additional_wrappers=wrappers)
    for cell in CELLS:
        gym.register(id=cell.env_id, entry_point=ENTRY_POINT, max_episode_steps=MAX_EPISODE_STEPS,
                     kwargs={"domain": cell.domain, "n_objects": cell.n_objects}, additional_wrappers=wrappers)
