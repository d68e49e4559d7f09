"""The exact box filter against a brute-force clipping oracle, plus its limits."""
from __future__ import annotations

import os
import sys

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

sys.path.insert(0, os.path.dirname(__file__))
from oracle import parallelogram_average, polygon_average  # noqa: E402

from parasat.filters import exact, filter_footprints, filter_quads  # noqa: E402
from parasat.polygon_integral import average_parallelograms  # noqa: E402
from parasat.texture import Texture  # noqa: E402

WRAPS = ("repeat", "mirror", "extend", "clip")
SETTINGS = dict(deadline=None, suppress_health_check=[HealthCheck.too_slow])


def _pixels(seed, h, w, c=2):
    return np.random.default_rng(seed).random((h, w, c))


@st.composite
def footprint(draw):
    """A texture and a parallelogram that may cross edges and several periods."""
    h = draw(st.integers(1, 6))
    w = draw(st.integers(1, 6))
    seed = draw(st.integers(0, 2**31))
    cx = draw(st.floats(-2.5 * w, 3.5 * w))
    cy = draw(st.floats(-2.5 * h, 3.5 * h))
    size = draw(st.sampled_from([0.05, 0.6, 2.0, 7.0, 20.0]))
    # Entries 0 or at least 0.05 in size: the float64 clipping oracle itself loses
    # digits on slivers a few ulps thick.
    entry = st.one_of(st.just(0.0), st.floats(0.05, 1.0), st.floats(-1.0, -0.05))
    jac = np.array(draw(st.lists(entry, min_size=4, max_size=4))).reshape(2, 2) * size
    cross = abs(np.linalg.det(jac))
    bbox = (abs(jac[0, 0]) + abs(jac[0, 1])) * (abs(jac[1, 0]) + abs(jac[1, 1]))
    assume(bbox > 0 and cross > 1e-3 * bbox)
    return _pixels(seed, h, w), np.array([cx, cy]), jac


@pytest.mark.parametrize("wrap", WRAPS)
@settings(max_examples=150, **SETTINGS)
@given(fp=footprint())
def test_exact_matches_oracle_parallelograms(wrap, fp):
    pix, c, jac = fp
    h, w = pix.shape[:2]
    tex = Texture(pix, wrap)
    uv = (c / [w, h])[None]
    jac_uv = (jac / np.array([w, h])[:, None])[None]
    got = filter_footprints(tex, uv, jac_uv, "exact")[0]
    ref = parallelogram_average(pix, wrap, c, jac)
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-10)


def _random_convex_quad(rng, scale):
    ang = np.sort(rng.uniform(0, 2 * np.pi, 4))
    m = rng.normal(size=(2, 2)) * scale
    pts = np.stack([np.cos(ang), np.sin(ang)], axis=1) @ m.T
    if rng.random() < 0.5:
        pts = pts[::-1]
    return pts


@pytest.mark.parametrize("wrap", WRAPS)
@settings(max_examples=100, **SETTINGS)
@given(seed=st.integers(0, 2**31), h=st.integers(1, 5), w=st.integers(1, 5),
       scale=st.sampled_from([0.1, 1.0, 4.0, 9.0]))
def test_filter_quads_matches_oracle(wrap, seed, h, w, scale):
    rng = np.random.default_rng(seed)
    pix = rng.random((h, w, 3))
    pts = rng.uniform(-2 * w, 3 * w) * np.array([1, 0]) + rng.uniform(-2 * h, 3 * h) * np.array([0, 1]) \
        + _random_convex_quad(rng, scale)
    area = 0.5 * abs(np.cross(pts[2] - pts[0], pts[3] - pts[1]))
    span = np.ptp(pts[:, 0]) * np.ptp(pts[:, 1])
    assume(area > 1e-3 * span)
    got = filter_quads(Texture(pix, wrap), (pts / [w, h])[None])[0]
    ref = polygon_average(pix, wrap, [tuple(p) for p in pts])
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-10)


