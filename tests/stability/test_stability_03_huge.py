"""Case 3: huge footprints, 1e3, 1e6 and 1e9 texture periods across.

Under repeat and mirror the average over an ever larger footprint tends to the
texture mean; under clip to mean * texture_area / footprint_area (the texture is a
unit square of UV inside a footprint of area |det J|, zero elsewhere); under extend
to a corner-weighted mean (derived below). Each is checked against an exact closed
form, so the bound is the numerical error, not the convergence rate, wherever the
geometry allows it.
"""
import numpy as np
import pytest

import parasat
import stability_oracle as so
from stability_helpers import METHODS, check_invariants, msat_bound, random_pixels, reference, rotation, texture

SIZES = (1e3, 1e6, 1e9)
AREA_METHODS = ("sat", "msat", "exact", "mipmap", "ewa")


def _tex(wrap):
    return texture(random_pixels(16, 16, 1, seed=31), wrap=wrap)


def _api(tex, method, uv, jac):
    return parasat.filter_footprints(tex, uv, jac, method=method)


def _check_centre_sample(method, tex, center_tx, got, rerun, label):
    """point/bilinear sample at the centre whatever the footprint size: exact for
    point, 1e-13 for bilinear (interpolation rounding)."""
    want = reference(method, tex, center_tx, np.zeros((center_tx.shape[0], 2, 2)))
    check_invariants(got, tex, rerun=rerun, oracle=want, atol=0.0 if method == "point" else 1e-13, label=label)


@pytest.mark.parametrize("wrap", ["repeat", "mirror"])
@pytest.mark.parametrize("method", METHODS)
def test_huge_axis_aligned_whole_periods_give_mean(method, wrap):
    """Case: axis-aligned footprints exactly 1e3, 1e6, 1e9 UV across (a whole number of
    repeat periods, an even number of mirror half-periods) at 5 random centres, 16 x 16.

    Property: every whole period is covered exactly L^2 times, so the exact average is
    the texture mean, whatever the centre; area methods must return it. point and
    bilinear (which ignore J) must return their centre sample.

    Bound: 1e-12 absolute for values in [0, 1]: the wrap decomposition groups the
    (m1 - m0), (n1 - n0) period terms, so nothing of size L^2 cancels and only the
    last-bit rounding of a handful of terms remains.
    """
    tex = _tex(wrap)
    rng = np.random.default_rng(32)
    uv = np.repeat(rng.uniform(-3.0, 3.0, (5, 2)), len(SIZES), axis=0)
    jac = np.tile(np.array([np.diag([s, s]) for s in SIZES]), (5, 1, 1))
    got = _api(tex, method, uv, jac)
    if method in AREA_METHODS:
        want = np.broadcast_to(tex.mean, got.shape)
    else:
        want = reference(method, tex, (uv - np.floor(uv)) * 16 if wrap == "repeat" else
                         (uv - 2 * np.floor(uv / 2)) * 16, np.zeros_like(jac))
    check_invariants(got, tex, rerun=lambda t: _api(t, method, uv, jac), oracle=want,
                     atol=1e-12 if method != "point" else 0.0, label=f"{method}/{wrap}")


