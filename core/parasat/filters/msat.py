"""Modified summed-area-table filter (Fan Bo and Wu Huizhong): box minus corner pieces.

The pixel footprint is the parallelogram ``c + J [s, t]``, s, t in [-1/2, 1/2] (texel
units), with half-edge vectors ``p = J[:, 0] / 2``, ``q = J[:, 1] / 2``, area
``S = 4 |p x q|`` and axis-aligned bounding box of half-extents ``ex = |px| + |qx|``,
``ey = |py| + |qy|`` and area ``T = 4 ex ey``. The result is

    (sum over the box - sum over the box outside the parallelogram) / S

where the outside part is covered by axis-aligned rectangles, each one SAT query:

* every parallelogram edge (A -> B, counter-clockwise) cuts off a right triangle with
  axis-aligned legs (right angle at (B.x, A.y) or (A.x, B.y), whichever lies outside).
  It is approximated by a staircase of ``Sub`` strips perpendicular to the leg that lies
  on a box side (anchored there), each strip reaching the hypotenuse at the strip's
  mid-point, so the staircase area equals the triangle area exactly and a constant
  texture is reproduced (to rounding);
* when ``px py`` and ``qx qy`` are non-zero with the same sign, two vertices lie inside
  the box and the rectangles between them and their box corners are subtracted exactly;
  with opposite signs the four triangles are the whole outside; when one product is
  zero two triangles vanish (zero-width strips give exactly 0);
* when both products are zero the parallelogram is its box: the result is computed by
  :func:`parasat.filters.sat.box_mean`, bit for bit the ``sat`` filter.

Adjacent strips share SAT corners: the whole sum is one signed combination
``sum_p sigma_p C(point_p)`` of the cumulative C (box corners +-1, rectangle corners,
staircase corners), evaluated as one gather with a coefficient per SAT entry
(:meth:`parasat.tables.sat.SummedAreaTable.signed_sum`). Along each triangle's anchoring
leg the strips' shared corners cancel (telescoping, coefficient 0) except the two ends,
so a triangle needs ``2 Sub + 2`` points (fewer than the ``3 Sub + 1`` of evaluating
every strip corner once); the two opposite triangles are the point reflections of the
other two. Per footprint: 4 box corners + 4 (2 Sub + 2) staircase points (+ 8 corners of
the two interior-vertex rectangles in the same-sign case), 4 SAT entries each:
``table_reads = 32 Sub + 48`` (``+ 32`` same-sign). Footprints that cross a period
boundary read up to 5 more entries per point from the table's last row/column (the
period terms); ``table_reads`` sees only the Jacobian and does not count those.

Adaptivity: ``Sub = I`` where ``S / T <= k`` (thin or strongly sheared footprints, where
the box is a poor stand-in) and ``Sub = J`` otherwise; ``subdivisions=(I, J)``, ``k``
(the paper's two-level rule).

Error-bounded rule (``tolerance=tau``, beyond the paper): Sub is chosen per footprint so
that the staircase's own error is at most ``tau`` times the texture's value range. A
staircase of Sub mid-point strips over a corner triangle of area A mis-assigns area
A / (2 Sub), half of it gained outside the parallelogram and half lost inside, so the
mean moves by at most ``(sum A) / (4 Sub S)`` of the range. With ``sum A = 4 (|px py| +
|qx qy|)`` this gives ``Sub = ceil((|px py| + |qx qy|) / (4 tau |p x q|))``, rounded up
to one of :data:`BOUNDED_LEVELS` (so few Sub groups are processed) and capped at I
(``subdivisions[0]``); J and k are not used. The bound is worst-case (texture contrast
aligned with the slivers); for real textures the errors of neighbouring slivers largely
cancel, so useful tolerances are far larger than the errors they produce.

Special regimes
---------------
* **Degenerate** (``S <= 1e-9 T``, including S = 0 and point footprints, and slivers
  larger than 2 x 2 texels with ``S <= 1e-7 L^2``, L the longer Jacobian column): box
  minus pieces would cancel catastrophically, so the footprint is treated as its
  rank-one limit, the pixel's uniform measure pushed onto the segment ``c + z d`` (``d``
  the longer Jacobian column, ``z = s + beta t``: trapezoidal density, uniform when one
  column is zero). A segment crossing at most ``MAX_SEGMENT_CUTS`` texel edges is cut
  at every edge and each piece gets its exact probability weight and its texel (the
  exact limit); a longer one is cut into ``max(16, 4 Sub)`` equal pieces, each with
  its exact weight and the mean over its bounding box. A zero Jacobian gives the point
  sample of the texel containing c.
* **Small footprints** (box at most one texel in both axes, not degenerate): the box
  touches at most 2 x 2 texels; the parallelogram is clipped exactly by the texel
  edges inside its box, in coordinates relative to c (no large SAT entries cancel),
  giving the four exact area weights; the result is sum(w t) / sum(w): the exact
  average, also on texel edges and corners, for footprints down to 1e-300.
* Results are clipped into the texture's value range ([min, max], with 0 under clip);
  the clip only removes rounding overshoots.

Defaults
--------
``DEFAULT_SUBDIVISIONS = (16, 8)``, ``DEFAULT_K = 0.5``: the cheapest setting measured
whose RMSE against ``exact`` is well under one 8-bit display step; the tuning table,
the command that produced it and its readings are in ``docs/msat-tuning.md``.
"""
from __future__ import annotations

