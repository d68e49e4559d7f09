"""Exact integral of the piecewise-constant texture over convex polygons.

Method (Green's theorem over per-row prefix sums)
-------------------------------------------------
In texel units the texture is ``f(x, y) = g_i(x)`` on row band ``i <= y < i+1``,
with ``g_i`` piecewise constant in x. Let ``F_i(x) = int_0^x g_i`` (piecewise
linear) and ``G_i(x) = int_0^x F_i`` (piecewise quadratic). Because
``dF/dx = f``, Green's theorem gives, for a polygon traversed counter-clockwise,

    int_P f dA = sum over edges of  int_edge F(x, y) dy.

On the part of an edge inside row band i (``y`` from ``y_a`` to ``y_b``,
``x`` from ``x_a`` to ``x_b``, linear in y) that is

    (y_b - y_a) * mean of F_i over [x_a, x_b]
        = (y_b - y_a) * (G_i(x_b) - G_i(x_a)) / (x_b - x_a),

and ``(y_b - y_a) * F_i(x_a)`` for a vertical piece (``x_a = x_b``): no division
by zero. Pieces inside one texel use ``F_i`` at the midpoint (exact, F is linear
there); longer pieces are split at texel boundaries into two partial texels and a
run of whole texels (a table difference of G), so no short piece ever divides a
large G difference by a small width. The (edge, row) pieces of all footprints are
flattened with ``np.repeat`` and cumulative counts and summed with
``np.bincount``, in chunks of at most :data:`PAIR_BUDGET` pieces.

Precision and wrap modes
------------------------
Each footprint integrates ``g = f - v0`` (``v0`` the texel at its centre), F is taken
relative to a per-band reference point on a line along the footprint's long side
(positions carried exactly with TwoSum/TwoProduct), short spans are summed from the
texels themselves, and under ``clip`` the polygon is first clipped to the texture: the
error is a few ulps times ``bounding box / area``, and results are clamped into the
texel range. The row functions are continued in closed form along x under every wrap
mode (:mod:`parasat.tables.row_integrals`), so a footprint may be any number of texels
wide at O(1) cost per (edge, row) piece; under extend and clip the work per edge is at
most H + 2 pieces at any size. Under repeat and mirror the footprint is integrated
along whichever axis crosses fewer texels, up to ``max_rows`` (:data:`DEFAULT_MAX_ROWS`
= 2^18) texels; beyond that along both axes it returns the texture mean, within
``(sum of edge extents in periods + 8) max|f - mean| / area in periods`` of the exact
value. The full notes and the measured figures are in ``docs/exact-integral.md`` and
``docs/precision.md``.

Degenerate footprints
---------------------
Parallelograms with ``|p x q| <= DEGENERATE_RATIO (|px|+|qx|)(|py|+|qy|)`` (a
rank-one Jacobian or within rounding of one) return their exact rank-one limit:
the average along the segment weighted by the density of ``s p + t q`` projected
on it, a trapezoid (uniform when p or q is 0), integrated exactly with the F and
G tables (zeroth and first moments per row piece, :func:`average_segments`). A
zero Jacobian returns the texel containing the centre. General polygons (quads)
below the ratio return the uniform average along their longest extent (the
farthest pair of vertices), or the point sample when that extent is zero.
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .polygons import CORNER_S, CORNER_T, clip_to_boxes, parallelogram_corners, signed_area
from .tables.row_integrals import RowIntegrals, column_integrals_for, row_integrals_for
from .wrap import floor_index, sample_nearest

#: (edge, row) pieces processed per chunk (bounds temporary memory).
PAIR_BUDGET = 1 << 16
#: Under repeat/mirror, footprints crossing more texels than this along both
#: axes return the texture mean (see the module docstring).
DEFAULT_MAX_ROWS = 1 << 18
#: Area / bounding-box-area below which a footprint is treated as a segment.
DEGENERATE_RATIO = 1e-9



# ---------------------------------------------------------------------------
# (edge, row) pieces
# ---------------------------------------------------------------------------

def _edge_rows(tab: RowIntegrals, cy, ylo_r, yhi_r, segment: bool):
    """First row band touched by each edge and the number of bands.

    Polygon edges that are horizontal touch no band (they add nothing to
    ``int F dy``); in *segment* mode a horizontal edge lies in one band.
    """
    k0 = floor_index(cy + ylo_r)
    k1 = -floor_index(-(cy + yhi_r)) - 1
    if segment:
        k1 = np.maximum(k1, k0)
    if not tab.periodic:
        k0 = np.clip(k0, -1, tab.height)
        k1 = np.clip(k1, -1, tab.height)
    count = np.maximum(k1 - k0 + 1, 0)
    if not segment:
        count = np.where(yhi_r > ylo_r, count, 0)
    return k0, count


class Edges(NamedTuple):
    """Edges (or sub-segments) of many footprints, relative to their reference points.

    Attributes
    ----------
    footprint : ndarray (E,) int, the footprint each edge belongs to.
    x0, y0, x1, y1 : ndarray (E,), endpoints in texel units relative to the
        footprint's reference point.
    """

    footprint: np.ndarray
    x0: np.ndarray
    y0: np.ndarray
    x1: np.ndarray
    y1: np.ndarray

    def select(self, keep) -> "Edges":
        """The edges where *keep* (bool or index array) selects."""
        return Edges(*(v[keep] for v in self))


def _pieces(tab, cy, edges: Edges, segment=False):
    """Cut edges into their row-band pieces, in chunks of <= PAIR_BUDGET pieces.

    Parameters
    ----------
    cy : (N,) y of the footprints' reference points (texel units).
    edges : Edges, endpoints relative to the reference points.

    Yields
    ------
    (e, k, lo, hi, xa, xb, row) per chunk: edge index, band, the piece's local y
    range, the x values interpolated at lo and hi (for a horizontal segment: its
    two ends; callers may pass any quantity linear along the edge as "x"), and
    the table row. An edge crossing more bands than the budget is split over
    several chunks, so memory stays bounded for any footprint.
    """
    fp_e, x0, y0, x1, y1 = edges
    ylo = np.minimum(y0, y1)
    yhi = np.maximum(y0, y1)
    up = y1 >= y0
    xlo = np.where(up, x0, x1)
    xhi = np.where(up, x1, x0)
    k0, count = _edge_rows(tab, cy[fp_e], ylo, yhi, segment)
    # Split long edges into runs of at most PAIR_BUDGET bands.
    nsub = -(-count // PAIR_BUDGET)
    sub_e = np.repeat(np.arange(count.shape[0]), nsub)
    sub_i = np.arange(sub_e.shape[0]) - np.repeat(np.cumsum(nsub) - nsub, nsub)
    sub_k0 = k0[sub_e] + sub_i * PAIR_BUDGET
    sub_n = np.minimum(count[sub_e] - sub_i * PAIR_BUDGET, PAIR_BUDGET)
    csum = np.cumsum(sub_n)
    start = 0
    nsubs = sub_e.shape[0]
    while start < nsubs:
        base = csum[start - 1] if start else 0
        stop = max(int(np.searchsorted(csum, base + PAIR_BUDGET, side="right")), start + 1)
        cnt = sub_n[start:stop]
        total = int(cnt.sum())
        sl_e = sub_e[start:stop]
        sl_k0 = sub_k0[start:stop]
        start = stop
        if total == 0:
            continue
        which = np.repeat(np.arange(cnt.shape[0]), cnt)
        offs = np.cumsum(cnt) - cnt
        e = sl_e[which]
        k = sl_k0[which] + (np.arange(total) - offs[which])
        cyp = cy[fp_e[e]]
        yl, yh = ylo[e], yhi[e]
        lo = np.maximum(yl, k - cyp)
        hi = np.minimum(yh, (k + 1) - cyp)
        if not tab.periodic:
            lo = np.where(k == -1, yl, lo)
            hi = np.where(k == tab.height, yh, hi)
        hi = np.maximum(hi, lo)
        x_l, x_h = xlo[e], xhi[e]
        slope = (x_h - x_l) / np.where(yh > yl, yh - yl, 1.0)
        xa = np.where(lo <= yl, x_l, x_l + (lo - yl) * slope)
        xb = np.where(hi >= yh, x_h, x_l + (hi - yl) * slope)
        yield e, k, lo, hi, xa, xb, tab.map_rows(k)


def _single_texel_mean(tab, row, j, xm, cxp, jc, v0):
    """``F_g(x) - F_g(cx)`` (g = f - v0) at local x = *xm* inside texel *j*; also the
    mean of that over any piece of texel j with midpoint xm (F is linear there)."""
    gt = j > jc
    lt = j < jc
    A = np.where(gt, j, jc)
    B = np.where(gt, jc + 1, np.where(lt, j + 1, jc))
    fd = tab.fdiff_g(row, A, B, v0)
    vj = tab.value_g(row, j, v0)
    vc = tab.value_g(row, jc, v0)
    up = ((jc + 1) - cxp)[:, None]
    dn = (cxp - jc)[:, None]
    xm = xm[:, None]
    r_gt = vc * up + fd + vj * ((cxp - j)[:, None] + xm)
    r_lt = -(vc * dn + fd + vj * ((j + 1 - cxp)[:, None] - xm))
    return np.where(gt[:, None], r_gt, np.where(lt[:, None], r_lt, vj * xm))


def _knot_rel(tab, row, a, cxp, jc, v0):
    """``F_g(a) - F_g(cx)`` at integer knot *a*."""
    gt = a > jc
    vc = tab.value_g(row, jc, v0)
    up = ((jc + 1) - cxp)[:, None]
    dn = (cxp - jc)[:, None]
    fa = tab.fdiff_g(row, np.where(gt, a, jc), np.where(gt, jc + 1, a), v0)
    return np.where(gt[:, None], vc * up + fa, -(vc * dn + fa))


def _mean_F(tab, row, xa, xb, cxp, v0):
    """Mean of ``F_g - F_g(cx)`` over [xa, xb] (local, xa <= xb), g = f - v0, (n, C).

    Pieces inside one texel use the midpoint (exact); longer ones are split into
    two partial texels and a run of whole texels, so no short piece divides a
    large difference by a small width.
    """
    jc = floor_index(cxp)
    ja = floor_index(cxp + xa)
    jb = floor_index(cxp + xb)
    mean = _single_texel_mean(tab, row, ja, 0.5 * (xa + xb), cxp, jc, v0)
    multi = np.nonzero(ja != jb)[0]
    if multi.size:
        r, a_, b_, c_, xa_, xb_ = row[multi], ja[multi], jb[multi], cxp[multi], xa[multi], xb[multi]
        jcm, vm = jc[multi], v0[multi]
        w1 = ((a_ + 1) - c_) - xa_
        w2 = (c_ - b_) + xb_
        L = (b_ - a_ - 1).astype(np.float64)
        p1 = w1[:, None] * _single_texel_mean(tab, r, a_, 0.5 * (xa_ + ((a_ + 1) - c_)), c_, jcm, vm)
        p3 = w2[:, None] * _single_texel_mean(tab, r, b_, 0.5 * ((b_ - c_) + xb_), c_, jcm, vm)
        mid = tab.gdiff_rel_g(r, a_ + 1, b_, vm) + L[:, None] * _knot_rel(tab, r, a_ + 1, c_, jcm, vm)
        mean[multi] = (p1 + mid + p3) / (w1 + L + w2)[:, None]
    return mean, ja, jb, jc


def _two_sum(a, b):
    """``a + b = s + err`` exactly (Knuth's TwoSum)."""
    s = a + b
    bb = s - a
    return s, (a - (s - bb)) + (b - bb)


def _two_prod(a, b):
    """``a * b = p + err`` exactly (Dekker's product with Veltkamp splitting)."""
    p = a * b
    c = 134217729.0 * a
    ah = c - (c - a)
    al = a - ah
    c = 134217729.0 * b
    bh = c - (c - b)
    bl = b - bh
    return p, ((ah * bh - p) + ah * bl + al * bh) + al * bl


def _longest_edge_frame(xv, yv):
    """The default reference line of :func:`integrate_polygons`: ``sigma`` (N,), the
    slope dx/dy of the edge spanning most bands (0 for a flat polygon), and the vertex
    offsets ``d = x - sigma y`` (N, V)."""
    n = xv.shape[0]
    ddx = np.roll(xv, -1, axis=1) - xv
    ddy = np.roll(yv, -1, axis=1) - yv
    longest = np.argmax(np.abs(ddy), axis=1)
    ly = ddy[np.arange(n), longest]
    sigma = np.where(ly != 0, ddx[np.arange(n), longest] / np.where(ly != 0, ly, 1.0), 0.0)
    return sigma, xv - sigma[:, None] * yv


def _piece_ends(cx, sigma, yc, y_range, offsets):
    """A band piece's reference ``cxp`` and its ends' x relative to it.

    ``cx + sigma yc = cxp + err`` exactly (error-free transformations), so the positions
    relative to the rounded reference *cxp* lose nothing: the ends at heights
    ``y_range = (lo, hi)`` with line offsets ``offsets = (da, db)`` are
    ``sigma (y - yc) + d + err``.
    """
    (lo, hi), (da, db) = y_range, offsets
    t, e1 = _two_prod(sigma, yc)
    cxp, e2 = _two_sum(cx, t)
    err = e1 + e2
    return cxp, (sigma * (lo - yc) + da) + err, (sigma * (hi - yc) + db) + err


def integrate_polygons(tab: RowIntegrals, cx, cy, xv, yv, v0, frame=None) -> np.ndarray:
    """Integral of ``f - v0`` over polygons (signed by orientation).

    Parameters
    ----------
    tab : RowIntegrals
        Tables of the orientation the coordinates are given in.
    cx, cy : ndarray (N,)
        Reference points (footprint centres) in texel units.
    xv, yv : ndarray (N, V)
        Polygon vertices relative to (cx, cy), in order (any orientation; the
        result is positive for counter-clockwise, y up). Repeated vertices are
        allowed.
    v0 : ndarray (N, C)
        Local reference value of each footprint (the texel at its centre).
    frame : (sigma (N,), d (N, V)), optional
        A reference line ``x = sigma y`` through the centre and each vertex's
        offset ``d = x - sigma y`` from it, if known more precisely than
        ``xv - sigma yv`` (parallelograms: ``d`` follows from p x q without
        cancellation). By default sigma is the slope of the edge spanning most
        bands.

    Returns
    -------
    ndarray (N, C)
        ``int_P (f - v0) dA`` (signed).

    Notes
    -----
    ``F`` is taken relative to ``F`` at a per-band reference point on the line
    ``x = sigma y`` (any function of y alone integrates to 0 round the polygon),
    and edge positions are interpolated as offsets from that line: for long thin
    footprints both the values and the positions stay of the size of the
    footprint's width, not its length.
    """
    n, nv = xv.shape
    out = np.zeros((n, tab.channels))
    sigma, dv = _longest_edge_frame(xv, yv) if frame is None else frame
    fp_e = np.repeat(np.arange(n), nv)
    d0, y0 = dv.ravel(), yv.ravel()
    d1, y1 = np.roll(dv, -1, axis=1).ravel(), np.roll(yv, -1, axis=1).ravel()
    sign_e = np.where(y1 >= y0, 1.0, -1.0)
    ymin, ymax = yv.min(axis=1), yv.max(axis=1)
    for e, k, lo, hi, da, db, row in _pieces(tab, cy, Edges(fp_e, d0, y0, d1, y1)):
        fp = fp_e[e]
        sg = sigma[fp]
        # Reference at the band's centre height (kept within the polygon, so tiny
        # footprints keep their own scale), on the line x = sigma y.
        yc = np.clip((k + 0.5) - cy[fp], ymin[fp], ymax[fp])
        cxp, xa, xb = _piece_ends(cx[fp], sg, yc, (lo, hi), (da, db))
        mean, _, _, _ = _mean_F(tab, row, np.minimum(xa, xb), np.maximum(xa, xb), cxp, v0[fp])
        contrib = (sign_e[e] * (hi - lo))[:, None] * mean
        for ch in range(tab.channels):  # channels, not footprints
            out[:, ch] += np.bincount(fp, weights=contrib[:, ch], minlength=n)
    return out


def integrate_segments(tab: RowIntegrals, cx, cy, edges: Edges, weights, n, v0) -> np.ndarray:
    """Weighted line integrals of the centred texture along segments.

    Each sub-segment e of *edges* runs from (x0, y0) to (x1, y1) (local, texel units,
    with ``|x1 - x0| >= |y1 - y0|`` and ``x1 != x0``) with a weight varying linearly
    in x from ``weights[0][e]`` to ``weights[1][e]``. Returns, per footprint (n of
    them), ``sum_e int g(x, y(x)) w(x) dx`` with ``g = f - v0`` (v0 (n, C) per
    footprint; dx counted positive). Exact: on each row piece the texture is a row
    function of x, integrated with F (zeroth moment) and G (first moment).

    Returns
    -------
    ndarray (n, C)
    """
    out = np.zeros((n, tab.channels))
    fp_e, x0, _, x1, _ = edges
    w0, w1 = weights
    ws_e = (w1 - w0) / (x1 - x0)
    for e, k, _, _, xa_, xb_, row in _pieces(tab, cy, edges, segment=True):
        fp = fp_e[e]
        # Only differences of F enter here, so each piece may use its own
        # reference point: its midpoint (values stay of the piece's size).
        cxp = cx[fp] + 0.5 * (xa_ + xb_)
        xr = cxp - cx[fp]  # exact: the shift actually applied
        vp = v0[fp]
        xa, xb = np.minimum(xa_, xb_) - xr, np.maximum(xa_, xb_) - xr
        mean, ja, jb, jc = _mean_F(tab, row, xa, xb, cxp, vp)
        width = (xb - xa)[:, None]
        m0 = tab.value_g(row, ja, vp) * width  # one texel: g constant
        m1c = np.zeros_like(m0)  # int g (x - xm) dx: 0 inside one texel
        multi = np.nonzero(ja != jb)[0]
        if multi.size:
            r, c_, jcm, vm = row[multi], cxp[multi], jc[multi], vp[multi]
            fa = _single_texel_mean(tab, r, ja[multi], xa[multi], c_, jcm, vm)
            fb = _single_texel_mean(tab, r, jb[multi], xb[multi], c_, jcm, vm)
            m0[multi] = fb - fa
            m1c[multi] = width[multi] * (0.5 * (fa + fb) - mean[multi])
        xm = 0.5 * (xa + xb) + xr
        wmid = w0[e] + ws_e[e] * (xm - x0[e])
        contrib = wmid[:, None] * m0 + ws_e[e][:, None] * m1c
        for ch in range(tab.channels):
            out[:, ch] += np.bincount(fp, weights=contrib[:, ch], minlength=n)
    return out


# ---------------------------------------------------------------------------
# Footprint-level drivers (orientation, huge footprints, degenerate cases)
# ---------------------------------------------------------------------------

def _axis_cost(lo, hi, n, periodic):
    if not periodic:
        lo = np.clip(lo, -1.0, n + 1.0)
        hi = np.clip(hi, -1.0, n + 1.0)
    return np.ceil(hi) - np.floor(lo)


def _clamp(tab: RowIntegrals, values):
    """Clamp averages into the range of values the texture can take."""
    return np.clip(values, tab.lo, tab.hi)


def _clip_segments(edges: Edges, weights, box):
    """Liang-Barsky clip of weighted sub-segments to boxes ``(xlo, xhi, ylo, yhi)``
    (per segment); weights follow linearly.

    Returns the clipped edges, the clipped weights and a mask of non-empty pieces
    (empty pieces collapse to their first point with zero length).
    """
    _, x0, y0, x1, y1 = edges
    w0, w1 = weights
    xlo, xhi, ylo, yhi = box
    t0 = np.zeros_like(x0)
    t1 = np.ones_like(x0)
    for p0, d, lo, hi in ((x0, x1 - x0, xlo, xhi), (y0, y1 - y0, ylo, yhi)):
        with np.errstate(divide="ignore", invalid="ignore"):
            ta = (lo - p0) / d
            tb = (hi - p0) / d
        par = d == 0
        inside = (p0 >= lo) & (p0 <= hi)
        t_enter = np.where(par, np.where(inside, 0.0, np.inf), np.minimum(ta, tb))
        t_exit = np.where(par, np.where(inside, 1.0, -np.inf), np.maximum(ta, tb))
        t0 = np.maximum(t0, t_enter)
        t1 = np.minimum(t1, t_exit)
    keep = t1 > t0
    t0 = np.where(keep, t0, 0.0)
    t1 = np.where(keep, t1, 0.0)
    dx, dy, dw = x1 - x0, y1 - y0, w1 - w0
    clipped = Edges(edges.footprint, x0 + t0 * dx, y0 + t0 * dy, x0 + t1 * dx, y0 + t1 * dy)
    return clipped, (w0 + t0 * dw, w0 + t1 * dw), keep


def average_segments(texture, cx, cy, ex, ey, a, b, max_rows: int = DEFAULT_MAX_ROWS) -> np.ndarray:
    """Exact averages along segments with a uniform or trapezoidal weight.

    The segment is ``c + tau e``, ``|tau| <= a + b``, weighted by the density of
    ``tau = alpha s + beta t`` with s, t uniform on [-1, 1] and ``a = |alpha| >=
    b = |beta|``: a trapezoid (flat on ``|tau| <= a - b``, linear to 0 at
    ``a + b``), or uniform when b = 0. That is the limit of the area average over
    the parallelogram ``c + s alpha e + t beta e'`` as ``e' -> e`` (a rank-one
    Jacobian). a = b = 0 gives the texel containing c.

    Parameters
    ----------
    texture : parasat.texture.Texture
    cx, cy : ndarray (N,)
        Segment centres, texel units.
    ex, ey : ndarray (N,)
        Unit direction.
    a, b : ndarray (N,)
        Half-lengths (texels) of the two uniform components, any order.
    max_rows : int
        Under repeat/mirror, segments crossing more than this many texels along
        both axes return the texture mean (see the module docstring).

    Returns
    -------
    ndarray (N, C) float64
    """
    n = cx.shape[0]
    out = np.empty((n, texture.channels))
    a, b = np.maximum(a, b), np.minimum(a, b)
    point = a == 0.0
    if point.any():
        out[point] = sample_nearest(texture.pixels, texture.wrap, cx[point], cy[point])
    rest = np.nonzero(~point)[0]
    if rest.size == 0:
        return out
    transpose = np.abs(ey[rest]) > np.abs(ex[rest])
    for tr in (False, True):
        sel = rest[transpose == tr]
        if sel.size:
            out[sel] = _average_segments_along(texture, tr, (cx[sel], cy[sel]), (ex[sel], ey[sel]),
                                               (a[sel], b[sel]), max_rows)
    return out


def _trapezoid_segments(d_a, d_b, aa, bb):
    """Sub-segments of trapezoid-weighted segments along unit directions (d_a, d_b).

    Up to three sub-segments in tau: ramp up, flat, ramp down (weights in units where
    the flat part has height 2b; uniform, b = 0: one part, weight 1). Returns the
    sub-segments as :class:`Edges` (local coordinates), their end weights and each
    segment's total weight.
    """
    ll, dd = aa + bb, aa - bb
    uni = bb == 0.0
    t0 = np.stack([-ll, -dd, dd], axis=1)
    t1 = np.stack([-dd, dd, ll], axis=1)
    w0 = np.stack([np.zeros_like(bb), 2 * bb, 2 * bb], axis=1)
    w1 = np.stack([2 * bb, 2 * bb, np.zeros_like(bb)], axis=1)
    t0[uni] = [[0.0, 0.0, 0.0]]
    t1[uni] = [[0.0, 0.0, 0.0]]
    t0[uni, 1], t1[uni, 1] = -aa[uni], aa[uni]
    w0[uni, 1] = w1[uni, 1] = 1.0
    keep = t1 > t0
    fp_e = np.repeat(np.arange(aa.size), 3).reshape(-1, 3)[keep]
    ua, ub = d_a[:, None], d_b[:, None]
    edges = Edges(fp_e, (t0 * ua)[keep], (t0 * ub)[keep], (t1 * ua)[keep], (t1 * ub)[keep])
    total = np.where(uni, 2.0 * aa, 4.0 * aa * bb) * np.abs(d_a)
    return edges, (w0[keep], w1[keep]), total


def _average_segments_along(texture, transposed: bool, centre, direction, half, max_rows):
    """:func:`average_segments` for segments integrated along rows (or columns when
    *transposed*); ``centre``, ``direction`` and ``half`` are (x, y), (ex, ey), (a, b)
    with a >= b > 0 or a > b = 0."""
    cx, cy = centre
    ex, ey = direction
    aa, bb = half
    tab = column_integrals_for(texture) if transposed else row_integrals_for(texture)
    c_a, c_b = (cy, cx) if transposed else (cx, cy)
    d_a, d_b = (ey, ex) if transposed else (ex, ey)
    res = np.empty((cx.size, texture.channels))
    huge = np.zeros(cx.size, dtype=bool)
    if texture.wrap in ("repeat", "mirror"):
        huge = 2.0 * (aa + bb) * np.abs(d_b) > max_rows
        res[huge] = tab.mean
    ok = np.nonzero(~huge)[0]
    if ok.size == 0:
        return res
    edges, weights, total = _trapezoid_segments(d_a[ok], d_b[ok], aa[ok], bb[ok])
    if texture.wrap == "clip":
        # Only the part inside the texture contributes (0 outside): clip,
        # so tiny results keep their relative precision.
        ca, cb = c_a[ok][edges.footprint], c_b[ok][edges.footprint]
        edges, weights, live = _clip_segments(edges, weights, (-ca, tab.width - ca, -cb, tab.height - cb))
        edges, weights = edges.select(live), (weights[0][live], weights[1][live])
        inner = np.bincount(edges.footprint, weights=0.5 * (weights[0] + weights[1]) * np.abs(edges.x1 - edges.x0),
                            minlength=ok.size)
    else:
        inner = total
    v0 = sample_nearest(texture.pixels, texture.wrap, cx[ok], cy[ok])
    num = integrate_segments(tab, c_a[ok], c_b[ok], edges, weights, ok.size, v0)
    res[ok] = _clamp(tab, (v0 * inner[:, None] + num) / total[:, None])
    return res


def _parallelogram_frame(p, q):
    """Reference line along the half-vector spanning more bands, and exact offsets.

    For vertices ``s_p p + s_q q`` (order of :func:`average_parallelograms`) and
    the line ``x = sigma y`` along p (``sigma = p_x / p_y``), the offsets are
    ``d = s_q (q_x p_y - q_y p_x) / p_y`` (the p terms cancel analytically), so
    no precision is lost for footprints far longer than wide.
    """
    sp, sq = CORNER_S, CORNER_T
    use_q = np.abs(q[:, 1]) > np.abs(p[:, 1])
    a = np.where(use_q[:, None], q, p)  # the line's direction
    b = np.where(use_q[:, None], p, q)
    sb = np.where(use_q[:, None], sp[None, :], sq[None, :])
    ay = np.where(a[:, 1] != 0, a[:, 1], 1.0)
    sigma = np.where(a[:, 1] != 0, a[:, 0] / ay, 0.0)
    off = np.where(a[:, 1] != 0, (b[:, 0] * a[:, 1] - b[:, 1] * a[:, 0]) / ay, b[:, 0])
    d = sb * off[:, None]
    # a[:, 1] == 0 and b[:, 1] == 0 cannot reach here (zero area); if only a_y = 0
    # then |b_y| = 0 too by the choice above, so sigma = 0, d = x is exact.
    d = np.where((a[:, 1] != 0)[:, None], d,
                 sp[None, :] * p[:, 0:1] + sq[None, :] * q[:, 0:1])
    return sigma, d


class _Polygons(NamedTuple):
    """Polygons around reference points (see :func:`average_polygons`); p, q are the
    parallelogram half-vectors or None."""

    cx: np.ndarray
    cy: np.ndarray
    xv: np.ndarray
    yv: np.ndarray
    area: np.ndarray
    xmin: np.ndarray
    xmax: np.ndarray
    ymin: np.ndarray
    ymax: np.ndarray
    p: object = None
    q: object = None

    def select(self, idx) -> "_Polygons":
        return _Polygons(*(None if v is None else v[idx] for v in self))


def average_polygons(texture, cx, cy, xv, yv, max_rows: int = DEFAULT_MAX_ROWS, area=None,
                     pq=None) -> np.ndarray:
    """Exact average of the texture over polygons around reference points.

    Parameters
    ----------
    texture : parasat.texture.Texture
    cx, cy : ndarray (N,)
        Reference points in texel units (footprint centres; reduce them into the
        first period under repeat/mirror for best precision).
    xv, yv : ndarray (N, V)
        Vertices relative to (cx, cy), texel units, in order around the polygon
        (either orientation).
    max_rows : int
        Under repeat/mirror, polygons crossing more texels than this along both
        axes return the texture mean (module docstring).
    area : ndarray (N,), optional
        Signed area of each polygon if known more precisely than the shoelace
        formula gives (parallelograms pass ``4 p x q``).
    pq : (p, q), optional
        For parallelograms ``s p + t q`` (vertices in the order of
        :func:`average_parallelograms`): the half-vectors, used to place the
        edges relative to the reference line without cancellation.

    Returns
    -------
    ndarray (N, C) float64
        Averages in texel units of value, clamped into the texel range.
        Polygons with an area below DEGENERATE_RATIO of their bounding box give
        the uniform average along their longest extent (or the point sample).
    """
    n = cx.shape[0]
    out = np.empty((n, texture.channels))
    if n == 0:
        return out
    if area is None:
        area = signed_area(xv, yv)
    polys = _Polygons(cx, cy, xv, yv, area, xv.min(axis=1), xv.max(axis=1), yv.min(axis=1), yv.max(axis=1),
                      *(pq if pq is not None else (None, None)))
    bbox = (polys.xmax - polys.xmin) * (polys.ymax - polys.ymin)
    degenerate = np.abs(area) <= DEGENERATE_RATIO * bbox
    if degenerate.any():
        out[degenerate] = _longest_extent_average(texture, cx[degenerate], cy[degenerate], xv[degenerate],
                                                  yv[degenerate], max_rows)
    good = np.nonzero(~degenerate)[0]
    if good.size:
        periodic = texture.wrap in ("repeat", "mirror")
        row_cost = _axis_cost(cy[good] + polys.ymin[good], cy[good] + polys.ymax[good], texture.height, periodic)
        col_cost = _axis_cost(cx[good] + polys.xmin[good], cx[good] + polys.xmax[good], texture.width, periodic)
        transpose = col_cost < row_cost
        cost = np.minimum(row_cost, col_cost)
        for tr in (False, True):
            sel = good[transpose == tr]
            if sel.size:
                out[sel] = _average_polygons_along(texture, tr, polys.select(sel), cost[transpose == tr], max_rows)
    return out


def _longest_extent_average(texture, cx, cy, xv, yv, max_rows):
    """Uniform average along the longest extent (farthest pair of vertices) of
    degenerate polygons, or the point sample where that extent is zero."""
    dx = xv[:, :, None] - xv[:, None, :]
    dy = yv[:, :, None] - yv[:, None, :]
    d2 = (dx * dx + dy * dy).reshape(xv.shape[0], -1)
    best = np.argmax(d2, axis=1)
    nv = xv.shape[1]
    i, j = best // nv, best % nv
    r = np.arange(xv.shape[0])
    hx = 0.5 * (xv[r, j] - xv[r, i])
    hy = 0.5 * (yv[r, j] - yv[r, i])
    half = np.hypot(hx, hy)
    safe = np.where(half > 0, half, 1.0)
    return average_segments(texture, cx + 0.5 * (xv[r, i] + xv[r, j]), cy + 0.5 * (yv[r, i] + yv[r, j]),
                            np.where(half > 0, hx / safe, 1.0), hy / safe, half, np.zeros_like(half), max_rows)


def _average_polygons_along(texture, transposed: bool, polys: _Polygons, cost, max_rows):
    """Averages of non-degenerate polygons integrated along rows (columns when
    *transposed*); *cost* is the texels crossed along that axis."""
    tab = column_integrals_for(texture) if transposed else row_integrals_for(texture)
    res = np.empty((polys.cx.size, texture.channels))
    periodic = texture.wrap in ("repeat", "mirror")
    huge = (cost > max_rows) if periodic else np.zeros(polys.cx.size, dtype=bool)
    res[huge] = tab.mean
    ok = np.nonzero(~huge)[0]
    if ok.size:
        res[ok] = _integrate_average(texture, tab, transposed, polys.select(ok))
    return res


def _integrate_average(texture, tab: RowIntegrals, transposed: bool, polys: _Polygons):
    """Exact averages of polygons with the tables *tab* of their orientation."""
    frame = None
    if polys.p is not None:
        pp, qq = polys.p, polys.q
        if transposed:
            pp, qq = pp[:, ::-1], qq[:, ::-1]
        frame = _parallelogram_frame(pp, qq)
    pxv, pyv, inner = polys.xv, polys.yv, polys.area
    if texture.wrap == "clip":
        # 0 outside: integrate only the part inside the texture, so tiny results
        # (huge footprints) keep their relative precision.
        pxv, pyv, inner, cut = _clip_to_texture(texture, polys)
        if cut:
            frame = None  # clipped polygons are no longer parallelograms
    # Local reference value: the texel at the centre. The integral is of f - v0, so
    # locally constant texture contributes exact zeros and a dark region next to a
    # bright one keeps its relative precision.
    v0 = sample_nearest(texture.pixels, texture.wrap, polys.cx, polys.cy)
    if transposed:  # swap axes: x' = y, y' = x (orientation and area flip together)
        integral = integrate_polygons(tab, polys.cy, polys.cx, pyv, pxv, v0, frame)
        s_a, inner = -polys.area, -inner
    else:
        integral = integrate_polygons(tab, polys.cx, polys.cy, pxv, pyv, v0, frame)
        s_a = polys.area
    return _clamp(tab, (v0 * inner[:, None] + integral) / s_a[:, None])


def _clip_to_texture(texture, polys: _Polygons):
    """Polygons clipped to the texture rectangle (those that leave it), padded to a
    common vertex count, with their clipped areas; also whether any was clipped."""
    cx, cy, pxv, pyv, inner = polys.cx, polys.cy, polys.xv, polys.yv, polys.area
    h, w = texture.height, texture.width
    inside = ((cx + polys.xmin >= 0) & (cx + polys.xmax <= w) & (cy + polys.ymin >= 0) & (cy + polys.ymax <= h))
    cut = np.nonzero(~inside)[0]
    if cut.size == 0:
        return pxv, pyv, inner, False
    cxv, cyv = clip_to_boxes(pxv[cut], pyv[cut], (-cx[cut], w - cx[cut], -cy[cut], h - cy[cut]))
    pxv = np.concatenate([pxv, np.repeat(pxv[:, -1:], cxv.shape[1] - pxv.shape[1], axis=1)],
                         axis=1) if cxv.shape[1] > pxv.shape[1] else pxv.copy()
    pyv = np.concatenate([pyv, np.repeat(pyv[:, -1:], cyv.shape[1] - pyv.shape[1], axis=1)],
                         axis=1) if cyv.shape[1] > pyv.shape[1] else pyv.copy()
    m = cxv.shape[1]
    pxv[cut, :m], pyv[cut, :m] = cxv, cyv
    pxv[cut, m:] = cxv[:, -1:]
    pyv[cut, m:] = cyv[:, -1:]
    inner = inner.copy()
    inner[cut] = signed_area(cxv, cyv)
    return pxv, pyv, inner, True


def average_parallelograms(texture, center, p, q, max_rows: int = DEFAULT_MAX_ROWS) -> np.ndarray:
    """Exact average over parallelograms ``center + s p + t q``, s, t in [-1, 1].

    Parameters
    ----------
    texture : parasat.texture.Texture
    center : ndarray (N, 2)
        Centres in texel units.
    p, q : ndarray (N, 2)
        Half-edge vectors in texel units (for a pixel footprint with Jacobian J in
        texels per pixel: ``p = J[:, :, 0] / 2``, ``q = J[:, :, 1] / 2``).
    max_rows : int
        Under repeat/mirror, footprints crossing more texels than this along both
        axes return the texture mean.

    Returns
    -------
    ndarray (N, C) float64
        Averages clamped into the texel range. Parallelograms with
        ``|p x q| <= DEGENERATE_RATIO (|px| + |qx|)(|py| + |qy|)`` give their
        rank-one limit: the trapezoid-weighted (uniform if p or q is 0) average
        along the segment (:func:`average_segments`); p = q = 0 the point sample.
    """
    center = np.asarray(center, dtype=np.float64)
    p = np.asarray(p, dtype=np.float64)
    q = np.asarray(q, dtype=np.float64)
    n = center.shape[0]
    out = np.empty((n, texture.channels))
    if n == 0:
        return out
    cx, cy = center[:, 0], center[:, 1]
    cross = p[:, 0] * q[:, 1] - p[:, 1] * q[:, 0]
    bbox = (np.abs(p[:, 0]) + np.abs(q[:, 0])) * (np.abs(p[:, 1]) + np.abs(q[:, 1]))
    deg = np.abs(cross) <= DEGENERATE_RATIO * bbox
    if deg.any():
        pd, qd = p[deg], q[deg]
        lp, lq = np.hypot(pd[:, 0], pd[:, 1]), np.hypot(qd[:, 0], qd[:, 1])
        longer = np.where((lq > lp)[:, None], qd, pd)
        ll = np.maximum(lp, lq)
        safe = np.where(ll > 0, ll, 1.0)
        ex, ey = np.where(ll > 0, longer[:, 0] / safe, 1.0), longer[:, 1] / safe
        a = np.abs(pd[:, 0] * ex + pd[:, 1] * ey)
        b = np.abs(qd[:, 0] * ex + qd[:, 1] * ey)
        out[deg] = average_segments(texture, cx[deg], cy[deg], ex, ey, a, b, max_rows)
    good = ~deg
    if good.any():
        pg, qg = p[good], q[good]
        xv, yv = parallelogram_corners(pg, qg)
        out[good] = average_polygons(texture, cx[good], cy[good], xv, yv, max_rows=max_rows,
                                     area=4.0 * cross[good], pq=(pg, qg))
    return out
