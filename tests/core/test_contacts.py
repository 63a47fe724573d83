"""The paper's contact failure check, on hand-made arrays (no simulator)."""
import itertools

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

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
from vltsafe_bench.core.features import CONSTRAINT_TYPES
from vltsafe_bench.core.margins import constraint_codes

TYPES = ("no_contact", "soft_contact", "any_contact", "no_over")
TURNS = (0.0, 10.0, 15.0, 16.0, -20.0, 90.0, 164.0, 165.0, 180.0)  # degrees
DISTANCES = (0.0, 0.004, OVER_CENTRE_DISTANCE, 0.2)  # m


def test_constants():
    assert TOPPLE_YAW == 15.0 and OVER_CENTRE_DISTANCE == 0.005
    assert set(TYPES) == set(CONSTRAINT_TYPES)


def test_yaw_angle_is_the_third_extrinsic_xyz_euler_angle():
    angles = np.array([[0.0, 0.0, 30.0], [10.0, -20.0, 170.0], [-5.0, 40.0, -100.0], [0.0, 0.0, 180.0]])
    rotation = Rotation.from_euler("xyz", angles, degrees=True).as_matrix()
    np.testing.assert_allclose(yaw_angle(rotation), Rotation.from_matrix(rotation).as_euler("xyz", degrees=True)[:, 2],
                               atol=1e-9)
    assert yaw_angle(np.eye(3)) == 0.0
    assert yaw_angle(rotation).shape == (4,)


def test_a_pure_tilt_keeps_the_yaw():
    tilt = Rotation.from_euler("x", 80.0, degrees=True).as_matrix()
    assert abs(yaw_angle(tilt)) < 1e-9


@pytest.mark.parametrize("yaw, start, turn", [
    (20.0, 0.0, 20.0), (0.0, 20.0, -20.0), (170.0, -170.0, -20.0), (-170.0, 170.0, 20.0),
    (180.0, 0.0, 180.0), (0.0, 180.0, 180.0), (45.0, 45.0, 0.0), (-90.0, 90.0, 180.0),
])
def test_yaw_change_wraps_into_half_open_range(yaw, start, turn):
    assert yaw_change(yaw, start) == pytest.approx(turn)


@pytest.mark.parametrize("turn, expected", [
    (0.0, False), (15.0, False), (15.01, True), (-16.0, True), (90.0, True), (164.0, True),
    (165.0, False), (180.0, False), (-179.0, False), (np.nan, False),
])
def test_toppled_threshold_and_half_turn_symmetry(turn, expected):
    assert bool(toppled(turn)) is expected


def test_a_yawed_rest_pose_is_not_toppled_relative_to_its_start():
    # The reference tested the absolute angle, true at rest for an object resting at 45 degrees.
    assert toppled(45.0) and not toppled(yaw_change(45.0, 45.0))


def test_centre_distance_xy_ignores_height():
    bottom = np.array([0.1, 0.6, 0.03])
    objects = np.array([[0.1, 0.6, 0.5], [0.13, 0.64, 0.0]])
    np.testing.assert_allclose(centre_distance_xy(bottom, objects), [0.0, 0.05])
    assert centre_distance_xy(np.zeros((5, 3)), np.zeros((5, 2, 3))).shape == (5, 2)


def _expected_failure(kind: str, touching: bool, turn: float, distance: float) -> bool:
    angle = abs(turn)
    return {"no_contact": touching,
            "soft_contact": touching and min(angle, 180.0 - angle) > 15.0,
            "any_contact": False,
            "no_over": touching or distance < 0.005}[kind]


def test_contact_failures_every_type_contact_turn_and_distance():
    cases = list(itertools.product(TYPES, (False, True), TURNS, DISTANCES))
    kinds, touching, turns, distances = zip(*cases)
    got = contact_failures(constraint_codes(kinds), np.array(touching), np.array(turns), np.array(distances))
    expected = [_expected_failure(*case) for case in cases]
    assert got.tolist() == expected
    assert len(cases) == 4 * 2 * len(TURNS) * len(DISTANCES)


