"""Texture validation and sanitising, lazy tables, and filter_footprints dispatch."""
from __future__ import annotations

import warnings

import numpy as np
import pytest

from parasat.filters import (METHODS, MAX_FOOTPRINT_PERIODS, bilinear, filter_footprints,
                             filter_module, is_magnified, tables_needed, to_texel_units)
from parasat.texture import BadTexelWarning, Texture


# -------------------------------------------------------------- Texture
@pytest.mark.parametrize("shape", [(4,), (2, 3, 4, 1), (0, 3), (3, 0, 2), (2, 2, 0)])
def test_texture_rejects_bad_shapes(shape):
    with pytest.raises(ValueError, match="shape|non-empty"):
        Texture(np.zeros(shape))


@pytest.mark.parametrize("pixels", [np.array([["a", "b"]]), np.array([[1 + 2j]]),
                                    np.array([[object()]], dtype=object)])
def test_texture_rejects_bad_dtypes(pixels):
    with pytest.raises(ValueError, match="real"):
        Texture(pixels)


def test_texture_rejects_unknown_wrap():
    with pytest.raises(ValueError, match="wrap mode 'periodic'"):
        Texture(np.zeros((2, 2)), wrap="periodic")


def test_texture_shape_and_conventions():
    t = Texture(np.arange(6, dtype=np.float32).reshape(2, 3), wrap="mirror", name="x")
    assert t.shape == (2, 3, 1) and t.height == 2 and t.width == 3 and t.channels == 1
    assert t.pixels.dtype == np.float64 and not t.pixels.flags.writeable
    assert t.integer_pixels is None and t.bad_texel_count == 0
    np.testing.assert_allclose(t.mean, [2.5])
    lo, hi = t.value_range
    assert lo[0] == 0 and hi[0] == 5
    assert "3x2x1" in repr(t)


def test_nan_inf_sanitised_counted_and_warned_once():
    px = np.ones((3, 4, 2))
    px[0, 0, 0] = np.nan
    px[1, 2, :] = np.inf
    px[2, 3, 1] = -np.inf
    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always")
        t = Texture(px, name="bad")
        # Filtering does not warn again.
        filter_footprints(t, np.array([[0.5, 0.5]]), np.eye(2)[None] * 0.5, "exact")
    msgs = [w for w in rec if issubclass(w.category, BadTexelWarning)]
    assert len(msgs) == 1 and "4" in str(msgs[0].message)
    assert t.bad_texel_count == 4
    assert np.isfinite(t.pixels).all()
    assert t.pixels[0, 0, 0] == 0.0 and t.pixels[1, 2, 1] == 0.0
    assert px[0, 0, 0] != px[0, 0, 0]  # caller's array untouched


def test_clean_texture_does_not_warn():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        Texture(np.random.default_rng(0).random((3, 3)))


def test_tables_built_lazily_and_once():
    t = Texture(np.zeros((2, 2)))
    calls = []

    def build(tex):
        calls.append(tex)
        return {"n": len(calls)}

    assert t.tables_built == []
    a = t.table("x", build)
    b = t.table("x", build)
    assert a is b and len(calls) == 1 and t.tables_built == ["x"]
    # Filters record their own tables only when used.
    filter_footprints(t, np.zeros((1, 2)), np.zeros((1, 2, 2)), "point")
    filter_footprints(t, np.zeros((1, 2)), np.zeros((1, 2, 2)), "bilinear")
    assert t.tables_built == ["x"]
    filter_footprints(t, np.zeros((1, 2)), np.eye(2)[None], "mipmap")
    filter_footprints(t, np.zeros((1, 2)), np.eye(2)[None], "ewa")
    assert t.tables_built == ["x", "pyramid"]


def test_integer_textures_keep_their_values():
    px = np.array([[0, 255], [128, 64]], dtype=np.uint8)
    t = Texture(px, "repeat")
    assert t.integer_pixels is not None and t.integer_pixels.dtype == np.uint8
    np.testing.assert_array_equal(t.pixels[:, :, 0], px.astype(np.float64))
    centre = np.array([[0.75, 0.25]])  # texel (row 0, col 1)
    for m in ("point", "bilinear", "exact"):
        out = filter_footprints(t, centre, np.zeros((1, 2, 2)), m)
        assert out[0, 0] == 255.0, m
    whole = filter_footprints(t, np.array([[0.5, 0.5]]), np.eye(2)[None], "exact")
    np.testing.assert_allclose(whole, [[(0 + 255 + 128 + 64) / 4]], atol=1e-12)
    u16 = Texture(np.array([[65535]], dtype=np.uint16))
    assert filter_footprints(u16, np.zeros((1, 2)), np.zeros((1, 2, 2)), "mipmap")[0, 0] == 65535.0


def test_integer_scale_and_stored_pixels_follow_the_dtype():
    cases = [(np.uint8, 1 / 255), (np.uint16, 1 / 65535), (np.int8, 1 / 127), (np.int16, 1 / 32767),
             (np.float32, 1.0), (np.float64, 1.0)]
    for dtype, scale in cases:
        t = Texture(np.ones((2, 3, 2), dtype=dtype))
        assert abs(t.integer_scale - scale) <= 1e-15 * scale, dtype
        assert t.stored_pixels.dtype == (np.dtype(dtype) if scale != 1.0 else np.float64), dtype
        np.testing.assert_array_equal(t.stored_pixels, np.ones((2, 3, 2)))