@pytest.mark.parametrize("wrap", WRAPS)
def test_large_footprints_beyond_the_texture_match_oracle(wrap):
    # 3 x 4 texture, footprints tens of texels across: several periods under
    # repeat/mirror, far outside under extend/clip (integrated in merged bands).
    rng = np.random.default_rng(5)
    pix = rng.random((3, 4, 1))
    tex = Texture(pix, wrap)
    for _ in range(4):
        c = rng.uniform(-30, 30, 2)
        jac = rng.normal(size=(2, 2)) * 12
        uv = (c / [4, 3])[None]
        got = filter_footprints(tex, uv, (jac / np.array([4, 3])[:, None])[None], "exact")[0]
        np.testing.assert_allclose(got, parallelogram_average(pix, wrap, c, jac), atol=1e-10)


@pytest.mark.parametrize("wrap", WRAPS)
def test_constant_texture_reproduced_for_every_footprint(wrap):
    rng = np.random.default_rng(3)
    tex = Texture(np.full((7, 5, 2), 0.3712), wrap)
    n = 3000
    uv = rng.uniform(-3, 3, (n, 2)) if wrap != "clip" else rng.uniform(0.3, 0.7, (n, 2))
    jac = rng.normal(size=(n, 2, 2)) * 10.0 ** rng.uniform(-13, 1, (n, 1, 1))
    if wrap == "clip":  # stay inside the texture
        jac = np.clip(jac, -0.05, 0.05)
    jac[:300, :, 1] = jac[:300, :, 0] * rng.normal(size=(300, 1))  # singular
    jac[300:400] = 0.0  # points
    jac[400:500, :, 1] = 0.0  # segments
    jac[500:600] = [[1e-3, 1e-3], [1e-3, 1e-3 * (1 + 1e-9)]]  # slivers
    out = filter_footprints(tex, uv, jac, "exact")
    np.testing.assert_allclose(out, 0.3712, rtol=0, atol=1e-12)


@pytest.mark.parametrize("wrap", WRAPS)
def test_values_within_range_and_finite_for_extreme_jacobians(wrap):
    rng = np.random.default_rng(4)
    pix = rng.random((9, 6, 3))
    tex = Texture(pix, wrap)
    j = np.array([
        [[0, 0], [0, 0]],
        [[1, 2], [2, 4]],
        [[1e-12, 0], [0, 1e-12]],
        [[1e-12, 3e-13], [-2e-13, 1e-12]],
        [[1e6, 2e5], [-3e5, 1e6]],
        [[1e6, 1e6], [1e6, 1e6 + 1e-3]],
        [[1e12, 0], [0, 1e-3]],
        [[np.inf, 1], [np.nan, -np.inf]],
        [[1e6, 0], [0, 1e6]],
    ], dtype=np.float64)
    uv = rng.uniform(-2, 2, (j.shape[0], 2))
    out = filter_footprints(tex, uv, j, "exact")
    assert np.isfinite(out).all()
    lo, hi = pix.min(axis=(0, 1)), pix.max(axis=(0, 1))
    if wrap == "clip":
        lo = np.minimum(lo, 0)
    assert (out >= lo - 1e-12).all() and (out <= hi + 1e-12).all()
    # A footprint spanning a million texels each way averages to the mean.
    if wrap in ("repeat", "mirror"):
        np.testing.assert_allclose(out[8], pix.mean(axis=(0, 1)), atol=2e-3)


def test_point_and_inside_one_texel():
    pix = _pixels(7, 4, 5, 3)
    for wrap in WRAPS:
        tex = Texture(pix, wrap)
        c = np.array([[2.25, 1.75], [2.999999, 3.2]])
        jac = np.array([np.zeros((2, 2)), [[1e-9, 2e-10], [-1e-10, 3e-9]]])
        out = exact.filter_texels(tex, c, jac)
        np.testing.assert_array_equal(out[0], pix[1, 2])
        np.testing.assert_allclose(out[1], pix[3, 2], rtol=0, atol=1e-15)


