"""Point, bilinear, mip-map (with the box pyramid) and EWA filters."""
from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from parasat.filters import bilinear, ewa, exact, filter_footprints, mipmap, point
from parasat import wrap
from parasat.tables.pyramid import build_pyramid, level_scales, pyramid_for
from parasat.texture import Texture

WRAPS = ("repeat", "mirror", "extend", "clip")
METHODS = ("point", "bilinear", "mipmap", "ewa")


def _tex(wrap, h=4, w=5, c=2, seed=0):
    return Texture(np.random.default_rng(seed).random((h, w, c)), wrap)


# ---------------------------------------------------------------- point
def test_point_texel_centres_and_edges():
    for wrap in WRAPS:
        tex = _tex(wrap)
        p = tex.pixels
        ii, jj = np.meshgrid(np.arange(4), np.arange(5), indexing="ij")
        c = np.stack([jj.ravel() + 0.5, ii.ravel() + 0.5], axis=1)
        out = point.filter_texels(tex, c, np.zeros((c.shape[0], 2, 2)))
        np.testing.assert_array_equal(out, p[ii.ravel(), jj.ravel()])
        # Just left of / below the texture, and just past the right edge.
        probe = np.array([[-0.5, 1.5], [1.5, -0.5], [5.5, 2.5], [0.0, 0.0], [4.999, 3.999]])
        got = point.filter_texels(tex, probe, np.zeros((5, 2, 2)))
        expect = {
            "repeat": [p[1, 4], p[3, 1], p[2, 0]],
            "mirror": [p[1, 0], p[0, 1], p[2, 4]],
            "extend": [p[1, 0], p[0, 1], p[2, 4]],
            "clip": [np.zeros(2), np.zeros(2), np.zeros(2)],
        }[wrap]
        np.testing.assert_array_equal(got[:3], np.array(expect))
        np.testing.assert_array_equal(got[3], p[0, 0])
        np.testing.assert_array_equal(got[4], p[3, 4])


def test_wrap_index_modes():
    idx = np.array([-6, -1, 0, 4, 5, 9, 10])
    np.testing.assert_array_equal(wrap.wrap_index(idx, 5, "repeat")[0], [4, 4, 0, 4, 0, 4, 0])
    np.testing.assert_array_equal(wrap.wrap_index(idx, 5, "mirror")[0], [4, 0, 0, 4, 4, 0, 0])
    np.testing.assert_array_equal(wrap.wrap_index(idx, 5, "extend")[0], [0, 0, 0, 4, 4, 4, 4])
    i, valid = wrap.wrap_index(idx, 5, "clip")
    np.testing.assert_array_equal(valid, [False, False, True, True, False, False, False])
    with pytest.raises(ValueError):
        wrap.wrap_index(idx, 5, "wrap")


# ------------------------------------------------------------- bilinear
def test_bilinear_known_answers():
    for wrap in WRAPS:
        tex = _tex(wrap)
        p = tex.pixels
        zeros = np.zeros((1, 2, 2))
        # Texel centre: exactly the texel.
        np.testing.assert_allclose(bilinear.filter_texels(tex, np.array([[2.5, 1.5]]), zeros)[0], p[1, 2])
        # Midway between centres horizontally, and at a corner of four centres.
        np.testing.assert_allclose(bilinear.filter_texels(tex, np.array([[3.0, 1.5]]), zeros)[0],
                                   0.5 * (p[1, 2] + p[1, 3]), atol=1e-15)
        np.testing.assert_allclose(bilinear.filter_texels(tex, np.array([[3.0, 2.0]]), zeros)[0],
                                   0.25 * (p[1, 2] + p[1, 3] + p[2, 2] + p[2, 3]), atol=1e-15)
        # The left edge x = 0 at a row centre: between column -1 and column 0.
        edge = bilinear.filter_texels(tex, np.array([[0.0, 1.5]]), zeros)[0]
        other = {"repeat": p[1, 4], "mirror": p[1, 0], "extend": p[1, 0], "clip": np.zeros(2)}[wrap]
        np.testing.assert_allclose(edge, 0.5 * (p[1, 0] + other), atol=1e-15)


