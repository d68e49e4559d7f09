"""Summed-area tables with exact fractional corners under every wrap mode.

Conventions
-----------
All coordinates here are in TEXEL units: x = u W along the width, y = v H along the
height, origin at the bottom-left corner of texel (0, 0); texel (i, j) covers
[j, j+1) x [i, i+1). The function integrated is the piecewise-constant
(nearest-texel) texture extended to the whole plane by the texture's wrap mode.

The table
---------
``table[i, j, c] = sum_{i' < i, j' < j} (pixels[i', j', c] - offset[c])`` with shape
(H+1, W+1, C). For float textures ``offset`` is the per-channel mean (centring keeps
the entries, and so the rounding of small queries, small); the table is accumulated in
``np.longdouble`` (80-bit on x86) one block of rows at a time and rounded once to
float64, so each entry is the correctly rounded centred sum (up to ~1e-18 relative
accumulation error). When every texel value is an integer (8/16-bit textures, or float
textures holding integers) the offset is the rounded integer mean, and the entries are
exact integers; for ``texture.integer_pixels`` the table is stored as int64 (exact by
construction). Both storages hold the same numbers, and every query converts entries to
float64 before any arithmetic, so the integer and float paths give bit-identical results
on the same values.

Bilinear interpolation of the table between lattice points is the exact integral of the
piecewise-constant texture over [0, x] x [0, y] for real x, y in [0, W] x [0, H].

Wrap modes without splitting
----------------------------
Per axis, the cumulative integral of the wrapped texture from 0 to X is written as
``alpha(X) G(r(X)) + kappa(X) G(W)`` with G the in-range cumulative and r in [0, W]:

* repeat: X = m W + r: alpha = 1, kappa = m.
* mirror (period 2W, odd periods reflected): X = 2W m + t; t <= W: alpha = 1, r = t,
  kappa = 2m; t > W: alpha = -1, r = 2W - t, kappa = 2m + 2.
* extend (edge texels continue): X < 0: alpha = X, r = 1 (G(1) is the edge column);
  0 <= X <= W: alpha = 1, r = X; X > W: alpha = W - X, r = W - 1, kappa = 1 + X - W.
* clip (zero outside): alpha = 1, r = clamp(X, 0, W), kappa = 0.

The 2-D cumulative is the tensor product
``C(X, Y) = ax ay S(r, s) + ax ky Row(r) + kx ay Col(s) + kx ky Tot`` with
``Row(r) = S(r, H)``, ``Col(s) = S(W, s)``, ``Tot = S(W, H)`` (the table's last row,
last column and corner): one bilinear lookup (4 entries of the 2-D table) per point,
plus 5 entries of a small 1-D copy of those margins (W + H + 3 entries) for the points
of queries that leave the texture rectangle, whatever the number of periods.

Evaluation
----------
Every query is a signed combination of cumulative values, ``sum_p sigma_p C(x_p, y_p)``
(:meth:`SummedAreaTable.signed_sum`): a rectangle is 4 points with signs (+, -, -, +),
the msat filter's box minus staircases is ~8 Sub + 20 points. Since C is linear in the
table entries, the combination is computed as ONE gather of all entries involved and
one weighted reduction with a coefficient per entry (a batched matrix-vector product),
with no per-point interpolation pass over the channels. Rows whose points all lie in
[0, W] x [0, H] (most, after the shift below) skip the wrap decomposition entirely, and
a rectangle at least one texel wide and tall inside it takes a dedicated path
(separable weights ``wy[r] wx[c] / area`` on its 4 x 4 entries, built on (4, n) rows).
All 2-D reads go through ``SummedAreaTable._gather`` (one ``np.take`` of a flat
(entries, C) view per chunk of queries, entries of a query contiguous).
Before evaluating, every query is *shifted* by a whole number of periods chosen from its
own lower corner (repeat/mirror) or towards the texture (extend: a rectangle entirely
left of 0 is moved so its right edge is at 0, which leaves its integral unchanged).
Subtracting a constant from kappa changes C by a function of one coordinate only, which
cancels in every rectangle, so this is exactly the grouping of the period terms by
(m1 - m0), (n1 - n0): nothing large cancels, a rectangle 1e9 periods wide costs the
same four point evaluations as a one-texel one.

Precision
---------
A query's rounding error is about eps * |entries| (the centred partial sums it reads);
measurements are in ``docs/precision.md``.

Oriented rectangles
-------------------
``rect_sum(x0, y0, x1, y1)`` is the ORIENTED integral
``int_{x0}^{x1} int_{y0}^{y1} f dy dx``: swapping x0 and x1 (or y0 and y1) flips its sign.
``rect_mean`` divides by the oriented area, so it does not depend on the order.
"""
from __future__ import annotations