@pytest.mark.parametrize("wrap", ["repeat", "mirror"])
@pytest.mark.parametrize("method", METHODS)
def test_huge_rotated_give_mean(method, wrap):
    """Case: footprints L x L and L x L/7 (L = 1e3, 1e6, 1e9 UV) rotated by 0.3 and
    1.1 rad, random centres.

    Property: tends to the texture mean; only period cells the boundary crosses can
    deviate (stability_oracle.periodic_mean_bound: (sum of edge extents + 8) *
    max|texel - mean| / area, in periods).

    Bound: periodic_mean_bound + 1e-12 (4e-3 at 1e3 periods down to 4e-9 at 1e9 for the
    square; the L/7 footprints are 4x looser). sat is held to the bound of its
    bounding box; mipmap/ewa to 1e-12 (the footprint's LOD is past the 1 x 1 top level,
    which is the exact mean). point and bilinear ignore J: their centre sample (exact,
    1e-13).
    """
    tex = _tex(wrap)
    period = 1.0 if wrap == "repeat" else 2.0
    rng = np.random.default_rng(33)
    jacs = []
    for s in SIZES:
        for a in (0.3, 1.1):
            for ratio in (1.0, 1.0 / 7.0):
                jacs.append(rotation(a) @ np.diag([s, s * ratio]))
    jac = np.array(jacs)
    uv = rng.uniform(-2.0, 2.0, (len(jac), 2))
    got = _api(tex, method, uv, jac)
    if method in ("point", "bilinear"):
        red = (uv - np.floor(uv)) * 16 if wrap == "repeat" else (uv - 2 * np.floor(uv / 2)) * 16
        _check_centre_sample(method, tex, red, got, lambda t: _api(t, method, uv, jac), f"{method}/{wrap}")
        return
    mean = tex.mean
    spread = float(np.abs(tex.pixels - mean).max())
    bounds = []
    for j in jac:
        jp = j / period
        if method == "sat":
            jp = np.diag(np.abs(jp).sum(axis=1))
        b = so.periodic_mean_bound(jp, spread) if method in ("sat", "msat", "exact") else 0.0
        bounds.append(b + 1e-12)
    check_invariants(got, tex, rerun=lambda t: _api(t, method, uv, jac),
                     oracle=np.broadcast_to(mean, got.shape), atol=np.array(bounds)[:, None],
                     label=f"{method}/{wrap}")


def _ewa_axes_uv(jac):
    """EWA's ellipse conjugate half-axes (texel units) after its anisotropy clamp."""
    from parasat.filters import ewa

    return ewa.ellipse_axes(jac * 16, ewa.DEFAULT_MAX_ANISOTROPY)


def _ewa_clip_limit(mean, jac, uv):
    """EWA's own limit under clip for an ellipse containing the texture: the texel sum
    weighted by w(r_c^2) = exp(-a r^2) - exp(-a) at the texture over the weight
    integral pi |a x b| ((1 - e^-a) / a - e^-a) of the ellipse (a = alpha = 2)."""
    from parasat.filters import ewa

    alpha = ewa.DEFAULT_ALPHA
    major, minor = _ewa_axes_uv(jac)
    out = []
    for ma, mi, c in zip(major, minor, uv):
        m = np.stack([ma, mi], axis=1)
        d = np.linalg.solve(m, (np.array([0.5, 0.5]) - c) * 16)  # texture centre, ellipse coords
        r2 = float(d @ d)
        w = np.exp(-alpha * r2) - np.exp(-alpha)
        integral = np.pi * abs(np.linalg.det(m)) * ((1 - np.exp(-alpha)) / alpha - np.exp(-alpha))
        out.append(mean * 256 * w / integral)
    return np.array(out)


@pytest.mark.parametrize("method", METHODS)
def test_huge_clip_tends_to_zero(method):
    """Case: clip; footprints of 1e3, 1e6, 1e9 UV (axis-aligned and rotated by 0.3 rad)
    whose parallelogram contains the whole texture square.

    Property: outside [0, 1)^2 the texture is 0, so the exact average is
    sum(texels) / (W H) / |det J| = mean * texture_area / footprint_area (UV area 1):
    it tends to 0 like 1 / area. sat: the same over its bounding box; mipmap: over its
    filter square of side rho (= the footprint here, squares); ewa: its Gaussian
    weighting of the ellipse, mean W H w(r_c^2) / integral of w (stability's
    _ewa_clip_limit); point and bilinear ignore J (their centre sample).

    Bound: 1e-12 relative for sat, msat, exact and mipmap (the numerator is the exact
    texel sum; only the area division and a few roundings remain); ewa 1e-5 relative
    (its weight varies by (16 texels / semi-axis)^2 <= 4e-6 over the texture).
    Met by all since the closed-form fixes of mipmap and ewa (commits dc820eb, 4f7a4a4); before,
    mipmap returned 0.428 and ewa 0.0985 at every size (limits 5.3e-7 .. 5.3e-19 and
    4.9e-7 .. 4.9e-19): their coarsest level could not see the zeros outside.
    """
    tex = _tex("clip")
    jac = np.array([np.diag([s, s]) for s in SIZES] + [rotation(0.3) @ np.diag([s, s]) for s in SIZES])
    uv = np.tile([[0.4, 0.6]], (len(jac), 1))
    got = _api(tex, method, uv, jac)
    rerun = lambda t: _api(t, method, uv, jac)  # noqa: E731
    if method in ("point", "bilinear"):
        _check_centre_sample(method, tex, uv * 16, got, rerun, method)
        return
    if method == "sat":
        ext = np.abs(jac).sum(axis=2)
        want = tex.mean / (ext[:, 0] * ext[:, 1])[:, None]
        rtol = 1e-12
    elif method == "ewa":
        want = _ewa_clip_limit(tex.mean, jac, uv)
        rtol = 1e-5
    else:
        want = tex.mean / np.abs(np.linalg.det(jac))[:, None]
        rtol = 1e-12
    check_invariants(got, tex, rerun=rerun, oracle=want, rtol=rtol, label=method)