def test_segment_limit_and_continuity():
    # A horizontal segment through row 1 from x = 0.5 to x = 3.5 (q = 0): the
    # average of the row over that range; a very thin parallelogram is close.
    pix = _pixels(8, 3, 5, 1)
    tex = Texture(pix, "repeat")
    row = pix[1, :, 0]
    expect = (0.5 * row[0] + row[1] + row[2] + 0.5 * row[3]) / 3.0
    seg = exact.filter_texels(tex, np.array([[2.0, 1.5]]), np.array([[[3.0, 0.0], [0.0, 0.0]]]))
    np.testing.assert_allclose(seg[0, 0], expect, atol=1e-14)
    thin = exact.filter_texels(tex, np.array([[2.0, 1.5]]), np.array([[[3.0, 0.0], [0.0, 1e-6]]]))
    np.testing.assert_allclose(thin[0, 0], expect, atol=1e-12)
    # A diagonal zero-area footprint: finite, in range, close to a thin one.
    jd = np.array([[[2.0, 1.0], [2.0, 1.0]]])
    d0 = exact.filter_texels(tex, np.array([[2.2, 1.3]]), jd)
    assert np.isfinite(d0).all() and pix.min() <= d0[0, 0] <= pix.max()


@pytest.mark.parametrize("wrap", ("repeat", "mirror"))
def test_periodic_shift_invariance(wrap):
    rng = np.random.default_rng(9)
    tex = Texture(rng.random((5, 7, 2)), wrap)
    uv = rng.random((200, 2))
    jac = rng.normal(size=(200, 2, 2)) * 0.4
    shift = np.array([6.0, -4.0])  # whole periods in both modes
    a = filter_footprints(tex, uv, jac, "exact")
    b = filter_footprints(tex, uv + shift, jac, "exact")
    np.testing.assert_allclose(a, b, atol=1e-12)


def test_repeat_beyond_max_rows_is_the_mean_within_the_periodic_bound():
    rng = np.random.default_rng(10)
    pix = rng.random((4, 4, 1))
    tex = Texture(pix, "repeat")
    c = np.array([[1.3, 2.1]])
    jac = np.array([[[37.0, 11.0], [-13.0, 41.0]]])
    ref = parallelogram_average(pix, "repeat", c[0], jac[0])
    np.testing.assert_allclose(exact.filter_texels(tex, c, jac)[0], ref, atol=1e-10)
    capped = exact.filter_texels(tex, c, jac, max_rows=16)  # > 16 texels both ways
    np.testing.assert_allclose(capped[0], pix.mean(axis=(0, 1)), atol=1e-15)
    # The documented bound: only period cells crossed by the boundary deviate.
    jp = jac[0] / 4.0
    bound = (2 * np.abs(jp).sum() + 8) * np.abs(pix - pix.mean()).max() / abs(np.linalg.det(jp))
    assert abs(capped[0, 0] - ref[0]) <= bound
    with pytest.raises(ValueError, match="max_rows"):
        exact.filter_texels(tex, c, jac, max_rows=0)


def test_long_thin_grazing_footprint_matches_oracle():
    # 1 x 3000 texels at 0.3 rad on a 16 x 16 repeat texture: ~900 columns,
    # ~2900 rows; integrated along columns with the reference-line offsets.
    rng = np.random.default_rng(30)
    pix = rng.random((16, 16, 1))
    tex = Texture(pix, "repeat")
    ca, sa = np.cos(0.3), np.sin(0.3)
    jac = np.array([[ca, -sa], [sa, ca]]) @ np.diag([1.0, 3000.0])
    c = np.array([7.3, 5.9])
    got = exact.filter_texels(tex, c[None], jac[None])[0, 0]
    ref = parallelogram_average(pix, "repeat", c, jac)[0]
    assert abs(got - ref) < 1e-12
    assert tex.tables_built == ["column_integrals"]


