"""numpy-only maths of the benchmark: token layout, geometry, margins, outcomes (the benchmark's
margin check and the paper's contact check), observations.

Nothing here imports mujoco or torch, so margins can be recomputed offline.
"""
from vltsafe_bench.core import features
from vltsafe_bench.core.contacts import (
    OVER_CENTRE_DISTANCE,
    TOPPLE_YAW,
    centre_distance_xy,
    contact_failures,
    contact_outcome,
    toppled,
    yaw_angle,
    yaw_change,
)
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
from vltsafe_bench.core.observations import STATE_HIGH, STATE_LOW, STATE_SIZE, state_vector, token_one_hots
from vltsafe_bench.core.outcomes import (
    ENV_BOUNDS_HIGH,
    ENV_BOUNDS_LOW,
    FAILURE_CHECKS,
    ON_VIOLATION,
    OUTCOMES,
    classify,
    episode_ends,
    inside_workspace,
)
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
    "FAILURE_CHECKS",
    "inside_workspace",
    "classify",
    "episode_ends",
    # the paper's contact failure check
    "TOPPLE_YAW",
    "OVER_CENTRE_DISTANCE",
    "yaw_angle",
    "yaw_change",
    "toppled",
    "centre_distance_xy",
    "contact_failures",
    "contact_outcome",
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