import numpy as np

from ..polygons import CORNER_S, CORNER_T, clip_half_plane, parallelogram_corners, signed_area
from ..tables.sat import sat_for
from ..wrap import fetch, floor_index
from . import sat as _sat
from .options import Option, check_options

TABLES = ("sat",)

DEFAULT_SUBDIVISIONS = (16, 8)
DEFAULT_K = 0.5

#: Below this S/T the footprint is treated as its segment (rank-one) limit.
DEGENERATE_RATIO = 1e-9

#: Footprints larger than 2 x 2 texels whose width/length ratio S / L^2 (L the longer
#: Jacobian column) is below this are also treated as their segment limit: the
#: segment is then within ~2e-7 of the footprint average, while box minus pieces would
#: divide the table's absolute rounding by S.
THIN_RATIO = 1e-7

#: Jacobian entries at most this fraction of their footprint's largest entry are set to 0
#: before the regime is chosen (:func:`snap_rounding_noise`). The staircase's anchoring
#: leg, the same-sign rectangles and the axis-aligned case are chosen by the signs of
#: ``px py`` and ``qx qy``, so msat is discontinuous where one of them changes sign, by
#: up to its staircase bound (0.13 of the range on the checker plane's far rows). A
#: structurally zero entry (a ground plane seen without yaw: dv/dx = 0) computes as 0 on
#: one CPU and as +-1e-16 of the footprint on another; below this ratio the entry is
#: rounding noise, and treating it as 0 makes the result the same on every machine.
ROUNDING_NOISE_RATIO = 1e-12

#: Segments crossing at most this many texel edges are cut exactly at every edge.
MAX_SEGMENT_CUTS = 4096

#: Largest accepted subdivision count.
MAX_SUBDIVISIONS = 256

#: Sub values the error-bounded rule rounds up to.
BOUNDED_LEVELS = (1, 2, 3, 4, 6, 8, 12, 16, 24, 32, 48, 64, 96, 128, 192, 256)

#: Corner points evaluated per sub-chunk (bounds temporary memory).
_POINTS_PER_CHUNK = 1 << 15

#: Below this many general footprints in one call, they are evaluated as one group: every
#: Sub at once (staircase points padded to the largest Sub with zero coefficients), the
#: interior-vertex rectangles everywhere (zero-width where not needed) and the wrap
#: handled per row. Small calls (the edge pass's fragments) are dominated by the fixed
#: cost per group; large ones by the table reads, which the groups per Sub keep minimal.
_MERGE_GROUPS_BELOW = 1024

OPTIONS = (
    Option("subdivisions", DEFAULT_SUBDIVISIONS, "int_pair", 1, MAX_SUBDIVISIONS,
           help="(I, J): strips per corner triangle where S/T <= k and elsewhere"),
    Option("k", DEFAULT_K, "float", 0.0, 1.0, help="threshold on S/T selecting I"),
    Option("tolerance", None, "optional_float", 1e-6, 1.0,
           help="bound on the staircase error as a fraction of the texture's value range; "
                "None: the two-level rule"),
)

_RECT = np.array([1.0, -1.0, -1.0, 1.0])
_BOX_X = np.array([1.0, -1.0, 1.0, -1.0])
_BOX_Y = np.array([1.0, 1.0, -1.0, -1.0])


def bounded_subdivisions(jacobian, tolerance: float, max_subdivisions: int) -> np.ndarray:
    """Per-footprint Sub of the error-bounded rule (see the module docstring), int64 (N,).

    Parameters
    ----------
    jacobian : ndarray (N, 2, 2), texel units per pixel.
    tolerance : float, bound on the staircase error as a fraction of the value range.
    max_subdivisions : int, the cap (I).

    Returns
    -------
    ndarray (N,) of values from :data:`BOUNDED_LEVELS` (and the cap), in [1, max_subdivisions].
    Degenerate footprints (|p x q| = 0) get the cap.
    """
    jac = np.asarray(jacobian, dtype=np.float64)
    p = 0.5 * jac[:, :, 0]
    q = 0.5 * jac[:, :, 1]
    cross = np.abs(p[:, 0] * q[:, 1] - p[:, 1] * q[:, 0])
    tri = np.abs(p[:, 0] * p[:, 1]) + np.abs(q[:, 0] * q[:, 1])
    with np.errstate(divide="ignore", invalid="ignore"):
        need = np.where(cross > 0, tri / (4.0 * tolerance * np.where(cross > 0, cross, 1.0)), np.inf)
    levels = np.array(BOUNDED_LEVELS + (np.inf,), dtype=np.float64)
    idx = np.searchsorted(levels, np.maximum(np.ceil(np.minimum(need, 1e9)), 1.0), side="left")
    sub = np.minimum(levels[np.minimum(idx, len(levels) - 1)], float(max_subdivisions))
    return sub.astype(np.int64)


