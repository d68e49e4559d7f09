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

Precision measures
------------------
* The texture is centred on its mean ``mu`` first (``g = f - mu``; Hensley et al.
  2005): a constant texture is reproduced exactly for any footprint, and the
  rounding error scales with ``max |f - mu|``, not ``max |f|``.
* Every ``F`` is taken relative to ``F`` at the footprint centre (any function of
  y alone integrates to zero round a closed curve), with vertex coordinates
  relative to the centre: a footprint inside one texel returns that texel to the
  last bit, and the error does not grow with the distance from the origin.
* Observed accuracy: relative to ``max|f - mu|``, the error is a few units of
  ``1e-16 * (bounding-box area / area)`` (the conditioning of the problem: moving
  a vertex by one ulp changes the area by that much). Measured: within 1e-14 of
  exact rational arithmetic for footprints tens of texels across that cross
  texture edges and several periods (``test_precision_against_rational_arithmetic``),
  within ~3e-14 of a float64 clipping oracle over thousands of random
  parallelograms; constant textures and footprints inside one texel (down to
  1e-12 texels) are reproduced exactly; results do not degrade with the distance
  from the texture (extend at u = 1e9). Results are finally clamped into the
  texel range (clamping only reduces the error).

Wrap modes
----------
Along x the per-row functions are continued in closed form, so a footprint may be
any number of texels wide at O(1) cost per (edge, row) piece:

* ``repeat`` (period W): ``x = m W + r``: ``F(x) = m T + F(r)``,
  ``G(x) = T W m (m - 1) / 2 + m G(W) + m T r + G(r)`` (T = row total); G
  differences are formed from the (m, r) parts directly so large m do not cancel.
* ``mirror``: the same with period 2W over the reflected row
  (``F(x) = 2T - F(2W - x)``, ``G(x) = 2T (x - W) + G(2W - x)`` on [W, 2W]).
* ``extend``: beyond the edges F grows linearly with the edge texel, G
  quadratically.
* ``clip``: texels outside are 0 (``-mu`` after centring, handled like extend with
  that constant).

Along y, row ``k`` maps to ``k mod H`` (repeat), the reflected row (mirror), the
edge row (extend) or the zero row (clip). Under extend and clip everything below
row 0 (above row H - 1) is *one* band with a single row function, so the work per
edge is at most H + 2 pieces for any footprint size: exact for every size.

Under repeat and mirror the rows cannot be merged; the footprint is instead
integrated along whichever axis (rows, or columns using the transposed tables)
crosses fewer texels, and if even that exceeds ``max_rows``
(:data:`DEFAULT_MAX_ROWS`) texels the footprint is shrunk about its centre until it
spans ``max_rows`` (for parallelograms only the half-vectors that are too long
are shortened). That is the documented exact-in-the-limit fallback: the shrunk
footprint still covers ``max_rows / H`` periods, so its average differs from the
true one by the O(period / size) fluctuation of averages over huge footprints, and
both converge to the same limit (the texture mean, or the row/column mean for
axis-parallel strips, which are never shrunk since they cross few texels along the
chosen axis).