def test_dark_region_next_to_a_bright_one_keeps_relative_precision():
    # HDR: a 1e6 texel beside 1e-6 .. 1e-3 texels; a small footprint in the dark
    # part whose rows run through the bright texel to its left.
    rng = np.random.default_rng(31)
    pix = 1e-6 * 10.0 ** rng.uniform(0, 3, (8, 32, 1))
    pix[:, 10] = 1e6
    tex = Texture(pix, "repeat")
    for k in range(5):
        c = np.array([14.2 + 0.37 * k, 3.1 + 0.5 * k])
        jac = np.array([[1.3, 0.4], [-0.5, 1.1]])
        from oracle import polygon_average_rational

        p, q = jac[:, 0] / 2, jac[:, 1] / 2
        poly = [tuple(c - p - q), tuple(c + p - q), tuple(c + p + q), tuple(c - p + q)]
        ref = polygon_average_rational(pix, "repeat", poly)[0]
        got = exact.filter_texels(tex, c[None], jac[None])[0, 0]
        assert abs(got - ref) <= 1e-9 * ref


def test_clip_huge_footprint_keeps_relative_precision():
    rng = np.random.default_rng(32)
    pix = rng.random((8, 8, 1))
    tex = Texture(pix, "clip")
    for s in (1e3, 1e6, 1e9):
        jac = np.array([[[s, 0.0], [0.0, s]], [[s * np.cos(0.3), -s * np.sin(0.3)], [s * np.sin(0.3), s * np.cos(0.3)]]])
        got = filter_footprints(tex, np.array([[0.4, 0.6], [0.4, 0.6]]), jac, "exact")[:, 0]
        want = pix.mean() / (s * s)  # texture area 1 in UV, footprint area s^2
        np.testing.assert_allclose(got, want, rtol=1e-12)


def test_tiny_footprints_on_texel_corners_split_in_quarters():
    pix = np.zeros((16, 16))
    pix[8, 4], pix[8, 5], pix[9, 4], pix[9, 5] = 0.0, 1.0, 10.0, 100.0
    tex = Texture(pix, "repeat")
    for phi in (0.0, 0.2, np.pi / 4):
        r = np.array([[np.cos(phi), -np.sin(phi)], [np.sin(phi), np.cos(phi)]])
        for size in (1e-3, 1e-6, 1e-9):
            jac = (r * size)[None]
            got = exact.filter_texels(tex, np.array([[5.0, 9.0]]), jac)[0, 0]
            assert abs(got - 111.0 / 4) < 1e-9 * 111.0, (phi, size, got)
            got = exact.filter_texels(tex, np.array([[5.0, 9.5]]), jac)[0, 0]
            assert abs(got - 55.0) < 1e-9 * 100.0


def test_orientation_tables_built_lazily():
    tex = Texture(_pixels(11, 8, 8), "repeat")
    # Wide, short footprint: rows are cheaper; only row tables built.
    exact.filter_texels(tex, np.array([[3.0, 3.0]]), np.array([[[5.0, 0.0], [0.0, 0.3]]]))
    assert tex.tables_built == ["row_integrals"]
    # Tall, narrow footprint: columns are cheaper.
    exact.filter_texels(tex, np.array([[3.0, 3.0]]), np.array([[[0.3, 0.0], [0.0, 5.0]]]))
    assert tex.tables_built == ["row_integrals", "column_integrals"]
    exact.filter_texels(tex, np.array([[3.0, 3.0]]), np.array([[[0.3, 0.0], [0.0, 5.0]]]))
    assert tex.tables_built == ["row_integrals", "column_integrals"]


