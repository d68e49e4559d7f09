"""Case 5: large UV offsets.

uv = 1e7 + 0.3 and -1e7 + 0.3 are the same place as uv = 0.3 under repeat (and
under mirror: 1e7 is an even number of periods). The only difference allowed is
the representation error of the input itself: float64 near 1e7 has a spacing of
2^-29 = 1.86e-9, so the nearest double to 1e7 + 0.3 sits delta = |fl(1e7 + 0.3) -
(1e7 + 0.3)| <= 9.3e-10 UV away from the intended point (computed exactly below
with fractions), i.e. delta * W texels. Moving a footprint by d texels changes its
box average by at most (max - min) * d * perimeter / area (the swept area); that,
plus 1e-12 rounding, is the bound.
"""
from fractions import Fraction

import numpy as np
import pytest

from stability_helpers import METHODS, check_invariants, random_pixels, rotation, texture

import parasat


def _shift_bound(offset, base, width):
    """delta in texels between fl(offset + base) - offset and base, exactly."""
    x = offset + base
    return abs(Fraction(x) - Fraction(offset) - Fraction(base)) * width, x


@pytest.mark.parametrize("wrap", ["repeat", "mirror"])
@pytest.mark.parametrize("method", METHODS)
def test_large_uv_offsets_match_small(method, wrap):
    """Case: 12 footprints (0.3 .. 20 texels, rotated) centred at u = 0.3 + small
    jitter; the same with u and v shifted by +1e7 and -1e7 periods; 64 x 64 texture.

    Property: equal to the unshifted result up to the input's own representation
    error; finite, in range, deterministic.

    Bound: (max - min) * delta_texels * perimeter / area + 1e-12, with delta_texels the
    exact representation error of 1e7 + u (<= 9.3e-10 UV = 6e-8 texels at W = 64;
    about 4e-7 for a unit-texel footprint). point: exact when the centre is farther
    than delta from a texel edge (it is: centres avoid edges by >= 1e-3 texel).
    bilinear/mipmap: 2 (max - min) delta (the interpolant's gradient). ewa: the
    Lipschitz bound of its normalised Gaussian weights (derived in the code).
    """
    pix = random_pixels(64, 64, 2, seed=51)
    tex = texture(pix, wrap=wrap)
    rng = np.random.default_rng(52)
    n = 12
    base = np.stack([0.3 + rng.uniform(-0.05, 0.05, n), 0.3 + rng.uniform(-0.05, 0.05, n)], axis=1)
    # keep centres >= 1e-3 texel from texel edges
    tx = base * 64
    tx = np.floor(tx) + np.clip(tx - np.floor(tx), 1e-3, 1 - 1e-3)
    base = tx / 64
    sizes = rng.uniform(0.3, 20.0, (n, 2))
    jac_tx = np.array([rotation(a) @ np.diag(s) for a, s in zip(rng.uniform(0, np.pi, n), sizes)])
    jac = jac_tx / 64
    ref = parasat.filter_footprints(tex, base, jac, method=method)
    spread = float(np.ptp(pix))
    perim = 2 * (np.hypot(jac_tx[:, 0, 0], jac_tx[:, 1, 0]) + np.hypot(jac_tx[:, 0, 1], jac_tx[:, 1, 1]))
    area = np.abs(np.linalg.det(jac_tx))
    for offset in (1e7, -1e7):
        uv = np.empty_like(base)
        delta = np.zeros(n)
        for k in range(n):
            du, uv[k, 0] = _shift_bound(offset, base[k, 0], 64)
            dv, uv[k, 1] = _shift_bound(offset, base[k, 1], 64)
            delta[k] = float(max(du, dv)) * np.sqrt(2)
        got = parasat.filter_footprints(tex, uv, jac, method=method)
        if method in ("point", "bilinear", "mipmap"):
            # samples at the centre: bilinear/trilinear move by at most the gradient of
            # the interpolant, 2 (max - min) per texel (corner to corner of a cell)
            bound = (0.0 if method == "point" else 2 * spread * delta) + (0.0 if method == "point" else 1e-12)
        else:
            bound = spread * delta * perim / area + 1e-12
        if method == "ewa":
            # EWA tap weight g = exp(-a r^2) - exp(-a), a = 2: |dg/dr^2| <= a and, as the
            # ellipse contains the unit disc (its +1 terms), |d r^2 / dc| <= 2 inside it,
            # so each tap moves by <= 2 a delta; the weight sum is >= exp(-a/2) - exp(-a)
            # (some texel centre has r^2 <= 1/2); at most K = 300 taps on the used level
            # (major axis <= 16, minor <= 2 level texels). Level shifts are smaller.
            alpha = 2.0
            bound = spread * delta * 300 * 2 * alpha / (np.exp(-alpha / 2) - np.exp(-alpha)) + 1e-12
        err = np.abs(got - ref).max(axis=1)
        assert (err <= np.broadcast_to(bound, err.shape)).all(), (
            f"{method}/{wrap} offset {offset:g}: errors {err} exceed bounds {bound}")
        check_invariants(got, tex, rerun=lambda t: parasat.filter_footprints(t, uv, jac, method=method),
                         label=f"{method}/{wrap}/{offset:g}")