def _extend_limit_axis(pix, uv, jac):
    """Exact extend average over axis-aligned footprints: separable overlap weights
    (edge texels collect everything beyond their edge), stability_oracle.rect_average."""
    out = []
    for c, j in zip(uv, jac):
        ex, ey = 0.5 * np.abs(j).sum(axis=1) * 16
        cx, cy = c * 16
        out.append(so.rect_average(pix, "extend", cx - ex, cx + ex, cy - ey, cy + ey))
    return np.array(out)


@pytest.mark.parametrize("method", METHODS)
def test_huge_extend_corner_limit(method):
    """Case: extend; axis-aligned footprints of 1e3, 1e6, 1e9 UV centred at (0.5, 0.5)
    and off-centre at (0.3, 0.8), plus rotated ones (0.3 rad) centred at (0.5, 0.5).

    Derivation: the extended texture is T[clamp(i), clamp(j)], separable in the overlap
    weights: along u, texel 0 collects the length of the footprint left of u = 0 plus
    1/W, texel W-1 the length right of 1 plus 1/W, the others 1/W. So the exact average
    is sum T_ij w_i w_j / area (stability_oracle.rect_average), and as L -> oo the
    four corner texels dominate: centred, each quadrant holds (L - 1)^2 / 4 of the L^2,
    limit = mean of the 4 corner texels, with |avg - limit| <= max|T - limit| (2L - 1)
    / L^2. For a rotated footprint centred at (0.5, 0.5), the limit is sum_corner
    T_corner * (parallelogram area in that quadrant) / area, and the strips of width 1
    along the texture's rows and columns (area <= 2 (diameter_u + diameter_v) + 1)
    are all that can differ.

    Bound: axis-aligned: 1e-12 relative to the exact separable value (sat, msat, exact;
    msat and sat are exact on boxes); rotated: the strip bound above + 1e-12 (exact,
    msat; msat adds its staircase error msat_bound, which does not cancel here because
    the over- and under-counted regions lie in different corner quadrants) and the
    axis-aligned exact value of the bounding box (sat). mipmap: the exact extend
    average over its filter square (side rho = the longer Jacobian column), 1e-12
    relative. Met by mipmap since its closed-form extend limit (edge sums and corner
    texels; before, its 1 x 1 top level gave the plain mean 0.5133 at every size instead
    of 0.6477 for the centred squares). ewa: the Gaussian weight of a quadrant of its (centred)
    ellipse is its sector angle in the ellipse's unit-disc coordinates over 2 pi, so
    its limit is sum_corner T_corner * angle / (2 pi); the strips of width 1 UV along the
    texture's rows and columns carry at most 4 W / R_min of the weight (R_min the
    minor semi-axis in texels) and the texture itself 256 / area; bound = spread times
    that + 1e-12. Met by ewa since its closed-form extend limit (commit bf596b9; before, the plain
    mean 0.5133 at every size against 0.6477). point/bilinear: their centre sample.
    """
    pix = random_pixels(16, 16, 1, seed=34)
    tex = texture(pix, wrap="extend")
    sizes = np.array(SIZES)
    uv_axis = np.array([[0.5, 0.5]] * 3 + [[0.3, 0.8]] * 3)
    jac_axis = np.array([np.diag([s, s]) for s in sizes] * 2)
    jac_rot = np.array([rotation(0.3) @ np.diag([s, s / 3]) for s in sizes])
    uv_rot = np.array([[0.5, 0.5]] * 3)
    uv = np.concatenate([uv_axis, uv_rot])
    jac = np.concatenate([jac_axis, jac_rot])
    got = _api(tex, method, uv, jac)
    corners = pix[[0, 0, -1, -1], [0, -1, 0, -1], 0]
    want_axis = _extend_limit_axis(pix, uv_axis, jac_axis)
    # the centred axis-aligned values must approach the corner mean as derived
    cm = corners.mean()
    for s, v in zip(sizes, want_axis[:3, 0]):
        assert abs(v - cm) <= np.abs(pix - cm).max() * (2 * s - 1) / s ** 2 + 1e-15
    rerun = lambda t: _api(t, method, uv, jac)  # noqa: E731
    if method in ("point", "bilinear"):
        _check_centre_sample(method, tex, uv * 16, got, rerun, method)
        return
    if method == "mipmap":
        want = []
        for c, j in zip(uv, jac):
            half = 0.5 * 16 * max(np.hypot(*j[:, 0]), np.hypot(*j[:, 1]))
            want.append(so.rect_average(pix, "extend", c[0] * 16 - half, c[0] * 16 + half,
                                        c[1] * 16 - half, c[1] * 16 + half))
        check_invariants(got, tex, rerun=rerun, oracle=np.array(want), rtol=1e-12, atol=1e-15, label=method)
        return
    if method == "ewa":
        major, minor = _ewa_axes_uv(jac)
        lim, bnd = [], []
        for c, ma, mi in zip(uv, major, minor):
            m = np.stack([ma, mi], axis=1)
            rel = (np.array([0.5, 0.5]) - c) * 16
            assert np.abs(rel).max() < 1e-3 * np.abs(m).max(), "offset must be << the ellipse (covered by the strip term)"
            dirs = np.linalg.solve(m, np.array([[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0], [0.0, -1.0]]).T).T
            ang = np.unwrap(np.arctan2(dirs[:, 1], dirs[:, 0]))
            ang = np.append(ang, ang[0] + 2 * np.pi * np.sign(ang[1] - ang[0]))
            frac = np.abs(np.diff(ang)) / (2 * np.pi)  # quadrants +x+y, -x+y, -x-y, +x-y
            corner = [pix[-1, -1, 0], pix[-1, 0, 0], pix[0, 0, 0], pix[0, -1, 0]]
            lim.append(float(np.dot(frac, corner)))
            r_min = min(np.linalg.svd(m, compute_uv=False))
            spread_c = np.abs(pix - lim[-1]).max()
            bnd.append(spread_c * (4 * 16 / r_min + 256 / (np.pi * abs(np.linalg.det(m)))) + 1e-12)
        check_invariants(got, tex, rerun=rerun, oracle=np.array(lim)[:, None], atol=np.array(bnd)[:, None],
                         label=method)
        return
    if method == "sat":
        want = np.concatenate([want_axis, _extend_limit_axis(pix, uv_rot, jac_rot)])
        check_invariants(got, tex, rerun=lambda t: _api(t, method, uv, jac), oracle=want, rtol=1e-12,
                         atol=1e-15, label=method)
        return
    # rotated: quadrant fractions of the centred parallelogram (texel units)
    lim, bnd = [], []
    for j in jac_rot:
        poly = so.parallelogram(np.array([8.0, 8.0]), j * 16)
        area = abs(np.linalg.det(j * 16))
        vals = 0.0
        big = 1e30
        for (cx, cy), t in zip([(0, 0), (1, 0), (0, 1), (1, 1)], corners):
            q = poly[None].copy()
            q = so._clip_halfplane(q, 0, 0.0 if cx == 0 else 16.0, cx == 1)
            q = so._clip_halfplane(q, 1, 0.0 if cy == 0 else 16.0, cy == 1)
            vals += t * so._shoelace(q)[0] / area
        lim.append(vals)
        diam = 16 * np.abs(j).sum(axis=1)
        strip = 16 * (2 * (diam[0] + diam[1])) + 256.0
        b = np.abs(pix - vals).max() * strip / area + 1e-12
        if method == "msat":
            b += msat_bound(j * 16, float(np.ptp(pix)))[0]
        bnd.append(b)
        del big
    want = np.concatenate([want_axis, np.array(lim)[:, None]])
    atol = np.concatenate([1e-12 * np.abs(want_axis[:, 0]), np.array(bnd)])[:, None]
    check_invariants(got, tex, rerun=lambda t: _api(t, method, uv, jac), oracle=want, atol=atol, label=method)
