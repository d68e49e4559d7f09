"""The ``sat`` (Crow box) and ``msat`` (box minus staircases) filters.

References: the ``exact`` filter when its module is present, else (and always for a
cross-check) dense midpoint supersampling of the pixel square, written here.
"""
from __future__ import annotations

import importlib

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from parasat.filters import filter_footprints, msat, sat
from parasat.texture import Texture

from oracle import wrap_cells  # noqa: E402  (tests/core/oracle.py)

WRAPS = ("repeat", "mirror", "extend", "clip")

try:
    exact = importlib.import_module("parasat.filters.exact")
except ImportError:  # pragma: no cover - other engineer's module not there yet
    exact = None


def supersampled(px, wrap, center, jac, n=256):
    """Midpoint-rule average over the pixel square pushed through J (texel units)."""
    s = (np.arange(n) + 0.5) / n - 0.5
    ss, tt = np.meshgrid(s, s)
    ss, tt = ss.ravel(), tt.ravel()
    out = []
    for c, j in zip(center, jac):
        x = c[0] + j[0, 0] * ss + j[0, 1] * tt
        y = c[1] + j[1, 0] * ss + j[1, 1] * tt
        jj, vj = wrap_cells(np.floor(x), px.shape[1], wrap)
        ii, vi = wrap_cells(np.floor(y), px.shape[0], wrap)
        out.append((px[ii, jj] * (vi & vj)[:, None]).mean(axis=0))
    return np.array(out)


def reference(tex, center, jac):
    if exact is not None:
        return exact.filter_texels(tex, center, jac)
    return supersampled(tex.pixels, tex.wrap, center, jac)


def random_footprints(n, rng, lo=0.5, hi=6.0, aniso=16.0, centre=(-5, 25)):
    """Random parallelograms: R(theta) diag(a m, m) R(psi), texel units."""
    m = np.exp(rng.uniform(np.log(lo), np.log(hi), n))
    a = np.exp(rng.uniform(0, np.log(aniso), n))
    th, ps = rng.uniform(0, np.pi, (2, n))

    def rot(t):
        c, s = np.cos(t), np.sin(t)
        return np.stack([np.stack([c, -s], -1), np.stack([s, c], -1)], -2)

    d = np.zeros((n, 2, 2))
    d[:, 0, 0], d[:, 1, 1] = a * m, m
    return rng.uniform(*centre, (n, 2)), rot(th) @ d @ rot(ps)


def special_jacobians():
    """Zero, singular, near-singular, tiny, huge and axis-aligned Jacobians (texel units)."""
    return np.array([
        np.zeros((2, 2)),
        [[3.0, 6.0], [1.0, 2.0]],                       # rank one, parallel columns
        [[3.0, 6.0], [1.0, 2.0 + 1e-18]],               # det 3e-18
        [[4.0, 0.0], [0.0, 0.0]],                       # zero-height segment
        [[0.0, 0.0], [2.5, 0.0]],                       # one zero column
        [[1e-12, 3e-13], [-2e-13, 1e-12]],              # 1e-12 texel
        [[1e-300, 0.0], [0.0, 1e-300]],
        [[1e6, 2e5], [-3e5, 1e6]],                      # 1e6 texels
        [[1e6, 1e6], [1e6, 1e6 * (1 + 1e-15)]],         # huge and nearly singular
        [[1e15, -3e14], [2e14, 1e15]],
        [[2.0, 0.0], [0.0, 5.0]],                       # axis aligned
        [[0.0, -3.0], [4.0, 0.0]],
        [[5.0, 0.0], [1.0, 3.0]],                       # one product zero
        [[0.3, 0.1], [0.2, -0.4]],                      # small, inside 2x2 texels
        [[0.7, 0.0], [0.0, 0.2]],
    ], dtype=np.float64)


@pytest.mark.parametrize("method", ["sat", "msat"])
@pytest.mark.parametrize("wrap", WRAPS)
def test_constant_texture_reproduced_for_every_footprint(method, wrap):
    mod = {"sat": sat, "msat": msat}[method]
    jac = special_jacobians()
    rng = np.random.default_rng(0)
    c_r, j_r = random_footprints(40, rng, lo=0.05, hi=20.0, centre=(4.0, 8.0))
    jac = np.concatenate([jac, j_r])
    if wrap == "clip":  # keep boxes inside the texture, where clip is the constant
        jac = jac[np.abs(jac).sum(axis=2).max(axis=1) < 6.0]
    for val in (0.1, 0.7, 1234.5):
        tex = Texture(np.full((24, 20, 2), val), wrap)
        center = np.tile([[10.3, 11.7]], (len(jac), 1))
        for opts in ({},) if method == "sat" else ({}, {"subdivisions": (1, 3), "k": 0.3},
                                                    {"subdivisions": (16, 16)}):
            got = mod.filter_texels(tex, center, jac, **opts)
            assert np.isfinite(got).all()
            np.testing.assert_allclose(got, val, rtol=1e-12)


