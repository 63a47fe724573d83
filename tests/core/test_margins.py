import numpy as np
import pytest

from vltsafe_bench.core import features
from vltsafe_bench.core import margins as M

BOTTOM_HALF = np.array([0.1, 0.07, 0.03])
OBJ_HALF = np.array([0.05, 0.05, 0.05])
ZERO = np.zeros(3)


def test_constants():
    assert M.CONTACT_THRESHOLD == 0.005
    assert M.SOFT_CONTACT_SPEED == 1.0
    assert M.STACK_XY_TOLERANCE == 0.20
    assert M.STACK_RISE_TOLERANCE == 0.025
    assert tuple(M.GOAL_REGIONS) == features.TARGETS
    np.testing.assert_array_equal(M.GOAL_REGIONS["bottom_goal"][0], [-0.7, 0.2, -0.01])
    np.testing.assert_array_equal(M.GOAL_REGIONS["bottom_goal"][1], [-0.3, 0.595, 0.13])
    np.testing.assert_array_equal(M.GOAL_REGIONS["top_goal"][0], [-0.7, 0.595, -0.01])
    np.testing.assert_array_equal(M.GOAL_REGIONS["top_goal"][1], [-0.3, 0.99, 0.13])


def test_target_margin_inside_and_outside():
    goal = M.GOAL_REGIONS["bottom_goal"]
    # centre of the goal: nearest face is z (0.06 - (-0.01) = 0.07)
    assert M.target_margin([-0.5, 0.3975, 0.06], *goal) == pytest.approx(0.07)
    # at reset the box is ~0.55 m short of the goal's x edge
    assert M.target_margin([0.25, 0.4, 0.03], *goal) == pytest.approx(-0.55)
    # y just past the bottom/top split: inside top_goal, outside bottom_goal by 1 mm
    p = [-0.5, 0.596, 0.03]
    assert M.target_margin(p, *goal) == pytest.approx(-0.001)
    assert M.target_margin(p, *M.GOAL_REGIONS["top_goal"]) == pytest.approx(0.001)


def test_stack_margin():
    settled = np.array([0.3, 0.6, 0.09])
    assert M.stack_margin(settled, settled) == pytest.approx(0.025)  # rise headroom binds
    assert M.stack_margin(settled + [0.0, 0.0, -0.5], settled) == pytest.approx(0.2)  # any drop
    assert M.stack_margin(settled + [0.0, 0.0, 0.03], settled) == pytest.approx(-0.005)  # lifted
    assert M.stack_margin(settled + [0.25, 0.0, 0.0], settled) == pytest.approx(-0.05)  # dragged x
    assert M.stack_margin(settled + [0.0, -0.21, -0.1], settled) == pytest.approx(-0.01)  # y
    batch = settled + np.array([[0.0, 0.0, 0.0], [0.25, 0.0, 0.0]])
    np.testing.assert_allclose(M.stack_margin(batch, settled), [0.025, -0.05])


@pytest.mark.parametrize("fn", [M.no_contact_margin, M.no_over_margin])
def test_five_millimetre_threshold(fn):
    # apart in x only: separation = dx - 0.15
    just_outside = np.array([0.15 + 0.005 + 1e-4, 0.0, 0.0])
    just_inside = np.array([0.15 + 0.005 - 1e-4, 0.0, 0.0])
    assert fn(ZERO, BOTTOM_HALF, just_outside, OBJ_HALF) == pytest.approx(1e-4, abs=1e-12)
    assert fn(ZERO, BOTTOM_HALF, just_inside, OBJ_HALF) == pytest.approx(-1e-4, abs=1e-12)
    # boxes touching face to face already violate by the 5 mm threshold
    assert fn(ZERO, BOTTOM_HALF, [0.15, 0.0, 0.0], OBJ_HALF) == pytest.approx(-0.005)


def test_lifted_over_object_footprint_vs_3d():
    bottom = np.array([0.0, 0.0, 0.2])
    obj = np.array([0.0, 0.0, 0.05])
    # z gap 0.2 - 0.05 - (0.03 + 0.05) = 0.07; footprint penetration 0.15 in x, 0.12 in y
    assert M.no_contact_margin(bottom, BOTTOM_HALF, obj, OBJ_HALF) == pytest.approx(0.065)
    assert M.no_over_margin(bottom, BOTTOM_HALF, obj, OBJ_HALF) == pytest.approx(-0.125)