# -------------------------------------------------------------- pyramid
def test_pyramid_non_power_of_two_sizes_and_exact_box_texels():
    tex = _tex("repeat", h=7, w=13, c=1, seed=3)
    levels = build_pyramid(tex)
    assert [lv.shape[:2] for lv in levels] == [(7, 13), (3, 6), (1, 3), (1, 1)]
    for lv in levels:
        assert lv.dtype == np.float64
        np.testing.assert_allclose(lv.mean(axis=(0, 1)), tex.mean, atol=1e-14)
    # Every texel of level 1 is the exact box average over the region it covers
    # (checked with the exact filter on that axis-aligned rectangle).
    sx, sy = 13 / 6, 7 / 3
    ii, jj = np.meshgrid(np.arange(3), np.arange(6), indexing="ij")
    centres = np.stack([(jj.ravel() + 0.5) * sx, (ii.ravel() + 0.5) * sy], axis=1)
    jac = np.tile(np.diag([sx, sy]), (centres.shape[0], 1, 1))
    ref = exact.filter_texels(tex, centres, jac)
    np.testing.assert_allclose(levels[1][ii.ravel(), jj.ravel()], ref, atol=1e-13)
    np.testing.assert_allclose(level_scales(levels)[1], [6 / 13, 3 / 7])


def test_pyramid_built_once():
    tex = _tex("mirror", h=6, w=6)
    jac = np.tile(np.eye(2) * 3, (4, 1, 1))
    mipmap.filter_texels(tex, np.full((4, 2), 2.0), jac)
    ewa.filter_texels(tex, np.full((4, 2), 2.0), jac)
    assert tex.tables_built == ["pyramid"]
    assert pyramid_for(tex) is pyramid_for(tex)


# --------------------------------------------------------------- mipmap
def test_mipmap_level_selection_power_of_two():
    tex = _tex("repeat", h=16, w=16, c=1, seed=4)
    levels = pyramid_for(tex)
    rng = np.random.default_rng(1)
    c = rng.uniform(0, 16, (50, 2))
    for k in range(len(levels)):
        jac = np.tile(np.eye(2) * 2.0 ** k, (50, 1, 1))
        got = mipmap.filter_texels(tex, c, jac)
        s = 2.0 ** -k
        ref = bilinear.bilinear_sample(levels[k], "repeat", c[:, 0] * s, c[:, 1] * s)
        np.testing.assert_allclose(got, ref, atol=1e-14)
    # Half-way between levels 1 and 2 is the mean of the two.
    jac = np.tile(np.eye(2) * 2.0 ** 1.5, (50, 1, 1))
    got = mipmap.filter_texels(tex, c, jac)
    a = bilinear.bilinear_sample(levels[1], "repeat", c[:, 0] / 2, c[:, 1] / 2)
    b = bilinear.bilinear_sample(levels[2], "repeat", c[:, 0] / 4, c[:, 1] / 4)
    np.testing.assert_allclose(got, 0.5 * (a + b), atol=1e-14)


def test_mipmap_non_power_of_two_texture():
    tex = _tex("extend", h=23, w=37, c=3, seed=5)
    rng = np.random.default_rng(2)
    n = 500
    c = rng.uniform(0, 37, (n, 2))
    jac = rng.normal(size=(n, 2, 2)) * 10.0 ** rng.uniform(-2, 2, (n, 1, 1))
    out = mipmap.filter_texels(tex, c, jac)
    assert np.isfinite(out).all()
    assert (out >= tex.pixels.min(axis=(0, 1)) - 1e-12).all()
    assert (out <= tex.pixels.max(axis=(0, 1)) + 1e-12).all()
    # Huge footprints under extend: the box average of the extended texture over the
    # filter square, which tends to the mean of the four corner texels.
    big = mipmap.filter_texels(tex, c[:3], np.tile(np.eye(2) * 1e9, (3, 1, 1)))
    corners = tex.pixels[[0, 0, -1, -1], [0, -1, 0, -1]].mean(axis=0)
    np.testing.assert_allclose(big, np.tile(corners, (3, 1)), atol=1e-6)
    assert np.abs(big - tex.mean).max() > 1e-3  # not the plain mean the top level holds
    # Magnified footprints: bilinear on level 0.
    small = mipmap.filter_texels(tex, c[:5], np.tile(np.eye(2) * 0.3, (5, 1, 1)))
    np.testing.assert_allclose(small, bilinear.filter_texels(tex, c[:5], jac[:5]), atol=1e-15)


