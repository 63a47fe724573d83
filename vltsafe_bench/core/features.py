"""Token layout of the observation: the one place that knows feature indices.

Every token is a row of ``N_FEATURES`` float32 values. Row 0 is the end-effector, row 1 the
bottom box (the one pulled), row 2 the top box, rows 3.. the clutter objects, padded to
``MAX_OBJECTS`` slots with all-zero rows (``token_mask`` is 0.0 there).

| slice          | features                                                        | unit |
|----------------|-----------------------------------------------------------------|------|
| POSITION       | x, y, z of the body in the world frame                          | m    |
| VELOCITY       | linear velocity vx, vy, vz in the world frame                   | m/s  |
| HALF_EXTENTS   | half-extents of the body's current axis-aligned box (0 for EE)  | m    |
| ROLE           | one-hot over ROLES (role for EE/boxes, observed constraint type) | -    |
| TARGET         | one-hot over TARGETS, repeated on every real token              | -    |
"""
from __future__ import annotations

CONSTRAINT_TYPES: tuple[str, ...] = ("no_contact", "soft_contact", "any_contact", "no_over")
ROLES: tuple[str, ...] = ("ee", "bottom_box", "top_box") + CONSTRAINT_TYPES
TARGETS: tuple[str, ...] = ("bottom_goal", "top_goal")

MAX_OBJECTS = 14
MIN_OBJECTS = 2
N_STACK_TOKENS = 3  # end-effector, bottom box, top box
N_TOKENS = N_STACK_TOKENS + MAX_OBJECTS

EE_ROW = 0
BOTTOM_ROW = 1
TOP_ROW = 2
FIRST_OBJECT_ROW = 3

POSITION = slice(0, 3)
VELOCITY = slice(3, 6)
HALF_EXTENTS = slice(6, 9)
ROLE = slice(9, 9 + len(ROLES))
TARGET = slice(ROLE.stop, ROLE.stop + len(TARGETS))
N_FEATURES = TARGET.stop

FEATURE_NAMES: tuple[str, ...] = (
    ("pos_x", "pos_y", "pos_z", "vel_x", "vel_y", "vel_z", "half_x", "half_y", "half_z")
    + tuple(f"role_{r}" for r in ROLES)
    + tuple(f"target_{t}" for t in TARGETS)
)


def role_index(role: str) -> int:
    """Column of ``role`` (an entry of ROLES) inside the token row."""
    return ROLE.start + ROLES.index(role)


def target_index(target: str) -> int:
    """Column of ``target`` (an entry of TARGETS) inside the token row."""
    return TARGET.start + TARGETS.index(target)


assert len(FEATURE_NAMES) == N_FEATURES == 18
