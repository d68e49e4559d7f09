"""Checks of the suite's own brute-force oracles (stability_oracle.py).

Every bound in tests/stability is measured against these oracles, so they are
checked here against independent evaluations: dense sampling of the pixel square
(the definition of the footprint average), the separable rectangle integral and
exact rational arithmetic.
"""
import math
from fractions import Fraction

import numpy as np
import pytest

import stability_oracle as so


def _texture(h, w, c=1, seed=0):
    return np.random.default_rng(seed).random((h, w, c))


def _dense(pixels, wrap, center, jac, n):
    """Midpoint rule over the pixel square: the definition of the box-filtered footprint."""
    s = (np.arange(n) + 0.5) / n - 0.5
    ss, tt = np.meshgrid(s, s, indexing="ij")
    pts = center[None, :] + ss.reshape(-1, 1) * jac[:, 0] + tt.reshape(-1, 1) * jac[:, 1]
    return so.point_sample(pixels, wrap, pts).mean(axis=0)


@pytest.mark.parametrize("wrap", ["repeat", "extend", "clip", "mirror"])
def test_polygon_oracle_matches_dense_sampling(wrap):
    """Case: random parallelograms of 0.3 to 12 texels, all wraps, partly outside the texture.

    Property: the exact clipped-cell integral equals the midpoint-rule average of the
    pixel square (its definition). Bound: 2e-3 absolute; the 1000 x 1000 midpoint rule
    misassigns at most ~(texel edges crossed) / 1000 of the samples.
    """
    pix = _texture(8, 8, 2, seed=1)
    rng = np.random.default_rng(2)
    for _ in range(6):
        c = rng.uniform(-4, 12, 2)
        j = rng.uniform(-6, 6, (2, 2))
        got = so.footprint_average(pix, wrap, c[None], j[None])[0]
        ref = _dense(pix, wrap, c, j, 1000)
        assert np.max(np.abs(got - ref)) < 2e-3


@pytest.mark.parametrize("wrap", ["repeat", "extend", "clip", "mirror"])
def test_polygon_oracle_equals_rectangle_oracle_on_boxes(wrap):
    """Case: axis-aligned footprints with fractional corners, crossing the texture edges
    and several periods.

    Property: the polygon clipper and the separable wrapped-overlap integral (the one
    the huge-footprint cases use) agree. Bound: 1e-13 absolute (two float64
    evaluations of the same sum of <= 1e4 terms).
    """
    pix = _texture(8, 8, 1, seed=3)
    rng = np.random.default_rng(4)
    for _ in range(10):
        c = rng.uniform(-10, 18, 2)
        ex, ey = rng.uniform(0.01, 30, 2)
        got = so.polygon_average(pix, wrap, so.parallelogram(c, np.diag([2 * ex, 2 * ey])))
        ref = so.rect_average(pix, wrap, c[0] - ex, c[0] + ex, c[1] - ey, c[1] + ey)
        assert np.max(np.abs(got - ref)) < 1e-13


def test_polygon_cell_areas_sum_to_parallelogram_area():
    """Case: a 3000 x 0.5 texel diagonal footprint (6e3 cells).

    Property: the clipped cell areas partition the footprint. Bound: 1e-12 relative
    (one float64 rounding per cell, ~1e4 cells).
    """
    j = np.array([[3000 * math.cos(0.7), -0.5 * math.sin(0.7)], [3000 * math.sin(0.7), 0.5 * math.cos(0.7)]])
    rows, cols, areas = so.polygon_cells(so.parallelogram(np.array([10.25, 3.5]), j))
    assert abs(areas.sum() / abs(np.linalg.det(j)) - 1) < 1e-12
    assert (areas >= 0).all()


def test_fraction_oracle_matches_float_oracle():
    """Case: small rotated footprints; Property: exact rational and float64 oracles agree.

    Bound: 1e-14 relative (float64 oracle rounding over ~30 cells).
    """
    pix = _texture(8, 8, 1, seed=5)
    rng = np.random.default_rng(6)
    for _ in range(4):
        c = rng.uniform(2, 6, 2)
        j = rng.uniform(-2, 2, (2, 2))
        poly = so.parallelogram(c, j)
        exact = so.polygon_average_fraction(pix, "repeat", poly)
        approx = so.polygon_average(pix, "repeat", poly)[0]
        assert abs(float(exact) - approx) <= 1e-14 * abs(approx)


@pytest.mark.parametrize("cols", ["one", "both"])
def test_segment_oracle_matches_dense_sampling(cols):
    """Case: rank-one Jacobians (one column zero: uniform; both columns parallel: trapezoid).

    Property: the exact cut-at-texel-edges segment integral equals dense sampling of
    the pixel square pushed onto the segment. Bound: 2e-3 absolute (1000 x 1000 midpoint
    rule, ~20 texel edges crossed).
    """
    pix = _texture(8, 8, 1, seed=7)
    e = np.array([math.cos(0.4), math.sin(0.4)])
    j = np.stack([7.0 * e, (3.0 * e if cols == "both" else 0 * e)], axis=1)
    c = np.array([3.3, 4.1])
    got = so.segment_average(pix, "repeat", c, j)
    ref = _dense(pix, "repeat", c, j, 1000)
    assert np.max(np.abs(got - ref)) < 2e-3


