"""Policies for ReachAvoidDDPG: the VLTSafe masked transformer, its NoMask variant and the MLP."""
from vltsafe_bench.policies.mlp import MlpPolicy
from vltsafe_bench.policies.transformer import (
    NoMaskPolicy,
    ObjectTransformer,
    ObjectTransformerPolicy,
    TransformerConfig,
    VLTSafePolicy,
    full_attention_mask,
    knn_attention_mask,
)

__all__ = [
    "MlpPolicy",
    "NoMaskPolicy",
    "ObjectTransformer",
    "ObjectTransformerPolicy",
    "TransformerConfig",
    "VLTSafePolicy",
    "full_attention_mask",
    "knn_attention_mask",
]