# ------------------------------------------------------------------ EWA
def test_ewa_weights_normalised_and_non_negative():
    rng = np.random.default_rng(6)
    n = 200
    s, t = rng.uniform(0, 8, n), rng.uniform(0, 8, n)
    major, minor = ewa.ellipse_axes(rng.normal(size=(n, 2, 2)) * 2)
    rows, cols, w = ewa.ewa_taps(s, t, major, minor)
    np.testing.assert_allclose(w.sum(axis=1), 1.0, atol=1e-14)
    assert (w >= 0).all()
    assert rows.shape == cols.shape == w.shape
    # Weights fall off with the ellipse radius r^2 = A ds^2 + B ds dt + C dt^2.
    A, B, C, _, _ = ewa._ellipse(major, minor)
    ds = cols - (s[:, None] - 0.5)
    dt = rows - (t[:, None] - 0.5)
    r2 = A[:, None] * ds * ds + B[:, None] * ds * dt + C[:, None] * dt * dt
    for k in range(0, n, 20):
        inside = w[k] > 0
        order = np.argsort(r2[k, inside])
        assert (np.diff(w[k, inside][order]) <= 1e-15).all()
        assert (r2[k, inside] < 1.0).all()


def test_ewa_anisotropy_clamp_and_degenerate_axes():
    jac = np.array([[[100.0, 0.0], [0.0, 1.0]], [[3.0, 0.0], [1.5, 0.0]], [[0.0, 0.0], [0.0, 0.0]]])
    major, minor = ewa.ellipse_axes(jac, max_anisotropy=8.0)
    lmaj, lmin = np.hypot(*major.T), np.hypot(*minor.T)
    np.testing.assert_allclose(lmaj[:2] / lmin[:2], 8.0)
    assert lmaj[2] == lmin[2] == 0.0
    np.testing.assert_allclose(np.dot(major[1], minor[1]), 0.0, atol=1e-12)  # perpendicular
    with pytest.raises(ValueError, match="max_anisotropy"):
        ewa.filter_texels(_tex("repeat"), np.zeros((1, 2)), jac[:1], max_anisotropy=0.5)
    with pytest.raises(ValueError, match="alpha"):
        ewa.filter_texels(_tex("repeat"), np.zeros((1, 2)), jac[:1], alpha=-1.0)


def test_ewa_continuous_at_zero_jacobian_and_anisotropic_blur_follows_axis():
    tex = _tex("repeat", h=8, w=8, c=1, seed=7)
    c = np.array([[3.3, 4.6], [0.01, 7.99]])
    zero = ewa.filter_texels(tex, c, np.zeros((2, 2, 2)))
    tiny = ewa.filter_texels(tex, c, np.tile(np.diag([1e-12, 1e-12]), (2, 1, 1)))
    np.testing.assert_allclose(zero, tiny, atol=1e-13)
    # ... and equals the unit-disc Gaussian on level 0 computed by hand.
    s, t = c[0]
    ii, jj = np.meshgrid(np.arange(-2, 10), np.arange(-2, 10), indexing="ij")
    r2 = (jj + 0.5 - s) ** 2 + (ii + 0.5 - t) ** 2
    w = np.where(r2 < 1, np.exp(-2 * r2) - np.exp(-2), 0.0)
    ref = (w * tex.pixels[ii % 8, jj % 8, 0]).sum() / w.sum()
    np.testing.assert_allclose(zero[0, 0], ref, atol=1e-14)
    # Vertical stripes: a footprint long along the stripes keeps contrast, one
    # across them averages it away.
    stripes = Texture(np.tile(np.array([0.0, 1.0] * 8), (16, 1)), "repeat")
    along = ewa.filter_texels(stripes, np.array([[4.5, 8.0]]), np.array([[[0.1, 0.0], [0.0, 6.0]]]))
    across = ewa.filter_texels(stripes, np.array([[4.5, 8.0]]), np.array([[[6.0, 0.0], [0.0, 0.1]]]))
    assert abs(along[0, 0] - 0.5) > 0.25 and abs(across[0, 0] - 0.5) < 0.1