def test_segment_oracle_is_limit_of_thin_parallelograms():
    """Case: parallelograms of width 1e-6 texel around a segment; Property: the segment
    oracle is their limit. Bound: 1e-5 (the area average moves by O(width) per texel edge).
    """
    pix = _texture(8, 8, 1, seed=8)
    e = np.array([math.cos(1.1), math.sin(1.1)])
    n = np.array([-e[1], e[0]])
    c = np.array([4.2, 3.7])
    j0 = np.stack([5.0 * e, 2.0 * e], axis=1)
    j1 = j0 + np.stack([0 * n, 1e-6 * n], axis=1)
    lim = so.segment_average(pix, "repeat", c, j0)
    thin = so.polygon_average(pix, "repeat", so.parallelogram(c, j1))
    assert np.max(np.abs(lim - thin)) < 1e-5


def test_wrap_index_conventions():
    """Case: indices around both edges; Property: the four Blender wrap modes as documented.

    Bound: exact (integer maps).
    """
    i = np.arange(-5, 9)
    assert so.wrap_index(i, 4, "repeat")[0].tolist() == [3, 0, 1, 2, 3, 0, 1, 2, 3, 0, 1, 2, 3, 0]
    assert so.wrap_index(i, 4, "extend")[0].tolist() == [0, 0, 0, 0, 0, 0, 1, 2, 3, 3, 3, 3, 3, 3]
    assert so.wrap_index(i, 4, "mirror")[0].tolist() == [3, 3, 2, 1, 0, 0, 1, 2, 3, 3, 2, 1, 0, 0]
    assert so.wrap_index(i, 4, "clip")[1].tolist() == [False] * 5 + [True] * 4 + [False] * 5


def test_periodic_mean_bound_holds():
    """Case: rotated footprints of 3-7 periods; Property: the geometric bound on
    |average - mean| used by the huge-footprint cases really bounds the exact oracle.
    Bound: the formula itself (it must not be violated).
    """
    pix = _texture(4, 4, 1, seed=9)
    mean = pix.mean()
    spread = np.abs(pix - mean).max()
    rng = np.random.default_rng(10)
    for _ in range(5):
        jp = rng.uniform(-7, 7, (2, 2)) + np.diag([3.0, 3.0])
        c = rng.uniform(0, 4, 2)
        got = so.polygon_average(pix, "repeat", so.parallelogram(c, jp * 4))[0]
        assert abs(got - mean) <= so.periodic_mean_bound(jp, spread)


def test_fraction_average_is_exact_on_constant():
    """Case: constant texture 0.1; Property: the rational oracle returns exactly the
    float 0.1 as a Fraction. Bound: exact equality."""
    pix = np.full((4, 4), 0.1)
    assert so.polygon_average_fraction(pix, "repeat", so.parallelogram(np.array([1.3, 2.2]),
                                       np.array([[1.5, 0.2], [-0.3, 0.9]]))) == Fraction(0.1)


def test_agrees_with_the_core_test_oracle():
    """Case: 12 random parallelograms (0.5 .. 9 texels), all wraps, against the separately
    written brute-force oracle of tests/core/oracle.py (Python loops over texels).

    Property: two independent implementations of the same exact integral agree.
    Bound: 1e-13 absolute (both are exact up to float64 rounding of ~100 cell areas).
    """
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "core" / "oracle.py"
    spec = importlib.util.spec_from_file_location("core_test_oracle", path)
    core_oracle = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(core_oracle)
    pix = _texture(8, 8, 2, seed=11)
    rng = np.random.default_rng(12)
    for wrap in ("repeat", "extend", "clip", "mirror"):
        for _ in range(3):
            c = rng.uniform(-4, 12, 2)
            j = rng.uniform(-6, 6, (2, 2)) + np.diag([3.0, 3.0])
            mine = so.footprint_average(pix, wrap, c[None], j[None])[0]
            theirs = core_oracle.parallelogram_average(pix, wrap, c, j)
            assert np.max(np.abs(mine - theirs)) < 1e-13


def test_float_oracle_is_exact_on_tiny_footprints():
    """Case: 1e-6 texel footprints on texel edges and corners at coordinates up to 64.

    Property: the float64 oracle (centre-relative clipping, vertex-relative areas)
    matches the exact rational integral of the same float inputs. Bound: 1e-12
    absolute, far below the 1e-9 the tiny-footprint case asserts on the filters.
    """
    pix = _texture(64, 64, 1, seed=13)
    for c in ([32.0, 3.7428], [10.0, 57.0], [63.9999995, 63.9999995], [0.0, 0.0]):
        for phi in (0.2, 1.0):
            j = np.array([[math.cos(phi), -math.sin(phi)], [math.sin(phi), math.cos(phi)]]) @ np.diag([1e-6, 4e-7])
            exact = so.polygon_average_fraction(pix, "repeat", center=np.array(c), jac=j)
            approx = so.footprint_average(pix, "repeat", np.array([c]), j[None])[0, 0]
            assert abs(float(exact) - approx) < 1e-12
