import numpy as np
import pytest

from vltsafe_bench.core.geometry import aabb_separation, box_signed_distance

LOW = np.array([0.0, 0.0, 0.0])
HIGH = np.array([1.0, 2.0, 3.0])


@pytest.mark.parametrize(
    "point, expected",
    [
        ((0.5, 1.0, 1.5), -0.5),  # centre: nearest face is x at 0.5
        ((0.9, 1.0, 1.5), -0.1),  # 0.1 from the x = 1 face
        ((1.0, 1.0, 1.5), 0.0),  # on a face
        ((1.3, 1.0, 1.5), 0.3),  # outside in x only
        ((1.3, -0.7, 1.5), 0.7),  # outside in x and y: the larger gap
        ((0.5, 1.0, 3.25), 0.25),  # above the top
    ],
)
def test_box_signed_distance_values(point, expected):
    assert box_signed_distance(point, LOW, HIGH) == pytest.approx(expected, abs=1e-12)


def test_box_signed_distance_infinite_bounds():
    low = np.array([0.0, 0.0, -np.inf])
    high = np.array([1.0, 1.0, 0.5])
    assert box_signed_distance([0.5, 0.5, -100.0], low, high) == pytest.approx(-0.5)
    assert box_signed_distance([0.5, 0.5, 0.7], low, high) == pytest.approx(0.2)
    open_box = (np.full(3, -np.inf), np.full(3, np.inf))
    assert box_signed_distance([1.0, 2.0, 3.0], *open_box) == -np.inf


def test_box_signed_distance_batched_equals_loop():
    rng = np.random.default_rng(0)
    points = rng.uniform(-1.0, 4.0, size=(4, 5, 3))
    batched = box_signed_distance(points, LOW, HIGH)
    assert batched.shape == (4, 5)
    assert batched.dtype == np.float64
    for idx in np.ndindex(4, 5):
        assert batched[idx] == box_signed_distance(points[idx], LOW, HIGH)


@pytest.mark.parametrize(
    "cb, expected",
    [
        ((3.0, 0.0, 0.0), 1.0),  # apart in x by 3 - (1 + 1)
        ((2.0, 0.0, 0.0), 0.0),  # touching faces
        ((1.5, 0.0, 0.0), -0.5),  # penetrating 0.5 in x
        ((0.2, 0.3, 1.9), -0.1),  # overlapping on all axes; z is the shallowest (2 - 1.9)
        ((3.0, 5.0, 0.0), 3.0),  # apart in x (1) and y (3): the larger gap
    ],
)
def test_aabb_separation_values(cb, expected):
    half = np.ones(3)
    assert aabb_separation([0.0, 0.0, 0.0], half, cb, half) == pytest.approx(expected, abs=1e-12)


def test_aabb_separation_symmetric_and_2d():
    ca, ha = np.array([0.1, 0.2]), np.array([0.3, 0.1])
    cb, hb = np.array([0.6, 0.25]), np.array([0.1, 0.2])
    # x: 0.5 - 0.4 = 0.1 apart; y: 0.05 - 0.3 = -0.25
    assert aabb_separation(ca, ha, cb, hb) == pytest.approx(0.1)
    assert aabb_separation(cb, hb, ca, ha) == pytest.approx(0.1)


def test_aabb_separation_batched_equals_loop():
    rng = np.random.default_rng(1)
    ca = rng.normal(size=(7, 3))
    cb = rng.normal(size=(7, 3))
    ha = rng.uniform(0.0, 1.0, size=(7, 3))
    hb = rng.uniform(0.0, 1.0, size=3)  # broadcast against the batch
    batched = aabb_separation(ca, ha, cb, hb)
    assert batched.shape == (7,)
    np.testing.assert_array_equal(batched, [aabb_separation(ca[i], ha[i], cb[i], hb) for i in range(7)])
