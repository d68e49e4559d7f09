"""Case 10: NaN, +Inf and -Inf texels.

One bad texel poisons every summed-area entry below and to the right of it, and every
mip level above it. parasat replaces them by BAD_TEXEL_REPLACEMENT (0.0) when the
Texture is built, counts them (``bad_texel_count``, one per channel value) and warns
once (BadTexelWarning).
"""
import warnings

import numpy as np
import pytest

import parasat
from stability_helpers import METHODS, check_invariants, reference, rotation, run


def _bad_pixels():
    rng = np.random.default_rng(101)
    pix = rng.random((16, 16, 4))
    pix[3, 4, 0] = np.nan
    pix[3, 4, 2] = np.inf
    pix[10, 12, 1] = -np.inf
    pix[0, 0, 3] = np.nan
    pix[15, 15, :] = np.inf
    return pix


@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_bad_texels_are_sanitised_counted_and_reported(dtype):
    """Case: a 16 x 16 x 4 texture with 8 bad channel values (NaN, +Inf, -Inf, a texel
    whose four channels are all +Inf), float64 and float32 input.

    Property: exactly one BadTexelWarning naming the count; ``bad_texel_count`` == 8;
    the stored pixels are finite with 0.0 at the bad places and untouched elsewhere.

    Bound: exact (counts and values).
    """
    pix = _bad_pixels().astype(dtype)
    with pytest.warns(parasat.BadTexelWarning, match="8") as rec:
        tex = parasat.Texture(pix)
    assert len([w for w in rec if issubclass(w.category, parasat.BadTexelWarning)]) == 1
    assert tex.bad_texel_count == 8
    assert np.isfinite(tex.pixels).all()
    bad = ~np.isfinite(pix)
    assert (tex.pixels[bad] == parasat.BAD_TEXEL_REPLACEMENT).all()
    assert np.array_equal(tex.pixels[~bad], pix[~bad].astype(np.float64))


def test_clean_texture_reports_nothing():
    """Case: a finite texture; Property: no warning, count 0. Bound: exact."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        tex = parasat.Texture(np.random.default_rng(102).random((8, 8, 3)))
    assert tex.bad_texel_count == 0


def test_all_bad_texture():
    """Case: a 4 x 4 texture of NaN only; Property: all 16 counted, every method returns
    0.0 (the replacement) everywhere. Bound: exact."""
    with pytest.warns(parasat.BadTexelWarning):
        tex = parasat.Texture(np.full((4, 4), np.nan))
    assert tex.bad_texel_count == 16
    uv = np.array([[0.3, 0.7], [-2.2, 5.1]])
    jac = np.array([np.eye(2) * 0.4, np.eye(2) * 30.0])
    for method in METHODS:
        assert np.array_equal(parasat.filter_footprints(tex, uv, jac, method=method), np.zeros((2, 1)))


@pytest.mark.parametrize("wrap", ["repeat", "clip"])
@pytest.mark.parametrize("method", METHODS)
def test_filters_never_emit_nan_on_bad_texels(method, wrap):
    """Case: 60 footprints (0 .. 40 texels, rotated) centred on and around the bad
    texels of the 16 x 16 x 4 texture, plus the whole-texture footprint.

    Property: no NaN or Inf anywhere in the output; results equal the brute-force
    answer on the sanitised texture (bad values = 0.0) for point, bilinear, sat and
    exact; msat within its staircase bound; mipmap/ewa invariants.

    Bound: 1e-12 (sat/exact, as on clean textures), 1e-13 (bilinear), exact (point).
    """
    from stability_helpers import msat_bound

    with pytest.warns(parasat.BadTexelWarning):
        tex = parasat.Texture(_bad_pixels(), wrap=wrap)
    rng = np.random.default_rng(103)
    hot = np.array([[4.5, 3.5], [12.5, 10.5], [0.5, 0.5], [15.5, 15.5]])
    c = np.concatenate([hot[rng.integers(0, 4, 59)] + rng.uniform(-3, 3, (59, 2)), [[8.0, 8.0]]])
    j = np.array([rotation(a) @ np.diag(s) for a, s in zip(rng.uniform(0, np.pi, 60),
                                                          rng.uniform(0, 40, (60, 2)))])
    j[-1] = np.diag([16.0, 16.0])
    got = run(tex, method, c, j)
    assert np.isfinite(got).all()
    ref = reference(method, tex, c, j)
    if method == "msat":
        atol = msat_bound(j, float(np.ptp(tex.pixels)))[:, None]
    else:
        atol = {"point": 0.0, "bilinear": 1e-13}.get(method, 1e-12)
    check_invariants(got, tex, rerun=lambda t: run(t, method, c, j), oracle=ref, atol=atol,
                     label=f"{method}/{wrap}")