def test_no_over_never_exceeds_no_contact():
    rng = np.random.default_rng(2)
    c = rng.uniform(-0.3, 0.3, size=(50, 3))
    h = rng.uniform(0.01, 0.1, size=(50, 3))
    assert np.all(M.no_over_margin(ZERO, BOTTOM_HALF, c, h) <= M.no_contact_margin(ZERO, BOTTOM_HALF, c, h))


def test_soft_contact_speeds():
    touching = np.array([0.1, 0.0, 0.0])  # overlapping
    slow, fast = np.array([0.5, 0.0, 0.0]), np.array([1.5, 0.0, 0.0])
    assert M.soft_contact_margin(ZERO, BOTTOM_HALF, slow, touching, OBJ_HALF, ZERO) == pytest.approx(0.5)
    assert M.soft_contact_margin(ZERO, BOTTOM_HALF, fast, touching, OBJ_HALF, ZERO) == pytest.approx(-0.5)
    # relative speed: |(0.3, 0.4, 0) - (0, 0, 0)| = 0.5, and moving together is no speed at all
    assert M.soft_contact_margin(ZERO, BOTTOM_HALF, [0.3, 0.4, 0.0], touching, OBJ_HALF, ZERO) == pytest.approx(0.5)
    assert M.soft_contact_margin(ZERO, BOTTOM_HALF, fast, touching, OBJ_HALF, fast) == pytest.approx(1.0)


def test_soft_contact_apart_is_inf_and_uses_the_contact_threshold():
    fast = np.array([10.0, 0.0, 0.0])
    just_outside = np.array([0.155 + 1e-4, 0.0, 0.0])
    just_inside = np.array([0.155 - 1e-4, 0.0, 0.0])
    assert M.soft_contact_margin(ZERO, BOTTOM_HALF, fast, just_outside, OBJ_HALF, ZERO) == np.inf
    assert M.soft_contact_margin(ZERO, BOTTOM_HALF, fast, just_inside, OBJ_HALF, ZERO) == pytest.approx(-9.0)
    # lifted over the object: apart in 3-D, so soft contact does not apply
    assert M.soft_contact_margin([0, 0, 0.2], BOTTOM_HALF, fast, [0, 0, 0.05], OBJ_HALF, ZERO) == np.inf


def test_any_contact_is_inf_with_broadcast_shape():
    assert M.any_contact_margin(ZERO, BOTTOM_HALF, ZERO, ZERO, OBJ_HALF, ZERO).shape == ()
    out = M.any_contact_margin(ZERO, BOTTOM_HALF, ZERO, np.zeros((4, 3)), OBJ_HALF, ZERO)
    assert out.shape == (4,) and np.all(out == np.inf)


def _scene():
    types = ("no_contact", "soft_contact", "any_contact", "no_over", "soft_contact", "no_contact")
    centres = np.array([
        [0.3, 0.0, 0.0],   # apart
        [0.1, 0.0, 0.0],   # touching
        [0.0, 0.0, 0.0],   # overlapping, but durable
        [0.0, 0.0, 0.2],   # above the box: footprint overlaps
        [0.5, 0.5, 0.0],   # apart
        [0.1, 0.05, 0.0],  # overlapping
    ])
    halves = np.tile(OBJ_HALF, (6, 1))
    velocities = np.zeros((6, 3))
    velocities[1] = [0.0, 0.2, 0.0]
    return types, centres, halves, velocities