Degenerate footprints
---------------------
Parallelograms thinner than :data:`THICKEN_RATIO` (area / bounding box, 1e-6) are
first thickened to that ratio perpendicular to their longer side
(:func:`thicken_parallelograms`): the result is continuous as the Jacobian
becomes singular and tends to the exact limit of the area average (for two
non-zero parallel sides, a trapezoid-weighted average along the segment), at a
relative precision of about 1e-10. A zero Jacobian returns the texel containing
the centre. General polygons (quads) with an area below :data:`DEGENERATE_RATIO`
times their bounding box (zero included) return the uniform average along their
longest extent (the farthest pair of vertices; same machinery with the mean of
``g_i`` instead of ``F_i``), or the point sample when that extent is zero.
"""
from __future__ import annotations

import numpy as np

from .filters.point import floor_index, sample_nearest

#: (edge, row) pieces processed per chunk (bounds temporary memory).
PAIR_BUDGET = 1 << 16
#: Under repeat/mirror, footprints crossing more texels than this along their
#: cheaper axis are shrunk to this size (see the module docstring).
DEFAULT_MAX_ROWS = 4096
#: Area / bounding-box-area below which a footprint is treated as a segment.
DEGENERATE_RATIO = 1e-10
#: Parallelograms thinner than this (area / bounding box) are thickened to it.
THICKEN_RATIO = 1e-6


class RowIntegrals:
    """Per-row prefix tables of the mean-centred texture for one orientation.

    Parameters
    ----------
    pixels : ndarray (H, W, C) float64
        Texels, rows along y. For the column orientation pass the transposed
        texture ``pixels.transpose(1, 0, 2)``.
    wrap : {"repeat", "mirror", "extend", "clip"}
    mean : ndarray (C,)
        The value subtracted from every texel (the texture mean).

    Attributes
    ----------
    F, G : ndarray (H', W + 1, C) float64
        ``F[i, j] = sum_{t<j} (f[i, t] - mean)`` and ``G[i, j] = int_0^j F_i``
        (H' = H + 1 under clip: the extra row is the constant ``-mean`` that stands
        for everything outside the texture). Texel values are read from *pixels*
        (not copied), so the tables take 2 (H+1) (W+1) C float64 values.
    """

    #: Rows processed at a time while building (bounds temporaries).
    BUILD_ROWS = 256

    def __init__(self, pixels: np.ndarray, wrap: str, mean: np.ndarray):
        pixels = np.asarray(pixels)
        mean = np.asarray(mean, dtype=np.float64)
        h, w, c = pixels.shape
        rows = h + 1 if wrap == "clip" else h
        self.wrap = wrap
        self.height = h
        self.width = w
        self.pix = pixels
        self.mean = mean
        F = np.zeros((rows, w + 1, c))
        G = np.zeros((rows, w + 1, c))
        for a in range(0, h, self.BUILD_ROWS):
            b = min(h, a + self.BUILD_ROWS)
            g = pixels[a:b].astype(np.float64) - mean
            np.cumsum(g, axis=1, out=F[a:b, 1:])
            np.cumsum(F[a:b, :-1] + 0.5 * g, axis=1, out=G[a:b, 1:])
        if wrap == "clip":
            j = np.arange(w + 1, dtype=np.float64)[:, None]
            F[h] = -mean * j
            G[h] = -0.5 * mean * j * j
        self.F, self.G = F, G
        self.T = F[:, w]
        self.GW = G[:, w]
        if wrap == "extend":
            self.eL = pixels[:, 0].astype(np.float64) - mean
            self.eR = pixels[:, w - 1].astype(np.float64) - mean
        elif wrap == "clip":
            self.eL = self.eR = np.broadcast_to(-mean, (rows, c))
        self.periodic = wrap in ("repeat", "mirror")
        self.period = 2 * w if wrap == "mirror" else w
        # Range of values the texture takes anywhere (0 outside under clip).
        self.lo = pixels.min(axis=(0, 1)).astype(np.float64)
        self.hi = pixels.max(axis=(0, 1)).astype(np.float64)
        if wrap == "clip":
            self.lo, self.hi = np.minimum(self.lo, 0.0), np.maximum(self.hi, 0.0)

    @property
    def channels(self) -> int:
        """Number of channels C."""
        return self.F.shape[2]

    @property
    def nbytes(self) -> int:
        """Memory held by the tables in bytes (F and G)."""
        return self.F.nbytes + self.G.nbytes

    def _texel(self, row, col):
        """Centred texel at table row *row* (clip's extra row is -mean), column in range."""
        if self.wrap == "clip":
            inside = row < self.height
            vals = self.pix[np.minimum(row, self.height - 1), col] - self.mean
            return np.where(inside[:, None], vals, -self.mean)
        return self.pix[row, col] - self.mean

    # -------------------------------------------------------------- rows
    def map_rows(self, k):
        """Table row of unwrapped row band *k* (bands -1 / H are the merged outside
        bands under extend and clip)."""
        h = self.height
        if self.wrap == "repeat":
            return np.mod(k, h)
        if self.wrap == "mirror":
            r = np.mod(k, 2 * h)
            return np.where(r < h, r, 2 * h - 1 - r)
        if self.wrap == "extend":
            return np.clip(k, 0, h - 1)
        return np.where((k >= 0) & (k < h), k, h)  # clip: the constant row

    # ------------------------------------------------- periodic helpers
    def _split(self, j):
        m = np.floor_divide(j, self.period)
        return m, j - m * self.period

    def _Fp(self, row, r):
        w = self.width
        if self.wrap == "repeat":
            return self.F[row, r]
        lo = r <= w
        a = self.F[row, np.minimum(r, w)]
        b = 2.0 * self.T[row] - self.F[row, np.clip(2 * w - r, 0, w)]
        return np.where(lo[:, None], a, b)

    def _Gp(self, row, r):
        w = self.width
        if self.wrap == "repeat":
            return self.G[row, r]
        lo = r <= w
        a = self.G[row, np.minimum(r, w)]
        b = 2.0 * self.T[row] * (r - w)[:, None] + self.G[row, np.clip(2 * w - r, 0, w)]
        return np.where(lo[:, None], a, b)

    def _Tp(self, row):
        return self.T[row] * (2.0 if self.wrap == "mirror" else 1.0)

    def _GWp(self, row):
        if self.wrap == "mirror":
            return 2.0 * self.width * self.T[row]
        return self.GW[row]

    # ---------------------------------------------------- public pieces
    def value(self, row, j):
        """Centred texel value of unwrapped texel *j* in table row *row*, (n, C)."""
        w = self.width
        if self.periodic:
            r = np.mod(j, self.period)
            if self.wrap == "mirror":
                r = np.where(r < w, r, 2 * w - 1 - r)
            return self._texel(row, r)
        inner = self._texel(row, np.clip(j, 0, w - 1))
        return np.where((j < 0)[:, None], self.eL[row], np.where((j >= w)[:, None], self.eR[row], inner))

    def knot_F(self, row, j):
        """``F`` at integer knot *j* (unwrapped), (n, C)."""
        if self.periodic:
            m, r = self._split(j)
            return self._Tp(row) * m[:, None] + self._Fp(row, r)
        w = self.width
        jf = j.astype(np.float64)[:, None]
        inner = self.F[row, np.clip(j, 0, w)]
        left = self.eL[row] * jf
        right = self.T[row] + self.eR[row] * (jf - w)
        return np.where((j <= 0)[:, None], left, np.where((j >= w)[:, None], right, inner))

    def _knot_G(self, row, j):
        w = self.width
        jf = j.astype(np.float64)[:, None]
        inner = self.G[row, np.clip(j, 0, w)]
        left = 0.5 * self.eL[row] * jf * jf
        d = jf - w
        right = self.GW[row] + self.T[row] * d + 0.5 * self.eR[row] * d * d
        return np.where((j <= 0)[:, None], left, np.where((j >= w)[:, None], right, inner))

    def fdiff(self, row, a, b):
        """``F(a) - F(b)`` at integer knots (exactly 0 where a == b), (n, C)."""
        if self.periodic:
            ma, ra = self._split(a)
            mb, rb = self._split(b)
            return self._Tp(row) * (ma - mb)[:, None] + (self._Fp(row, ra) - self._Fp(row, rb))
        w = self.width
        d = (a - b).astype(np.float64)[:, None]
        both_left = ((a <= 0) & (b <= 0))[:, None]
        both_right = ((a >= w) & (b >= w))[:, None]
        general = self.knot_F(row, a) - self.knot_F(row, b)
        return np.where(both_left, self.eL[row] * d, np.where(both_right, self.eR[row] * d, general))

    def gdiff_rel(self, row, a, b):
        """``int_a^b (F(t) - F(a)) dt`` for integer knots a <= b, (n, C)."""
        L = (b - a).astype(np.float64)[:, None]
        if self.periodic:
            ma, ra = self._split(a)
            mb, rb = self._split(b)
            dm = (mb - ma).astype(np.float64)[:, None]
            tp = self._Tp(row)
            gd = (0.5 * tp * self.period * dm * (ma + mb - 1).astype(np.float64)[:, None]
                  + dm * self._GWp(row)
                  + tp * (dm * rb[:, None] + ma[:, None].astype(np.float64) * (rb - ra)[:, None])
                  + (self._Gp(row, rb) - self._Gp(row, ra)))
            return gd - L * (tp * ma[:, None] + self._Fp(row, ra))
        w = self.width
        both_left = ((a <= 0) & (b <= 0))[:, None]
        both_right = ((a >= w) & (b >= w))[:, None]
        general = self._knot_G(row, b) - self._knot_G(row, a) - L * self.knot_F(row, a)
        return np.where(both_left, 0.5 * self.eL[row] * L * L,
                        np.where(both_right, 0.5 * self.eR[row] * L * L, general))


def row_integrals(texture) -> RowIntegrals:
    """The texture's row tables (cached as ``texture.table("row_integrals")``)."""
    return texture.table("row_integrals",
                         lambda t: RowIntegrals(t.pixels, t.wrap, t.mean))


def column_integrals(texture) -> RowIntegrals:
    """Tables of the transposed texture (cached as ``"column_integrals"``), used for
    footprints that cross fewer columns than rows."""
    return texture.table("column_integrals",
                         lambda t: RowIntegrals(t.pixels.transpose(1, 0, 2), t.wrap, t.mean))


# ---------------------------------------------------------------------------
# (edge, row) pieces
# ---------------------------------------------------------------------------

def _edge_rows(tab: RowIntegrals, cy, ylo_r, yhi_r):
    """First/last row band touched by each edge, and the count (0 if horizontal)."""
    k0 = floor_index(cy + ylo_r)
    k1 = -floor_index(-(cy + yhi_r)) - 1
    if not tab.periodic:
        k0 = np.clip(k0, -1, tab.height)
        k1 = np.clip(k1, -1, tab.height)
    count = np.where(yhi_r > ylo_r, np.maximum(k1 - k0 + 1, 0), 0)
    return k0, count


def _chunks(counts_per_fp):
    """Split footprints into contiguous chunks of at most PAIR_BUDGET pieces."""
    n = counts_per_fp.shape[0]
    start = 0
    csum = np.cumsum(counts_per_fp)
    while start < n:
        base = csum[start - 1] if start else 0
        stop = int(np.searchsorted(csum, base + PAIR_BUDGET, side="right"))
        stop = max(stop, start + 1)
        yield start, min(stop, n)
        start = stop


def _pieces(tab, cx, cy, xs, ys, xe, ye):
    """Flatten edges (one footprint per row of the (n, V) arrays) into row pieces.

    Yields per chunk: footprint index of each piece (relative to the whole
    call), signed dy, x_min, x_max (local), table row, centre x.
    """
    n, nv = xs.shape
    ylo = np.minimum(ys, ye)
    yhi = np.maximum(ys, ye)
    up = ye > ys
    xlo = np.where(up, xs, xe)
    xhi = np.where(up, xe, xs)
    k0, count = _edge_rows(tab, cy[:, None], ylo, yhi)
    per_fp = count.sum(axis=1)
    for a, b in _chunks(per_fp):
        cnt = count[a:b].ravel()
        total = int(cnt.sum())
        if total == 0:
            continue
        e = np.repeat(np.arange(cnt.shape[0]), cnt)
        offs = np.cumsum(cnt) - cnt
        k = k0[a:b].ravel()[e] + (np.arange(total) - offs[e])
        fp = a + e // nv
        cyp = cy[fp]
        yl = ylo[a:b].ravel()[e]
        yh = yhi[a:b].ravel()[e]
        lo = np.maximum(yl, k - cyp)
        hi = np.minimum(yh, (k + 1) - cyp)
        if not tab.periodic:
            lo = np.where(k == -1, yl, lo)
            hi = np.where(k == tab.height, yh, hi)
        dy = np.maximum(hi - lo, 0.0)
        x_l = xlo[a:b].ravel()[e]
        x_h = xhi[a:b].ravel()[e]
        slope = (x_h - x_l) / np.where(yh > yl, yh - yl, 1.0)
        xa = np.where(lo <= yl, x_l, x_l + (lo - yl) * slope)
        xb = np.where(hi >= yh, x_h, x_l + (hi - yl) * slope)
        sign = np.where(up[a:b].ravel()[e], 1.0, -1.0)
        yield fp, sign * dy, np.minimum(xa, xb), np.maximum(xa, xb), tab.map_rows(k), cx[fp]


def _single_texel_mean(tab, row, j, xm, cxp, jc):
    """Mean of ``F - F(cx)`` over a piece inside texel *j* with local midpoint xm."""
    gt = j > jc
    lt = j < jc
    A = np.where(gt, j, jc)
    B = np.where(gt, jc + 1, np.where(lt, j + 1, jc))
    fd = tab.fdiff(row, A, B)
    vj = tab.value(row, j)
    vc = tab.value(row, jc)
    up = ((jc + 1) - cxp)[:, None]
    dn = (cxp - jc)[:, None]
    xm = xm[:, None]
    r_gt = vc * up + fd + vj * ((cxp - j)[:, None] + xm)
    r_lt = -(vc * dn + fd + vj * ((j + 1 - cxp)[:, None] - xm))
    return np.where(gt[:, None], r_gt, np.where(lt[:, None], r_lt, vj * xm))


def _knot_rel(tab, row, a, cxp, jc):
    """``F(a) - F(cx)`` at integer knot *a*."""
    gt = a > jc
    vc = tab.value(row, jc)
    up = ((jc + 1) - cxp)[:, None]
    dn = (cxp - jc)[:, None]
    fa = tab.fdiff(row, np.where(gt, a, jc), np.where(gt, jc + 1, a))
    return np.where(gt[:, None], vc * up + fa, -(vc * dn + fa))


def integrate_polygons(tab: RowIntegrals, cx, cy, xv, yv) -> np.ndarray:
    """Integral of the centred texture over polygons (signed by orientation).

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

    Returns
    -------
    ndarray (N, C)
        ``int_P (f - mean) dA`` (signed).
    """
    n = cx.shape[0]
    c = tab.channels
    out = np.zeros((n, c))
    xs, ys = xv, yv
    xe, ye = np.roll(xv, -1, axis=1), np.roll(yv, -1, axis=1)
    for fp, sdy, xa, xb, row, cxp in _pieces(tab, cx, cy, xs, ys, xe, ye):
        jc = floor_index(cxp)
        ja = floor_index(cxp + xa)
        jb = floor_index(cxp + xb)
        mean = _single_texel_mean(tab, row, ja, 0.5 * (xa + xb), cxp, jc)
        multi = np.nonzero(ja != jb)[0]
        if multi.size:
            r, a_, b_, c_, xa_, xb_ = row[multi], ja[multi], jb[multi], cxp[multi], xa[multi], xb[multi]
            jcm = jc[multi]
            w1 = ((a_ + 1) - c_) - xa_
            w2 = (c_ - b_) + xb_
            L = (b_ - a_ - 1).astype(np.float64)
            p1 = w1[:, None] * _single_texel_mean(tab, r, a_, 0.5 * (xa_ + ((a_ + 1) - c_)), c_, jcm)
            p3 = w2[:, None] * _single_texel_mean(tab, r, b_, 0.5 * ((b_ - c_) + xb_), c_, jcm)
            mid = tab.gdiff_rel(r, a_ + 1, b_) + L[:, None] * _knot_rel(tab, r, a_ + 1, c_, jcm)
            mean[multi] = (p1 + mid + p3) / (w1 + L + w2)[:, None]
        contrib = sdy[:, None] * mean
        for ch in range(c):  # channels, not footprints
            out[:, ch] += np.bincount(fp, weights=contrib[:, ch], minlength=n)
    return out


def average_segments(tab: RowIntegrals, cx, cy, hx, hy) -> np.ndarray:
    """Uniform average of the centred texture along segments ``c - h .. c + h``.

    The weight of each row piece is its length in y, so the caller must orient the
    problem with ``|hy| >= |hx|`` and ``hy != 0``.

    Returns
    -------
    ndarray (N, C)
        Mean of ``f - mean`` along each segment.
    """
    n = cx.shape[0]
    c = tab.channels
    num = np.zeros((n, c))
    den = np.zeros(n)
    xs, ys = -hx[:, None], -hy[:, None]
    xe, ye = hx[:, None], hy[:, None]
    for fp, sdy, xa, xb, row, cxp in _pieces(tab, cx, cy, xs, ys, xe, ye):
        dy = np.abs(sdy)
        ja = floor_index(cxp + xa)
        jb = floor_index(cxp + xb)
        mean = tab.value(row, ja)
        multi = np.nonzero(ja != jb)[0]
        if multi.size:
            r, a_, b_, c_ = row[multi], ja[multi], jb[multi], cxp[multi]
            w1 = ((a_ + 1) - c_) - xa[multi]
            w2 = (c_ - b_) + xb[multi]
            L = (b_ - a_ - 1).astype(np.float64)
            s = (tab.value(r, a_) * w1[:, None] + tab.fdiff(r, b_, a_ + 1)
                 + tab.value(r, b_) * w2[:, None])
            mean[multi] = s / (w1 + L + w2)[:, None]
        contrib = dy[:, None] * mean
        for ch in range(c):
            num[:, ch] += np.bincount(fp, weights=contrib[:, ch], minlength=n)
        den += np.bincount(fp, weights=dy, minlength=n)
    return num / np.where(den > 0, den, 1.0)[:, None]


# ---------------------------------------------------------------------------
# Footprint-level drivers (orientation, fallback, degenerate cases)
# ---------------------------------------------------------------------------

def _axis_cost(lo, hi, n, periodic):
    if not periodic:
        lo = np.clip(lo, -1.0, n + 1.0)
        hi = np.clip(hi, -1.0, n + 1.0)
    return np.ceil(hi) - np.floor(lo)


def _clamp(tab: RowIntegrals, values):
    """Clamp averages into the range of values the texture can take."""
    return np.clip(values, tab.lo, tab.hi)


def _check_max_rows(max_rows):
    if not (isinstance(max_rows, (int, np.integer)) and max_rows >= 4):
        raise ValueError(f"max_rows must be an integer >= 4, got {max_rows!r}")


def _segments(texture, cx, cy, hx, hy, max_rows):
    """Average (true values) along segments; points where h = 0."""
    n = cx.shape[0]
    out = np.empty((n, texture.channels))
    point = (hx == 0.0) & (hy == 0.0)
    if point.any():
        out[point] = sample_nearest(texture.pixels, texture.wrap, cx[point], cy[point])
    seg = ~point
    if seg.any():
        cxs, cys, hxs, hys = cx[seg], cy[seg], hx[seg], hy[seg]
        transpose = np.abs(hx[seg]) > np.abs(hy[seg])
        res = np.empty((cxs.shape[0], texture.channels))
        periodic = texture.wrap in ("repeat", "mirror")
        for tr in (False, True):
            sel = transpose == tr
            if not sel.any():
                continue
            tab = column_integrals(texture) if tr else row_integrals(texture)
            a_c, b_c = (cys, cxs) if tr else (cxs, cys)
            a_h, b_h = (hys, hxs) if tr else (hxs, hys)
            ah, bh = a_h[sel], b_h[sel]
            if periodic:
                lim = 0.5 * max_rows
                f = np.minimum(1.0, lim / np.abs(bh))
                ah, bh = ah * f, bh * f
            res[sel] = _clamp(tab, average_segments(tab, a_c[sel], b_c[sel], ah, bh) + tab.mean)
        out[seg] = res
    return out


def average_polygons(texture, cx, cy, xv, yv, max_rows: int = DEFAULT_MAX_ROWS,
                     area=None, shrink=None) -> np.ndarray:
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
        Fallback threshold under repeat/mirror (see the module docstring).
    area : ndarray (N,), optional
        Signed area of each polygon if known more precisely than the shoelace
        formula gives (parallelograms pass ``4 p x q``).
    shrink : callable, optional
        ``shrink(xv, yv, max_rows) -> (xv, yv, area)`` replacing the default
        uniform shrink about the centre for the repeat/mirror fallback; called in
        the integration orientation (y is the iterated axis) and must return
        polygons spanning at most ``max_rows`` texels in y.

    Returns
    -------
    ndarray (N, C) float64
        Averages in texel units of value, clamped into the texel range.
        Degenerate polygons give the segment/point limit (module docstring).
    """
    _check_max_rows(max_rows)
    n = cx.shape[0]
    out = np.empty((n, texture.channels))
    if n == 0:
        return out
    if area is None:
        area = 0.5 * np.sum(xv * np.roll(yv, -1, axis=1) - np.roll(xv, -1, axis=1) * yv, axis=1)
    xmin, xmax = xv.min(axis=1), xv.max(axis=1)
    ymin, ymax = yv.min(axis=1), yv.max(axis=1)
    bbox = (xmax - xmin) * (ymax - ymin)
    degenerate = np.abs(area) <= DEGENERATE_RATIO * bbox
    if degenerate.any():
        # Longest extent: the farthest pair of vertices.
        xd, yd = xv[degenerate], yv[degenerate]
        dx = xd[:, :, None] - xd[:, None, :]
        dy = yd[:, :, None] - yd[:, None, :]
        d2 = (dx * dx + dy * dy).reshape(xd.shape[0], -1)
        best = np.argmax(d2, axis=1)
        nv = xd.shape[1]
        i, j = best // nv, best % nv
        r = np.arange(xd.shape[0])
        mx = 0.5 * (xd[r, i] + xd[r, j])
        my = 0.5 * (yd[r, i] + yd[r, j])
        hx = 0.5 * (xd[r, j] - xd[r, i])
        hy = 0.5 * (yd[r, j] - yd[r, i])
        out[degenerate] = _segments(texture, cx[degenerate] + mx, cy[degenerate] + my, hx, hy, max_rows)
    good = ~degenerate
    if good.any():
        h, w = texture.height, texture.width
        periodic = texture.wrap in ("repeat", "mirror")
        gx, gy, gxv, gyv, ga = cx[good], cy[good], xv[good], yv[good], area[good]
        row_cost = _axis_cost(gy + ymin[good], gy + ymax[good], h, periodic)
        col_cost = _axis_cost(gx + xmin[good], gx + xmax[good], w, periodic)
        transpose = col_cost < row_cost
        res = np.empty((gx.shape[0], texture.channels))
        for tr in (False, True):
            sel = transpose == tr
            if not sel.any():
                continue
            tab = column_integrals(texture) if tr else row_integrals(texture)
            if tr:  # swap axes: x' = y, y' = x (orientation and area flip together)
                a_c, b_c, a_v, b_v, s_a = gy[sel], gx[sel], gyv[sel], gxv[sel], -ga[sel]
                cost = col_cost[sel]
            else:
                a_c, b_c, a_v, b_v, s_a = gx[sel], gy[sel], gxv[sel], gyv[sel], ga[sel]
                cost = row_cost[sel]
            if periodic:
                big = cost > max_rows
                if big.any():
                    if shrink is not None:
                        nav, nbv, nsa = shrink(a_v[big], b_v[big], max_rows)
                    else:
                        ext = b_v[big].max(axis=1) - b_v[big].min(axis=1)
                        f = (max_rows - 2.0) / ext
                        nav, nbv, nsa = a_v[big] * f[:, None], b_v[big] * f[:, None], s_a[big] * f * f
                    a_v, b_v, s_a = a_v.copy(), b_v.copy(), s_a.copy()
                    a_v[big], b_v[big], s_a[big] = nav, nbv, nsa
            integral = integrate_polygons(tab, a_c, b_c, a_v, b_v)
            res[sel] = _clamp(tab, tab.mean + integral / s_a[:, None])
        out[good] = res
    return out


def thicken_parallelograms(p, q, ratio: float = THICKEN_RATIO):
    """Give near-singular parallelograms a minimum thickness.

    A parallelogram ``s p + t q`` whose area is below *ratio* times its bounding
    box (``|p x q| < ratio (|px| + |qx|)(|py| + |qy|)``), or which is an
    axis-parallel segment, gets the shorter half-vector moved perpendicular to
    the longer one until the area is ``ratio`` times the bounding box (at least
    ``1e-9 |a|^2`` for axis-parallel segments). The change in the footprint is a
    strip of relative width ``ratio / 2`` along it, so the result stays continuous
    as the Jacobian becomes singular and tends to the exact limit of the area
    average (a trapezoid-weighted segment average), while Green's sum keeps a
    relative precision of about ``1e-16 / ratio`` (bounding box / area). Points
    (p = q = 0) are left alone (they become point samples).

    Parameters
    ----------
    p, q : array_like (N, 2)
        Half-edge vectors in texel units.
    ratio : float

    Returns
    -------
    p, q : ndarray (N, 2) float64
        Copies, with the shorter vector of the thin ones adjusted.
    """
    p = np.array(p, dtype=np.float64)
    q = np.array(q, dtype=np.float64)
    cross = p[:, 0] * q[:, 1] - p[:, 1] * q[:, 0]
    bbox = (np.abs(p[:, 0]) + np.abs(q[:, 0])) * (np.abs(p[:, 1]) + np.abs(q[:, 1]))
    lp = np.hypot(p[:, 0], p[:, 1])
    lq = np.hypot(q[:, 0], q[:, 1])
    la = np.maximum(lp, lq)
    target = np.maximum(ratio * bbox, 1e-9 * la * la)
    thin = (np.abs(cross) < target) & (la > 0)
    if not thin.any():
        return p, q
    swap = lq > lp
    a = np.where(swap[:, None], q, p)[thin]
    b = np.where(swap[:, None], p, q)[thin]
    lat = la[thin]
    n = np.stack([-a[:, 1], a[:, 0]], axis=1) / lat[:, None]
    along = (b * a).sum(axis=1) / (lat * lat)
    sign = np.where(cross[thin] < 0, -1.0, 1.0)
    if swap[thin].any():  # a x b has the opposite sign of p x q when swapped
        sign = np.where(swap[thin], -sign, sign)
    width = target[thin] / lat
    b_new = a * along[:, None] + n * (sign * width)[:, None]
    sw = swap[thin]
    idx = np.nonzero(thin)[0]
    p[idx[~sw]], q[idx[~sw]] = a[~sw], b_new[~sw]
    p[idx[sw]], q[idx[sw]] = b_new[sw], a[sw]
    return p, q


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
        Repeat/mirror fallback threshold; only the half-vectors whose extent along
        the integration axis is too large are shortened.

    Returns
    -------
    ndarray (N, C) float64
    """
    center = np.asarray(center, dtype=np.float64)
    p, q = thicken_parallelograms(p, q)
    cx, cy = center[:, 0], center[:, 1]
    sx = np.array([-1.0, 1.0, 1.0, -1.0])
    sy = np.array([-1.0, -1.0, 1.0, 1.0])
    xv = sx[None, :] * p[:, 0:1] + sy[None, :] * q[:, 0:1]
    yv = sx[None, :] * p[:, 1:2] + sy[None, :] * q[:, 1:2]
    area = 4.0 * (p[:, 0] * q[:, 1] - p[:, 1] * q[:, 0])

    def shrink(a_v, b_v, limit):
        # Recover p, q (in the current orientation) from the vertices and shorten
        # each one whose extent along the integration axis exceeds limit / 4.
        pa = 0.5 * (a_v[:, 1] - a_v[:, 0]), 0.5 * (b_v[:, 1] - b_v[:, 0])
        qa = 0.5 * (a_v[:, 3] - a_v[:, 0]), 0.5 * (b_v[:, 3] - b_v[:, 0])
        lim = 0.25 * (limit - 2.0)
        fp_ = np.minimum(1.0, lim / np.maximum(np.abs(pa[1]), 1e-300))
        fq_ = np.minimum(1.0, lim / np.maximum(np.abs(qa[1]), 1e-300))
        px, py = pa[0] * fp_, pa[1] * fp_
        qx, qy = qa[0] * fq_, qa[1] * fq_
        nav = sx[None, :] * px[:, None] + sy[None, :] * qx[:, None]
        nbv = sx[None, :] * py[:, None] + sy[None, :] * qy[:, None]
        return nav, nbv, 4.0 * (px * qy - py * qx)

    return average_polygons(texture, cx, cy, xv, yv, max_rows=max_rows, area=area, shrink=shrink)
