"""Heckbert's elliptical weighted average (EWA) on the mip pyramid, pbrt-v4 style.

This is the anisotropic filter production renderers use (pbrt-v4 ``MIPMap::EWA``,
OpenImageIO), restated:

1. The two Jacobian columns (level-0 texels per pixel) are the ellipse's conjugate
   half-axes ``a`` (the longer) and ``b``.
2. Anisotropy clamp: if ``|b| * max_anisotropy < |a|``, ``b`` is lengthened to
   ``|a| / max_anisotropy`` (default ``max_anisotropy = 8``). This bounds the number
   of taps. A zero ``b`` with non-zero ``a`` (a singular Jacobian) is replaced by
   the perpendicular of ``a`` of that length (pbrt returns a bilinear sample there;
   the perpendicular keeps the filter's limit continuous). A zero Jacobian is
   not special-cased either (pbrt returns a bilinear sample): its ellipse is the
   unit reconstruction disc below, the limit of ever smaller footprints, so the
   filter is continuous at J = 0.
3. Level: ``lod = clamp(log2 |b|, 0, L - 1)``, chosen from the *minor* axis; the
   result blends EWA on levels ``floor(lod)`` and ``floor(lod) + 1`` linearly.
   On level l the ellipse is scaled by the level's size ratio, so its minor axis
   is 1..2 texels and its major axis at most ``2 max_anisotropy`` texels. On the
   coarsest level (footprints larger than the whole texture) the ellipse is shrunk
   to a minor axis of 2 texels there: it then already spans the entire 1 x 1 (or
   few-texel) level. Under ``clip`` and ``extend`` an ellipse that contains the whole
   texture gets EWA's closed-form limit instead (clip: the mean's weight over the
   ellipse's weight integral, tending to 0 like 1 / area; extend: the corner texels
   weighted by their sectors, plus the edge strips, to first order in texture /
   ellipse size), since the shrunk ellipse on the 1 x 1 level cannot see outside.
4. Weights: the ellipse ``A s^2 + B s t + C t^2 < 1`` with
   ``A = a_y^2 + b_y^2 + 1``, ``B = -2 (a_x a_y + b_x b_y)``,
   ``C = a_x^2 + b_x^2 + 1`` normalised by ``A C - B^2 / 4`` (the ``+1`` terms
   convolve the ellipse with a unit-texel reconstruction disc so that it always
   covers texel centres). Every texel centre inside the ellipse's bounding box
   with ``r^2 < 1`` gets weight ``exp(-alpha r^2) - exp(-alpha)`` (a Gaussian that
   reaches 0 on the ellipse boundary; ``alpha = 2`` by default, option ``alpha``),
   and the result is ``sum(w texel) / sum(w)``.

Texel centres are at integer + 0.5 in texel units; fetches honour the wrap mode
(see :mod:`parasat.wrap`). Vectorised: footprints are sorted by their
tap-box size and processed in chunks padded to the largest box in the chunk, with
the chunk length chosen to bound the number of taps held in memory.
"""
from __future__ import annotations

from math import erf, pi, sqrt

import numpy as np

from ..tables.pyramid import level_scales, pyramid_for
from ..wrap import fetch
from .options import Option, check_options

TABLES = ("pyramid",)

DEFAULT_MAX_ANISOTROPY = 8.0
DEFAULT_ALPHA = 2.0
#: Taps (footprint x box cells) held in memory per chunk.
TAP_BUDGET = 1 << 20


OPTIONS = (
    Option("max_anisotropy", DEFAULT_MAX_ANISOTROPY, "float", 1.0,
           help="largest major/minor axis ratio kept; longer ellipses are widened"),
    Option("alpha", DEFAULT_ALPHA, "float", 0.0, low_open=True, help="Gaussian fall-off exp(-alpha r^2)"),
)