def snap_rounding_noise(jacobian) -> np.ndarray:
    """Jacobians with rounding-noise entries set to exactly 0 (float64 (N, 2, 2), a copy).

    Parameters
    ----------
    jacobian : ndarray (N, 2, 2), texel units per pixel.

    Returns
    -------
    ndarray (N, 2, 2)
        Each entry whose magnitude is at most :data:`ROUNDING_NOISE_RATIO` times the
        largest magnitude in its footprint's Jacobian is replaced by 0; all others are
        unchanged. The
        footprint moves by at most 1e-12 of its own size, far below the staircase's
        error, while the regime (which signs are zero) no longer depends on rounding.
    """
    jac = np.array(jacobian, dtype=np.float64)
    scale = np.abs(jac).reshape(jac.shape[0], 4).max(axis=1)
    jac[np.abs(jac) <= ROUNDING_NOISE_RATIO * scale[:, None, None]] = 0.0
    return jac


def _classify(jac):
    """Per-footprint quantities: p, q (CCW), ex, ey, S, T and the regime masks."""
    p = 0.5 * jac[:, :, 0]
    q = 0.5 * jac[:, :, 1]
    det = p[:, 0] * q[:, 1] - p[:, 1] * q[:, 0]
    swap = det < 0
    p2 = np.where(swap[:, None], q, p)
    q2 = np.where(swap[:, None], p, q)
    ex, ey = _sat.box_half_extents(jac)
    s_area = 4.0 * np.abs(det)
    t_area = 4.0 * ex * ey
    axis = (p[:, 0] * p[:, 1] == 0) & (q[:, 0] * q[:, 1] == 0) & (s_area > 0)
    box_small = (2 * ex <= 1.0) & (2 * ey <= 1.0)
    # Outside 2 x 2 texels the box-minus-pieces sum has an absolute rounding error of
    # ~eps * |table entries|, whatever T is: a long sliver (thin box, tiny S) must go to
    # the segment limit even when S/T is not small (S/L^2 is its width/length ratio).
    long2 = 4.0 * np.maximum((p * p).sum(axis=1), (q * q).sum(axis=1))
    sliver = ~box_small & ~(s_area > THIN_RATIO * long2)
    degen = ~axis & (~(s_area > DEGENERATE_RATIO * t_area) | sliver)
    small = ~axis & ~degen & box_small
    general = ~axis & ~degen & ~small
    return p2, q2, ex, ey, s_area, t_area, axis, degen, small, general


def _edge_params(p, q, rects):
    """Per-footprint staircase and rectangle parameters (computed once per group).

    Returns ``(ra, rb, length, height, along_x, sgn, rect)``: for triangles 0 and 1
    (triangles 2 and 3 are their point reflections through the centre) the right-angle
    corner in (along the anchoring leg, across) coordinates, the leg length, the
    height, whether the anchoring leg is horizontal and the staircase sign, all (n, 2);
    ``rect`` is None or ``(kx, ky, vx, vy, sign)`` (n, 2) for the two interior-vertex
    rectangles (box corner k, interior vertex v; zero width outside the same-sign case).
    """
    n = p.shape[0]
    px, py, qx, qy = p[:, 0], p[:, 1], q[:, 0], q[:, 1]
    vx, vy = parallelogram_corners(p, q)  # (n, 4) vertices
    spq = (CORNER_S * CORNER_T)[None, :]
    y_ext = spq * (py * qy)[:, None] >= 0  # vertex is extreme in y (on a box side)
    nxt = [1, 2, 3, 0]
    bx_, by_ = vx[:, nxt], vy[:, nxt]
    prod = np.stack([px * py, qx * qy, px * py, qx * qy], axis=1)
    pos = prod > 0
    rx = np.where(pos, bx_, vx)  # right-angle corner of edge e's triangle
    ry = np.where(pos, vy, by_)
    along_x = np.where(pos, y_ext, y_ext[:, nxt])  # horizontal leg on a box side
    e_is_a = pos == along_x
    exx = np.where(e_is_a, vx, bx_)
    exy = np.where(e_is_a, vy, by_)
    fxx = np.where(e_is_a, bx_, vx)
    fxy = np.where(e_is_a, by_, vy)
    ra = np.where(along_x, rx, ry)
    rb = np.where(along_x, ry, rx)
    length = np.where(along_x, exx, exy) - ra
    height = np.where(along_x, fxy, fxx) - rb
    ra, rb, length, height, along_x = ra[:, :2], rb[:, :2], length[:, :2], height[:, :2], along_x[:, :2]
    sgn = np.sign(length) * np.sign(height)
    rect = None
    if rects:
        same = (px * py) * (qx * qy) > 0
        v0 = np.where(px * qx < 0, 0, 1)
        vs = np.stack([v0, v0 + 2], axis=1)  # the two interior vertices
        rows = np.arange(n)[:, None]
        vxr, vyr = vx[rows, vs], vy[rows, vs]
        ia, ib = (vs + 3) % 4, (vs + 1) % 4
        pp = (px * py > 0)[:, None]
        kx = np.where(pp, vx[rows, ib], vx[rows, ia])  # box corner of the rectangle
        ky = np.where(pp, vy[rows, ia], vy[rows, ib])
        kx = np.where(same[:, None], kx, vxr)
        ky = np.where(same[:, None], ky, vyr)
        rect = (kx, ky, vxr, vyr, -(np.sign(kx - vxr) * np.sign(ky - vyr)))
    return ra, rb, length, height, along_x, sgn, rect


