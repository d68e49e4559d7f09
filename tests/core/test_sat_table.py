"""SummedAreaTable: exact rectangle integrals under every wrap mode, precision, integers.

The oracle (``brute_rect``) clips every texel cell the rectangle touches, in the test,
straight from the conventions (texel j covers [j, j+1); repeat period W; mirror period
2W reflected; extend clamps to the edge texel; clip is 0 outside).
"""
from __future__ import annotations

import numpy as np
import pytest
from hypothesis import example, given, settings, strategies as st

from parasat.tables.sat import SummedAreaTable, sat_for
from parasat.texture import Texture

from oracle import wrap_cells  # noqa: E402  (tests/core/oracle.py)

WRAPS = ("repeat", "mirror", "extend", "clip")


def _rect_cells(px, wrap, x0, y0, x1, y1):
    """Overlap lengths (rows, columns) of the rectangle with every cell it touches, and
    the cells' values (rows, columns, C)."""
    a, b = min(x0, x1), max(x0, x1)
    c, d = min(y0, y1), max(y0, y1)
    js = np.arange(np.floor(a), np.ceil(b) + 1).astype(np.int64)
    is_ = np.arange(np.floor(c), np.ceil(d) + 1).astype(np.int64)
    ox = np.clip(np.minimum(js + 1, b) - np.maximum(js, a), 0, None)
    oy = np.clip(np.minimum(is_ + 1, d) - np.maximum(is_, c), 0, None)
    jj, vj = wrap_cells(js, px.shape[1], wrap)
    ii, vi = wrap_cells(is_, px.shape[0], wrap)
    return oy, ox, px[ii][:, jj] * (vi[:, None] & vj[None, :])[..., None]


def brute_rect(px, wrap, x0, y0, x1, y1):
    """Oriented integral over the rectangle, by clipping every cell (float64)."""
    sign = np.sign(x1 - x0) * np.sign(y1 - y0)
    oy, ox, vals = _rect_cells(px, wrap, x0, y0, x1, y1)
    return sign * np.einsum("i,j,ijc->c", oy, ox, vals)


def brute_rect_mean(px, wrap, x0, y0, x1, y1):
    """Average over the rectangle, normalising each axis's overlaps separately so a
    rectangle whose area underflows (1e-160 x 1e-160) still has an accurate reference."""
    oy, ox, vals = _rect_cells(px, wrap, x0, y0, x1, y1)
    return np.einsum("i,j,ijc->c", oy / oy.sum(), ox / ox.sum(), vals)


def _tex(h, w, c, seed, wrap):
    px = np.random.default_rng(seed).random((h, w, c))
    return px, Texture(px, wrap)


coord = st.floats(-40.0, 40.0, allow_nan=False)


@settings(max_examples=120, deadline=None)
@given(wrap=st.sampled_from(WRAPS), x0=coord, y0=coord, x1=coord, y1=coord,
       snap=st.sampled_from([None, "x0", "all"]), seed=st.integers(0, 3))
@example(wrap="repeat", x0=0.0, y0=0.0, x1=9.140014288100841e-160, y1=9.140014288100841e-160, snap=None, seed=0)
def test_rect_sum_matches_brute_force(wrap, x0, y0, x1, y1, snap, seed):
    """Random real rectangles (negative, many periods wide, integer-aligned corners)."""
    if snap == "x0":
        x0 = float(np.round(x0))
    elif snap == "all":
        x0, y0, x1, y1 = (float(np.round(v)) for v in (x0, y0, x1, y1))
    px, tex = _tex(5, 7, 2, seed, wrap)
    sat = sat_for(tex)
    got = sat.rect_sum(x0, y0, x1, y1)
    ref = brute_rect(px, wrap, x0, y0, x1, y1)
    assert got.shape == (2,)
    np.testing.assert_allclose(got, ref, rtol=1e-12, atol=1e-11)
    area = (x1 - x0) * (y1 - y0)
    if area != 0:
        np.testing.assert_allclose(sat.rect_mean(x0, y0, x1, y1), brute_rect_mean(px, wrap, x0, y0, x1, y1),
                                   rtol=1e-11, atol=1e-11)


