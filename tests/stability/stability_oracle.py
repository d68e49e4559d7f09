"""Brute-force reference answers for the numerical-stability suite.

Everything here is written independently of ``parasat``'s filters, straight from the
conventions in :mod:`parasat.texture`:

* texel (i, j) (row i, column j) covers x in [j, j+1), y in [i, i+1) in texel units
  (x = u W, y = v H); the box filters integrate this piecewise-constant texture;
* wraps: ``repeat`` (period W), ``extend`` (edge texel), ``clip`` (0 outside),
  ``mirror`` (period 2W, reflected on odd periods);
* a footprint with centre ``c`` and Jacobian ``J`` (texel units) is the parallelogram
  ``c + J @ [s, t]``, s, t in [-1/2, 1/2].

The oracles are deliberately slow and simple (clip every texel cell the footprint
touches, sum exact areas); :mod:`test_stability_oracle` checks them against dense
sampling so the suite does not rest on an unchecked reference.
"""
from __future__ import annotations

import math
from fractions import Fraction

import numpy as np

# --------------------------------------------------------------------------- wraps


def wrap_index(i, n, wrap):
    """Map integer texel indices (any range) to ``(index in [0, n), valid mask)``.

    ``valid`` is False only for ``clip`` outside the texture (the value there is 0).
    """
    i = np.asarray(i, dtype=np.int64)
    valid = np.ones(i.shape, dtype=bool)
    if wrap == "repeat":
        return np.mod(i, n), valid
    if wrap == "extend":
        return np.clip(i, 0, n - 1), valid
    if wrap == "clip":
        valid = (i >= 0) & (i < n)
        return np.clip(i, 0, n - 1), valid
    if wrap == "mirror":
        m = np.mod(i, 2 * n)
        return np.where(m < n, m, 2 * n - 1 - m), valid
    raise ValueError(wrap)


def texel_values(pixels, wrap, rows, cols):
    """Values (M, C) of the wrapped piecewise-constant texture at integer cells."""
    pixels = np.asarray(pixels, dtype=np.float64)
    if pixels.ndim == 2:
        pixels = pixels[:, :, None]
    h, w, _ = pixels.shape
    r, vr = wrap_index(rows, h, wrap)
    c, vc = wrap_index(cols, w, wrap)
    vals = pixels[r, c]
    return np.where((vr & vc)[..., None], vals, 0.0)


# ------------------------------------------------------------------ point samples


def point_sample(pixels, wrap, center):
    """Nearest-texel (piecewise-constant) value at centres (N, 2) in texel units."""
    center = np.asarray(center, dtype=np.float64)
    cols = np.floor(center[:, 0]).astype(np.int64)
    rows = np.floor(center[:, 1]).astype(np.int64)
    return texel_values(pixels, wrap, rows, cols)


def bilinear_sample(pixels, wrap, center):
    """Bilinear interpolation of the texel-centre samples of the wrapped texture.

    Texel (i, j) is a sample at (j + 0.5, i + 0.5); ``clip`` samples outside are 0.
    """
    center = np.asarray(center, dtype=np.float64)
    x = center[:, 0] - 0.5
    y = center[:, 1] - 0.5
    j0 = np.floor(x).astype(np.int64)
    i0 = np.floor(y).astype(np.int64)
    fx = (x - j0)[:, None]
    fy = (y - i0)[:, None]
    t00 = texel_values(pixels, wrap, i0, j0)
    t01 = texel_values(pixels, wrap, i0, j0 + 1)
    t10 = texel_values(pixels, wrap, i0 + 1, j0)
    t11 = texel_values(pixels, wrap, i0 + 1, j0 + 1)
    return (1 - fy) * ((1 - fx) * t00 + fx * t01) + fy * ((1 - fx) * t10 + fx * t11)


# ------------------------------------------------------------- rectangle averages