def _patterns(sub):
    """Along-leg and across fractions of a staircase's 2 Sub + 2 points, and their signs.

    Points: the leg's two ends, then the strips' top corners at the strip starts and at
    the strip ends (shared corners on the leg telescope away).
    """
    frac = np.arange(sub + 1) / sub
    lam = (np.arange(sub) + 0.5) / sub
    ua = np.concatenate([[0.0, 1.0], frac[:-1], frac[1:]])
    ub = np.concatenate([[0.0, 0.0], 1.0 - lam, 1.0 - lam])
    pattern = np.concatenate([[-1.0, 1.0], np.ones(sub), -np.ones(sub)])
    return ua, ub, pattern


def _points(params, ex, ey, cx, cy, sub, rects, patterns=None):
    """Absolute points and signed coefficients of ``box - rectangles - staircases``.

    ``sum_p sigma_p C(X_p, Y_p)`` with C a cumulative function. Per footprint: 4 box
    corners; per triangle the two ends of the anchoring leg and the 2 Sub staircase
    top corners (triangles 2, 3 are the reflections ``c - d`` of triangles 0, 1, with
    the same signs); with ``rects`` the 8 corners of the two interior-vertex
    rectangles. Returns ``X, Y, sigma`` of shape (n, P), P = 4 + 4 (2 Sub + 2) (+ 8);
    every point is ``c + d`` with ``d`` the offset from the centre, added once.
    """
    ra, rb, length, height, along_x, sgn, rect = params
    n = ex.shape[0]
    m = 2 * sub + 2
    npts = _npoints(sub, rects)
    ua, ub, pattern = _patterns(sub) if patterns is None else patterns
    X = np.empty((n, npts))
    Y = np.empty((n, npts))
    sg = np.empty((n, npts))
    cx2, cy2 = cx[:, None], cy[:, None]
    np.multiply(ex[:, None], _BOX_X, out=X[:, :4])
    X[:, :4] += cx2
    np.multiply(ey[:, None], _BOX_Y, out=Y[:, :4])
    Y[:, :4] += cy2
    sg[:, :4] = _RECT
    # offsets along x and y: base + ua * (leg length) + ub * (height), with the unused
    # term multiplied by exactly 0 (so the values equal the plain two-term sums)
    zero = np.zeros_like(length)
    bx = np.where(along_x, ra, rb)[..., None]
    by = np.where(along_x, rb, ra)[..., None]
    lx = np.where(along_x, length, zero)[..., None]
    hx = np.where(along_x, zero, height)[..., None]
    ly = np.where(along_x, zero, length)[..., None]
    hy = np.where(along_x, height, zero)[..., None]
    d = np.empty((n, 2, m))
    tmp = np.empty((n, 2, m))
    for dst, c2, base, lv, hv in ((X, cx2, bx, lx, hx), (Y, cy2, by, ly, hy)):
        np.multiply(ua, lv, out=d)
        d += base
        np.multiply(ub, hv, out=tmp)
        d += tmp
        dflat = d.reshape(n, 2 * m)
        np.add(c2, dflat, out=dst[:, 4:4 + 2 * m])
        np.subtract(c2, dflat, out=dst[:, 4 + 2 * m:4 + 4 * m])
    np.multiply(sgn[..., None], pattern, out=sg[:, 4:4 + 2 * m].reshape(n, 2, m))
    sg[:, 4 + 2 * m:4 + 4 * m] = sg[:, 4:4 + 2 * m]
    if rects:
        kx, ky, vxr, vyr, sign_rect = rect
        o = 4 + 4 * m
        X[:, o:].reshape(n, 2, 4)[:] = np.stack([kx, vxr, kx, vxr], axis=2)
        X[:, o:] += cx2
        Y[:, o:].reshape(n, 2, 4)[:] = np.stack([ky, ky, vyr, vyr], axis=2)
        Y[:, o:] += cy2
        sg[:, o:].reshape(n, 2, 4)[:] = sign_rect[:, :, None] * _RECT
    return X, Y, sg


