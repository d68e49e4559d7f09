"""Case 2: degenerate Jacobians.

Zero (a point), rank one (a segment at any angle), near-singular (det = 1e-18 texel^2),
mirrored (negative determinant) and non-finite entries. There is no area to divide by
in the first two, and catastrophic cancellation waits in the third; the correct
answers are limits:

* J -> 0: the point sample of the piecewise-constant texture (box methods); bilinear,
  mipmap and ewa document bilinear interpolation of level 0 as their point limit.
* rank one, columns J0 = alpha e, J1 = beta e: the area average is
  E_{s,t}[f(c + (alpha s + beta t) e)] for every det != 0, so its det -> 0 limit is the
  pixel's uniform measure pushed onto the segment: uniform when one column is zero,
  trapezoidal when both are parallel and non-zero (stability_oracle.segment_average).
"""
import functools
import math

import numpy as np
import pytest

import parasat
import stability_oracle as so
from stability_helpers import (METHODS, check_invariants, random_pixels, reference, rotation, run,
                               texture)

WRAPS = ("repeat", "extend", "clip", "mirror")


def _tex(wrap, channels=2):
    return texture(random_pixels(16, 16, channels, seed=21), wrap=wrap)


def _point_limit(method, tex, centers):
    if method in ("point", "sat", "msat", "exact"):
        return so.point_sample(tex.pixels, tex.wrap, centers)
    return so.bilinear_sample(tex.pixels, tex.wrap, centers)


@pytest.mark.parametrize("wrap", WRAPS)
@pytest.mark.parametrize("method", METHODS)
def test_zero_jacobian_is_point_limit(method, wrap):
    """Case: J = 0 at 40 random centres (inside, across the edges, several periods out).

    Property: box methods (sat, msat, exact) and point return the point sample of the
    piecewise-constant texture; bilinear and mipmap their documented point limit,
    bilinear interpolation of level 0; ewa must equal its own limit as J -> 0 (the
    value at J = 1e-12 texel): no jump at the degenerate footprint. Finite, in range,
    deterministic.

    Bound: 1e-13 absolute (at most a difference of 4 centred table entries of
    magnitude <= 16 texels, ~16 ulp); point: exact.
    """
    tex = _tex(wrap)
    rng = np.random.default_rng(22)
    c = rng.uniform(-20.0, 36.0, (40, 2))
    j = np.zeros((40, 2, 2))
    got = run(tex, method, c, j)
    want = _point_limit(method, tex, c)
    if method == "ewa":
        # ewa's J = 0 value must be the limit of its J -> 0 values (continuity)
        want = run(tex, method, c, np.tile(np.diag([1e-12, 1e-12]), (40, 1, 1)))
    check_invariants(got, tex, rerun=lambda t: run(t, method, c, j), oracle=want,
                     atol=0.0 if method == "point" else 1e-13, label=f"{method}/{wrap}")


def _rank_one_case():
    """Segments at angles 0 (off the grid lines), 0.3, pi/4, 1.2, pi/2, 2.5 rad, lengths
    0.4 .. 40 texels; one column zero (uniform) or both parallel (trapezoid)."""
    rng = np.random.default_rng(23)
    cs, js = [], []
    for ang in (0.0, 0.3, np.pi / 4, 1.2, np.pi / 2, 2.5):
        e = np.array([math.cos(ang), math.sin(ang)])
        for length in (0.4, 3.0, 40.0):
            for kind in ("one", "both"):
                j = np.stack([length * e, (0.0 * e if kind == "one" else -0.37 * length * e)], axis=1)
                if kind == "one" and ang == 1.2:
                    j = j[:, ::-1].copy()  # the zero column second / first
                cs.append(rng.uniform(0.0, 16.0, 2) + 0.013)
                js.append(j)
    return np.array(cs), np.array(js)


@functools.lru_cache(maxsize=None)
def _rank_one_oracle(wrap):
    tex = _tex(wrap)
    c, j = _rank_one_case()
    seg = np.array([so.segment_average(tex.pixels, wrap, ci, ji) for ci, ji in zip(c, j)])
    box = so.bbox_average(tex.pixels, wrap, c, j)
    return seg, box