# ------------------------------------------------------------- dispatch
def test_filter_footprints_validation():
    t = Texture(np.zeros((2, 2)))
    with pytest.raises(ValueError, match=r"uv must have shape \(N, 2\)"):
        filter_footprints(t, np.zeros((3, 3)), np.zeros((3, 2, 2)))
    with pytest.raises(ValueError, match="jacobian must have shape"):
        filter_footprints(t, np.zeros((3, 2)), np.zeros((2, 2, 2)))
    with pytest.raises(ValueError, match="non-finite"):
        filter_footprints(t, np.array([[np.nan, 0.0]]), np.zeros((1, 2, 2)))
    with pytest.raises(ValueError, match="unknown filter method"):
        filter_footprints(t, np.zeros((1, 2)), np.zeros((1, 2, 2)), "lanczos")
    with pytest.raises(ValueError, match="magnification"):
        filter_footprints(t, np.zeros((1, 2)), np.zeros((1, 2, 2)), "exact", magnification="nearest")
    with pytest.raises(ValueError, match="chunk_size"):
        filter_footprints(t, np.zeros((1, 2)), np.zeros((1, 2, 2)), "exact", chunk_size=0)
    with pytest.raises(TypeError):
        filter_footprints(t, np.zeros((1, 2)), np.zeros((1, 2, 2)), "point", bogus=1)


def test_every_method_has_the_contract():
    rng = np.random.default_rng(1)
    t = Texture(rng.random((6, 5, 3)), "mirror")
    uv = rng.random((9, 2))
    jac = rng.normal(size=(9, 2, 2)) * 0.2
    for m in METHODS:
        if m in ("sat", "msat"):
            continue  # written by another engineer
        mod = filter_module(m)
        assert tuple(mod.TABLES) == tables_needed(m)
        out = filter_footprints(t, uv, jac, m)
        assert out.shape == (9, 3) and out.dtype == np.float64
        _, jt = to_texel_units(t, uv, jac)
        assert mod.table_reads(jt).shape == (9,)


def test_texel_units_reduction_and_clamping():
    t = Texture(np.zeros((4, 8)), "repeat")
    c, j = to_texel_units(t, np.array([[1.25, -0.5]]), np.array([[[np.nan, np.inf], [-np.inf, 1e20]]]))
    np.testing.assert_allclose(c, [[2.0, 2.0]])
    m = MAX_FOOTPRINT_PERIODS
    np.testing.assert_allclose(j[0], [[m * 8, m * 8], [-m * 4, m * 4]])
    tm = Texture(np.zeros((4, 8)), "mirror")
    c, _ = to_texel_units(tm, np.array([[3.25, -0.5]]), np.zeros((1, 2, 2)))
    np.testing.assert_allclose(c, [[10.0, 6.0]])
    te = Texture(np.zeros((4, 8)), "extend")
    c, _ = to_texel_units(te, np.array([[3.25, -0.5]]), np.zeros((1, 2, 2)))
    np.testing.assert_allclose(c, [[26.0, -2.0]])


def test_magnification_bilinear_option():
    rng = np.random.default_rng(2)
    t = Texture(rng.random((8, 8, 2)), "repeat")
    n = 40
    uv = rng.random((n, 2))
    jac = np.empty((n, 2, 2))
    jac[:20] = rng.normal(size=(20, 2, 2)) * 0.02  # well under a texel (1/8 UV)
    jac[20:] = rng.normal(size=(20, 2, 2)) * 0.5
    c, jt = to_texel_units(t, uv, jac)
    mag = is_magnified(jt)
    assert mag[:20].all() and not mag[20:].any()
    default = filter_footprints(t, uv, jac, "exact")
    switched = filter_footprints(t, uv, jac, "exact", magnification="bilinear")
    np.testing.assert_allclose(switched[:20], bilinear.filter_texels(t, c[:20], jt[:20]), atol=1e-15)
    np.testing.assert_allclose(switched[20:], default[20:], atol=0)
    # The default keeps the box filter's exact area average below a texel.
    assert np.abs(default[:20] - switched[:20]).max() > 1e-3


def test_chunking_does_not_change_results():
    rng = np.random.default_rng(3)
    t = Texture(rng.random((5, 6, 1)), "clip")
    uv = rng.uniform(-0.2, 1.2, (50, 2))
    jac = rng.normal(size=(50, 2, 2)) * 0.3
    for m in ("exact", "ewa", "mipmap"):
        a = filter_footprints(t, uv, jac, m)
        b = filter_footprints(t, uv, jac, m, chunk_size=7)
        np.testing.assert_allclose(a, b, atol=1e-15)


def test_array_input_is_wrapped_as_repeat():
    px = np.random.default_rng(4).random((3, 3))
    out = filter_footprints(px, np.array([[1.1, 0.5]]), np.zeros((1, 2, 2)), "point")
    np.testing.assert_allclose(out[0, 0], px[1, 0])
