"""Surface quantities at covered pixel centres: UV, the UV Jacobian, the preimage
quad, camera-space positions and shading normals.

:func:`surface_samples` evaluates each triangle's projective map ``uv = N(x, y) / D(x, y)``
(N, D affine, from :attr:`parasat.geometry.Geometry.coef`) at pixel centres and its
Jacobian ``J = [[du/dx, du/dy], [dv/dx, dv/dy]]`` (UV units per pixel), either analytic
(exact derivative), central differences with step ``d`` pixels (the paper's section 1),
or with the four mapped pixel corners (the true preimage quad).

Footprint clamp: at silhouettes and the horizon the footprint grows without bound
(``1/w -> 0``). Each column of the Jacobian (the image of one pixel edge in UV) is
scaled down, keeping its direction, until neither of its entries exceeds
``max_footprint`` UV units per pixel (default :data:`MAX_FOOTPRINT_UV` = 64 texture
periods); non-finite entries are first replaced by ``+-max_footprint``. Scaling whole
columns instead of clipping entries keeps a grazing footprint's direction (clipping
only its large entry rotates it, which leaves visible moire; measurements in
``docs/precision.md``). A periodic texture averaged over 64 periods is within about
1/64 of its mean, so the clamp does not change the image visibly while bounding the
work of filters whose cost grows with the footprint (exact, EWA). Clamped pixels are
counted in the render stats.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .geometry import Q_NX, Q_NZ, Q_U, Q_V, Q_W, Q_X, Q_Z, Geometry

#: Default clamp of each Jacobian entry, UV units (texture periods) per pixel.
MAX_FOOTPRINT_UV = 64.0


def _eval(coef_rows, x, y):
    """Evaluate affine rows (n, K, 3) at points (n,) -> (n, K)."""
    return coef_rows[:, :, 0] * x[:, None] + coef_rows[:, :, 1] * y[:, None] + coef_rows[:, :, 2]


def _uv_at(cf, x, y):
    """Projective map of each triangle at (x, y): (uv (n, 2), denominator (n,))."""
    v = _eval(cf[:, :Q_V + 1], x, y)
    den = v[:, 0]
    with np.errstate(divide="ignore", invalid="ignore"):
        uv = v[:, 1:3] / den[:, None]
    return uv, den


@dataclass
class Samples:
    """Surface quantities at covered pixels (one row per pixel).

    Attributes
    ----------
    uv : (n, 2) perspective-correct UV at the pixel centre.
    jacobian : (n, 2, 2) clamped UV Jacobian, UV units per pixel.
    corners : (n, 4, 2) or None, mapped pixel corners (``jacobian="quad"``), in the
        order (x-, y-), (x+, y-), (x+, y+), (x-, y+).
    position_camera : (n, 3) camera-space surface point.
    clamped : (n,) bool, the Jacobian (or quad) was clamped.
    fallback : (n,) bool, central differences or a quad corner crossed the horizon of
        the triangle's plane, so the analytic Jacobian / its parallelogram was used.
    """

    uv: np.ndarray
    jacobian: np.ndarray
    corners: object
    position_camera: np.ndarray
    clamped: np.ndarray
    fallback: np.ndarray


def shading_points(geom: Geometry, tri, x, y):
    """Camera-space surface points and unit world-space shading normals at pixel centres.

    The normal is the perspective-correct interpolation of the mesh's per-corner
    normals (flat normal when the mesh has none), normalised; it is NOT turned
    towards the camera (the renderer's shading does that, two-sided as in Cycles).

    Parameters
    ----------
    geom : Geometry
    tri : (n,) int; x, y : (n,) pixel-centre coordinates.

    Returns
    -------
    position_camera : (n, 3); normal_world : (n, 3)
    """
    tri = np.asarray(tri, dtype=np.int64)
    x = np.asarray(x, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    vals = _eval(geom.coef[tri], x, y)
    den = np.where(vals[:, Q_W] > 0, vals[:, Q_W], 1.0)[:, None]
    pos = vals[:, Q_X:Q_Z + 1] / den
    nrm = vals[:, Q_NX:Q_NZ + 1] / den
    length = np.linalg.norm(nrm, axis=1, keepdims=True)
    geo = geom.normal_world[tri]
    nrm = np.where(length > 1e-12, nrm / np.where(length > 1e-12, length, 1.0), geo)
    return pos, nrm


def clamp_jacobian(jac, max_footprint: float = MAX_FOOTPRINT_UV):
    """Limit the footprint: scale each Jacobian column so no entry exceeds
    ``max_footprint`` UV units per pixel, keeping the column's direction.

    Non-finite entries are first replaced by ``+max_footprint`` (NaN) or
    ``+-max_footprint`` (Inf).

    Parameters
    ----------
    jac : array_like (n, 2, 2), ``[[du/dx, du/dy], [dv/dx, dv/dy]]``.
    max_footprint : float > 0.

    Returns
    -------
    jac : ndarray (n, 2, 2), clamped copy.
    clamped : ndarray (n,) bool, True where the footprint was changed.
    """
    jac = np.asarray(jac, dtype=np.float64)
    bad = ~np.isfinite(jac)
    out = np.nan_to_num(jac, nan=max_footprint, posinf=max_footprint, neginf=-max_footprint)
    peak = np.abs(out).max(axis=1, keepdims=True)  # (n, 1, 2): largest entry of each column
    scale = np.where(peak > max_footprint, max_footprint / np.where(peak > 0, peak, 1.0), 1.0)
    out = out * scale
    clamped = (scale < 1.0).any(axis=(1, 2)) | bad.any(axis=(1, 2))  # (also for n = 0)
    return out, clamped


def _central_jacobian(cf, x, y, d: float, analytic):
    """Central differences ``(h(x + d) - h(x - d)) / 2d`` of the projective map with
    coefficients *cf*; where a point is behind the camera or the result is not finite,
    the *analytic* Jacobian. Returns ``(jacobian (n, 2, 2), fallback (n,) bool)``."""
    cols = []
    ok = np.ones(x.shape[0], dtype=bool)
    for dx, dy in ((d, 0.0), (0.0, d)):
        up, dp = _uv_at(cf, x + dx, y + dy)
        um, dm = _uv_at(cf, x - dx, y - dy)
        ok &= (dp > 0) & (dm > 0)
        with np.errstate(invalid="ignore"):
            cols.append((up - um) / (2.0 * d))
    cen = np.stack(cols, axis=2)  # (n, 2 uv, 2 xy)
    ok &= np.isfinite(cen).all(axis=(1, 2))
    return np.where(ok[:, None, None], cen, analytic), ~ok


def _quad_corners(geom: Geometry, cf, at, uv, jac, clamped, max_footprint: float):
    """The four mapped pixel corners (n, 4, 2) of the pixels centred *at* ``(x, y)``,
    with the parallelogram ``uv + J [+-1/2, +-1/2]`` where the quad is unusable (a
    clamped Jacobian, a corner behind the camera or not finite, or a spread beyond
    ``2 max_footprint``). Returns ``(corners, ok)``, *ok* False where replaced."""
    x, y = at
    offs = ((-0.5, -0.5), (0.5, -0.5), (0.5, 0.5), (-0.5, 0.5))
    cs = []
    ok = ~clamped
    for ox_, oy_ in offs:
        if geom.ortho:
            c = uv + jac @ np.array([ox_, oy_])
            dc = np.ones(x.shape[0])
        else:
            c, dc = _uv_at(cf, x + ox_, y + oy_)
        ok &= dc > 0
        cs.append(c)
    corners = np.stack(cs, axis=1)
    ok &= np.isfinite(corners).all(axis=(1, 2))
    ok &= (np.ptp(corners, axis=1) <= 2.0 * max_footprint).all(axis=1)
    para = uv[:, None, :] + np.einsum("nij,kj->nki", jac, np.array(offs))
    return np.where(ok[:, None, None], corners, para), ok


def surface_samples(geom: Geometry, tri, x, y, jacobian: str = "analytic", central_step: float = 0.5,
                    max_footprint: float = MAX_FOOTPRINT_UV) -> Samples:
    """UVs, Jacobians and positions at pixel centres.

    Parameters
    ----------
    geom : Geometry
    tri : (n,) int, triangle index per pixel (from :func:`rasterize_tile`, no -1).
    x, y : (n,) float, pixel-centre coordinates.
    jacobian : {"analytic", "central", "quad"}
        ``analytic``: the exact derivative of the triangle's projective map
        ``uv = N(x, y) / D(x, y)`` (N, D affine): ``d uv/dx = (N_x - uv D_x) / D``.
        For orthographic cameras it is the per-triangle constant
        :attr:`Geometry.jac_const` (no per-pixel linearisation).
        ``central``: ``(h(x + d) - h(x - d)) / 2d`` with ``d = central_step`` pixels,
        of the same projective map (the paper's section 1).
        ``quad``: analytic Jacobian plus the four mapped pixel corners (the true
        preimage quadrilateral) in :attr:`Samples.corners`.
    central_step : float, d in pixels (> 0).
    max_footprint : float, clamp of each Jacobian entry (UV units per pixel).

    Returns
    -------
    Samples
    """
    tri = np.asarray(tri, dtype=np.int64)
    x = np.asarray(x, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    n = tri.size
    cf = geom.coef[tri]
    vals = _eval(cf, x, y)
    den = vals[:, Q_W]
    safe = np.where(den > 0, den, 1.0)
    uv = vals[:, Q_U:Q_V + 1] / safe[:, None]
    pos = vals[:, Q_X:Q_Z + 1] / safe[:, None]
    fallback = np.zeros(n, dtype=bool)
    if geom.ortho:
        jac = geom.jac_const[tri]
    else:
        jac = (cf[:, Q_U:Q_V + 1, :2] - uv[:, :, None] * cf[:, Q_W, None, :2]) / safe[:, None, None]
    if jacobian == "central" and not geom.ortho:
        jac, fallback = _central_jacobian(cf, x, y, float(central_step), jac)
    jac, clamped = clamp_jacobian(jac, max_footprint)
    corners = None
    if jacobian == "quad":
        corners, ok = _quad_corners(geom, cf, (x, y), uv, jac, clamped, max_footprint)
        fallback |= ~ok & ~clamped
        clamped = clamped | ~ok
    return Samples(uv=uv, jacobian=jac, corners=corners, position_camera=pos, clamped=clamped, fallback=fallback)