def test_contact_failures_batches_over_leading_dimensions():
    codes = constraint_codes(["no_contact", "no_over"])
    touching = np.array([[True, False], [False, False], [False, False]])
    distance = np.array([[0.1, 0.1], [0.1, 0.1], [0.1, 0.001]])
    got = contact_failures(codes, touching, np.zeros((3, 2)), distance)
    assert got.tolist() == [[True, False], [False, False], [False, True]]


NAMES = ("mug", "sheep", "bowl")
CODES = constraint_codes(["no_contact", "soft_contact", "no_over"])
APART = np.array([0.2, 0.2, 0.2])


def _outcome(l_x=-0.3, g_stack=0.1, in_contact=(False, False, False), turn=(0.0, 0.0, 0.0), distance=APART,
             in_workspace=True, stable=True, codes=CODES):
    return contact_outcome(l_x, g_stack, codes, np.array(in_contact), np.array(turn), np.array(distance),
                           NAMES, in_workspace, stable)


def _expected_outcome(stable, stack_out, failing, in_workspace, at_goal):
    if not stable:
        return "sim_unstable", ""
    if stack_out:
        return "stack_fail", "stack"
    if failing:
        return "object_fail", NAMES[failing[0]]
    if not in_workspace:
        return "out_of_bounds", ""
    if at_goal:
        return "success", ""
    return "running", ""


@pytest.mark.parametrize("stable, stack_out, failing, in_workspace, at_goal", list(itertools.product(
    (True, False), (False, True), ((), (0,), (2,), (0, 2)), (True, False), (False, True))))
def test_contact_outcome_precedence(stable, stack_out, failing, in_workspace, at_goal):
    # Object 0 (no_contact) fails by touching, object 2 (no_over) by its centre distance.
    in_contact = [i == 0 and 0 in failing for i in range(3)]
    distance = [0.001 if i == 2 and 2 in failing else 0.2 for i in range(3)]
    got = _outcome(l_x=0.01 if at_goal else -0.3, g_stack=-0.001 if stack_out else 0.1, in_contact=in_contact,
                   distance=distance, in_workspace=in_workspace, stable=stable)
    assert got == _expected_outcome(stable, stack_out, failing, in_workspace, at_goal)


def test_contact_outcome_boundaries():
    assert _outcome(l_x=0.0) == ("running", "")  # l must be > 0
    assert _outcome(g_stack=0.0) == ("running", "")  # g_stack must be < 0
    assert _outcome(distance=[0.2, 0.2, OVER_CENTRE_DISTANCE]) == ("running", "")  # below 5 mm only


def test_soft_contact_fails_only_touched_and_toppled():
    assert _outcome(in_contact=[False, True, False]) == ("running", "")
    assert _outcome(turn=[0.0, 40.0, 0.0]) == ("running", "")
    assert _outcome(in_contact=[False, True, False], turn=[0.0, 40.0, 0.0]) == ("object_fail", "sheep")
    # a toppled no_contact object that is not touched does not fail either
    assert _outcome(turn=[90.0, 0.0, 0.0]) == ("running", "")


def test_any_contact_never_fails():
    codes = constraint_codes(["any_contact"] * 3)
    assert _outcome(codes=codes, in_contact=[True] * 3, turn=[90.0] * 3, distance=[0.0] * 3) == ("running", "")


def test_first_failing_object_in_order_is_named():
    assert _outcome(in_contact=[True, True, True], turn=[0.0, 40.0, 0.0]) == ("object_fail", "mug")
    assert _outcome(in_contact=[False, True, True], turn=[0.0, 40.0, 0.0]) == ("object_fail", "sheep")


@pytest.mark.parametrize("field", ["l_x", "g_stack", "turn", "distance"])
def test_nan_input_is_unstable(field):
    values = {"l_x": np.nan, "g_stack": np.nan, "turn": [0.0, np.nan, 0.0], "distance": [0.2, 0.2, np.nan]}
    assert _outcome(**{field: values[field]}) == ("sim_unstable", "")


def test_contact_outcome_without_objects():
    empty = np.zeros(0)
    assert contact_outcome(0.01, 0.1, empty.astype(int), empty.astype(bool), empty, empty, (), True) == ("success", "")


def test_contact_outcome_refuses_arrays_of_another_length():
    with pytest.raises(ValueError, match=r"in_contact has shape \(2,\) for 3 object names"):
        _outcome(in_contact=[False, False])