def _axis_weights(a, b, n, wrap):
    """Wrapped overlap weights (n,) of the interval [a, b] (texel units) with each texel.

    Exact for any interval length: whole periods are counted, only the two ends are
    fractional, so intervals of 1e12 periods lose no precision. Under ``clip`` the
    part outside the texture gets no texel (its value is 0); under ``extend`` it is
    credited to the edge texels.
    """
    j = np.arange(n, dtype=np.float64)
    if not b > a:
        # zero-width interval (in float64): the point limit, the texel containing a
        idx, valid = wrap_index(np.array([math.floor(a)]), n, wrap)
        w = np.zeros(n)
        w[idx[0]] = 1.0 if valid[0] else 0.0
        return w
    if wrap in ("repeat", "mirror"):
        period = n if wrap == "repeat" else 2 * n
        ka, kb = math.floor(a / period), math.floor(b / period)
        ra, rb = a - ka * period, b - kb * period   # exact: whole periods removed
        cells = [j] if wrap == "repeat" else [j, 2 * n - 1 - j]
        w = np.zeros(n)
        for lo in cells:
            w += (kb - ka) + (np.clip(rb - lo, 0.0, 1.0) - np.clip(ra - lo, 0.0, 1.0))
        return w
    w = np.clip(np.minimum(j + 1, b) - np.maximum(j, a), 0.0, None)
    if wrap == "extend":
        w[0] += max(0.0, min(b, 0.0) - a)
        w[-1] += max(0.0, b - max(a, float(n)))
    return w


def rect_average(pixels, wrap, x0, x1, y0, y1):
    """Exact average of the wrapped piecewise-constant texture over one rectangle.

    Corners in texel units; ``x0 <= x1`` and ``y0 <= y1``; any size. A zero-width
    axis gives the segment / point limit (the texel containing the coordinate, texel j
    covering [j, j+1)). Returns (C,).
    """
    pixels = np.asarray(pixels, dtype=np.float64)
    if pixels.ndim == 2:
        pixels = pixels[:, :, None]
    h, w, _ = pixels.shape
    wx = _axis_weights(x0, x1, w, wrap)
    wy = _axis_weights(y0, y1, h, wrap)
    total = np.einsum("i,j,ijc->c", wy, wx, pixels)
    return total / ((x1 - x0 if x1 > x0 else 1.0) * (y1 - y0 if y1 > y0 else 1.0))


def _axis_weights_centred(c, e, n, wrap):
    """Like _axis_weights for [c - e, c + e], with overlaps taken relative to c (exact
    near the box) when the interval is narrower than a texel."""
    if not e < 0.5:
        return _axis_weights(c - e, c + e, n, wrap), 2 * e
    if e == 0:
        return _axis_weights(c, c, n, wrap), 1.0
    j0 = math.floor(c - e)
    w = np.zeros(n)
    for j in (j0 - 1, j0, j0 + 1, j0 + 2):
        ov = min((j + 1) - c, e) - max(j - c, -e)
        if ov > 0:
            idx, valid = wrap_index(np.array([j]), n, wrap)
            if valid[0]:
                w[idx[0]] += ov
    return w, 2 * e


def rect_average_centred(pixels, wrap, cx, cy, ex, ey):
    """rect_average of [cx - ex, cx + ex] x [cy - ey, cy + ey], with sub-texel axes
    integrated relative to the centre (no rounding of cx -+ ex). Returns (C,)."""
    pixels = np.asarray(pixels, dtype=np.float64)
    if pixels.ndim == 2:
        pixels = pixels[:, :, None]
    h, w, _ = pixels.shape
    wx, lx = _axis_weights_centred(cx, ex, w, wrap)
    wy, ly = _axis_weights_centred(cy, ey, h, wrap)
    return np.einsum("i,j,ijc->c", wy, wx, pixels) / (lx * ly)


def bbox_average(pixels, wrap, center, jac):
    """Exact averages (N, C) over the axis-aligned bounding boxes of footprints.

    This is Crow's SAT answer: the box of half-extents (|J00|+|J01|)/2,
    (|J10|+|J11|)/2 around the centre. Zero-width boxes reduce to the segment /
    point limit along the remaining axis.
    """
    out = []
    for c, j in zip(np.asarray(center, float), np.asarray(jac, float)):
        ex = 0.5 * (abs(j[0, 0]) + abs(j[0, 1]))
        ey = 0.5 * (abs(j[1, 0]) + abs(j[1, 1]))
        out.append(rect_average_centred(pixels, wrap, c[0], c[1], ex, ey))
    return np.array(out)


# --------------------------------------------------------------- polygon clipping