@pytest.mark.parametrize("wrap", WRAPS)
def test_no_nan_and_within_range_for_extreme_footprints(wrap):
    rng = np.random.default_rng(1)
    px = rng.random((16, 12, 3))
    tex = Texture(px, wrap)
    jac = special_jacobians()
    centers = rng.uniform(-30, 40, (len(jac), 2))
    lo, hi = px.min(axis=(0, 1)), px.max(axis=(0, 1))
    if wrap == "clip":
        lo, hi = np.minimum(lo, 0), np.maximum(hi, 0)
    for mod in (sat, msat):
        got = mod.filter_texels(tex, centers, jac)
        assert got.shape == (len(jac), 3) and np.isfinite(got).all()
        assert np.all(got >= lo) and np.all(got <= hi)
        reads = mod.table_reads(jac)
        assert reads.shape == (len(jac),) and np.all(reads > 0)
    # through the public entry point (UV units, clamped Jacobians) as well
    uv = centers / np.array([12, 16])
    juv = jac / np.array([12, 16])[None, :, None]
    juv[0] = np.inf
    got = filter_footprints(tex, uv, juv, "msat")
    assert np.isfinite(got).all()


@settings(max_examples=60, deadline=None)
@given(j=st.lists(st.floats(-40, 40, allow_nan=False), min_size=4, max_size=4),
       c=st.lists(st.floats(-20, 40, allow_nan=False), min_size=2, max_size=2),
       wrap=st.sampled_from(WRAPS), sub=st.sampled_from([(1, 1), (4, 2), (8, 8)]))
def test_box_methods_stay_in_range(j, c, wrap, sub):
    px = np.random.default_rng(2).random((9, 7, 2))
    tex = Texture(px, wrap)
    lo, hi = px.min(axis=(0, 1)), px.max(axis=(0, 1))
    if wrap == "clip":
        lo, hi = np.minimum(lo, 0), np.maximum(hi, 0)
    jac = np.array(j).reshape(1, 2, 2)
    center = np.array([c])
    for got in (sat.filter_texels(tex, center, jac), msat.filter_texels(tex, center, jac, subdivisions=sub)):
        assert np.isfinite(got).all() and np.all(got >= lo) and np.all(got <= hi)


@pytest.mark.parametrize("wrap", WRAPS)
def test_msat_equals_sat_bit_for_bit_on_axis_aligned(wrap):
    rng = np.random.default_rng(3)
    tex = Texture(rng.random((13, 17, 2)), wrap)
    n = 200
    a, b = rng.uniform(-8, 8, (2, n))
    jac = np.zeros((n, 2, 2))
    swap = rng.random(n) < 0.5
    jac[~swap, 0, 0], jac[~swap, 1, 1] = a[~swap], b[~swap]
    jac[swap, 0, 1], jac[swap, 1, 0] = a[swap], b[swap]
    center = rng.uniform(-20, 40, (n, 2))
    for opts in ({}, {"subdivisions": (3, 7), "k": 0.9}):
        np.testing.assert_array_equal(msat.filter_texels(tex, center, jac, **opts), sat.filter_texels(tex, center, jac))


@pytest.mark.parametrize("wrap", WRAPS)
def test_sat_is_the_bounding_box_average(wrap):
    rng = np.random.default_rng(4)
    px = rng.random((10, 8, 2))
    tex = Texture(px, wrap)
    center, jac = random_footprints(30, rng, lo=0.2, hi=5.0)
    got = sat.filter_texels(tex, center, jac)
    ex = 0.5 * np.abs(jac[:, 0]).sum(axis=1)
    ey = 0.5 * np.abs(jac[:, 1]).sum(axis=1)
    box = np.zeros((30, 2, 2))
    box[:, 0, 0], box[:, 1, 1] = 2 * ex, 2 * ey
    np.testing.assert_allclose(got, supersampled(px, wrap, center, box, n=300), atol=0.02)
    # exact for boxes: compare to the table's own rectangle mean
    from parasat.tables.sat import sat_for
    ref = sat_for(tex).rect_mean(center[:, 0] - ex, center[:, 1] - ey, center[:, 0] + ex, center[:, 1] + ey)
    np.testing.assert_array_equal(got, np.clip(ref, px.min(axis=(0, 1)) if wrap != "clip" else np.minimum(px.min(axis=(0, 1)), 0),
                                               px.max(axis=(0, 1)) if wrap != "clip" else np.maximum(px.max(axis=(0, 1)), 0)))


@pytest.mark.parametrize("wrap", WRAPS)
def test_msat_error_falls_as_subdivision_grows(wrap):
    rng = np.random.default_rng(5)
    px = rng.random((16, 16, 1))
    tex = Texture(px, wrap)
    center, jac = random_footprints(80, rng, lo=0.5, hi=4.0)
    ref = reference(tex, center, jac)

    def rmse(v):
        return float(np.sqrt(np.mean((v - ref) ** 2)))

    errs = {s: rmse(msat.filter_texels(tex, center, jac, subdivisions=(s, s))) for s in (1, 2, 4, 8, 16, 32)}
    e_sat = rmse(sat.filter_texels(tex, center, jac))
    assert errs[32] < errs[8] < errs[2]
    assert errs[16] < 0.25 * e_sat
    assert errs[32] < 0.02