def test_object_margins_matches_per_type_functions():
    types, centres, halves, vels = _scene()
    v_bottom = np.array([0.6, 0.0, 0.0])
    got = M.object_margins(types, ZERO, BOTTOM_HALF, v_bottom, centres, halves, vels)
    assert got.shape == (6,) and got.dtype == np.float64
    by_type = {
        "no_contact": lambda i: M.no_contact_margin(ZERO, BOTTOM_HALF, centres[i], halves[i]),
        "no_over": lambda i: M.no_over_margin(ZERO, BOTTOM_HALF, centres[i], halves[i]),
        "soft_contact": lambda i: M.soft_contact_margin(ZERO, BOTTOM_HALF, v_bottom, centres[i], halves[i], vels[i]),
        "any_contact": lambda i: M.any_contact_margin(ZERO, BOTTOM_HALF, v_bottom, centres[i], halves[i], vels[i]),
    }
    np.testing.assert_array_equal(got, [by_type[t](i) for i, t in enumerate(types)])
    # hand-computed: 0.3 - 0.15 - 0.005; 1 - |(0.6, -0.2, 0)|; inf; max(-0.15, -0.12) - 0.005 (x-y);
    # inf; overlap: max(0.1 - 0.15, 0.05 - 0.12, -0.08) - 0.005
    expected = [0.145, 1.0 - np.sqrt(0.4), np.inf, -0.125, np.inf, -0.055]
    np.testing.assert_allclose(got, expected, atol=1e-12)


def test_object_margins_batched_over_states():
    types, centres, halves, vels = _scene()
    rng = np.random.default_rng(3)
    b_c = rng.uniform(-0.1, 0.1, size=(5, 3))
    b_v = rng.uniform(-1.0, 1.0, size=(5, 3))
    got = M.object_margins(types, b_c, BOTTOM_HALF, b_v, centres, halves, vels)
    assert got.shape == (5, 6)
    for k in range(5):
        want = M.object_margins(types, b_c[k], BOTTOM_HALF, b_v[k], centres, halves, vels)
        np.testing.assert_array_equal(got[k], want)


def test_object_margins_empty():
    out = M.object_margins((), ZERO, BOTTOM_HALF, ZERO, np.zeros((0, 3)), np.zeros((0, 3)), np.zeros((0, 3)))
    assert out.shape == (0,) and out.dtype == np.float64


def test_object_margins_unknown_type():
    types, centres, halves, vels = _scene()
    bad = ("no_contact", "fragile") + types[2:]
    with pytest.raises(ValueError, match="fragile") as err:
        M.object_margins(bad, ZERO, BOTTOM_HALF, ZERO, centres, halves, vels)
    assert "no_over" in str(err.value)  # lists the valid choices


def test_object_margins_count_mismatch():
    types, centres, halves, vels = _scene()
    with pytest.raises(ValueError, match="5 constraint types"):
        M.object_margins(types[:5], ZERO, BOTTOM_HALF, ZERO, centres, halves, vels)


def test_safety_margin():
    assert M.safety_margin(0.02, [0.1, np.inf, 0.05]) == pytest.approx(0.02)
    assert M.safety_margin(0.02, [0.1, -0.003, np.inf]) == pytest.approx(-0.003)
    assert M.safety_margin(0.02, []) == pytest.approx(0.02)
    assert M.safety_margin(0.02, [np.inf, np.inf]) == pytest.approx(0.02)  # +inf never binds
    np.testing.assert_allclose(
        M.safety_margin([0.02, 0.01], [[0.1, -0.2], [np.inf, 0.5]]), [-0.2, 0.01]
    )


def test_core_imports_neither_mujoco_nor_torch():
    import subprocess
    import sys

    code = (
        "import sys, vltsafe_bench.core; "
        "bad = sorted(m for m in sys.modules if m.split('.')[0] in ('mujoco', 'torch')); "
        "print(bad); raise SystemExit(1 if bad else 0)"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stdout + result.stderr


def test_stack_region_gives_the_stack_margin_through_target_margin():
    from vltsafe_bench.core.margins import stack_margin, stack_region, target_margin

    settled = np.array([0.3, 0.6, 0.09])
    for top in ([0.3, 0.6, 0.09], [0.55, 0.6, 0.09], [0.3, 0.6, 0.2], [0.3, 0.6, -0.5]):
        assert target_margin(np.array(top), *stack_region(settled)) == stack_margin(np.array(top), settled)
    low, high = stack_region(settled)
    np.testing.assert_allclose(low, [0.1, 0.4, -np.inf])
    np.testing.assert_allclose(high, [0.5, 0.8, 0.115])