def test_filter_quads_validation_and_degenerate():
    tex = Texture(_pixels(12, 4, 4), "extend")
    with pytest.raises(ValueError, match=r"\(N, 4, 2\)"):
        filter_quads(tex, np.zeros((3, 3, 2)))
    bad = np.tile(np.array([[0.1, 0.1], [0.2, 0.1], [0.2, 0.2], [0.1, 0.2]]), (2, 1, 1))
    bad[1, 2, 0] = np.nan
    with pytest.raises(ValueError, match="non-finite"):
        filter_quads(tex, bad)
    bowtie = np.array([[[0.1, 0.1], [0.3, 0.3], [0.3, 0.1], [0.1, 0.3]]])
    with pytest.raises(ValueError, match="cross themselves"):
        filter_quads(tex, bowtie)
    # Zero-area quads: a point and a segment (collinear corners).
    point = np.full((1, 4, 2), 0.3)
    seg = np.array([[[0.1, 0.375], [0.4, 0.375], [0.9, 0.375], [0.5, 0.375]]])
    out = filter_quads(tex, np.concatenate([point, seg]))
    np.testing.assert_array_equal(out[0], tex.pixels[1, 1])
    row = tex.pixels[1, :, :]
    # x from 0.4 to 3.6 texels along row 1.
    expect = (0.6 * row[0] + row[1] + row[2] + 0.6 * row[3]) / 3.2
    np.testing.assert_allclose(out[1], expect, atol=1e-13)
    # Triangle (repeated corner) against the oracle.
    tri = np.array([[[0.1, 0.1], [0.8, 0.2], [0.4, 0.9], [0.4, 0.9]]])
    ref = polygon_average(tex.pixels, "extend", [tuple(p) for p in (tri[0, :3] * 4)])
    np.testing.assert_allclose(filter_quads(tex, tri)[0], ref, atol=1e-12)


def test_integer_texture_not_rescaled_and_table_reads():
    pix = np.array([[0, 255], [255, 0]], dtype=np.uint8)
    tex = Texture(pix, "repeat")
    out = filter_footprints(tex, np.array([[0.5, 0.5]]), np.array([[[1.0, 0.0], [0.0, 1.0]]]), "exact")
    np.testing.assert_allclose(out, 127.5, atol=1e-12)
    reads = exact.table_reads(np.array([[[4.0, 0.0], [0.0, 2.0]], [[0.0, 0.0], [0.0, 0.0]]]))
    assert reads.shape == (2,) and reads[0] > reads[1] > 0


def test_parallelogram_driver_accepts_half_vectors():
    pix = _pixels(13, 5, 5, 1)
    tex = Texture(pix, "clip")
    c = np.array([[2.2, 2.7]])
    p = np.array([[1.1, 0.3]])
    q = np.array([[-0.4, 0.9]])
    got = average_parallelograms(tex, c, p, q)
    ref = parallelogram_average(pix, "clip", c[0], np.stack([2 * p[0], 2 * q[0]], axis=1))
    np.testing.assert_allclose(got[0], ref, atol=1e-12)


def _trapezoid_reference(pix, wrap, c, jac):
    """Rank-one limit computed independently: cut the segment at every texel edge
    and weight each cut by the exact trapezoid CDF of s alpha + t beta."""
    from oracle import texel_value

    n0, n1 = np.hypot(*jac[:, 0]), np.hypot(*jac[:, 1])
    e = jac[:, 0] / n0 if n0 >= n1 else jac[:, 1] / n1
    a, b = sorted([0.5 * abs(jac[:, 0] @ e), 0.5 * abs(jac[:, 1] @ e)], reverse=True)
    L = a + b

    def cdf(w):  # of X + Y, X ~ U[-a, a], Y ~ U[-b, b]
        if b == 0:
            return np.clip((w + a) / (2 * a), 0, 1)

        def ramp(z):
            return np.where(z < -a, 0.0, np.where(z > a, z, (z + a) ** 2 / (4 * a)))
        return (ramp(w + b) - ramp(w - b)) / (2 * b)

    ts = [-L, L]
    for ax in (0, 1):
        if e[ax] != 0:
            lo, hi = sorted([c[ax] - L * e[ax], c[ax] + L * e[ax]])
            ts += [(k - c[ax]) / e[ax] for k in range(int(np.ceil(lo)), int(np.floor(hi)) + 1)]
    ts = np.unique(np.clip(ts, -L, L))
    mids = 0.5 * (ts[:-1] + ts[1:])
    wts = np.diff(cdf(ts))
    vals = [texel_value(pix, wrap, int(np.floor(c[1] + m * e[1])), int(np.floor(c[0] + m * e[0])))[0] for m in mids]
    return float(np.dot(wts, vals) / wts.sum())