def _compact(points, valid):
    """Move valid vertices to the front (keeping order), pad with the last valid one."""
    order = np.argsort(~valid, axis=1, kind="stable")
    points = np.take_along_axis(points, order[:, :, None], axis=1)
    count = valid.sum(axis=1)
    k = max(int(count.max(initial=0)), 1)
    points = points[:, :k].copy()
    slot = np.arange(k)[None, :]
    last = np.take_along_axis(points, np.maximum(count - 1, 0)[:, None, None].repeat(2, axis=2), axis=1)
    pad = slot >= count[:, None]
    points = np.where(pad[:, :, None], last, points)
    points[count == 0] = 0.0
    return points


def _clip_halfplane(points, axis, bound, keep_ge):
    """Sutherland-Hodgman clip of convex polygons (M, K, 2) to x[axis] >= / <= bound.

    ``bound`` is scalar or (M,). Repeated consecutive vertices are allowed (they add
    no area), which keeps the arrays rectangular.
    """
    bound = np.broadcast_to(np.asarray(bound, dtype=np.float64), points.shape[:1])[:, None]
    s_pt = points
    e_pt = np.roll(points, -1, axis=1)
    s = s_pt[..., axis] - bound
    e = e_pt[..., axis] - bound
    if not keep_ge:
        s, e = -s, -e
    s_in = s >= 0
    e_in = e >= 0
    cross = s_in != e_in
    denom = np.where(cross, s - e, 1.0)
    t = np.where(cross, s / denom, 0.0)
    inter = s_pt + t[..., None] * (e_pt - s_pt)
    inter[..., axis] = np.broadcast_to(bound, inter.shape[:2])
    m, k, _ = points.shape
    out = np.stack([inter, e_pt], axis=2).reshape(m, 2 * k, 2)
    valid = np.stack([cross, e_in], axis=2).reshape(m, 2 * k)
    return _compact(out, valid)


def _shoelace(points):
    """Areas of polygons (M, K, 2), taken relative to each polygon's first vertex so that
    a tiny polygon far from the origin keeps full relative precision."""
    rel = points - points[:, :1, :]
    x, y = rel[..., 0], rel[..., 1]
    return 0.5 * np.abs(np.sum(x * np.roll(y, -1, axis=1) - np.roll(x, -1, axis=1) * y, axis=1))


def parallelogram(center, jac):
    """The four vertices (4, 2) of the footprint ``c + J [s, t]``, in order."""
    return np.asarray(center, dtype=np.float64)[None, :] + parallelogram_offsets(jac)


def parallelogram_offsets(jac):
    """Vertices (4, 2) of ``J [s, t]`` relative to the footprint centre."""
    p = 0.5 * np.asarray(jac, dtype=np.float64)[:, 0]
    q = 0.5 * np.asarray(jac, dtype=np.float64)[:, 1]
    return np.array([-p - q, p - q, p + q, -p + q])


def polygon_cells(poly, origin=(0.0, 0.0), max_cells=3_000_000, chunk=20_000):
    """Exact areas of a convex polygon inside every integer cell it touches.

    ``poly`` (K, 2) holds the vertices relative to ``origin`` (so that a tiny footprint
    keeps its shape exactly: no ``c + p`` rounding). Returns ``rows, cols, areas``.
    The polygon is clipped to each unit column, then each column piece to each unit
    cell, all in origin-relative coordinates (cell bounds ``col - origin`` are exact
    near the footprint), and areas are taken relative to a vertex.
    """
    poly = np.asarray(poly, dtype=np.float64)
    ox, oy = float(origin[0]), float(origin[1])
    x0 = math.floor(ox + poly[:, 0].min()) - 1
    x1 = math.ceil(ox + poly[:, 0].max()) + 1
    cols = np.arange(x0, x1, dtype=np.int64)
    pts = np.broadcast_to(poly, (cols.size,) + poly.shape).copy()
    pts = _clip_halfplane(pts, 0, cols - ox, True)
    pts = _clip_halfplane(pts, 0, (cols + 1) - ox, False)
    ylo = np.floor(oy + pts[:, :, 1].min(axis=1)).astype(np.int64) - 1
    yhi = np.ceil(oy + pts[:, :, 1].max(axis=1)).astype(np.int64) + 1
    counts = yhi - ylo
    if counts.sum() > max_cells:
        raise ValueError(f"footprint touches {counts.sum()} cells; too many for the brute-force oracle")
    col_of = np.repeat(np.arange(cols.size), counts)
    row = np.repeat(ylo, counts) + (np.arange(counts.sum()) - np.repeat(np.cumsum(counts) - counts, counts))
    areas = np.empty(row.size)
    for start in range(0, row.size, chunk):
        sl = slice(start, start + chunk)
        piece = pts[col_of[sl]]
        piece = _clip_halfplane(piece, 1, row[sl] - oy, True)
        piece = _clip_halfplane(piece, 1, (row[sl] + 1) - oy, False)
        areas[sl] = _shoelace(piece)
    keep = areas > 0
    return row[keep], cols[col_of[keep]], areas[keep]


