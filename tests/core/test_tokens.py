
import numpy as np
import pytest

from vltsafe_bench.core import features as F
from vltsafe_bench.core.tokens import build_tokens, observed_types_from_tokens

TYPES = ("no_contact", "soft_contact", "any_contact", "no_over")


def _state(n, seed=0):
    rng = np.random.default_rng(seed)
    return dict(
        ee_position=rng.normal(size=3),
        ee_velocity=rng.normal(size=3),
        box_centres=rng.normal(size=(2, 3)),
        box_velocities=rng.normal(size=(2, 3)),
        box_halves=rng.uniform(0.01, 0.1, size=(2, 3)),
        object_centres=rng.normal(size=(n, 3)),
        object_velocities=rng.normal(size=(n, 3)),
        object_halves=rng.uniform(0.01, 0.1, size=(n, 3)),
        observed_types=tuple(TYPES[i % 4] for i in range(n)),
        target="top_goal",
    )


def test_layout_and_values():
    s = _state(3)
    tokens, mask = build_tokens(**s)
    assert tokens.shape == (F.N_TOKENS, F.N_FEATURES) == (17, 18)
    assert tokens.dtype == np.float32 and mask.dtype == np.float32
    np.testing.assert_array_equal(mask, [1.0] * 6 + [0.0] * 11)

    ee = tokens[F.EE_ROW]
    np.testing.assert_array_equal(ee[F.POSITION], s["ee_position"].astype(np.float32))
    np.testing.assert_array_equal(ee[F.VELOCITY], s["ee_velocity"].astype(np.float32))
    np.testing.assert_array_equal(ee[F.HALF_EXTENTS], 0.0)
    for row, k in ((F.BOTTOM_ROW, 0), (F.TOP_ROW, 1)):
        np.testing.assert_array_equal(tokens[row, F.POSITION], s["box_centres"][k].astype(np.float32))
        np.testing.assert_array_equal(tokens[row, F.VELOCITY], s["box_velocities"][k].astype(np.float32))
        np.testing.assert_array_equal(tokens[row, F.HALF_EXTENTS], s["box_halves"][k].astype(np.float32))
    for i in range(3):
        row = tokens[F.FIRST_OBJECT_ROW + i]
        np.testing.assert_array_equal(row[F.POSITION], s["object_centres"][i].astype(np.float32))
        np.testing.assert_array_equal(row[F.VELOCITY], s["object_velocities"][i].astype(np.float32))
        np.testing.assert_array_equal(row[F.HALF_EXTENTS], s["object_halves"][i].astype(np.float32))

    roles = ["ee", "bottom_box", "top_box", "no_contact", "soft_contact", "any_contact"]
    for row, role in enumerate(roles):
        expected = np.zeros(len(F.ROLES), np.float32)
        expected[F.ROLES.index(role)] = 1.0
        np.testing.assert_array_equal(tokens[row, F.ROLE], expected)
        np.testing.assert_array_equal(tokens[row, F.TARGET], [0.0, 1.0])  # top_goal everywhere
    np.testing.assert_array_equal(tokens[6:], 0.0)  # padding rows all zero


def test_bottom_goal_one_hot():
    tokens, mask = build_tokens(**{**_state(2), "target": "bottom_goal"})
    np.testing.assert_array_equal(tokens[mask > 0][:, F.TARGET], np.tile([1.0, 0.0], (5, 1)))


@pytest.mark.parametrize("n", [0, 2, 6, F.MAX_OBJECTS])
def test_round_trip_and_padding(n):
    s = _state(n, seed=n)
    tokens, mask = build_tokens(**s)
    assert observed_types_from_tokens(tokens, mask) == s["observed_types"]
    assert mask.sum() == 3 + n
    np.testing.assert_array_equal(tokens[mask == 0], 0.0)
    # each real row has exactly one role and one target bit
    np.testing.assert_array_equal(tokens[mask == 1][:, F.ROLE].sum(axis=1), 1.0)
    np.testing.assert_array_equal(tokens[mask == 1][:, F.TARGET].sum(axis=1), 1.0)


def test_calls_do_not_share_buffers():
    a, mask_a = build_tokens(**_state(4))
    b, mask_b = build_tokens(**_state(2, seed=1))
    assert not np.shares_memory(a, b) and not np.shares_memory(mask_a, mask_b)
    assert mask_a.sum() == 7 and mask_b.sum() == 5


def test_errors():
    with pytest.raises(ValueError, match="fragile"):
        build_tokens(**{**_state(2), "observed_types": ("no_contact", "fragile")})
    with pytest.raises(ValueError, match="middle_goal"):
        build_tokens(**{**_state(2), "target": "middle_goal"})
    with pytest.raises(ValueError, match="observed types"):
        build_tokens(**{**_state(2), "observed_types": ("no_contact",)})
    with pytest.raises(ValueError, match="MAX_OBJECTS"):
        build_tokens(**_state(F.MAX_OBJECTS + 1))


def test_observed_types_rejects_non_constraint_role():
    tokens, mask = build_tokens(**_state(2))
    tokens[F.FIRST_OBJECT_ROW, F.ROLE] = 0.0
    tokens[F.FIRST_OBJECT_ROW, F.role_index("ee")] = 1.0
    with pytest.raises(ValueError, match="non-constraint role"):
        observed_types_from_tokens(tokens, mask)