def _mixed_patterns(subs, top):
    """:func:`_patterns` of each footprint's Sub (*subs*, (n,)) padded to Sub = *top*:
    ``ua, ub, pattern`` of shape (n, 1, 2 top + 2), padding points at the leg's start
    with coefficient 0 (the values of each footprint's own points are those of
    :func:`_patterns`)."""
    n = subs.size
    k = np.arange(top)[None, :]
    s = subs[:, None].astype(np.float64)
    used = k < subs[:, None]
    ua = np.zeros((n, 2 * top + 2))
    ub = np.zeros((n, 2 * top + 2))
    pattern = np.zeros((n, 2 * top + 2))
    ua[:, 1] = 1.0
    pattern[:, 0], pattern[:, 1] = -1.0, 1.0
    ua[:, 2:2 + top] = np.where(used, k / s, 0.0)
    ua[:, 2 + top:] = np.where(used, (k + 1) / s, 0.0)
    lam = np.where(used, 1.0 - (k + 0.5) / s, 0.0)
    ub[:, 2:2 + top] = lam
    ub[:, 2 + top:] = lam
    pattern[:, 2:2 + top] = used
    pattern[:, 2 + top:] = -1.0 * used
    return ua[:, None, :], ub[:, None, :], pattern[:, None, :]


