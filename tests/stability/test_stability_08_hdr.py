"""Case 8: high dynamic range, a sun in a sky.

A 64 x 64 sky of values 1e-6 .. 1 (log-uniform) holds a sun disc of 1e6 (radius
2.5 texels). The texture mean is ~400, the centred table entries reach ~2e7 near the
sun, so a small dark region next to the sun is a difference of entries 1e13 times
larger than its own average: every absolute error of the table becomes a relative
error of the answer. The reference is exact rational arithmetic (fractions) on the
float64 texels.
"""
import functools
from fractions import Fraction

import numpy as np
import pytest

import stability_oracle as so
from stability_helpers import METHODS, check_invariants, msat_bound, rotation, run, texture

SUN = (40.3, 22.7)  # texel units (x, y)


def sky_pixels():
    rng = np.random.default_rng(81)
    pix = 1e-6 * 10.0 ** rng.uniform(0.0, 6.0, (64, 64))
    yy, xx = np.mgrid[0:64, 0:64] + 0.5
    sun = (xx - SUN[0]) ** 2 + (yy - SUN[1]) ** 2 <= 2.5 ** 2
    pix[sun] = 1e6
    return pix[:, :, None]


def _footprints():
    """24 footprints 0.5 .. 3 texels, rotated, centred 2.6 .. 6 texels from the sun's
    centre: some overlap the sun's rim, most lie in the dark sky right next to it."""
    rng = np.random.default_rng(82)
    n = 24
    ang = rng.uniform(0, 2 * np.pi, n)
    dist = rng.uniform(2.6, 6.0, n)
    c = np.stack([SUN[0] + dist * np.cos(ang), SUN[1] + dist * np.sin(ang)], axis=1)
    j = np.array([rotation(a) @ np.diag(s) for a, s in zip(rng.uniform(0, np.pi, n), rng.uniform(0.5, 3.0, (n, 2)))])
    return c, j


@functools.lru_cache(maxsize=None)
def _exact_oracle(kind):
    pix = sky_pixels()
    c, j = _footprints()
    out = []
    for ci, ji in zip(c, j):
        if kind == "box":
            ex, ey = 0.5 * np.abs(ji).sum(axis=1)
            jj = np.diag([2 * ex, 2 * ey])
            val = so.polygon_average_fraction(pix, "repeat", center=ci, jac=jj)
        else:
            val = so.polygon_average_fraction(pix, "repeat", center=ci, jac=ji)
        out.append(val)
    return out


def _rel_err(got, exact_fracs):
    return np.array([abs(Fraction(float(g)) - e) / e for g, e in zip(got[:, 0], exact_fracs)], dtype=float)


#: Relative-error bound for the box methods on small HDR regions.
HDR_RTOL = 1e-9


@pytest.mark.parametrize("method", METHODS)
def test_hdr_small_regions_near_the_sun(method):
    """Case: 24 small footprints (0.5 .. 3 texels) around a 1e6 sun in a 1e-6 .. 1 sky.

    Property: exact and sat keep a relative error below the bound against the exact
    rational integral of the parallelogram (exact) or its bounding box (sat); msat
    stays within its staircase design error computed with the value spread of the
    texels its box touches, plus the same relative allowance; point is exact;
    bilinear relative 1e-14; mipmap/ewa: invariants.

    Bound: relative 1e-9 (float64 carries 16 digits; 1e-9 allows a table whose
    absolute rounding is ~1e7 ulps of the region's own magnitude, but not one that
    lets the sun's 1e6 leak into a 1e-3 dark average through centred entries of ~2e7).
    Measured: exact 1.4e-12, sat 3.7e-14 (sat was 4.4e-7 before small boxes
    with an ill-conditioned table answer were re-summed from their texels).
    """
    pix = sky_pixels()
    tex = texture(pix)
    c, j = _footprints()
    got = run(tex, method, c, j)
    if method in ("exact", "sat"):
        err = _rel_err(got, _exact_oracle("box" if method == "sat" else "par"))
        assert err.max() <= HDR_RTOL, f"{method}: relative errors {np.sort(err)[-5:]} exceed {HDR_RTOL:g}"
    elif method == "msat":
        exact = np.array([float(v) for v in _exact_oracle("par")])
        spread = []
        for ci, ji in zip(c, j):
            ex, ey = 0.5 * np.abs(ji).sum(axis=1)
            r0, r1 = int(np.floor(ci[1] - ey)), int(np.ceil(ci[1] + ey))
            c0, c1 = int(np.floor(ci[0] - ex)), int(np.ceil(ci[0] + ex))
            block = pix[r0:r1, c0:c1, 0]
            spread.append(np.ptp(block))
        bound = np.array([msat_bound(ji, s)[0] for ji, s in zip(j, spread)]) + HDR_RTOL * exact
        err = np.abs(got[:, 0] - exact)
        assert (err <= bound).all(), f"msat: errors {err[err > bound]} exceed bounds {bound[err > bound]}"
    elif method == "point":
        assert np.array_equal(got, so.point_sample(pix, "repeat", c))
    elif method == "bilinear":
        want = so.bilinear_sample(pix, "repeat", c)
        assert (np.abs(got - want) <= 1e-14 * np.abs(want)).all()
    check_invariants(got, tex, rerun=lambda t: run(t, method, c, j), label=method)