@pytest.mark.parametrize("wrap", WRAPS)
def test_singular_jacobian_limit_is_trapezoid_weighted_and_continuous(wrap):
    pix = _pixels(14, 5, 8, 1)
    tex = Texture(pix, wrap)
    rng = np.random.default_rng(33)
    for ang in (0.0, 0.3, np.pi / 4, 1.2, np.pi / 2, 2.5):
        e = np.array([np.cos(ang), np.sin(ang)])
        for length in (0.4, 3.0, 11.0):
            for beta in (0.0, -0.37, 1.0):
                jac = np.stack([length * e, beta * length * e], axis=1)
                c = rng.uniform(-3, 11, 2) + 0.013
                got = exact.filter_texels(tex, c[None], jac[None])[0, 0]
                assert abs(got - _trapezoid_reference(pix, wrap, c, jac)) < 1e-12, (ang, length, beta)
    # Approaching the singular Jacobian the area average converges to the limit.
    a = np.array([3.0, 2.2])
    n = np.array([-2.2, 3.0]) / np.hypot(3.0, 2.2)
    vals = [exact.filter_texels(tex, np.array([[3.3, 1.1]]), np.stack([a, 0.7 * a + e * n], 1)[None])[0, 0]
            for e in (1e-4, 1e-6, 1e-8, 0.0)]
    assert abs(vals[0] - vals[3]) < 1e-3 and abs(vals[1] - vals[3]) < 1e-5 and abs(vals[2] - vals[3]) < 1e-7


@pytest.mark.parametrize("wrap", WRAPS)
def test_precision_against_rational_arithmetic(wrap):
    # The float64 result is within a few 1e-16 of the exact rational answer for
    # footprints crossing texture edges and periods.
    from oracle import polygon_average_rational

    rng = np.random.default_rng(21)
    pix = rng.random((3, 4, 1))
    tex = Texture(pix, wrap)
    worst = 0.0
    for _ in range(3):
        c = rng.uniform(-5, 9, 2)
        jac = rng.normal(size=(2, 2)) * 3
        p, q = jac[:, 0] / 2, jac[:, 1] / 2
        uv = (c / [4, 3])[None]
        got = filter_footprints(tex, uv, (jac / np.array([4, 3])[:, None])[None], "exact")[0, 0]
        # The rational oracle sees the centre the filter sees (after period reduction).
        cr = np.asarray(uv[0] * [4, 3])
        if wrap == "repeat":
            cr = (uv[0] - np.floor(uv[0])) * [4, 3]
        elif wrap == "mirror":
            cr = (uv[0] - 2 * np.floor(uv[0] / 2)) * [4, 3]
        poly = [tuple(cr - p - q), tuple(cr + p - q), tuple(cr + p + q), tuple(cr - p + q)]
        worst = max(worst, abs(got - polygon_average_rational(pix, wrap, poly)[0]))
    assert worst < 1e-14