def polygon_average(pixels, wrap, poly, origin=(0.0, 0.0)):
    """Exact average (C,) of the wrapped piecewise-constant texture over a convex polygon
    (vertices relative to ``origin``)."""
    rows, cols, areas = polygon_cells(poly, origin)
    vals = texel_values(pixels, wrap, rows, cols)
    total = areas.sum()
    return (areas[:, None] * vals).sum(axis=0) / total


# --------------------------------------------------------------- segment averages


def _ramp_integral(z, a):
    """Antiderivative of the CDF of U[-a, a] (a > 0)."""
    return np.where(z < -a, 0.0, np.where(z > a, z, (z + a) ** 2 / (4 * a)))


def _sum_of_uniforms_cdf(w, a, b):
    """CDF of X + Y with X ~ U[-a, a], Y ~ U[-b, b], a >= b >= 0 (a > 0)."""
    if b == 0.0:
        return np.clip((w + a) / (2 * a), 0.0, 1.0)
    return (_ramp_integral(w + b, a) - _ramp_integral(w - b, a)) / (2 * b)


def segment_average(pixels, wrap, center, jac):
    """The rank-one limit of a footprint: the pixel's uniform measure pushed onto a segment.

    For ``J`` of rank one with columns ``J0 = alpha e`` and ``J1 = beta e`` (``e`` a unit
    vector), the footprint is the segment ``c + w e`` with ``w = alpha s + beta t``,
    s, t ~ U[-1/2, 1/2]: uniform along the segment when one column is zero,
    trapezoidal otherwise. That is the limit of the area average as det J -> 0.
    The integral is exact: the segment is cut at every texel edge it crosses.
    Returns (C,). ``J == 0`` gives the point sample.
    """
    c = np.asarray(center, dtype=np.float64)
    j = np.asarray(jac, dtype=np.float64)
    n0, n1 = np.hypot(*j[:, 0]), np.hypot(*j[:, 1])
    if n0 == 0 and n1 == 0:
        return point_sample(pixels, wrap, c[None])[0]
    e = j[:, 0] / n0 if n0 >= n1 else j[:, 1] / n1
    a = 0.5 * abs(float(j[:, 0] @ e))
    b = 0.5 * abs(float(j[:, 1] @ e))
    if b > a:
        a, b = b, a
    half = a + b
    ts = [-half, half]
    for axis in (0, 1):
        if e[axis] != 0.0:
            lo = c[axis] - half * abs(e[axis])
            hi = c[axis] + half * abs(e[axis])
            lines = np.arange(math.ceil(lo), math.floor(hi) + 1, dtype=np.float64)
            ts.extend(((lines - c[axis]) / e[axis]).tolist())
    ts = np.unique(np.clip(np.array(ts), -half, half))
    mids = 0.5 * (ts[:-1] + ts[1:])
    pts = c[None, :] + mids[:, None] * e[None, :]
    vals = point_sample(pixels, wrap, pts)
    g = _sum_of_uniforms_cdf(ts, a, b)
    weights = np.diff(g)
    return (weights[:, None] * vals).sum(axis=0) / weights.sum()


# ------------------------------------------------------------ generic footprints


def footprint_average(pixels, wrap, center, jac):
    """Exact box-filtered averages (N, C) over footprints (texel units).

    Non-degenerate footprints: exact parallelogram integral. Rank-one or zero
    Jacobians: :func:`segment_average` (the det -> 0 limit).
    """
    out = []
    for c, j in zip(np.asarray(center, float), np.asarray(jac, float)):
        det = j[0, 0] * j[1, 1] - j[0, 1] * j[1, 0]
        if det == 0.0:
            out.append(segment_average(pixels, wrap, c, j))
        else:
            out.append(polygon_average(pixels, wrap, parallelogram_offsets(j), origin=c))
    return np.array(out)