@pytest.mark.parametrize("wrap", WRAPS)
@pytest.mark.parametrize("method", METHODS)
def test_rank_one_is_segment_average(method, wrap):
    """Case: rank-one Jacobians (36 segments, 6 angles, 3 lengths, both kinds).

    Property: exact and msat return the segment limit (uniform or trapezoidal, exact
    1-D integral cut at every texel edge, checked against dense sampling in
    test_stability_oracle); sat its bounding-box average (a 2-D box for a diagonal
    segment); point/bilinear their centre sample; mipmap/ewa invariants.

    Bound: exact and msat 1e-12 (no area term exists; a stable implementation sums
    O(40) exact 1-D pieces), sat 1e-12, bilinear 1e-13, point exact.
    Measured: exact 9e-16, msat 1.7e-15 (msat was 0.011 with equal pieces and
    bounding-box means, exact 0.106 with a uniform instead of trapezoidal weight).
    """
    tex = _tex(wrap)
    c, j = _rank_one_case()
    got = run(tex, method, c, j)
    seg, box = _rank_one_oracle(wrap)
    oracle, atol = {"exact": (seg, 1e-12), "msat": (seg, 1e-12), "sat": (box, 1e-12)}.get(
        method, (reference(method, tex, c, j), 1e-13 if method != "point" else 0.0))
    check_invariants(got, tex, rerun=lambda t: run(t, method, c, j), oracle=oracle, atol=atol,
                     label=f"{method}/{wrap}")


def _near_singular_case():
    """det J = 1e-18 texel^2 footprints and their rank-one limits.

    A det of 1e-18 is only representable in float64 when it does not hide under the
    rounding of O(1) entries, so the opening is a tiny perpendicular second column
    (any angle; limit: uniform segment), plus axis-aligned trapezoid segments
    (q = (-0.37 L, 1e-18 / L)) whose tiny entry sits alone in its row.
    """
    rng = np.random.default_rng(26)
    cs, js, lims = [], [], []
    for ang in (0.0, 0.3, np.pi / 4, 1.2, np.pi / 2, 2.5):
        e = np.array([math.cos(ang), math.sin(ang)])
        perp = np.array([-e[1], e[0]])
        for length in (0.4, 3.0, 40.0):
            cs.append(rng.uniform(0.0, 16.0, 2) + 0.013)
            js.append(np.stack([length * e, perp * (1e-18 / length)], axis=1))
            lims.append(np.stack([length * e, 0 * e], axis=1))
    for length in (0.4, 3.0, 40.0):
        for axis in (0, 1):
            p = np.zeros(2)
            p[axis] = length
            q = np.zeros(2)
            q[axis] = -0.37 * length
            q[1 - axis] = 1e-18 / length
            cs.append(rng.uniform(0.0, 16.0, 2) + 0.013)
            js.append(np.stack([p, q], axis=1))
            q0 = q.copy()
            q0[1 - axis] = 0.0
            lims.append(np.stack([p, q0], axis=1))
    return np.array(cs), np.array(js), np.array(lims)


@pytest.mark.parametrize("method", METHODS)
def test_near_singular_is_close_to_segment(method):
    """Case: 24 footprints with det J = 1e-18 texel^2 (exactly, in rational arithmetic on
    the float64 entries, to 1e-3 relative): segments 0.4 .. 40 texels at 6 angles opened
    by a 1e-19 .. 2.5e-18 texel perpendicular column, and axis-aligned trapezoid
    segments opened likewise; repeat.

    Property: the answer is within the bound of the rank-one limit (continuity in J);
    a naive (box - corner triangles) / area divides rounding noise of order
    1e-16 * 16^2 by 1e-18.

    Bound: 1e-9 for exact and msat. The true distance to the limit is below 1e-15
    (the strip is <= 2.5e-18 texel wide and only cells where it crosses a texel edge
    differ), so 1e-9 only allows a degenerate-footprint switch threshold. sat: 1e-12
    against its own bounding box; point/bilinear as for rank one.
    Measured: exact 3.5e-13, msat 1.1e-15 (msat was 0.84: a 40-texel sliver with
    a thin box has S/T = 1e-5 and went through box minus pieces).
    """
    from fractions import Fraction

    tex = _tex("repeat")
    c, jj, lim = _near_singular_case()
    for m in jj:
        f = [[Fraction(float(x)) for x in row] for row in m]
        det = abs(f[0][0] * f[1][1] - f[0][1] * f[1][0])
        assert abs(float(det) / 1e-18 - 1) < 1e-3
    got = run(tex, method, c, jj)
    seg = np.array([so.segment_average(tex.pixels, "repeat", ci, li) for ci, li in zip(c, lim)])
    if method in ("exact", "msat"):
        oracle, atol = seg, 1e-9
    elif method == "sat":
        oracle, atol = so.bbox_average(tex.pixels, "repeat", c, jj), 1e-12
    else:
        oracle, atol = reference(method, tex, c, jj), (1e-13 if method != "point" else 0.0)
    check_invariants(got, tex, rerun=lambda t: run(t, method, c, jj), oracle=oracle, atol=atol, label=method)