@pytest.mark.parametrize("wrap", WRAPS)
def test_row_function_closed_forms(wrap):
    # F and G differences at integer knots, over +-4 periods, against an explicitly
    # unwrapped row.
    from parasat.tables.row_integrals import RowIntegrals

    rng = np.random.default_rng(22)
    h, w = 3, 5
    pix = rng.random((h, w, 2))
    mean = pix.mean(axis=(0, 1))
    tab = RowIntegrals(pix, wrap, mean)
    lo, hi = -4 * w, 5 * w
    cols = np.arange(lo, hi)
    for row in range(h):
        vals = np.array([_unwrapped(pix, wrap, row, j) for j in cols]) - mean  # (n, 2)
        F = np.concatenate([[np.zeros(2)], np.cumsum(vals, axis=0)])  # F at knots lo..hi
        Fm = F - F[cols.tolist().index(0)]  # F(0) = 0
        G = np.concatenate([[np.zeros(2)], np.cumsum(Fm[:-1] + 0.5 * vals, axis=0)])
        a = rng.integers(lo, hi, 40)
        b = rng.integers(lo, hi, 40)
        a, b = np.minimum(a, b), np.maximum(a, b)
        r = np.full(40, row)
        ia, ib = a - lo, b - lo
        np.testing.assert_allclose(tab.fdiff(r, b, a), Fm[ib] - Fm[ia], atol=1e-12)
        np.testing.assert_allclose(tab.gdiff_rel(r, a, b), G[ib] - G[ia] - (b - a)[:, None] * Fm[ia], atol=1e-11)
        np.testing.assert_allclose(tab.value_g(r, a, mean), vals[ia], atol=0)


def _unwrapped(pix, wrap, i, j):
    from oracle import texel_value

    return texel_value(pix, wrap, i, j)


@pytest.mark.parametrize("wrap", ("extend", "clip"))
def test_far_outside_bounded_modes(wrap):
    # Under extend a footprint far to the right sees only the last column
    # (continued); under clip it sees zeros. Precision does not degrade with u.
    pix = _pixels(23, 4, 4, 1)
    tex = Texture(pix, wrap)
    jac = np.array([[[0.3, 0.1], [0.05, 0.2]]])
    for u in (2.0, 1e3, 1e6, 1e9):
        got = filter_footprints(tex, np.array([[u, 0.4]]), jac, "exact")[0, 0]
        if wrap == "clip":
            assert got == 0.0
        else:
            ref = parallelogram_average(pix, wrap, np.array([4.5, 1.6]), jac[0] * 4)[0]
            assert abs(got - ref) < 1e-12, u


@pytest.mark.parametrize("wrap", WRAPS)
def test_locally_referenced_pieces(wrap):
    # F and G differences relative to a local value v0, short (summed texel by
    # texel) and long (tables), against the explicitly unwrapped row.
    from parasat.tables.row_integrals import RowIntegrals

    rng = np.random.default_rng(24)
    h, w = 3, 5
    pix = rng.random((h, w, 1))
    tab = RowIntegrals(pix, wrap, pix.mean(axis=(0, 1)))
    lo, hi = -4 * w, 5 * w
    cols = np.arange(lo, hi)
    for row in range(h):
        v0 = np.full((60, 1), rng.random())
        vals = np.array([_unwrapped(pix, wrap, row, j) for j in cols]) - v0[0]
        F = np.concatenate([[np.zeros(1)], np.cumsum(vals, axis=0)])
        G = np.concatenate([[np.zeros(1)], np.cumsum(F[:-1] + 0.5 * vals, axis=0)])
        a = rng.integers(lo, hi, 60)
        b = np.minimum(a + rng.integers(0, 20, 60), hi - 1)
        r = np.full(60, row)
        ia, ib = a - lo, b - lo
        np.testing.assert_allclose(tab.fdiff_g(r, b, a, v0), F[ib] - F[ia], atol=1e-12)
        np.testing.assert_allclose(tab.gdiff_rel_g(r, a, b, v0), G[ib] - G[ia] - (b - a)[:, None] * F[ia],
                                   atol=1e-11)
