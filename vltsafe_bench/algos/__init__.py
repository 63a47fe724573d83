"""Reach-avoid learning: the pure backup, the margin-storing replay buffer, ReachAvoidDDPG."""
from vltsafe_bench.algos.backup import reach_avoid_target, state_value
from vltsafe_bench.algos.buffer import ReachAvoidReplayBuffer, ReachAvoidReplayBufferSamples
from vltsafe_bench.algos.ddpg import ReachAvoidDDPG

__all__ = [
    "ReachAvoidDDPG",
    "ReachAvoidReplayBuffer",
    "ReachAvoidReplayBufferSamples",
    "reach_avoid_target",
    "state_value",
]