def _general_merged(sat, center, shape, subs, gsel, out):
    """msat on the general footprints *gsel* as one group (see :data:`_MERGE_GROUPS_BELOW`);
    *shape* = ``(p, q, ex, ey, s_area)`` of every footprint, results into *out*."""
    p, q, ex, ey, s_area = shape
    top = int(subs[gsel].max())
    step = max(1, _POINTS_PER_CHUNK // _npoints(top, True))
    for start in range(0, gsel.size, step):
        idx = gsel[start:start + step]
        params = _edge_params(p[idx], q[idx], True)
        out[idx] = _general(sat, center[idx], (ex[idx], ey[idx], s_area[idx]), top, True, params,
                            patterns=_mixed_patterns(subs[idx], top))


def _npoints(sub, rects):
    return 4 + 4 * (2 * sub + 2) + (8 if rects else 0)


def _general(sat, center, box, sub, rects, params, patterns=None):
    """msat on footprints whose box exceeds a texel (SAT cumulative at every point);
    *box* = ``(ex, ey, s_area)``: half-extents of their boxes and their areas.

    ``params`` are these footprints' :func:`_edge_params`; *patterns*: per-footprint
    staircases (:func:`_mixed_patterns`, padded to *sub*) instead of one Sub.
    """
    ex, ey, s_area = box
    cx = center[:, 0] + sat.shift_for(center[:, 0] - ex, center[:, 0] + ex, 0)
    cy = center[:, 1] + sat.shift_for(center[:, 1] - ey, center[:, 1] + ey, 1)
    dx, dy, sig = _points(params, ex, ey, cx, cy, sub, rects, patterns)
    # every point lies in the footprint's box (up to rounding, which the table's
    # bilinear lookup tolerates): the box decides whether the wrap decomposition is needed
    w, h = sat.width, sat.height
    inside = (cx - ex >= 0) & (cx + ex <= w) & (cy - ey >= 0) & (cy + ey <= h)
    tot = sat.signed_sum(dx, dy, sig, inside=inside)
    if sat.wrap == "clip":
        w, h = sat.width, sat.height
        cov = ((np.clip(dx, 0, w) - np.clip(cx, 0, w)[:, None])
               * (np.clip(dy, 0, h) - np.clip(cy, 0, h)[:, None]))
        covsum = np.einsum("np,np->n", sig, cov)
        return (tot + covsum[:, None] * sat.offset) / s_area[:, None]
    tot /= s_area[:, None]
    tot += sat.offset
    return tot


def _area(poly):
    """Unsigned areas of polygons (n, K, 2)."""
    return np.abs(signed_area(poly[..., 0], poly[..., 1]))


def _small(texture, center, p, q, ex, ey):
    """Exact average over footprints inside 2 x 2 texels, in centre-relative coordinates.

    The parallelogram is clipped by the (at most one) vertical and one horizontal
    texel edge inside its box, so the four texels get their exact area shares (no
    staircase). Returns (values (n, C), weight sums (n,)).
    """
    cx, cy = center[:, 0], center[:, 1]
    jlo = np.floor(cx - ex)
    ilo = np.floor(cy - ey)
    xb = (jlo + 1.0) - cx  # texel edges relative to the centre (exact near it)
    yb = (ilo + 1.0) - cy
    poly = np.stack(parallelogram_corners(p, q), axis=2)
    a_all = _area(poly)
    left = clip_half_plane(poly, 0, xb)
    a_x = _area(left)
    a_y = _area(clip_half_plane(poly, 1, yb))
    a_xy = _area(clip_half_plane(left, 1, yb))
    wts = np.maximum(np.stack([a_xy, a_y - a_xy, a_x - a_xy, a_all - a_x - a_y + a_xy], axis=1), 0.0)
    rows = floor_index(ilo)[:, None] + np.array([0, 0, 1, 1])
    cols = floor_index(jlo)[:, None] + np.array([0, 1, 0, 1])
    vals = fetch(texture.pixels, texture.wrap, rows, cols)  # (n, 4, C)
    wsum = wts.sum(axis=1)
    safe = np.where(wsum > 0, wsum, 1.0)
    return np.einsum("nk,nkc->nc", wts, vals) / safe[:, None], wsum


def _trapezoid_cdf(z, b):
    """CDF of s + beta t, s, t ~ U[-1/2, 1/2], with b = |beta| / 2 in [0, 1/2]."""
    def ramp(u):
        return np.where(u < -0.5, 0.0, np.where(u > 0.5, u, 0.5 * (u + 0.5) ** 2))
    tiny = b < 1e-7
    bs = np.where(tiny, 1.0, b)
    smooth = (ramp(z + bs) - ramp(z - bs)) / (2.0 * bs)
    return np.where(tiny, np.clip(z + 0.5, 0.0, 1.0), np.clip(smooth, 0.0, 1.0))


def segment_mean(sat, center, jac, pieces, texture=None, max_cuts=MAX_SEGMENT_CUTS):
    """Rank-one limit of the footprint average (texel units), see the module docstring.

    Parameters
    ----------
    sat : SummedAreaTable
    center : ndarray (n, 2)
    jac : ndarray (n, 2, 2)
        Texel units per pixel; its columns are (nearly) parallel.
    pieces : int
        Equal pieces the segment is cut into when it is not cut exactly.
    texture : Texture, optional
        When given, segments crossing at most ``max_cuts`` texel edges are cut at every
        edge and each piece gets its exact trapezoid weight and its texel: the exact
        limit. Longer segments use the ``pieces`` equal pieces.

    Returns
    -------
    ndarray (n, C)
    """
    if texture is not None:
        vals, ok = _segment_exact(texture, center, jac, max_cuts)
        if not ok.all():
            rest = ~ok
            vals[rest] = segment_mean(sat, center[rest], jac[rest], pieces)
        return vals
    d, b, half = _segment_axis(jac)
    zs = half[:, None] * np.linspace(-1.0, 1.0, pieces + 1)[None, :]  # (n, pieces+1)
    cdf = _trapezoid_cdf(zs, b[:, None])
    wts = np.diff(cdf, axis=1)
    x = center[:, 0:1] + zs * d[:, 0:1]
    y = center[:, 1:2] + zs * d[:, 1:2]
    means = sat.rect_mean(x[:, :-1], y[:, :-1], x[:, 1:], y[:, 1:])  # (n, pieces, C)
    tot = wts.sum(axis=1)
    return np.einsum("nk,nkc->nc", wts, means) / np.where(tot > 0, tot, 1.0)[:, None]


def _segment_axis(jac):
    """The segment a (near) rank-one footprint collapses to.

    Returns ``d`` (n, 2), the longer Jacobian column (the segment runs from
    ``c - half d`` to ``c + half d``), ``b`` (n,), half the other column's projection on
    ``d`` in units of ``|d|`` (capped at 1/2), which turns the uniform weight along the
    segment into a trapezoid, and ``half = 1/2 + b``.
    """
    j0, j1 = jac[:, :, 0], jac[:, :, 1]
    n0 = np.einsum("ni,ni->n", j0, j0)
    n1 = np.einsum("ni,ni->n", j1, j1)
    first = n0 >= n1
    d = np.where(first[:, None], j0, j1)
    e = np.where(first[:, None], j1, j0)
    dd = np.maximum(n0, n1)
    beta = np.where(dd > 0, np.einsum("ni,ni->n", e, d) / np.where(dd > 0, dd, 1.0), 0.0)
    b = np.minimum(0.5 * np.abs(beta), 0.5)
    return d, b, 0.5 + b


def _segment_exact(texture, center, jac, max_cuts):
    """Segment limit cut at every texel edge; returns (values, ok) with ok False where
    the segment crosses more than ``max_cuts`` edges (those values are unset)."""
    d, b, half = _segment_axis(jac)
    out = np.empty((center.shape[0], texture.channels))
    first_line, count = [], []
    for ax in (0, 1):
        ext = half * np.abs(d[:, ax])
        lo = np.ceil(center[:, ax] - ext)
        cnt = np.where(d[:, ax] != 0, np.maximum(np.floor(center[:, ax] + ext) - lo + 1, 0), 0)
        first_line.append(lo)
        count.append(cnt)
    ok = count[0] + count[1] <= max_cuts
    sel = np.flatnonzero(ok)
    if sel.size == 0:
        return out, ok
    k = int((count[0] + count[1])[sel].max())
    hs = half[sel, None]
    zs = np.empty((sel.size, k + 2))
    zs[:, 0] = -half[sel]
    zs[:, 1:] = hs
    col = np.arange(k)[None, :]
    start = np.zeros((sel.size, 1))
    for ax in (0, 1):
        cnt = count[ax][sel][:, None]
        m = (col >= start) & (col < start + cnt)
        dax = d[sel, ax][:, None]
        # A (sub)normal-tiny dax overflows z to +-inf, which the clip below maps to the
        # segment's end: the intended limit, so the overflow is not worth a warning.
        with np.errstate(over="ignore"):
            z = (first_line[ax][sel][:, None] + (col - start) - center[sel, ax][:, None]) / np.where(dax != 0, dax, 1.0)
        zs[:, 1:-1] = np.where(m, np.clip(z, -hs, hs), zs[:, 1:-1])
        start = start + cnt
    zs.sort(axis=1)
    mid = 0.5 * (zs[:, :-1] + zs[:, 1:])
    x = center[sel, 0:1] + mid * d[sel, 0:1]
    y = center[sel, 1:2] + mid * d[sel, 1:2]
    vals = fetch(texture.pixels, texture.wrap, floor_index(y), floor_index(x))
    wts = np.diff(_trapezoid_cdf(zs, b[sel, None]), axis=1)
    tot = wts.sum(axis=1)
    out[sel] = np.einsum("nk,nkc->nc", wts, vals) / np.where(tot > 0, tot, 1.0)[:, None]
    return out, ok


def _segment_pieces(sub):
    return max(16, 4 * sub)


def filter_texels(texture, center, jacobian, **options):
    """Modified-SAT average over each footprint parallelogram.

    Parameters
    ----------
    texture, center, jacobian : Texture, ndarray (N, 2), ndarray (N, 2, 2)
        In texel units; the Jacobian's columns span the parallelogram averaged.
        (The signature of every filter: see :mod:`parasat.filters`.)
    **options
        See :data:`OPTIONS`. ``subdivisions`` (I, J), integers in [1, 256], default
        (16, 8): strips per corner triangle where ``S/T <= k`` and elsewhere; ``k`` in
        [0, 1], default 0.5: the threshold on S/T selecting I; ``tolerance`` in
        [1e-6, 1] or None (default): None is the two-level rule (I, J, k), a number
        the error-bounded rule, Sub per footprint from :func:`bounded_subdivisions`
        with cap I (J and k unused).

    Returns
    -------
    ndarray (N, C) float64

    Raises
    ------
    OptionValueError, UnknownOptionError
        On invalid or unknown options (see :mod:`parasat.filters.options`).
    """
    i_sub, j_sub, kf, tol = _rule(options)
    center = np.asarray(center, dtype=np.float64)
    jac = snap_rounding_noise(jacobian)
    sat = sat_for(texture)
    n = center.shape[0]
    out = np.empty((n, texture.channels))
    p, q, ex, ey, s_area, t_area, axis, degen, small, general = _classify(jac)
    if axis.any():
        out[axis] = _sat.box_mean(sat, center[axis], ex[axis], ey[axis], texture)
    subs = _subs(jac, s_area, t_area, i_sub, j_sub, kf, tol)
    gsel = np.flatnonzero(general)
    if 0 < gsel.size < _MERGE_GROUPS_BELOW:
        _general_merged(sat, center, (p, q, ex, ey, s_area), subs, gsel, out)
        groups = (("small", small, True),)
    else:
        groups = _general_groups(sat, center, p, q, ex, ey, general) + (("small", small, True),)
    for sub in sorted(set(np.unique(subs).tolist())):
        for kind, mask, rects in groups:
            sel = np.flatnonzero(mask & (subs == sub))
            if sel.size == 0:
                continue
            if kind == "general":
                _general_chunks(sat, center, (p, q, ex, ey, s_area), (sel, sub, rects), out)
            else:  # a zero weight sum cannot happen for S > 1e-9 T; be safe, never NaN
                degen[_small_chunks(texture, center, (p, q, ex, ey), (sel, sub, rects), out)] = True
        dsel = np.flatnonzero(degen & (subs == sub))
        if dsel.size:
            _segment_chunks(sat, texture, center, jac, (dsel, sub), out)
    return sat.clip_range(out)


def _general_groups(sat, center, p, q, ex, ey, general):
    """The general footprints in four groups ``("general", mask, rects)``: whether the
    corner triangles are rectangles (p and q in the same quadrant pair) and whether the
    (shifted) box lies in the texture rectangle, which skips the wrap decomposition:
    grouping them apart keeps every chunk on one path (no splitting)."""
    same = (p[:, 0] * p[:, 1]) * (q[:, 0] * q[:, 1]) > 0
    cxs = center[:, 0] + sat.shift_for(center[:, 0] - ex, center[:, 0] + ex, 0)
    cys = center[:, 1] + sat.shift_for(center[:, 1] - ey, center[:, 1] + ey, 1)
    inside = (cxs - ex >= 0) & (cxs + ex <= sat.width) & (cys - ey >= 0) & (cys + ey <= sat.height)
    return (("general", general & same & inside, True), ("general", general & same & ~inside, True),
            ("general", general & ~same & inside, False), ("general", general & ~same & ~inside, False))


def _general_chunks(sat, center, shape, group, out) -> None:
    """:func:`_general` on footprints ``group = (sel, sub, rects)`` in chunks of at most
    :data:`_POINTS_PER_CHUNK` points, into ``out[sel]``; ``shape = (p, q, ex, ey, s_area)``."""
    p, q, ex, ey, s_area = shape
    sel, sub, rects = group
    step = max(1, _POINTS_PER_CHUNK // _npoints(sub, rects))
    params = _edge_params(p[sel], q[sel], rects)
    for start in range(0, sel.size, step):
        idx = sel[start:start + step]
        part = tuple(None if a is None else (tuple(b[start:start + step] for b in a)
                                             if isinstance(a, tuple) else a[start:start + step])
                     for a in params)
        out[idx] = _general(sat, center[idx], (ex[idx], ey[idx], s_area[idx]), sub, rects, part)


def _small_chunks(texture, center, shape, group, out) -> np.ndarray:
    """:func:`_small` on footprints ``group = (sel, sub, rects)`` in chunks, into
    ``out[sel]``; ``shape = (p, q, ex, ey)``. Returns the footprints whose weights summed
    to zero (to be treated as degenerate)."""
    p, q, ex, ey = shape
    sel, sub, rects = group
    step = max(1, _POINTS_PER_CHUNK // _npoints(sub, rects))
    bad_all = []
    for start in range(0, sel.size, step):
        idx = sel[start:start + step]
        vals, wsum = _small(texture, center[idx], p[idx], q[idx], ex[idx], ey[idx])
        out[idx] = vals
        bad_all.append(idx[~(wsum > 0)])
    return np.concatenate(bad_all)


def _segment_chunks(sat, texture, center, jac, group, out) -> None:
    """:func:`segment_mean` on the degenerate footprints ``group = (dsel, sub)`` in chunks,
    into ``out[dsel]``."""
    dsel, sub = group
    pieces = _segment_pieces(sub)
    step = max(1, _POINTS_PER_CHUNK // (4 * pieces))
    for start in range(0, dsel.size, step):
        idx = dsel[start:start + step]
        out[idx] = segment_mean(sat, center[idx], jac[idx], pieces, texture=texture)


def _subs(jac, s_area, t_area, i_sub, j_sub, kf, tol):
    if tol is None:
        return np.where(s_area <= kf * t_area, i_sub, j_sub)
    return bounded_subdivisions(jac, tol, i_sub)


def _rule(options):
    """``(I, J, k, tolerance)`` from validated options."""
    opts = check_options("msat", OPTIONS, options)
    (i_sub, j_sub), kf, tol = opts["subdivisions"], opts["k"], opts["tolerance"]
    return i_sub, j_sub, kf, tol


def table_reads(jacobian_texels, **options) -> np.ndarray:
    """Texture-table entries read per footprint (float64 array (N,)).

    General footprints: ``32 Sub + 48`` SAT entries, ``+ 32`` when the two interior
    rectangles exist; axis-aligned: as :func:`parasat.filters.sat.table_reads`; small
    (inside 2 x 2 texels): 4 texels; degenerate: one texel per piece of a segment cut
    at its texel edges (at most ``MAX_SEGMENT_CUTS``), else as ``sat`` per equal piece
    (``max(16, 4 Sub)`` pieces). Period-boundary margin reads are not counted.
    """
    i_sub, j_sub, kf, tol = _rule(options)
    jac = snap_rounding_noise(jacobian_texels)
    p, q, ex, ey, s_area, t_area, axis, degen, small, general = _classify(jac)
    subs = _subs(jac, s_area, t_area, i_sub, j_sub, kf, tol).astype(np.float64)
    same = (p[:, 0] * p[:, 1]) * (q[:, 0] * q[:, 1]) > 0
    reads = np.where(general, 32.0 * subs + 48.0 + 32.0 * same, 0.0)
    reads = np.where(axis, _sat.table_reads(jac), reads)
    reads = np.where(small, 4.0, reads)
    a = np.abs(jac)
    cuts = np.floor(a[:, 0, 0] + a[:, 0, 1]) + np.floor(a[:, 1, 0] + a[:, 1, 1]) + 2.0  # edges crossed, at most
    seg = np.where(cuts <= MAX_SEGMENT_CUTS, cuts + 1.0, 16.0 * np.maximum(16.0, 4.0 * subs))
    reads = np.where(degen, seg, reads)
    return reads