# -------------------------------------------------------- all methods
@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("wrap", ("repeat", "mirror", "extend"))
def test_constant_texture_every_footprint(method, wrap):
    rng = np.random.default_rng(8)
    tex = Texture(np.full((11, 6, 2), 0.62), wrap)
    n = 1500
    uv = rng.uniform(-3, 3, (n, 2))
    jac = rng.normal(size=(n, 2, 2)) * 10.0 ** rng.uniform(-13, 3, (n, 1, 1))
    jac[:200] = 0.0
    jac[200:400, :, 1] = jac[200:400, :, 0] * 0.5
    out = filter_footprints(tex, uv, jac, method)
    np.testing.assert_allclose(out, 0.62, rtol=0, atol=1e-12)


@pytest.mark.parametrize("method", METHODS)
def test_constant_texture_clip_inside(method):
    tex = Texture(np.full((16, 16, 1), 0.25), "clip")
    rng = np.random.default_rng(9)
    uv = rng.uniform(0.4, 0.6, (200, 2))
    jac = rng.normal(size=(200, 2, 2)) * 0.004
    np.testing.assert_allclose(filter_footprints(tex, uv, jac, method), 0.25, atol=1e-12)


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("wrap", WRAPS)
def test_finite_and_in_range_for_extreme_jacobians(method, wrap):
    tex = _tex(wrap, h=9, w=14, c=3, seed=10)
    j = np.array([
        [[0, 0], [0, 0]],
        [[1, 2], [2, 4]],
        [[1e-12, 0], [0, 1e-12]],
        [[1e6, 2e5], [-3e5, 1e6]],
        [[1e6, 0], [0, 0]],
        [[np.inf, 1], [np.nan, -np.inf]],
        [[1e12, 1e12], [1e12, 1e12]],
    ], dtype=np.float64)
    uv = np.random.default_rng(11).uniform(-2, 2, (j.shape[0], 2))
    out = filter_footprints(tex, uv, j, method)
    assert np.isfinite(out).all()
    lo, hi = tex.value_range
    assert (out >= np.minimum(lo, 0) - 1e-12).all() and (out <= hi + 1e-12).all()


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**31), method=st.sampled_from(METHODS), wrap=st.sampled_from(WRAPS),
       scale=st.floats(-6, 3))
def test_random_footprints_convex_combinations(seed, method, wrap, scale):
    rng = np.random.default_rng(seed)
    tex = Texture(rng.random((5, 7, 1)), wrap)
    uv = rng.uniform(-1, 2, (20, 2))
    jac = rng.normal(size=(20, 2, 2)) * 10.0 ** scale
    out = filter_footprints(tex, uv, jac, method)
    lo, hi = tex.value_range
    assert np.isfinite(out).all()
    assert (out >= min(lo[0], 0.0) - 1e-12).all() and (out <= hi[0] + 1e-12).all()


def test_table_reads_shapes():
    jac = np.array([[[0.0, 0.0], [0.0, 0.0]], [[4.0, 0.0], [0.0, 4.0]], [[64.0, 1.0], [0.0, 2.0]]])
    np.testing.assert_array_equal(point.table_reads(jac), [1, 1, 1])
    np.testing.assert_array_equal(bilinear.table_reads(jac), [4, 4, 4])
    assert mipmap.table_reads(jac).shape == (3,)
    r = ewa.table_reads(jac)
    assert r.shape == (3,) and r[0] == 9 and r[2] > r[1] >= 9
    assert point.TABLES == () and bilinear.TABLES == ()
    assert mipmap.TABLES == ("pyramid",) and ewa.TABLES == ("pyramid",)