@pytest.mark.parametrize("method", METHODS)
def test_mirrored_jacobians(method):
    """Case: 30 random footprints (0.2 .. 12 texels) with J, J diag(1, -1) (same set,
    det < 0), and the mirror-image footprint on the mirrored texture
    (x -> W - x, J -> diag(-1, 1) J, pixels[:, ::-1]), extend wrap.

    Property: the footprint set, not the orientation of J, decides the answer; and
    every method is symmetric under reflecting texture and footprint together.

    Bound: 1e-12 absolute (the same sums taken in another order; centres kept off
    texel edges so point sampling is unambiguous).
    """
    pix = random_pixels(16, 16, 1, seed=24)
    rng = np.random.default_rng(25)
    c = rng.uniform(1.0, 15.0, (30, 2))
    c = np.floor(c) + rng.uniform(0.05, 0.95, c.shape)
    j = np.array([rotation(a) @ np.diag(s) for a, s in zip(rng.uniform(0, np.pi, 30),
                                                          rng.uniform(0.2, 12.0, (30, 2)))])
    tex = texture(pix, wrap="extend")
    base = run(tex, method, c, j)
    flipped_j = run(tex, method, c, j @ np.diag([1.0, -1.0]))
    mtex = texture(pix[:, ::-1].copy(), wrap="extend")
    mc = np.stack([16.0 - c[:, 0], c[:, 1]], axis=1)
    mj = np.diag([-1.0, 1.0]) @ j
    mirrored = run(mtex, method, mc, mj)
    check_invariants(base, tex, rerun=lambda t: run(t, method, c, j), label=method)
    err1 = np.abs(base - flipped_j).max()
    err2 = np.abs(base - mirrored).max()
    assert err1 <= 1e-12, f"{method}: J diag(1,-1) changes the answer by {err1:.3g}"
    assert err2 <= 1e-12, f"{method}: mirror-image footprint differs by {err2:.3g}"


NONFINITE = {
    # name: (J in UV per pixel, what the documented clamp makes of it)
    "strip_inf": [[np.inf, 0.0], [0.0, 1.0 / 64]],
    "neg_inf_strip": [[0.0, -np.inf], [1.0 / 64, 0.0]],
    "huge_inf": [[np.inf, -np.inf], [np.inf, np.inf]],
    "nan_diag": [[np.nan, 0.0], [0.0, np.nan]],
    "all_nan": [[np.nan, np.nan], [np.nan, np.nan]],
    "all_inf": [[np.inf, np.inf], [np.inf, np.inf]],
    "mixed": [[np.nan, np.inf], [-np.inf, 1e300]],
}


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("name", list(NONFINITE))
def test_nonfinite_jacobian_entries(method, name):
    """Case: Jacobians with +-Inf, NaN and 1e300 entries, repeat texture.

    Property: finite output equal to the documented limit. The documentation
    (parasat.filters.MAX_FOOTPRINT_PERIODS): entries are clamped to +-1e12 periods with
    their sign, NaN -> +1e12, "the limit of the average over an ever larger footprint,
    which is the texture mean under repeat". So: strip cases (one finite short side of
    a quarter texel) give the average of the rows / columns they cover (the exact
    wrapped-rectangle oracle) for the box methods, while mipmap and ewa, whose level
    follows the long axis (mipmap) or the anisotropy-clamped minor axis (ewa), reach
    their 1 x 1 top level, the mean; footprints infinite in both directions (huge_inf,
    nan_diag, all_nan, all_inf, mixed) give the texture mean for every area method;
    point and bilinear give their sample at the centre.

    Bound: 1e-12 absolute plus the periodic_mean_bound of the clamped footprint
    (< 1e-11 here).
    """
    tex = _tex("repeat", channels=1)
    uv = np.array([[0.3, 0.55]])
    jac = np.array([NONFINITE[name]], dtype=np.float64)
    got = parasat.filter_footprints(tex, uv, jac, method=method)
    center_tx = uv * 16
    if method in ("point", "bilinear"):
        want = reference(method, tex, center_tx, np.zeros((1, 2, 2)))
        atol = 0.0 if method == "point" else 1e-13
    elif name in ("strip_inf", "neg_inf_strip") and method in ("sat", "msat", "exact"):
        jj = np.clip(np.nan_to_num(jac[0], posinf=1e12, neginf=-1e12), -1e12, 1e12) * 16
        ex, ey = 0.5 * np.abs(jj).sum(axis=1)
        want = so.rect_average(tex.pixels, "repeat", center_tx[0, 0] - ex, center_tx[0, 0] + ex,
                               center_tx[0, 1] - ey, center_tx[0, 1] + ey)[None]
        atol = 1e-12 + 1e-11
    else:
        want = tex.mean[None]
        atol = 1e-12 + 1e-11
    check_invariants(got, tex, rerun=lambda t: parasat.filter_footprints(t, uv, jac, method=method),
                     oracle=want, atol=atol, label=f"{method}/{name}")
