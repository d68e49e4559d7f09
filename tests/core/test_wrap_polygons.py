"""The one home of the wrap-mode period rules (parasat.wrap) and of the polygon rules
(parasat.polygons) shared by the filters."""
import numpy as np
import pytest

from parasat import polygons, wrap


def test_period_shift_and_reduction():
    x = np.array([-7.25, -0.5, 0.0, 3.0, 4.0, 9.75])
    np.testing.assert_array_equal(wrap.reduce_to_period(x, 4, "repeat"), [0.75, 3.5, 0.0, 3.0, 0.0, 1.75])
    np.testing.assert_array_equal(wrap.reduce_to_period(x, 4, "mirror"), [0.75, 7.5, 0.0, 3.0, 4.0, 1.75])
    for mode in ("extend", "clip"):
        np.testing.assert_array_equal(wrap.reduce_to_period(x, 4, mode), x)
        np.testing.assert_array_equal(wrap.period_shift(x, 4, mode), 0.0)
    assert wrap.period(5, "repeat") == 5 and wrap.period(5, "mirror") == 10 and wrap.period(5, "clip") is None
    # per-axis sizes broadcast, and the reduction is the same arithmetic as x - floor(x / n) n
    xy = np.array([[13.5, -2.25]])
    np.testing.assert_array_equal(wrap.reduce_to_period(xy, np.array([4.0, 3.0]), "repeat"),
                                  xy - np.floor(xy / [4.0, 3.0]) * [4.0, 3.0])


def test_fetch_and_sample_nearest_follow_the_wrap_modes():
    px = np.arange(12, dtype=np.float64).reshape(3, 4, 1)
    rows, cols = np.array([-1, 0, 3]), np.array([4, -1, 2])
    assert wrap.fetch(px, "repeat", rows, cols)[:, 0].tolist() == [8.0, 3.0, 2.0]
    assert wrap.fetch(px, "mirror", rows, cols)[:, 0].tolist() == [3.0, 0.0, 10.0]
    assert wrap.fetch(px, "extend", rows, cols)[:, 0].tolist() == [3.0, 0.0, 10.0]
    assert wrap.fetch(px, "clip", rows, cols)[:, 0].tolist() == [0.0, 0.0, 0.0]
    assert wrap.sample_nearest(px, "repeat", np.array([1.99]), np.array([2.0]))[0, 0] == 9.0
    assert wrap.floor_index(np.array([1e300, -1e300])).tolist() == [int(wrap.COORD_LIMIT), -int(wrap.COORD_LIMIT)]


def test_parallelogram_corners_are_counter_clockwise_for_positive_cross():
    p, q = np.array([[2.0, 0.5]]), np.array([[-0.25, 1.0]])
    xv, yv = polygons.parallelogram_corners(p, q)
    np.testing.assert_array_equal(xv[0], [-p[0, 0] - q[0, 0], p[0, 0] - q[0, 0], p[0, 0] + q[0, 0],
                                          -p[0, 0] + q[0, 0]])
    cross = p[0, 0] * q[0, 1] - p[0, 1] * q[0, 0]
    assert polygons.signed_area(xv, yv)[0] == pytest.approx(4.0 * cross, rel=1e-15)
    assert polygons.signed_area(xv[:, ::-1], yv[:, ::-1])[0] == pytest.approx(-4.0 * cross, rel=1e-15)


def test_clipping_against_a_grid_count():
    rng = np.random.default_rng(3)
    n = 200
    p, q = rng.normal(size=(n, 2)), rng.normal(size=(n, 2))
    xv, yv = polygons.parallelogram_corners(p, q)
    c = rng.uniform(-1, 1, size=(n, 2))
    xv, yv = xv + c[:, :1], yv + c[:, 1:]
    box = (np.full(n, -0.5), np.full(n, 0.75), np.full(n, -1.0), np.full(n, 0.25))
    cx, cy = polygons.clip_to_boxes(xv, yv, box)
    got = np.abs(polygons.signed_area(cx, cy))
    # reference: the fraction of a fine grid of the box inside each parallelogram
    gx, gy = np.meshgrid(np.linspace(-0.5, 0.75, 501)[:-1] + 1.25 / 1000, np.linspace(-1, 0.25, 501)[:-1] + 1.25 / 1000)
    pts = np.stack([gx.ravel(), gy.ravel()], 1)
    for i in range(0, n, 20):
        rel = pts - c[i]
        m = np.linalg.inv(np.stack([p[i], q[i]], axis=1))
        st = rel @ m.T
        inside = (np.abs(st) <= 1).all(axis=1).mean() * 1.25 * 1.25
        assert got[i] == pytest.approx(inside, abs=0.01)
    # a half-plane clip keeps the part below the bound
    poly = np.stack(polygons.parallelogram_corners(np.array([[1.0, 0.0]]), np.array([[0.0, 1.0]])), axis=2)
    left = polygons.clip_half_plane(poly, 0, np.array([0.5]))
    assert np.abs(polygons.signed_area(left[..., 0], left[..., 1]))[0] == pytest.approx(3.0)
    right = polygons.clip_half_plane(poly, 0, np.array([0.5]), keep_below=False)
    assert np.abs(polygons.signed_area(right[..., 0], right[..., 1]))[0] == pytest.approx(1.0)
    outside = polygons.clip_half_plane(poly, 1, np.array([-3.0]))
    assert not outside.any()
