"""numpy-only maths of the benchmark: token layout, geometry, margins, outcomes, observations.

Nothing here imports mujoco or torch, so margins can be recomputed offline.
"""
from vltsafe_bench.core import features
from vltsafe_bench.core.geometry import aabb_separation, box_signed_distance
from vltsafe_bench.core.margins import (
    CONTACT_THRESHOLD,
    GOAL_REGIONS,
    SOFT_CONTACT_SPEED,
    STACK_RISE_TOLERANCE,
    STACK_XY_TOLERANCE,
    any_contact_margin,
    no_contact_margin,
    no_over_margin,
    object_margins,
    safety_margin,
    soft_contact_margin,
    stack_margin,
    target_margin,
)
from vltsafe_bench.core.outcomes import (
    ENV_BOUNDS_HIGH,
    ENV_BOUNDS_LOW,
    ON_VIOLATION,
    OUTCOMES,
    classify,
    episode_ends,
    inside_workspace,
)
from vltsafe_bench.core.observations import STATE_HIGH, STATE_LOW, STATE_SIZE, state_vector, token_one_hots
from vltsafe_bench.core.tokens import build_tokens, observed_types_from_tokens

__all__ = [
    "features",
    # geometry
    "box_signed_distance",
    "aabb_separation",
    # margins
    "CONTACT_THRESHOLD",
    "SOFT_CONTACT_SPEED",
    "STACK_XY_TOLERANCE",
    "STACK_RISE_TOLERANCE",
    "GOAL_REGIONS",
    "target_margin",
    "stack_margin",
    "no_contact_margin",
    "no_over_margin",
    "soft_contact_margin",
    "any_contact_margin",
    "object_margins",
    "safety_margin",
    # outcomes
    "ENV_BOUNDS_LOW",
    "ENV_BOUNDS_HIGH",
    "OUTCOMES",
    "ON_VIOLATION",
    "inside_workspace",
    "classify",
    "episode_ends",
    # other observation modes
    "STATE_SIZE",
    "STATE_LOW",
    "STATE_HIGH",
    "state_vector",
    "token_one_hots",
    # tokens
    "build_tokens",
    "observed_types_from_tokens",
]