@pytest.mark.parametrize("wrap", WRAPS)
def test_rect_sum_vectorised_and_oriented(wrap):
    px, tex = _tex(6, 4, 3, 1, wrap)
    sat = sat_for(tex)
    rng = np.random.default_rng(2)
    x0, x1 = rng.uniform(-30, 30, (2, 50))
    y0, y1 = rng.uniform(-30, 30, (2, 50))
    got = sat.rect_sum(x0, y0, x1, y1)
    assert got.shape == (50, 3)
    ref = np.array([brute_rect(px, wrap, *r) for r in zip(x0, y0, x1, y1)])
    np.testing.assert_allclose(got, ref, rtol=1e-12, atol=1e-11)
    # swapping x corners flips the sign; the mean does not depend on corner order
    np.testing.assert_allclose(sat.rect_sum(x1, y0, x0, y1), -got, rtol=1e-12, atol=1e-11)
    np.testing.assert_allclose(sat.rect_mean(x1, y1, x0, y0), sat.rect_mean(x0, y0, x1, y1), rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("wrap", ["repeat", "mirror"])
def test_many_periods_and_far_offsets_give_the_mean(wrap):
    """A rectangle exactly 2e9 periods wide (even, for mirror) at offsets up to 2W."""
    px, tex = _tex(8, 6, 2, 3, wrap)
    sat = sat_for(tex)
    h, w, _ = px.shape
    rng = np.random.default_rng(4)
    ox, oy = rng.uniform(0, 2 * w, 20), rng.uniform(0, 2 * h, 20)
    m = 2e9
    got = sat.rect_mean(ox, oy, ox + m * w, oy + m * h)
    np.testing.assert_allclose(got, np.broadcast_to(px.mean(axis=(0, 1)), got.shape), rtol=1e-9)
    # one period wide (2W for mirror) and 2e9 periods tall
    period = w if wrap == "repeat" else 2 * w
    got = sat.rect_mean(ox, oy, ox + period, oy + 1e9 * 2 * h)
    np.testing.assert_allclose(got, np.broadcast_to(px.mean(axis=(0, 1)), got.shape), rtol=1e-9)


@pytest.mark.parametrize("wrap", WRAPS)
def test_huge_rect_straddling_each_period_boundary(wrap):
    """Rectangles of ~1e3 periods against the brute-force integral."""
    px, tex = _tex(3, 4, 1, 5, wrap)
    sat = sat_for(tex)
    x0, y0, x1, y1 = -2003.3, -57.25, 1501.7, 91.5
    np.testing.assert_allclose(sat.rect_sum(x0, y0, x1, y1), brute_rect(px, wrap, x0, y0, x1, y1), rtol=1e-12)


def test_extend_far_away_and_huge():
    """Extend: a thin rectangle far outside keeps full precision; a huge centred square
    tends to the mean of the four corner texels."""
    px, tex = _tex(5, 5, 1, 6, "extend")
    sat = sat_for(tex)
    got = sat.rect_mean(-1e12, 1.25, -1e12 + 0.5, 3.75)
    ref = brute_rect(px, "extend", -3.0, 1.25, -2.5, 3.75) / (0.5 * 2.5)
    np.testing.assert_allclose(got, ref, rtol=1e-12)
    big = 1e9 * 5
    got = sat.rect_mean(2.5 - big, 2.5 - big, 2.5 + big, 2.5 + big)
    corners = np.mean([px[0, 0], px[0, -1], px[-1, 0], px[-1, -1]], axis=0)
    np.testing.assert_allclose(got, corners, rtol=1e-8)


def test_clip_outside_is_zero_and_counts_area():
    px, tex = _tex(4, 4, 2, 7, "clip")
    sat = sat_for(tex)
    assert np.all(sat.rect_sum(-10, -10, -5, 3) == 0)
    np.testing.assert_allclose(sat.rect_mean(-4, -4, 8, 8), px.sum(axis=(0, 1)) / 144.0, rtol=1e-13)


def test_far_corner_texel_of_large_texture():
    """One-texel queries at the far corner (and centre) of a 2048^2 texture with a
    strong gradient reproduce the texel to 1e-9 relative."""
    n = 2048
    y, x = np.mgrid[0:n, 0:n]
    px = (x / n + 3.0 * (y > n // 2) + 0.01 * np.sin(x * 0.37 + y * 0.11))[..., None]
    tex = Texture(px, "repeat")
    sat = sat_for(tex)
    for i, j in [(n - 1, n - 1), (n // 2, n // 2), (0, n - 1), (n - 1, 0), (1000, 17)]:
        got = sat.rect_mean(j, i, j + 1, i + 1)[0]
        assert abs(got - px[i, j, 0]) <= 1e-9 * abs(px[i, j, 0])
        got = sat.rect_sum(j + 0.25, i + 0.5, j + 0.75, i + 1.0)[0]
        assert abs(got - 0.25 * px[i, j, 0]) <= 1e-9 * abs(px[i, j, 0])


@pytest.mark.parametrize("wrap", WRAPS)
def test_tiny_and_degenerate_rectangles(wrap):
    """Thin axes are exact weighted texel averages: 1e-12-wide boxes keep full precision,
    zero width gives the segment average, zero area the point sample."""
    px, tex = _tex(6, 5, 2, 8, wrap)
    sat = sat_for(tex)
    # inside one texel
    np.testing.assert_allclose(sat.rect_mean(2.3, 3.6, 2.3 + 1e-12, 3.6 + 1e-12), px[3, 2], rtol=1e-12)
    # straddling a texel corner symmetrically: the mean of four texels
    e = 1e-12
    four = px[3:5, 1:3].mean(axis=(0, 1))
    np.testing.assert_allclose(sat.rect_mean(2 - e, 4 - e, 2 + e, 4 + e), four, rtol=1e-9)
    # zero area: point sample of the texel containing the point (texel j covers [j, j+1))
    np.testing.assert_array_equal(sat.rect_mean(3.0, 2.0, 3.0, 2.0), px[2, 3])
    # zero width: average along the vertical segment x = 1.5, y in [0.5, 3.5]
    seg = (0.5 * px[0, 1] + px[1, 1] + px[2, 1] + 0.5 * px[3, 1]) / 3.0
    np.testing.assert_allclose(sat.rect_mean(1.5, 0.5, 1.5, 3.5), seg, rtol=1e-12)
    assert np.isfinite(sat.rect_mean(1.5, 0.5, 1.5 + 1e-300, 3.5)).all()


@pytest.mark.parametrize("dtype", [np.uint8, np.uint16])
@pytest.mark.parametrize("wrap", WRAPS)
def test_integer_tables_exact_and_identical_to_float_path(dtype, wrap):
    rng = np.random.default_rng(9)
    hi = np.iinfo(dtype).max
    ints = rng.integers(0, hi + 1, (9, 11, 3)).astype(dtype)
    tex_i = Texture(ints, wrap)
    tex_f = Texture(ints.astype(np.float64), wrap)
    si, sf = sat_for(tex_i), sat_for(tex_f)
    assert si.table.dtype == np.int64 and si.exact and sf.exact
    # the table is the exact integer prefix sum of (value - integer offset)
    ref = np.zeros((10, 12, 3), dtype=object)
    vals = ints.astype(object) - si.offset.astype(np.int64).astype(object)
    for i in range(9):
        for j in range(11):
            ref[i + 1, j + 1] = ref[i, j + 1] + ref[i + 1, j] - ref[i, j] + vals[i, j]
    assert np.array_equal(si.table.astype(object), ref)
    x0, x1 = rng.uniform(-30, 30, (2, 200))
    y0, y1 = rng.uniform(-30, 30, (2, 200))
    gi, gf = si.rect_sum(x0, y0, x1, y1), sf.rect_sum(x0, y0, x1, y1)
    np.testing.assert_array_equal(gi, gf)
    np.testing.assert_array_equal(si.rect_mean(x0, y0, x1, y1), sf.rect_mean(x0, y0, x1, y1))
    # integer-aligned rectangles are exact integers
    a, b = np.floor(x0), np.floor(y0)
    got = si.rect_sum(a, b, a + 13, b + 4)
    ref = np.array([brute_rect(ints.astype(np.float64), wrap, *r) for r in zip(a, b, a + 13, b + 4)])
    np.testing.assert_array_equal(got, ref)


def test_table_is_cached_and_cumulative_matches_rect():
    px, tex = _tex(4, 6, 1, 10, "repeat")
    s1 = sat_for(tex)
    s2 = sat_for(tex)
    assert s1 is s2 and tex.tables_built == ["sat"]
    assert isinstance(s1, SummedAreaTable) and "SummedAreaTable" in repr(s1)
    # cumulative differences are the rect sums of the centred texture
    c = s1.cumulative(np.array([[1.5, 4.25]]), np.array([[0.5, 3.0]]))
    assert c.shape == (1, 2, 1)
    rect = c[0, 1] - s1.cumulative(1.5, 3.0) - s1.cumulative(4.25, 0.5) + c[0, 0]
    ref = brute_rect(px - s1.offset, "repeat", 1.5, 0.5, 4.25, 3.0)
    np.testing.assert_allclose(rect, ref, rtol=1e-12, atol=1e-14)


def test_rejects_non_finite_corners():
    _, tex = _tex(3, 3, 1, 0, "repeat")
    with pytest.raises(ValueError, match="finite"):
        sat_for(tex).rect_sum(0.0, 0.0, np.inf, 1.0)
