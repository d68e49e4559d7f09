"""Shared helpers of the numerical-stability suite: footprint runners and invariants.

Footprints in this suite are written in *texel units* (x = u W, y = v H) because
that is where the bounds are derived; :func:`run` converts them to the UV units of
the public API (``parasat.filter_footprints``). Texture sizes are powers of two
wherever an oracle is compared bit-closely, so that the conversion is exact.
"""
from __future__ import annotations

import numpy as np

import parasat
import stability_oracle as so

METHODS = tuple(parasat.METHODS)

#: Methods whose answer is an area average of the piecewise-constant texture over a
#: region tied to the footprint (the box methods): parallelogram (exact, msat) or its
#: bounding box (sat).
BOX_METHODS = ("sat", "msat", "exact")

#: Methods that ignore the footprint size and sample at the centre.
SAMPLE_METHODS = ("point", "bilinear")

#: Methods that prefilter on a mip pyramid.
PYRAMID_METHODS = ("mipmap", "ewa")


def texture(pixels, wrap="repeat", name="stability"):
    return parasat.Texture(pixels, wrap=wrap, name=name)


def random_pixels(h, w, c=1, seed=0, lo=0.0, hi=1.0):
    return np.random.default_rng(seed).uniform(lo, hi, (h, w, c))


def uv_of(tex, center_tx, jac_tx):
    """Texel-unit footprints -> (uv (N, 2), J_uv (N, 2, 2)) for the public API."""
    scale = np.array([tex.width, tex.height], dtype=np.float64)
    center_tx = np.asarray(center_tx, dtype=np.float64).reshape(-1, 2)
    jac_tx = np.asarray(jac_tx, dtype=np.float64).reshape(-1, 2, 2)
    return center_tx / scale, jac_tx / scale[None, :, None]


def run(tex, method, center_tx, jac_tx, **options):
    """``parasat.filter_footprints`` on texel-unit footprints."""
    uv, jac = uv_of(tex, center_tx, jac_tx)
    return parasat.filter_footprints(tex, uv, jac, method=method, **options)


def reference(method, tex, center_tx, jac_tx):
    """The brute-force answer a method is defined to give, or None if it has none here.

    point: nearest texel at the centre; bilinear: bilinear interpolation at the centre;
    sat: exact average over the footprint's bounding box; msat and exact: exact
    average over the parallelogram (rank-one/zero footprints: the segment/point limit).
    mipmap and ewa have no closed-form reference (their answer depends on pyramid
    level choices), so only the invariants apply to them.
    """
    pix = tex.pixels
    center_tx = np.asarray(center_tx, dtype=np.float64).reshape(-1, 2)
    jac_tx = np.asarray(jac_tx, dtype=np.float64).reshape(-1, 2, 2)
    # The API reduces repeat/mirror centres into the first period before the method
    # sees them; the oracles are wrap-aware, so they take the centres as given.
    if method == "point":
        return so.point_sample(pix, tex.wrap, center_tx)
    if method == "bilinear":
        return so.bilinear_sample(pix, tex.wrap, center_tx)
    if method == "sat":
        return so.bbox_average(pix, tex.wrap, center_tx, jac_tx)
    if method in ("msat", "exact"):
        return so.footprint_average(pix, tex.wrap, center_tx, jac_tx)
    return None


def value_range(tex):
    """Per-channel (lo, hi) every convex-combination filter must stay within.

    All seven methods are convex combinations of texels (box weights, bilinear
    weights, normalised Gaussian weights on a box-filtered pyramid), so their output
    lies in [min, max] of the texels; under ``clip`` the outside value 0 joins the set.
    """
    lo, hi = tex.value_range
    if tex.wrap == "clip":
        lo, hi = np.minimum(lo, 0.0), np.maximum(hi, 0.0)
    return lo, hi