# -------------------------------------------------------- exact rational oracle


def _fclip(poly, axis, bound, keep_ge):
    out = []
    n = len(poly)
    for k in range(n):
        s_pt, e_pt = poly[k], poly[(k + 1) % n]
        s = s_pt[axis] - bound
        e = e_pt[axis] - bound
        if not keep_ge:
            s, e = -s, -e
        s_in, e_in = s >= 0, e >= 0
        if s_in != e_in:
            t = s / (s - e)
            pt = [s_pt[0] + t * (e_pt[0] - s_pt[0]), s_pt[1] + t * (e_pt[1] - s_pt[1])]
            pt[axis] = bound
            out.append(tuple(pt))
        if e_in:
            out.append(e_pt)
    return out


def _farea(poly):
    n = len(poly)
    if n < 3:
        return Fraction(0)
    acc = Fraction(0)
    for k in range(n):
        x0, y0 = poly[k]
        x1, y1 = poly[(k + 1) % n]
        acc += x0 * y1 - x1 * y0
    return abs(acc) / 2


def polygon_average_fraction(pixels, wrap, poly=None, *, center=None, jac=None):
    """Exact rational average of one channel over a small convex polygon.

    Give either ``poly`` (vertices, float64 taken as exact numbers) or the footprint
    ``center`` and ``jac`` (texel units): the vertices ``c + J [+-1/2, +-1/2]`` are then
    formed exactly in rational arithmetic from the float64 inputs. The answer is a
    Fraction, exact for the piecewise-constant texture with the float64 texel values
    as given. Pure Python: for footprints touching at most a few hundred cells.
    """
    pix = np.asarray(pixels, dtype=np.float64)
    if pix.ndim == 3:
        assert pix.shape[2] == 1
        pix = pix[:, :, 0]
    if poly is not None:
        fpoly = [(Fraction(float(x)), Fraction(float(y))) for x, y in poly]
    else:
        cx, cy = (Fraction(float(v)) for v in center)
        jf = [[Fraction(float(v)) for v in row] for row in np.asarray(jac)]
        half = Fraction(1, 2)
        fpoly = [(cx + s * half * jf[0][0] + t * half * jf[0][1], cy + s * half * jf[1][0] + t * half * jf[1][1])
                 for s, t in ((-1, -1), (1, -1), (1, 1), (-1, 1))]
    xs = [p[0] for p in fpoly]
    ys = [p[1] for p in fpoly]
    total = Fraction(0)
    area = Fraction(0)
    for col in range(math.floor(min(xs)), math.ceil(max(xs))):
        strip = _fclip(_fclip(fpoly, 0, Fraction(col), True), 0, Fraction(col + 1), False)
        if len(strip) < 3:
            continue
        for row in range(math.floor(min(p[1] for p in strip)), math.ceil(max(p[1] for p in strip))):
            cell = _fclip(_fclip(strip, 1, Fraction(row), True), 1, Fraction(row + 1), False)
            a = _farea(cell)
            if a:
                v = texel_values(pix, wrap, np.array([row]), np.array([col]))[0, 0]
                total += a * Fraction(float(v))
                area += a
    return total / area


# ------------------------------------------------------------- geometric bounds


def periodic_mean_bound(jac_periods, spread):
    """Bound on |average - mean| for a footprint over a periodic texture.

    ``jac_periods`` (2, 2): the Jacobian in units of the period. Cells of the period
    grid fully inside the footprint average to the mean exactly; only the cells that
    the boundary crosses can deviate, and a polygon edge of extent (dx, dy) crosses at
    most |dx| + |dy| + 2 cells. So
    ``|avg - mean| <= (sum over edges (|dx| + |dy| + 2)) * spread / area`` with
    ``spread = max |texel - mean|``.
    """
    j = np.asarray(jac_periods, dtype=np.float64)
    area = abs(j[0, 0] * j[1, 1] - j[0, 1] * j[1, 0])
    edges = 2 * (np.abs(j[:, 0]).sum() + np.abs(j[:, 1]).sum()) + 8
    if area == 0:
        return np.inf
    return edges * spread / area