def test_reference_oracles_agree():
    """The exact filter (when present) and the supersampled oracle agree."""
    if exact is None:
        pytest.skip("parasat.filters.exact not available")
    rng = np.random.default_rng(6)
    px = rng.random((8, 8, 1))
    tex = Texture(px, "repeat")
    center, jac = random_footprints(10, rng, lo=0.5, hi=3.0)
    np.testing.assert_allclose(exact.filter_texels(tex, center, jac), supersampled(px, "repeat", center, jac, 400),
                               atol=0.01)


def test_small_footprints_converge_to_the_exact_average():
    """Footprints inside 2x2 texels (the centre-relative path), including tiny ones."""
    rng = np.random.default_rng(7)
    px = rng.random((8, 8, 2))
    tex = Texture(px, "repeat")
    center = rng.uniform(0, 8, (60, 2))
    jac = rng.normal(size=(60, 2, 2)) * 0.2
    ref = reference(tex, center, jac)
    e4 = np.abs(msat.filter_texels(tex, center, jac, subdivisions=(4, 4)) - ref).max()
    e64 = np.abs(msat.filter_texels(tex, center, jac, subdivisions=(64, 64)) - ref).max()
    assert e64 < 0.01 and e64 < e4
    # a 1e-12 footprint on a texel corner: the four texels weighted by their coverage
    c = np.array([[3.0, 5.0]])
    j = np.array([[[1e-12, 0.5e-12], [-0.5e-12, 1e-12]]])
    got = msat.filter_texels(tex, c, j, subdivisions=(64, 64))
    big = msat.filter_texels(tex, c, j * 1e11, subdivisions=(64, 64))  # same shape, 0.1 texel
    np.testing.assert_allclose(got, big, rtol=1e-9)


def test_degenerate_footprints_give_the_segment_limit():
    rng = np.random.default_rng(8)
    px = rng.random((10, 10, 1))
    tex = Texture(px, "repeat")
    # horizontal zero-height segment, uniform density: exact line average
    c = np.array([[2.5, 3.25]])
    j = np.array([[[4.0, 0.0], [0.0, 0.0]]])
    ref = (0.5 * px[3, 0] + px[3, 1:4].sum(axis=0) + 0.5 * px[3, 4]) / 4.0
    np.testing.assert_allclose(msat.filter_texels(tex, c, j), ref[None], rtol=1e-12)
    # diagonal rank-one footprints (trapezoidal density): close to dense sampling
    c = rng.uniform(0, 10, (10, 2))
    j = np.zeros((10, 2, 2))
    d = rng.normal(size=(10, 2)) * 3
    j[:, :, 0] = d
    j[:, :, 1] = d * rng.uniform(-1, 1, (10, 1))
    ref = supersampled(px, "repeat", c, j, n=600)
    got = msat.filter_texels(tex, c, j)
    assert np.abs(got - ref).max() < 0.08
    assert np.sqrt(np.mean((got - ref) ** 2)) < 0.03
    # a nearly singular parallelogram (S/T < 1e-9) uses the same limit
    j2 = j.copy()
    j2[:, 1, 1] += 1e-12
    np.testing.assert_allclose(msat.filter_texels(tex, c, j2), got, atol=1e-9)
    # point footprint: the texel containing the centre
    np.testing.assert_allclose(msat.filter_texels(tex, c, np.zeros((10, 2, 2))),
                               px[np.floor(c[:, 1]).astype(int), np.floor(c[:, 0]).astype(int)], rtol=1e-14)


def test_options_validated_and_tables_declared():
    tex = Texture(np.ones((4, 4)), "repeat")
    c, j = np.zeros((1, 2)), np.eye(2)[None] * 3
    for bad in ({"subdivisions": (0, 4)}, {"subdivisions": (2,)}, {"subdivisions": (2.5, 3)},
                {"k": 1.5}, {"k": "x"}, {"subdivisions": (1, 1000)}):
        with pytest.raises(ValueError):
            msat.filter_texels(tex, c, j, **bad)
    with pytest.raises(ValueError):
        sat.filter_texels(tex, c, j, subdivisions=(2, 2))
    assert sat.TABLES == ("sat",) and msat.TABLES == ("sat",)
    msat.filter_texels(tex, c, j)
    assert tex.tables_built == ["sat"]


def test_table_reads_formula():
    jac = np.array([[[4.0, 1.0], [1.0, 3.0]],      # same-sign: rectangles
                    [[4.0, -1.0], [1.0, 3.0]],     # opposite sign
                    [[4.0, 0.0], [0.0, 3.0]],      # axis aligned: as sat
                    [[0.3, 0.1], [0.1, 0.2]]])     # small: 4 texels
    r = msat.table_reads(jac, subdivisions=(2, 8), k=0.5)
    s_t = [15.0 / 25.0, 13.0 / 25.0]  # S/T > 0.5 -> J = 8
    assert all(v > 0.5 for v in s_t)
    np.testing.assert_array_equal(r, [32 * 8 + 48 + 32, 32 * 8 + 48, 16, 4])
    np.testing.assert_array_equal(sat.table_reads(jac), [16, 16, 16, 64])