def check_invariants(result, tex, *, rerun=None, oracle=None, atol=0.0, rtol=0.0, in_range=True,
                     constant=True, range_tol=None, label=""):
    """Assert the invariants every stability case shares.

    Parameters
    ----------
    result : ndarray (N, C)
        What the public API returned.
    tex : parasat.Texture
        The texture it was computed on.
    rerun : callable(Texture) -> ndarray (N, C), optional
        Recomputes the same footprints on a given texture. Used for determinism
        (``rerun(tex)`` must equal ``result`` bit for bit) and constant reproduction
        (``rerun`` on a constant texture of the same shape must return the constant
        to 1e-12; under ``clip`` the constant texture uses ``extend`` so that the
        constant holds everywhere).
    oracle : ndarray (N, C), optional
        Brute-force reference; asserted with ``atol`` / ``rtol``.
    in_range : bool
        Assert ``result`` lies in [min, max] of the texels (0 included under clip).
    range_tol : float, optional
        Slack for the range check; default 1e-12 times the largest texel magnitude.
    """
    result = np.asarray(result)
    where = f" [{label}]" if label else ""
    assert result.shape[-1] == tex.channels, f"channel count{where}"
    bad = ~np.isfinite(result)
    assert not bad.any(), f"{int(bad.sum())} non-finite output value(s){where}"
    if in_range:
        lo, hi = value_range(tex)
        tol = range_tol if range_tol is not None else 1e-12 * max(1.0, float(np.abs(tex.pixels).max()))
        below = (lo - result).max()
        above = (result - hi).max()
        assert below <= tol and above <= tol, (
            f"output leaves [min, max] of the texture by {max(below, above):.3g}{where}")
    if oracle is not None:
        err = np.abs(result - oracle)
        limit = atol + rtol * np.abs(oracle)
        worst = int(np.argmax((err - limit).max(axis=-1)))
        assert (err <= limit).all(), (
            f"oracle mismatch {err[worst].max():.3g} > bound {np.broadcast_to(limit, err.shape)[worst].max():.3g} "
            f"({int((err > limit).any(axis=-1).sum())} of {err.shape[0]} footprints) at footprint {worst}: "
            f"got {result[worst]}, want {oracle[worst]}{where}")
    if rerun is not None:
        again = rerun(tex)
        assert np.array_equal(again, result), f"not deterministic: second run differs{where}"
        if constant:
            wrap = "extend" if tex.wrap == "clip" else tex.wrap
            value = 0.7
            const = parasat.Texture(np.full(tex.shape, value), wrap=wrap, name="constant")
            got = rerun(const)
            err = float(np.abs(got - value).max())
            assert err <= 1e-12, f"constant texture not reproduced: error {err:.3g} > 1e-12{where}"


def rotation(phi):
    c, s = np.cos(phi), np.sin(phi)
    return np.array([[c, -s], [s, c]])


def grazing_jacobian(theta_deg, phi, minor=1.0):
    """Analytic footprint of a plane seen at ``theta_deg`` between view ray and normal.

    Locally (first order, at the pixel centre) the pixel's side along the plane's
    tilt axis is stretched by 1/cos(theta), the other side is not: J =
    minor * R(phi) @ diag(1, 1/cos(theta)), in texel units; ``phi`` rotates the
    texture in the plane. Anisotropy is 1/cos(theta): 57 at 89 deg, 573 at 89.9,
    5730 at 89.99, 5.7e4 at 89.999.
    """
    theta = np.deg2rad(theta_deg)
    return minor * rotation(phi) @ np.diag([1.0, 1.0 / np.cos(theta)])


def ground_plane_jacobian(delta_px, x_px, focal_px, height, period):
    """Exact Jacobian (UV per pixel) of a ground plane seen by a level pinhole camera.

    Camera at ``height`` above the plane z = 0, looking along +Y, focal length
    ``focal_px`` pixels; the pixel ``delta_px`` below the horizon and ``x_px`` right of
    the principal point sees ground point X = h x / delta, Y = h f / delta (world
    units); the texture repeats every ``period`` world units. Differentiating
    (x, y = -delta): dX/dx = h / delta, dX/dy = h x / delta^2, dY/dx = 0,
    dY/dy = h f / delta^2. Returns (uv (2,), J (2, 2)).
    """
    d = float(delta_px)
    h = float(height)
    uv = np.array([h * x_px / d, h * focal_px / d]) / period
    jac = np.array([[h / d, h * x_px / d ** 2], [0.0, h * focal_px / d ** 2]]) / period
    return uv, jac



def msat_bound(jac_tx, value_spread, subdivisions=None, k=None):
    """Per-footprint bound on |msat - exact parallelogram average| (msat's design error).

    msat replaces each corner triangle (axis-aligned legs Lx, Ly) by ``Sub`` strips
    whose tops cross the hypotenuse at their mid-points: in every strip the area
    wrongly subtracted equals the area wrongly kept, two triangles of area
    (Lx/Sub)(Ly/Sub)/8. So the integral is off by at most
    ``(max - min) * Lx Ly / (8 Sub)`` per triangle; the four triangles' Lx Ly/2 sum to
    at most T - S (box minus parallelogram), giving

        |msat - exact| <= (max - min) (T - S) / (4 Sub S)  (+ 1e-12 rounding),

    with Sub = I where S/T <= k, else J (msat's DEFAULT_SUBDIVISIONS and DEFAULT_K
    unless given). Axis-aligned footprints have T = S: the bound is the rounding term
    alone. The degenerate regime (S <= 1e-9 T) is not covered (its reference is the
    segment limit).
    """
    from parasat.filters import msat as _msat

    subdivisions = _msat.DEFAULT_SUBDIVISIONS if subdivisions is None else subdivisions
    k = _msat.DEFAULT_K if k is None else k
    j = np.asarray(jac_tx, dtype=np.float64).reshape(-1, 2, 2)
    a = np.abs(j)
    t_area = (a[:, 0, 0] + a[:, 0, 1]) * (a[:, 1, 0] + a[:, 1, 1])
    s_area = np.abs(j[:, 0, 0] * j[:, 1, 1] - j[:, 0, 1] * j[:, 1, 0])
    sub = np.where(s_area <= k * t_area, subdivisions[0], subdivisions[1])
    with np.errstate(divide="ignore", invalid="ignore"):
        b = np.where(s_area > 0, value_spread * (t_area - s_area) / (4 * sub * s_area), np.inf)
    return b + 1e-12
