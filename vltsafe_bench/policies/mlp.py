"""MLP baseline policy: the flattened observation through five Linear layers of width 256.

SB3's own ``MultiInputPolicy`` (``CombinedExtractor`` flattens and concatenates every entry of the
Dict observation: the padded tokens and the token mask) with the reference baseline's sizes
(docs/reference.md §7.6): actor obs -> 256 x 4 -> actions (ReLU, tanh output), critic [obs, a] -> 256 x 4
-> 1. Five Linear layers per network. Unlike the transformer it sees the objects in slot order, so
it is neither permutation invariant nor able to change the number of slots.
"""
from __future__ import annotations

import torch.nn as nn
from stable_baselines3.td3.policies import MultiInputPolicy

MLP_HIDDEN = (256, 256, 256, 256)


class MlpPolicy(MultiInputPolicy):
    """``MultiInputPolicy`` with ``net_arch=[256] * 4`` and ReLU unless given otherwise."""

    def __init__(self, observation_space, action_space, lr_schedule, **kwargs):
        kwargs.setdefault("net_arch", list(MLP_HIDDEN))
        kwargs.setdefault("activation_fn", nn.ReLU)
        super().__init__(observation_space, action_space, lr_schedule, **kwargs)