import numpy as np

from ..texture import Texture
from ..wrap import period_shift

#: Name under which the table is cached on a :class:`~parasat.texture.Texture`.
TABLE_NAME = "sat"

#: Thin box axes narrower than this times their coordinate get centre-relative overlap
#: weights in :meth:`SummedAreaTable.rect_mean` (when the centre is given).
_REL_WEIGHTS = 2.0 ** -9

#: Rows are accumulated in blocks of about this many values (bounds build memory).
_BUILD_BLOCK_VALUES = 1 << 22

#: Signs of the corners (x1,y1), (x0,y1), (x1,y0), (x0,y0) of a rectangle sum.
_RECT_SIGNS = np.array([1.0, -1.0, -1.0, 1.0])


def _build_table(values: np.ndarray, offset: np.ndarray, dtype) -> np.ndarray:
    """Centred summed-area table of ``values`` (H, W, C); see the module docstring."""
    h, w, c = values.shape
    table = np.zeros((h + 1, w + 1, c), dtype=dtype)
    rows = max(1, _BUILD_BLOCK_VALUES // max(1, w * c))
    if dtype == np.int64:
        acc_type = np.int64
    else:
        acc_type = np.longdouble
    carry = np.zeros((w, c), dtype=acc_type)
    off = offset.astype(acc_type)
    for start in range(0, h, rows):
        stop = min(h, start + rows)
        blk = values[start:stop].astype(acc_type)
        blk -= off
        np.cumsum(blk, axis=1, out=blk)
        np.cumsum(blk, axis=0, out=blk)
        blk += carry
        carry = blk[-1].copy()
        table[start + 1:stop + 1, 1:, :] = blk  # one rounding to float64 here
    return table


def _all_small_integers(px: np.ndarray) -> bool:
    """True if every value is an integer of magnitude < 2^31 (checked by row blocks)."""
    rows = max(1, _BUILD_BLOCK_VALUES // max(1, px.shape[1] * px.shape[2]))
    for start in range(0, px.shape[0], rows):
        blk = px[start:start + rows]
        if not (np.all(np.abs(blk) < 2.0 ** 31) and np.all(blk == np.rint(blk))):
            return False
    return True


class SummedAreaTable:
    """Summed-area table of a :class:`~parasat.texture.Texture`, wrap-aware.

    Build it with :func:`sat_for` (cached on the texture as table ``"sat"``) or
    :meth:`from_texture`. All coordinates are texel units (x = u W, y = v H).

    Attributes
    ----------
    table : ndarray (H+1, W+1, C), float64 or int64
        Centred cumulative sums (see the module docstring).
    offset : ndarray (C,) float64
        The per-channel value subtracted from every texel before summing (the mean,
        or the rounded integer mean for integer-valued data).
    exact : bool
        True when the entries are exact (integer-valued data).
    wrap : str
        The texture's wrap mode.
    """

    def __init__(self, texture: Texture):
        self.height, self.width, self.channels = texture.shape
        self.wrap = texture.wrap
        h, w, c = texture.shape
        if texture.integer_pixels is not None:
            offset = np.rint(texture.pixels.mean(axis=(0, 1))).astype(np.int64)
            self.table = _build_table(texture.integer_pixels, offset, np.int64)
            self.offset = offset.astype(np.float64)
            self.exact = True
        else:
            px = texture.pixels
            integral = _all_small_integers(px)
            mean = px.mean(axis=(0, 1))
            offset = np.rint(mean) if integral else mean
            self.table = _build_table(px, offset, np.float64)
            self.offset = np.asarray(offset, dtype=np.float64)
            self.exact = integral
        self.table.setflags(write=False)
        # Flat (lattice point, channel) view for np.take; 1-D margins (small copies).
        self._flat = self.table.reshape(-1, c)
        self._corner_offsets = np.array([0, 1, w + 1, w + 2], dtype=np.intp)
        self.value_min, self.value_max = texture.value_range
        if self.wrap == "clip":
            self.value_min = np.minimum(self.value_min, 0.0)
            self.value_max = np.maximum(self.value_max, 0.0)

    @classmethod
    def from_texture(cls, texture: Texture) -> "SummedAreaTable":
        """Build the table of *texture* (use :func:`sat_for` to get the cached one)."""
        return cls(texture)

    # ------------------------------------------------------------- per axis
    def _axis(self, x: np.ndarray, n: int):
        """Per-axis decomposition ``(alpha, r, kappa)`` of the cumulative at *x*.

        ``int_0^x g(wrap(t)) dt = alpha G(r) + kappa G(n)`` with r in [0, n]; kappa is
        None when it is identically zero (clip).
        """
        wrap = self.wrap
        if wrap == "repeat":
            k = np.floor(x * (1.0 / n))
            r = x - k * n
            # floor(x / n) can be off by one ulp-wise; clipping then moves x by at most
            # an ulp of x, which changes C by a negligible amount
            np.clip(r, 0.0, n, out=r)
            return None, r, k
        if wrap == "mirror":
            k = np.floor(x / (2 * n))
            t = x - k * (2 * n)
            np.clip(t, 0.0, 2.0 * n, out=t)
            upper = t > n
            alpha = np.where(upper, -1.0, 1.0)
            r = np.where(upper, 2.0 * n - t, t)
            kappa = 2.0 * k + 2.0 * upper
            return alpha, r, kappa
        if wrap == "extend":
            left = x < 0
            right = x > n
            alpha = np.where(left, x, np.where(right, n - x, 1.0))
            r = np.where(left, min(1.0, n), np.where(right, n - 1.0, x))
            kappa = np.where(right, 1.0 + x - n, 0.0)
            return alpha, r, kappa
        # clip
        return None, np.clip(x, 0.0, n), None

    def shift_for(self, lo: np.ndarray, hi: np.ndarray, axis: int) -> np.ndarray:
        """Whole-period shift (texel units) for a query spanning [lo, hi] along *axis*.

        Adding the returned shift to every coordinate of a query (rectangle or
        footprint) whose extent along *axis* is [lo, hi] leaves its integral unchanged
        and brings it near the texture: repeat/mirror move lo into the first period,
        extend moves a query lying entirely outside onto the edge. Zero for clip.
        """
        n = self.width if axis == 0 else self.height
        lo = np.asarray(lo, dtype=np.float64)
        hi = np.asarray(hi, dtype=np.float64)
        if self.wrap == "extend":
            return np.where(hi < 0, -hi, np.where(lo > n, n - lo, 0.0))
        if self.wrap == "clip":
            return np.zeros(np.broadcast(lo, hi).shape)
        return period_shift(lo, n, self.wrap)

    # ---------------------------------------------------------- cumulative
    def signed_sum(self, xs, ys, sigma, inside=None) -> np.ndarray:
        """``sum_p sigma_p C(xs_p, ys_p)`` per row: signed sums of centred cumulatives.

        Parameters
        ----------
        xs, ys : ndarray (n, P), texel units
            Points of each query row, already shifted with :meth:`shift_for`
            (precision, not correctness, depends on it).
        sigma : ndarray (P,) or (n, P)
            Signed coefficients (e.g. ``(+1, -1, -1, +1)`` for a rectangle).
        inside : ndarray (n,) bool, optional
            Rows known to have every point in [0, W] x [0, H] up to rounding (e.g. from
            the query's bounding box); computed from the points when omitted.

        Returns
        -------
        ndarray (n, C) float64
            The combination of ``C`` (the integral of ``pixels - offset`` from the
            origin; inside the texture only under clip). Every point is a bilinear
            interpolation of 4 entries of the 2-D table; the whole combination is one
            gather and one weighted reduction (coefficient per entry). Points of rows
            that leave the texture rectangle also read 5 entries of the 1-D margin
            table (the 2-D table's last row, last column and corner: ``Row``, ``Col``
            and ``Tot``), with coefficient 0 where they are not past a period boundary.
        """
        xs = np.asarray(xs, dtype=np.float64)
        ys = np.asarray(ys, dtype=np.float64)
        n, npts = xs.shape
        w, h = self.width, self.height
        sigma = np.asarray(sigma, dtype=np.float64)
        if sigma.shape != (n, npts):
            sigma = np.broadcast_to(sigma, (n, npts))
        if inside is None:
            inside = (xs.min(axis=1) >= 0) & (xs.max(axis=1) <= w) & (ys.min(axis=1) >= 0) & (ys.max(axis=1) <= h)
        if inside.all():
            return self._signed_sum_inside(xs, ys, sigma)
        if not inside.any():
            return self._signed_sum_wrapped(xs, ys, sigma)
        out = np.empty((n, self.channels))
        out[inside] = self._signed_sum_inside(xs[inside], ys[inside], sigma[inside])
        out[~inside] = self._signed_sum_wrapped(xs[~inside], ys[~inside], sigma[~inside])
        return out

    def _block_offsets(self):
        """Flat offsets of a lattice point's 2 x 2 block: (i, j), (i, j+1), (i+1, j), (i+1, j+1)."""
        w1 = self.width + 1
        return (0, 1, w1, w1 + 1)

    def _bilinear_terms(self, x, y, sig):
        """Block bases and coefficients of ``sum_p sig_p S(x_p, y_p)``, points in [0, W] x [0, H].

        ``x, y, sig`` are (n, P); returns ``base`` (n, P) intp (flat lattice index of
        each point's block corner (i, j)) and ``cf`` (n, P, 4) float64, the
        coefficients of the block's entries in :meth:`_block_offsets` order, for
        :meth:`_combine_blocks`. Points up to an ulp outside the rectangle extrapolate
        linearly (no index leaves the table; callers guarantee x, y > -1).
        """
        w, h = self.width, self.height
        w1 = w + 1
        n, npts = x.shape
        j = x.astype(np.intp)  # truncation: points within an ulp below 0 give 0
        np.minimum(j, w - 1, out=j)
        i = y.astype(np.intp)
        np.minimum(i, h - 1, out=i)
        fx = x - j
        fy = y - i
        i *= w1
        i += j
        a = np.multiply(sig, fy, out=fy)  # sig fy
        b = sig - a  # sig (1 - fy)
        cf = np.empty((n, npts, 4))
        np.multiply(b, fx, out=cf[..., 1])
        np.subtract(b, cf[..., 1], out=cf[..., 0])
        np.multiply(a, fx, out=cf[..., 3])
        np.subtract(a, cf[..., 3], out=cf[..., 2])
        return i, cf

    def _combine_blocks(self, base, cf):
        """``sum_{p, e} cf[n, p, e] table[base[n, p] + offset_e]`` -> (n, C).

        The entries are gathered point by point (each point's 2 x 2 block together,
        rows one after the other: the fastest order measured for the gather, against
        one gather per block entry) and reduced with one batched matmul.
        """
        n, npts = base.shape
        idx = np.empty((n, npts, 4), dtype=np.intp)
        for e, off in enumerate(self._block_offsets()):
            np.add(base, off, out=idx[..., e])
        vals = self._gather(idx.reshape(-1)).reshape(n, 4 * npts, self.channels)
        return np.matmul(cf.reshape(n, 1, 4 * npts), vals)[:, 0, :]

    def _signed_sum_inside(self, xs, ys, sigma):
        """:meth:`signed_sum` for rows whose points all lie in [0, W] x [0, H]."""
        base, cf = self._bilinear_terms(xs, ys, sigma)
        return self._combine_blocks(base, cf)

    def _margin_table(self):
        """1-D margin table (W+H+3, C) float64: the 2-D table's last row ``Row(j)``
        (W+1 entries), last column ``Col(i)`` (H+1) and corner ``Tot`` (built once)."""
        mt = getattr(self, "_margins", None)
        if mt is None:
            h, w = self.height, self.width
            mt = np.concatenate([self.table[h, :, :], self.table[:, w, :], self.table[h, w][None, :]])
            mt = mt.astype(np.float64)
            mt.setflags(write=False)
            self._margins = mt
        return mt

    def _signed_sum_wrapped(self, xs, ys, sigma):
        """:meth:`signed_sum` for rows with points outside the texture rectangle.

        ``C(X, Y) = ax ay S(r, s) + ax ky Row(r) + kx ay Col(s) + kx ky Tot`` per point
        (see the module docstring): the S terms are 4 entries of the 2-D table, the
        others 5 entries of the 1-D margin table.
        """
        n, npts = xs.shape
        w, h = self.width, self.height
        ax, r, kx = self._axis(xs.reshape(-1), w)
        ay, s, ky = self._axis(ys.reshape(-1), h)
        sg = np.ascontiguousarray(sigma).reshape(-1)
        sig = sg
        if ax is not None:
            sig = sig * ax
        if ay is not None:
            sig = sig * ay
        base, cf = self._bilinear_terms(r.reshape(n, npts), s.reshape(n, npts), sig.reshape(n, npts))
        out = self._combine_blocks(base, cf)
        if kx is None and ky is None:  # clip: no period terms
            return out
        zero = np.zeros(sg.size)
        kxp = zero if kx is None else kx
        kyp = zero if ky is None else ky
        if not (kxp.any() or kyp.any()):
            return out
        axp = 1.0 if ax is None else ax
        ayp = 1.0 if ay is None else ay
        j = np.minimum(r.astype(np.intp), w - 1)
        i = np.minimum(s.astype(np.intp), h - 1)
        fx = r - j
        fy = s - i
        midx = np.empty((n, 5, npts), dtype=np.intp)
        mcf = np.empty((n, 5, npts))
        midx[:, 0] = j.reshape(n, npts)
        midx[:, 1] = midx[:, 0] + 1
        midx[:, 2] = (i + (w + 1)).reshape(n, npts)
        midx[:, 3] = midx[:, 2] + 1
        midx[:, 4] = w + h + 2
        rowc = (sg * axp * kyp).reshape(n, npts)
        colc = (sg * ayp * kxp).reshape(n, npts)
        np.multiply(rowc, fx.reshape(n, npts), out=mcf[:, 1])
        np.subtract(rowc, mcf[:, 1], out=mcf[:, 0])
        np.multiply(colc, fy.reshape(n, npts), out=mcf[:, 3])
        np.subtract(colc, mcf[:, 3], out=mcf[:, 2])
        mcf[:, 4] = (sg * kxp * kyp).reshape(n, npts)
        mt = self._margin_table()
        vals = mt.take(midx.reshape(-1), axis=0)
        out += np.matmul(mcf.reshape(n, 1, 5 * npts), vals.reshape(n, 5 * npts, self.channels))[:, 0, :]
        return out

    def _gather(self, idx, shift=0):
        """Table entries ``(idx.size, C)`` float64 at flat lattice indices ``idx + shift``.

        ``idx`` is 1-D intp; ``shift`` is applied by taking from the flat view
        ``_flat[shift:]`` (no index array is added to). Every read of the 2-D table goes
        through here (the benchmark wraps it to time a bare gather of exactly the same
        entries).
        """
        vals = (self._flat[shift:] if shift else self._flat).take(idx, axis=0)
        if vals.dtype != np.float64:
            vals = vals.astype(np.float64)
        return vals

    def _combine(self, idx, coef):
        """``sum_k coef[n, k] table[idx[n, k]]`` -> (n, C): one gather, one batched matmul.

        ``idx`` and ``coef`` have the same shape (n, ...) and are C-contiguous.
        """
        n = idx.shape[0]
        k = idx.size // max(n, 1)
        vals = self._gather(idx.reshape(-1))
        return np.matmul(coef.reshape(n, 1, k), vals.reshape(n, k, self.channels))[:, 0, :]

    _reduce = _combine

    def _wide_inside_mean(self, x0, y0, x1, y1):
        """Means over rectangles ``x0 + 1 <= x1 <= W``, ``y0 + 1 <= y1 <= H``, x0, y0 >= 0.

        The 16 entries (rows i0, i0+1, i1, i1+1 by columns j0, j0+1, j1, j1+1) get the
        separable coefficients ``wy[r] wx[c] / area``; weights and indices are built
        one (4, n) row at a time, the gather and the reduction per rectangle.
        """
        n = x0.size
        w, h = self.width, self.height
        w1 = w + 1
        j0 = x0.astype(np.intp)
        j1 = x1.astype(np.intp)
        np.minimum(j1, w - 1, out=j1)
        i0 = y0.astype(np.intp)
        i1 = y1.astype(np.intp)
        np.minimum(i1, h - 1, out=i1)
        wx = np.empty((4, n))
        wy = np.empty((4, n))
        np.subtract(x0, j0, out=wx[1])
        np.subtract(wx[1], 1.0, out=wx[0])  # -(1 - fx0)
        np.negative(wx[1], out=wx[1])  # -fx0
        np.subtract(x1, j1, out=wx[3])  # fx1
        np.subtract(1.0, wx[3], out=wx[2])  # 1 - fx1
        np.subtract(y0, i0, out=wy[1])
        np.subtract(wy[1], 1.0, out=wy[0])
        np.negative(wy[1], out=wy[1])
        np.subtract(y1, i1, out=wy[3])
        np.subtract(1.0, wy[3], out=wy[2])
        inv = (x1 - x0) * (y1 - y0)
        np.divide(1.0, inv, out=inv)
        wy *= inv
        coef = np.multiply(wy[:, None, :], wx[None, :, :])  # (4 rows, 4 cols, n)
        cols = np.empty((4, n), dtype=np.intp)
        cols[0] = j0
        np.add(j0, 1, out=cols[1])
        cols[2] = j1
        np.add(j1, 1, out=cols[3])
        rows = np.empty((4, n), dtype=np.intp)
        np.multiply(i0, w1, out=rows[0])
        np.add(rows[0], w1, out=rows[1])
        np.multiply(i1, w1, out=rows[2])
        np.add(rows[2], w1, out=rows[3])
        idx = np.add(rows.T[:, :, None], cols.T[:, None, :])  # (n, 4, 4): rectangle by rectangle
        vals = self._gather(idx.reshape(-1)).reshape(n, 16, self.channels)
        out = np.matmul(coef.reshape(16, n).T[:, None, :], vals)[:, 0, :]
        out += self.offset
        return out

    def cumulative(self, x, y) -> np.ndarray:
        """Centred cumulative ``C(x, y)`` at points in texel units, shape ``x.shape + (C,)``.

        ``C`` integrates ``pixels - offset`` (inside the texture for clip) from the
        origin; rectangle sums are ``C(x1,y1) - C(x0,y1) - C(x1,y0) + C(x0,y0)``. Points
        should already be shifted with :meth:`shift_for` (precision, not correctness).
        """
        x = np.asarray(x, dtype=np.float64)
        y = np.asarray(y, dtype=np.float64)
        shape = np.broadcast(x, y).shape
        xs = np.broadcast_to(x, shape).reshape(-1, 1)
        ys = np.broadcast_to(y, shape).reshape(-1, 1)
        out = self.signed_sum(xs, ys, np.ones(1))
        return out.reshape(shape + (self.channels,))

    # ---------------------------------------------------------- rectangles
    def _prep(self, x0, y0, x1, y1):
        x0, y0, x1, y1 = (np.asarray(a, dtype=np.float64) for a in (x0, y0, x1, y1))
        shape = np.broadcast(x0, y0, x1, y1).shape
        x0, y0, x1, y1 = (np.broadcast_to(a, shape).ravel() for a in (x0, y0, x1, y1))
        if not (np.isfinite(x0).all() and np.isfinite(x1).all() and np.isfinite(y0).all() and np.isfinite(y1).all()):
            raise ValueError("rectangle corners must be finite")
        return shape, x0, y0, x1, y1

    def _centred_rect(self, x0, y0, x1, y1):
        sx = self.shift_for(np.minimum(x0, x1), np.maximum(x0, x1), 0)
        sy = self.shift_for(np.minimum(y0, y1), np.maximum(y0, y1), 1)
        a, b = x0 + sx, x1 + sx
        cc, d = y0 + sy, y1 + sy
        xs = np.stack([b, a, b, a], axis=1)
        ys = np.stack([d, d, cc, cc], axis=1)
        out = self.signed_sum(xs, ys, _RECT_SIGNS)
        if self.wrap == "clip":
            # outside the texture the clipped corners coincide and their terms cancel
            # only up to the reduction's rounding: make that exactly 0
            w, h = self.width, self.height
            empty = (np.clip(a, 0, w) == np.clip(b, 0, w)) | (np.clip(cc, 0, h) == np.clip(d, 0, h))
            out[empty] = 0.0
        return out

    def _offset_area(self, x0, y0, x1, y1):
        """Oriented area over which ``offset`` is added back (the clipped area for clip)."""
        if self.wrap == "clip":
            w, h = self.width, self.height
            return (np.clip(x1, 0, w) - np.clip(x0, 0, w)) * (np.clip(y1, 0, h) - np.clip(y0, 0, h))
        return (x1 - x0) * (y1 - y0)

    def rect_sum(self, x0, y0, x1, y1) -> np.ndarray:
        """Exact oriented integral of the wrapped texture over rectangles.

        Parameters
        ----------
        x0, y0, x1, y1 : array_like, broadcastable, texel units
            Opposite corners; any real values, any number of periods wide.

        Returns
        -------
        ndarray, shape ``broadcast_shape + (C,)``, float64
            ``int_{x0}^{x1} int_{y0}^{y1} f(x, y) dy dx`` (sign flips with x0 <-> x1 or
            y0 <-> y1). O(1) per rectangle: 16 entries of the 2-D table.

        Raises
        ------
        ValueError
            If a corner is not finite.
        """
        shape, x0, y0, x1, y1 = self._prep(x0, y0, x1, y1)
        out = self._centred_rect(x0, y0, x1, y1)
        out += self._offset_area(x0, y0, x1, y1)[:, None] * self.offset
        return out.reshape(shape + (self.channels,))

    def rect_mean(self, x0, y0, x1, y1, center=None, half=None) -> np.ndarray:
        """Average of the wrapped texture over rectangles (texel units).

        Independent of corner order. Axes narrower than one texel are evaluated as the
        overlap-weighted average of the (at most two) whole texel columns/rows they
        touch, which is an identity for the piecewise-constant texture and keeps full
        relative precision for tiny rectangles. A zero-width axis therefore gives the
        limit: the average along the segment (one zero axis) or the point sample of
        the texel containing the point (both), with texel j covering [j, j+1).

        ``center`` (N, 2) and ``half`` (ex, ey) optionally give the same rectangles as
        centre and half-extents (one rectangle per flattened corner entry); the
        overlap weights of thin axes narrower than ``2^-9 |x|`` are then taken
        relative to the centre, so they do not inherit the rounding of ``cx -+ ex`` (a
        1e-6-texel box at x = 64 would otherwise carry a 1.4e-8 relative weight
        error); wider axes keep the corner formula (bit-identical results).

        Returns
        -------
        ndarray, shape ``broadcast_shape + (C,)``, float64
        """
        shape, x0, y0, x1, y1 = self._prep(x0, y0, x1, y1)
        xl, xh = np.minimum(x0, x1), np.maximum(x0, x1)
        yl, yh = np.minimum(y0, y1), np.maximum(y0, y1)
        out = np.empty((xl.size, self.channels))
        thin_x = (xh - xl) < 1.0
        thin_y = (yh - yl) < 1.0
        thin = thin_x | thin_y
        wide = ~thin
        if wide.all():
            out = self._wide_mean(xl, yl, xh, yh)
        elif wide.any():
            out[wide] = self._wide_mean(xl[wide], yl[wide], xh[wide], yh[wide])
        if thin.any():
            rel = None
            if center is not None:
                c = np.asarray(center, dtype=np.float64).reshape(-1, 2)[thin]
                rel = (c[:, 0], np.asarray(half[0], dtype=np.float64).ravel()[thin],
                       c[:, 1], np.asarray(half[1], dtype=np.float64).ravel()[thin])
            out[thin] = self._thin_mean(xl[thin], yl[thin], xh[thin], yh[thin], thin_x[thin], thin_y[thin], rel)
        return out.reshape(shape + (self.channels,))

    def _wide_mean(self, xl, yl, xh, yh):
        """Means over rectangles at least one texel wide and tall (xl < xh, yl < yh)."""
        w, h = self.width, self.height
        fast = (xl >= 0) & (xh <= w) & (yl >= 0) & (yh <= h)
        if fast.all():
            return self._wide_inside_mean(xl, yl, xh, yh)
        out = np.empty((xl.size, self.channels))
        if fast.any():
            out[fast] = self._wide_inside_mean(xl[fast], yl[fast], xh[fast], yh[fast])
        rest = ~fast
        a, b, cc, d = xl[rest], yl[rest], xh[rest], yh[rest]
        area = (cc - a) * (d - b)
        res = self._centred_rect(a, b, cc, d) / area[:, None]
        res += (self._offset_area(a, b, cc, d) / area)[:, None] * self.offset
        out[rest] = res
        return out

    @staticmethod
    def _pieces(lo, hi, thin, mid=None, half=None):
        """Up to two pieces per axis: (start, end, weight) arrays of shape (n, 2)."""
        j = np.floor(lo)
        width = hi - lo
        safe = np.where(width > 0, width, 1.0)
        w1 = np.where(width > 0, (np.minimum(hi, j + 1.0) - lo) / safe, 1.0)
        w2 = np.where(width > 0, np.maximum(hi - (j + 1.0), 0.0) / safe, 0.0)
        if mid is not None:
            # Where the box is tiny against its coordinates, the corners' own rounding
            # (ulp(x) / width > ~1e-13 relative) would dominate: take the weights
            # relative to the centre instead, where (j + 1) - mid is exact.
            h2 = 2.0 * np.abs(half)
            rel = thin & (width > 0) & (h2 > 0) & (width < _REL_WEIGHTS * np.maximum(np.abs(lo), np.abs(hi)))
            if rel.any():
                r1 = np.clip((((j + 1.0) - mid) + np.abs(half)) / np.where(rel, h2, 1.0), 0.0, 1.0)
                w1 = np.where(rel, r1, w1)
                w2 = np.where(rel, 1.0 - r1, w2)
        starts = np.stack([np.where(thin, j, lo), j + 1.0], axis=1)
        ends = np.stack([np.where(thin, j + 1.0, hi), j + 2.0], axis=1)
        weights = np.stack([np.where(thin, w1, 1.0), np.where(thin, w2, 0.0)], axis=1)
        return starts, ends, weights

    def _thin_mean(self, xl, yl, xh, yh, thin_x, thin_y, rel=None):
        cx, hx, cy, hy = rel if rel is not None else (None, None, None, None)
        sx, ex, wx = self._pieces(xl, xh, thin_x, cx, hx)
        sy, ey, wy = self._pieces(yl, yh, thin_y, cy, hy)
        a = np.repeat(sx, 2, axis=1)
        cc = np.repeat(ex, 2, axis=1)
        b = np.tile(sy, (1, 2))
        d = np.tile(ey, (1, 2))
        wgt = np.repeat(wx, 2, axis=1) * np.tile(wy, (1, 2))  # (n, 4)
        area = (cc - a) * (d - b)
        a, b, cc, d, area = (v.ravel() for v in (a, b, cc, d, area))
        means = self._centred_rect(a, b, cc, d) / area[:, None]
        means += (self._offset_area(a, b, cc, d) / area)[:, None] * self.offset
        means = means.reshape(xl.size, 4, self.channels)
        return np.einsum("nk,nkc->nc", wgt, means)

    def clip_range(self, values: np.ndarray) -> np.ndarray:
        """Clip averages into the texture's value range, in place, and return them.

        Averages of the texture cannot leave [min, max] (with 0 included under clip);
        this only removes rounding overshoots of order 1e-16 relative.
        """
        np.clip(values, self.value_min, self.value_max, out=values)
        return values

    def __repr__(self) -> str:
        kind = "int64" if self.table.dtype == np.int64 else "float64"
        return f"SummedAreaTable({self.width}x{self.height}x{self.channels}, {kind}, wrap={self.wrap!r})"


def sat_for(texture: Texture) -> SummedAreaTable:
    """The (cached) :class:`SummedAreaTable` of *texture*, built on first use as ``"sat"``."""
    return texture.table(TABLE_NAME, SummedAreaTable.from_texture)
