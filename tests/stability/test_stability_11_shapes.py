"""Case 11: texture shapes 1 x 1, 1 x N, N x 1, and 1 or 4 channels.

Degenerate sizes break pyramids (an axis that reaches 1 must stay 1), bilinear
neighbours (the neighbour of the only texel is itself under repeat) and tables
(one row of lattice points). Channels must be independent.
"""
import numpy as np
import pytest

from stability_helpers import METHODS, check_invariants, msat_bound, random_pixels, reference, rotation, run, texture

WRAPS = ("repeat", "extend", "clip", "mirror")
SHAPES = ((1, 1), (1, 7), (7, 1), (1, 16), (16, 1), (3, 5))


def _footprints(h, w, seed):
    rng = np.random.default_rng(seed)
    n = 30
    c = np.stack([rng.uniform(-1.5 * w, 2.5 * w, n), rng.uniform(-1.5 * h, 2.5 * h, n)], axis=1)
    # keep centres off texel edges so the point sample is unambiguous after the
    # API's uv -> texel rounding (non-power-of-two sizes)
    c = np.floor(c) + np.clip(c - np.floor(c), 0.01, 0.99)
    j = np.array([rotation(a) @ np.diag(s) for a, s in zip(rng.uniform(0, np.pi, n),
                                                          10 ** rng.uniform(-2, 1.3, (n, 2)))])
    j[:3] = 0.0
    j[3:6] = np.array([np.diag(s) for s in rng.uniform(0.1, 9.0, (3, 2))])
    return c, j


@pytest.mark.parametrize("wrap", WRAPS)
@pytest.mark.parametrize("shape", SHAPES, ids=[f"{h}x{w}" for h, w in SHAPES])
@pytest.mark.parametrize("method", METHODS)
def test_degenerate_shapes(method, shape, wrap):
    """Case: 1x1, 1x7, 7x1, 1x16, 16x1 and 3x5 textures (rows x columns), 4 channels,
    30 footprints (zero, axis-aligned, rotated, 0.01 .. 20 texels, up to 2 periods out).

    Property: finite, in range, deterministic, constant reproduced; point, bilinear,
    sat and exact equal their brute-force definitions, msat the exact integral within
    its staircase bound; a 1 x 1 texture gives its texel everywhere (0 outside
    under clip for the point-like methods, the covered fraction under clip for the
    box methods - both inside the oracle).

    Bound: 1e-12 absolute (sat/exact; W/H <= 16 so table terms are small), 1e-12
    bilinear (non-power-of-two sizes: the API's uv -> texel conversion rounds by
    1 ulp), point exact, msat msat_bound.
    """
    h, w = shape
    tex = texture(random_pixels(h, w, 4, seed=111 + h * 31 + w), wrap=wrap)
    c, j = _footprints(h, w, seed=112 + h + w)
    got = run(tex, method, c, j)
    ref = reference(method, tex, c, j)
    if method == "msat":
        atol = msat_bound(j, float(np.ptp(tex.pixels)))[:, None] + 1e-12
    else:
        atol = {"point": 0.0}.get(method, 1e-12)
    check_invariants(got, tex, rerun=lambda t: run(t, method, c, j), oracle=ref, atol=atol,
                     label=f"{method}/{h}x{w}/{wrap}")
    if shape == (1, 1) and wrap != "clip":
        assert np.allclose(got, tex.pixels[0, 0], rtol=0, atol=1e-12)


@pytest.mark.parametrize("method", METHODS)
def test_channels_are_independent(method):
    """Case: a 16 x 16 x 4 texture and each of its channels as a 1-channel texture,
    40 footprints, mirror.

    Property: channel k of the 4-channel result equals the 1-channel result on
    channel k. Bound: 1e-12 absolute, the oracle bound these methods meet anyway:
    the channels go through the same vectorised code, but the SAT is accumulated in
    row blocks whose size depends on W * C, so entries can differ in the last bit and
    a query by a few ulps of the entries over the area (measured: sat 1.1e-15, exact
    1.6e-15, msat 3.4e-14; point, bilinear, mipmap, ewa 0).
    """
    pix = random_pixels(16, 16, 4, seed=113)
    tex4 = texture(pix, wrap="mirror")
    c, j = _footprints(16, 16, seed=114)
    got4 = run(tex4, method, c, j)
    for k in range(4):
        tex1 = texture(pix[:, :, k:k + 1].copy(), wrap="mirror")
        got1 = run(tex1, method, c, j)
        err = np.abs(got4[:, k:k + 1] - got1).max()
        assert err <= 1e-12, f"{method}: channel {k} differs by {err:.3g} between 4- and 1-channel textures"
    tex2d = texture(pix[:, :, 0].copy(), wrap="mirror")
    assert tex2d.channels == 1
    assert np.abs(run(tex2d, method, c, j) - got4[:, :1]).max() <= 1e-12
