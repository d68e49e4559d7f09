"""Per-row prefix integrals of the mean-centred texture, for the exact filter.

In texel units the texture is ``f(x, y) = g_i(x)`` on row band ``i <= y < i+1``. Per
row the tables hold ``F_i(x) = int_0^x (g_i - mean)`` and ``G_i(x) = int_0^x F_i`` at the
integer knots; :class:`RowIntegrals` continues them in closed form along x under every
wrap mode (repeat: ``x = m W + r`` gives ``F(x) = m T + F(r)`` and a closed form for G;
mirror: the same with period 2W over the reflected row; extend: linear / quadratic
growth with the edge texel; clip: 0 outside, one extra constant row standing for
everything outside the texture) and maps unwrapped row bands to table rows.
:func:`row_integrals_for` and :func:`column_integrals_for` (the transposed texture) are
the cached tables; :mod:`parasat.polygon_integral` integrates over polygons with them.
"""
from __future__ import annotations

import numpy as np

from ..wrap import wrap_index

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
        # Flat view for fast gathers: texel (i, j) is flat[i * sr + j * sc].
        if pixels.flags.c_contiguous:
            self._flat, self._sr, self._sc = pixels.reshape(h * w, c), w, 1
        elif pixels.transpose(1, 0, 2).flags.c_contiguous:  # the column orientation
            self._flat, self._sr, self._sc = pixels.transpose(1, 0, 2).reshape(h * w, c), 1, h
        else:
            self._flat, self._sr, self._sc = np.ascontiguousarray(pixels).reshape(h * w, c), w, 1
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

    def _at(self, table, row, col):
        """``table[row, col]`` for the (rows, W + 1, C) tables, via one flat take."""
        return table.reshape(-1, table.shape[2]).take(row * table.shape[1] + col, axis=0)

    @property
    def channels(self) -> int:
        """Number of channels C."""
        return self.F.shape[2]

    @property
    def nbytes(self) -> int:
        """Memory held by the tables in bytes (F and G)."""
        return self.F.nbytes + self.G.nbytes

    # -------------------------------------------------------------- rows
    def map_rows(self, k):
        """Table row of unwrapped row band *k* (bands -1 / H are the merged outside
        bands under extend and clip)."""
        rows, valid = wrap_index(k, self.height, self.wrap)
        if valid is None:
            return rows
        return np.where(valid, rows, self.height)  # clip: the constant row

    # ------------------------------------------------- periodic helpers
    def _split(self, j):
        m = np.floor_divide(j, self.period)
        return m, j - m * self.period

    def _Fp(self, row, r):
        w = self.width
        if self.wrap == "repeat":
            return self._at(self.F, row, r)
        lo = r <= w
        a = self._at(self.F, row, np.minimum(r, w))
        b = 2.0 * self.T[row] - self._at(self.F, row, np.clip(2 * w - r, 0, w))
        return np.where(lo[:, None], a, b)

    def _Gp(self, row, r):
        w = self.width
        if self.wrap == "repeat":
            return self._at(self.G, row, r)
        lo = r <= w
        a = self._at(self.G, row, np.minimum(r, w))
        b = 2.0 * self.T[row] * (r - w)[:, None] + self._at(self.G, row, np.clip(2 * w - r, 0, w))
        return np.where(lo[:, None], a, b)

    def _Tp(self, row):
        return self.T[row] * (2.0 if self.wrap == "mirror" else 1.0)

    def _GWp(self, row):
        if self.wrap == "mirror":
            return 2.0 * self.width * self.T[row]
        return self.GW[row]

    # ---------------------------------------------------- public pieces
    def knot_F(self, row, j):
        """``F`` at integer knot *j* (unwrapped), (n, C)."""
        if self.periodic:
            m, r = self._split(j)
            return self._Tp(row) * m[:, None] + self._Fp(row, r)
        w = self.width
        jf = j.astype(np.float64)[:, None]
        inner = self._at(self.F, row, np.clip(j, 0, w))
        left = self.eL[row] * jf
        right = self.T[row] + self.eR[row] * (jf - w)
        return np.where((j <= 0)[:, None], left, np.where((j >= w)[:, None], right, inner))

    def _knot_G(self, row, j):
        w = self.width
        jf = j.astype(np.float64)[:, None]
        inner = self._at(self.G, row, np.clip(j, 0, w))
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

    # ------------------------------------- pieces relative to a local value v0
    #: Spans of at most this many texels are summed from the texels themselves
    #: instead of differencing table entries (whose size reflects everything to
    #: the left in the row: a bright sun would otherwise leak rounding into a dark
    #: neighbourhood).
    SHORT_SPAN = 8

    def true_value(self, row, j):
        """Texel value (not centred) of unwrapped texel *j* in table row *row*, (n, C)."""
        col, valid = wrap_index(j, self.width, self.wrap)
        if valid is None:
            return self._flat.take(row * self._sr + col * self._sc, axis=0)
        inside = (row < self.height) & valid  # clip: the extra row and columns outside are 0
        vals = self._flat.take(np.minimum(row, self.height - 1) * self._sr + col * self._sc, axis=0)
        return np.where(inside[:, None], vals, 0.0)

    def value_g(self, row, j, v0):
        """``f - v0`` at unwrapped texel *j* (exactly 0 where the texel equals v0)."""
        return self.true_value(row, j) - v0

    def _run(self, row, start, span, v0):
        """``f - v0`` at texels start .. start + span - 1 (0 beyond), (n, K, C)."""
        k = int(span.max())
        offs = np.arange(k)
        n = start.shape[0]
        vals = self.true_value(np.repeat(row, k), (start[:, None] + offs[None, :]).ravel())
        vals = vals.reshape(n, k, -1) - v0[:, None, :]
        return np.where((offs[None, :] < span[:, None])[:, :, None], vals, 0.0)

    def fdiff_g(self, row, a, b, v0):
        """``sum_{b <= t < a} (f_t - v0)`` for integer knots a >= b, (n, C)."""
        span = a - b
        out = np.zeros(v0.shape)
        short = np.nonzero((span > 0) & (span <= self.SHORT_SPAN))[0]
        if short.size:
            out[short] = self._run(row[short], b[short], span[short], v0[short]).sum(axis=1)
        long_ = np.nonzero(span > self.SHORT_SPAN)[0]
        if long_.size:
            r, a_, b_ = row[long_], a[long_], b[long_]
            out[long_] = (self.fdiff(r, a_, b_)
                          + (self.mean - v0[long_]) * span[long_].astype(np.float64)[:, None])
        return out

    def gdiff_rel_g(self, row, a, b, v0):
        """``int_a^b (F_g(t) - F_g(a)) dt`` with ``g = f - v0``, knots a <= b, (n, C)."""
        span = b - a
        out = np.zeros(v0.shape)
        short = np.nonzero((span > 0) & (span <= self.SHORT_SPAN))[0]
        if short.size:
            sp = span[short]
            g = self._run(row[short], a[short], sp, v0[short])
            before = np.cumsum(g, axis=1) - g  # sum of the texels before each one
            live = (np.arange(g.shape[1])[None, :] < sp[:, None])[:, :, None]
            out[short] = np.where(live, before + 0.5 * g, 0.0).sum(axis=1)
        long_ = np.nonzero(span > self.SHORT_SPAN)[0]
        if long_.size:
            r, a_, b_ = row[long_], a[long_], b[long_]
            L = span[long_].astype(np.float64)[:, None]
            out[long_] = self.gdiff_rel(r, a_, b_) + 0.5 * (self.mean - v0[long_]) * L * L
        return out


def row_integrals_for(texture) -> RowIntegrals:
    """The texture's row tables (cached as ``texture.table("row_integrals")``)."""
    return texture.table("row_integrals",
                         lambda t: RowIntegrals(t.pixels, t.wrap, t.mean))


def column_integrals_for(texture) -> RowIntegrals:
    """Tables of the transposed texture (cached as ``"column_integrals"``), used for
    footprints that cross fewer columns than rows."""
    return texture.table("column_integrals",
                         lambda t: RowIntegrals(t.pixels.transpose(1, 0, 2), t.wrap, t.mean))