def ellipse_axes(jacobian_texels, max_anisotropy: float = DEFAULT_MAX_ANISOTROPY):
    """Major/minor conjugate half-axes after the anisotropy clamp (level-0 texels).

    Returns
    -------
    major, minor : ndarray (N, 2)
        ``|minor| <= |major| <= max_anisotropy |minor|``; both zero for a zero
        Jacobian.
    """
    j = np.asarray(jacobian_texels, dtype=np.float64)
    c0, c1 = j[:, :, 0], j[:, :, 1]
    l0 = np.hypot(c0[:, 0], c0[:, 1])
    l1 = np.hypot(c1[:, 0], c1[:, 1])
    swap = l1 > l0
    major = np.where(swap[:, None], c1, c0)
    minor = np.where(swap[:, None], c0, c1)
    longer = np.maximum(l0, l1)
    shorter = np.minimum(l0, l1)
    target = longer / max_anisotropy
    zero_minor = (shorter == 0.0) & (longer > 0.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        perp = np.stack([-major[:, 1], major[:, 0]], axis=1) / np.where(longer > 0, longer, 1.0)[:, None]
        minor = np.where(zero_minor[:, None], perp * target[:, None], minor)
        shorter = np.where(zero_minor, target, shorter)
        grow = shorter < target
        scale = np.where(grow, target / np.where(shorter > 0, shorter, 1.0), 1.0)
    minor = minor * scale[:, None]
    return major, minor


def _ellipse(a, b):
    """Normalised ellipse coefficients and bounding half-extents (level texels)."""
    A = a[:, 1] ** 2 + b[:, 1] ** 2 + 1.0
    B = -2.0 * (a[:, 0] * a[:, 1] + b[:, 0] * b[:, 1])
    C = a[:, 0] ** 2 + b[:, 0] ** 2 + 1.0
    F = A * C - 0.25 * B * B
    A, B, C = A / F, B / F, C / F
    det = 4.0 * A * C - B * B
    hx = 2.0 * np.sqrt(C / det)
    hy = 2.0 * np.sqrt(A / det)
    return A, B, C, hx, hy


def ewa_taps(s, t, a, b, alpha: float = DEFAULT_ALPHA):
    """Texel taps and normalised Gaussian weights of EWA on one level.

    Parameters
    ----------
    s, t : ndarray (N,)
        Footprint centres in this level's texel units (x, y; texel centres are at
        integer + 0.5).
    a, b : ndarray (N, 2)
        Conjugate half-axes of the ellipse in this level's texels per pixel.
    alpha : float
        Gaussian fall-off.

    Returns
    -------
    rows, cols : ndarray (N, K) int64
        Unwrapped texel indices of the taps (padded to the largest bounding box).
    weights : ndarray (N, K) float64
        Non-negative weights summing to 1 per footprint (0 for padding taps).
    """
    A, B, C, hx, hy = _ellipse(a, b)
    sc = s - 0.5
    tc = t - 0.5
    s0 = np.ceil(sc - hx).astype(np.int64)
    s1 = np.floor(sc + hx).astype(np.int64)
    t0 = np.ceil(tc - hy).astype(np.int64)
    t1 = np.floor(tc + hy).astype(np.int64)
    nx = int(max(1, (s1 - s0 + 1).max(initial=1)))
    ny = int(max(1, (t1 - t0 + 1).max(initial=1)))
    ox = np.arange(nx, dtype=np.int64)
    oy = np.arange(ny, dtype=np.int64)
    cols = s0[:, None, None] + ox[None, None, :]
    rows = t0[:, None, None] + oy[None, :, None]
    inbox = (cols <= s1[:, None, None]) & (rows <= t1[:, None, None])
    ds = cols - sc[:, None, None]
    dt = rows - tc[:, None, None]
    r2 = A[:, None, None] * ds * ds + B[:, None, None] * ds * dt + C[:, None, None] * dt * dt
    w = np.where(inbox & (r2 < 1.0), np.exp(-alpha * np.minimum(r2, 1.0)) - np.exp(-alpha), 0.0)
    n = s.shape[0]
    w = w.reshape(n, -1)
    total = w.sum(axis=1)
    # The +1 terms make the ellipse contain a disc of radius 1, so at least one
    # texel centre lies at r^2 <= 1/2 and total > 0; guard anyway.
    w = w / np.where(total > 0, total, 1.0)[:, None]
    rows = np.broadcast_to(rows, (n, ny, nx)).reshape(n, -1)
    cols = np.broadcast_to(cols, (n, ny, nx)).reshape(n, -1)
    return rows, cols, w


def _ewa_level(level, wrap, s, t, a, b, alpha):
    """EWA on one level, chunked by tap-box size."""
    n = s.shape[0]
    c = level.shape[2]
    out = np.empty((n, c), dtype=np.float64)
    if n == 0:
        return out
    _, _, _, hx, hy = _ellipse(a, b)
    nx = np.floor(2.0 * hx) + 2.0
    ny = np.floor(2.0 * hy) + 2.0
    # Sort by box shape so a chunk pads to boxes of similar width and height.
    order = np.lexsort((ny, nx))
    snx, sny = nx[order], ny[order]
    start = 0
    while start < n:
        # Longest chunk whose padded box (largest width x largest height in the
        # chunk) times its length stays within the tap budget.
        cost = (np.arange(1, n - start + 1) * np.maximum.accumulate(snx[start:])
                * np.maximum.accumulate(sny[start:]))
        stop = start + max(1, int(np.count_nonzero(cost <= TAP_BUDGET)))
        sel = order[start:stop]
        rows, cols, w = ewa_taps(s[sel], t[sel], a[sel], b[sel], alpha)
        vals = fetch(level, wrap, rows, cols)
        out[sel] = np.einsum("nk,nkc->nc", w, vals)
        start = stop
    return out


def filter_texels(texture, center, jacobian, **options) -> np.ndarray:
    """EWA-filter the texture over elliptical footprints.

    Parameters
    ----------
    texture, center, jacobian : Texture, ndarray (N, 2), ndarray (N, 2, 2)
        Level-0 texel units; the Jacobian's columns are the ellipse's conjugate
        half-axes (see the module docstring for the pixel-size convention).
        (The signature of every filter: see :mod:`parasat.filters`.)
    **options
        ``max_anisotropy`` (float >= 1, default 8): largest major/minor axis ratio
        kept; ``alpha`` (float > 0, default 2): Gaussian fall-off
        ``exp(-alpha r^2)`` (shifted to 0 at the boundary). See :data:`OPTIONS`.

    Returns
    -------
    ndarray (N, C) float64
        Normalised weighted averages of texels (within their range; under
        ``clip`` zeros outside the texture are averaged in).
    """
    opts = check_options("ewa", OPTIONS, options)
    max_anisotropy, alpha = opts["max_anisotropy"], opts["alpha"]
    levels = pyramid_for(texture)
    scales = level_scales(levels)
    nlev = len(levels)
    center = np.asarray(center, dtype=np.float64)
    n = center.shape[0]
    out = np.zeros((n, texture.channels), dtype=np.float64)
    major, minor = ellipse_axes(jacobian, max_anisotropy)
    shorter = np.hypot(minor[:, 0], minor[:, 1])
    # A zero Jacobian needs no special case: the ellipse degenerates to the unit
    # reconstruction disc on level 0, the limit of ever smaller footprints.
    with np.errstate(divide="ignore"):
        lod = np.clip(np.log2(shorter), 0.0, nlev - 1)
    il = np.floor(lod).astype(np.int64)
    frac = lod - il
    cx, cy = center[:, 0], center[:, 1]
    for which in (0, 1):
        lvl = np.minimum(il + which, nlev - 1)
        wgt = 1.0 - frac if which == 0 else frac
        use = wgt > 0.0
        for lv in np.unique(lvl[use]):  # at most L level groups
            sel = use & (lvl == lv)
            sx, sy = scales[lv]
            a = major[sel] * np.array([sx, sy])
            b = minor[sel] * np.array([sx, sy])
            mlen = np.hypot(b[:, 0], b[:, 1])
            shrink = np.where(mlen > 2.0, 2.0 / np.where(mlen > 0, mlen, 1.0), 1.0)[:, None]
            vals = _ewa_level(levels[lv], texture.wrap, cx[sel] * sx, cy[sel] * sy, a * shrink, b * shrink, alpha)
            out[sel] += wgt[sel, None] * vals
    if texture.wrap in ("clip", "extend"):
        _clip_beyond_texture(texture, levels[-1], center, major, minor, alpha, out)
    return out


def _clip_beyond_texture(texture, top, center, major, minor, alpha, out):
    """Under clip, the EWA limit for ellipses that contain the whole texture.

    The coarsest level's lookup shrinks the ellipse to two texels of the 1 x 1 level,
    so it never sees more than a few of the zero texels outside: it returned ~0.1 for
    footprints of any size. For an ellipse (conjugate half-axes ``major``, ``minor``,
    level-0 texels) that contains the four texture corners, EWA's sum over the 1 x 1
    level is the one texel (the mean, at the texture centre, r_c^2 from the ellipse)
    over the weight of every lattice point of the ellipse, whose limit is the weight
    integral ``pi |major x minor| ((1 - e^-a) / a - e^-a)`` per level-0 texel area:
    ``w(r_c^2) mean W H / integral``, which tends to 0 like 1 / area. Updates ``out``.
    """
    h, w = texture.height, texture.width
    m = np.stack([major, minor], axis=2)  # (n, 2, 2): columns are the half-axes
    det = m[:, 0, 0] * m[:, 1, 1] - m[:, 0, 1] * m[:, 1, 0]
    ok = np.abs(det) > 0
    if not ok.any():
        return
    inv = np.zeros_like(m)
    d = np.where(ok, det, 1.0)
    inv[:, 0, 0], inv[:, 1, 1] = m[:, 1, 1] / d, m[:, 0, 0] / d
    inv[:, 0, 1], inv[:, 1, 0] = -m[:, 0, 1] / d, -m[:, 1, 0] / d

    def r2(px, py):
        rel = np.stack([px - center[:, 0], py - center[:, 1]], axis=1)
        q = np.einsum("nij,nj->ni", inv, rel)
        return (q * q).sum(axis=1)

    inside = ok.copy()
    for px, py in ((0.0, 0.0), (w, 0.0), (0.0, h), (w, h)):
        inside &= r2(px, py) < 1.0
    if not inside.any():
        return
    integral = np.pi * np.abs(det[inside]) * ((1.0 - np.exp(-alpha)) / alpha - np.exp(-alpha))
    if texture.wrap == "clip":
        rc2 = r2(0.5 * w, 0.5 * h)[inside]
        weight = np.exp(-alpha * rc2) - np.exp(-alpha)
        out[inside] = (weight / integral)[:, None] * (top[0, 0] * (w * h))
        return
    out[inside] = _extend_limit(texture, top, inv[inside], integral, alpha)


def _extend_limit(texture, top, inv, integral, alpha):
    """Under extend, EWA's limit for ellipses containing the texture (to first order in
    texture size / ellipse size; exact for a constant texture).

    In the ellipse's unit-disc coordinates z = M^-1 (x - c) the weight is radial, so the
    quadrant beyond each texture corner gets its sector angle theta / (2 pi) of the
    weight integral I, less half of the two strips beside it and a quarter of the
    texture; a strip of width W beyond an edge (normal e) carries W L / |M^-1 e| with
    L = int_0^1 (exp(-a r^2) - exp(-a)) dr and the edge row/column's mean value; the
    texture itself W H (1 - e^-a) and its mean. Corner quadrants hold the corner texels.
    The error is O(W / R) for a texture off the ellipse centre, O((W / R)^2) centred.
    """
    h, w = texture.height, texture.width
    px = texture.pixels
    lint = sqrt(pi) / (2.0 * sqrt(alpha)) * erf(sqrt(alpha)) - np.exp(-alpha)
    w0 = 1.0 - np.exp(-alpha)
    eu = inv[:, :, 0]  # M^-1 e_u
    ev = inv[:, :, 1]
    s_h = w * lint / np.hypot(ev[:, 0], ev[:, 1])  # bottom / top strip weight
    s_v = h * lint / np.hypot(eu[:, 0], eu[:, 1])  # left / right strip weight

    def angle(a, b):
        return np.abs(np.arctan2(a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0], (a * b).sum(axis=1)))

    corners = ((-eu, -ev, px[0, 0]), (eu, -ev, px[0, w - 1]), (-eu, ev, px[h - 1, 0]), (eu, ev, px[h - 1, w - 1]))
    num = np.zeros((inv.shape[0], texture.channels))
    for a, b, t in corners:
        wedge = integral * angle(a, b) / (2.0 * np.pi) - 0.5 * s_h - 0.5 * s_v - 0.25 * w * h * w0
        num += wedge[:, None] * t
    num += s_h[:, None] * (px[0].mean(axis=0) + px[h - 1].mean(axis=0))
    num += s_v[:, None] * (px[:, 0].mean(axis=0) + px[:, w - 1].mean(axis=0))
    num += (w * h * w0) * top[0, 0]
    return num / integral[:, None]


def table_reads(jacobian_texels, **options) -> np.ndarray:
    """Texels in the bounding boxes EWA reads (both blended levels), float64 (N,).

    Estimated with level size ratios ``2^-l`` (exact for power-of-two textures
    below the coarsest level).
    """
    opts = check_options("ewa", OPTIONS, options)
    major, minor = ellipse_axes(jacobian_texels, opts["max_anisotropy"])
    shorter = np.hypot(minor[:, 0], minor[:, 1])
    with np.errstate(divide="ignore"):
        lod = np.clip(np.log2(np.where(shorter > 0, shorter, 1.0)), 0.0, None)
    il = np.floor(lod)
    reads = np.zeros(shorter.shape[0])
    for which in (0, 1):
        s = 2.0 ** -(il + which)
        _, _, _, hx, hy = _ellipse(major * s[:, None], minor * s[:, None])
        cnt = (np.floor(2 * hx) + 1) * (np.floor(2 * hy) + 1)
        reads += np.where((which == 0) | (lod > il), cnt, 0.0)
    return reads
