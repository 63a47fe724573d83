import numpy as np
import pytest

from vltsafe_bench.core.outcomes import (
    ENV_BOUNDS_HIGH,
    ENV_BOUNDS_LOW,
    OUTCOMES,
    classify,
    episode_ends,
    inside_workspace,
)

NAMES = ("mug", "plush_sheep", "bowl")
SAFE = np.array([0.1, np.inf, 0.2])


def test_bounds_and_outcomes():
    np.testing.assert_array_equal(ENV_BOUNDS_LOW, [-0.69, 0.2, -0.2])
    np.testing.assert_array_equal(ENV_BOUNDS_HIGH, [0.69, 0.99, 1.0])
    assert OUTCOMES == ("running", "success", "stack_fail", "object_fail", "out_of_bounds", "sim_unstable")


def test_inside_workspace_is_strict():
    inside = np.array([[0.0, 0.6, 0.3], [0.25, 0.6, 0.03], [0.28, 0.6, 0.09]])
    assert inside_workspace(inside) is True
    assert inside_workspace(inside[0]) is True
    on_low = inside.copy()
    on_low[1, 1] = 0.2  # exactly on the y bound counts as out, as in the reference
    assert inside_workspace(on_low) is False
    on_high = inside.copy()
    on_high[2, 0] = 0.69
    assert inside_workspace(on_high) is False
    just_in = inside.copy()
    just_in[2, 0] = 0.69 - 1e-9
    assert inside_workspace(just_in) is True
    nan = inside.copy()
    nan[0, 2] = np.nan
    assert inside_workspace(nan) is False


def test_classify_running_and_success():
    assert classify(-0.5, 0.02, SAFE, NAMES, True, True) == ("running", "")
    assert classify(0.0, 0.02, SAFE, NAMES, True, True) == ("running", "")  # l must be > 0
    assert classify(0.01, 0.02, SAFE, NAMES, True, True) == ("success", "")
    assert classify(0.01, 0.0, np.array([0.0, np.inf, 0.0]), NAMES, True, True) == ("success", "")


def test_classify_precedence():
    bad_obj = np.array([0.1, -0.2, -0.5])
    # unstable beats everything
    assert classify(0.01, -1.0, bad_obj, NAMES, False, False) == ("sim_unstable", "")
    # stack beats objects, out-of-bounds and success
    assert classify(0.01, -0.001, bad_obj, NAMES, False, True) == ("stack_fail", "stack")
    # the object with the smallest margin is named; violations beat out-of-bounds and success
    assert classify(0.01, 0.02, bad_obj, NAMES, False, True) == ("object_fail", "bowl")
    # out of bounds beats success
    assert classify(0.01, 0.02, SAFE, NAMES, False, True) == ("out_of_bounds", "")


def test_classify_nan_margin_is_unstable():
    assert classify(np.nan, 0.02, SAFE, NAMES, True, True) == ("sim_unstable", "")
    assert classify(0.01, 0.02, np.array([0.1, np.nan, 0.2]), NAMES, True, True) == ("sim_unstable", "")


def test_classify_padding():
    padded = np.full(14, np.inf, dtype=np.float32)
    padded[:3] = [0.1, -0.01, 0.2]
    assert classify(-0.5, 0.02, padded, NAMES, True, True) == ("object_fail", "plush_sheep")
    assert classify(-0.5, 0.02, np.full(14, np.inf), (), True, True) == ("running", "")
    not_padding = padded.copy()
    not_padding[5] = -1.0
    with pytest.raises(ValueError, match="padding"):
        classify(-0.5, 0.02, not_padding, NAMES, True, True)
    with pytest.raises(ValueError, match="2 entries for 3"):
        classify(-0.5, 0.02, padded[:2], NAMES, True, True)


@pytest.mark.parametrize("outcome, in_workspace, terminate, cont", [
    ("running", True, False, False),
    ("success", True, True, True),
    ("stack_fail", True, True, False),
    ("object_fail", True, True, False),
    ("stack_fail", False, True, True),  # a violating step that also left the workspace
    ("object_fail", False, True, True),
    ("out_of_bounds", False, True, True),
    ("sim_unstable", True, True, True),
])
def test_episode_ends_by_on_violation(outcome, in_workspace, terminate, cont):
    assert episode_ends(outcome, in_workspace) is terminate
    assert episode_ends(outcome, in_workspace, "terminate") is terminate
    assert episode_ends(outcome, in_workspace, "continue") is cont


def test_episode_ends_rejects_unknown_mode():
    with pytest.raises(ValueError, match="unknown on_violation 'stop'; valid choices: terminate, continue"):
        episode_ends("running", True, "stop")
