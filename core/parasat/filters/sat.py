"""Crow (1984) summed-area-table filter: the average over the footprint's bounding box.

The pixel parallelogram ``c + J [s, t]``, s, t in [-1/2, 1/2] (texel units), is replaced
by its axis-aligned bounding box with half-extents ``ex = (|J00| + |J01|) / 2`` and
``ey = (|J10| + |J11|) / 2``; the result is the exact average of the piecewise-constant
texture over that box (fractional corners by bilinear interpolation of the SAT, any
wrap mode, any size; see :mod:`parasat.tables.sat`). It over-blurs thin diagonal
footprints; :mod:`parasat.filters.msat` corrects that.

Small boxes (at most ``DIRECT_SPAN`` = 8 texels wide and tall) whose table answer may
be off by more than 1e-10 relative (high dynamic range: see :func:`box_mean`) are summed
again directly from their texels with exact overlap weights.

Degenerate boxes: a box narrower than one texel along an axis is evaluated as the
overlap-weighted average of the whole texel columns/rows it touches (exact, and precise
for tiny boxes), so a zero-width box gives the average along the segment and a point
footprint the point sample of the texel containing it; never a division by zero.
Results are clipped into the texture's [min, max] (with 0 under clip); that clip only
removes rounding overshoots.

Table reads (``table_reads``): entries of the 2-D SAT read, 16 per box (4 corners, each
a bilinear interpolation of 4 entries), 64 when the box is thinner than a texel along
either axis (4 texel-aligned boxes, two of weight 0 when only one axis is thin). Not
counted: the 1-D margin table (W+H+3 entries, cache resident) read for boxes that leave
the texture rectangle, and the texels of the rare small boxes re-summed directly.
"""
from __future__ import annotations

import numpy as np

from ..tables.sat import sat_for
from ..wrap import fetch, floor_index
from .options import check_options

TABLES = ("sat",)
OPTIONS = ()

#: Footprints per internal chunk (measured: 8192 is ~2x faster than 65536).
_CHUNK = 8192


def box_half_extents(jac):
    """Half-extents ``(ex, ey)`` (texel units) of the footprint bounding boxes.

    Parameters
    ----------
    jac : ndarray (N, 2, 2)
        Jacobian in texel units per pixel.
    """
    a = np.abs(jac)
    return 0.5 * (a[:, 0, 0] + a[:, 0, 1]), 0.5 * (a[:, 1, 0] + a[:, 1, 1])


def box_mean(sat, center, ex, ey, texture=None):
    """Mean over boxes ``[cx-ex, cx+ex] x [cy-ey, cy+ey]`` (texel units), clipped to range.

    With ``texture``, a box at most :data:`DIRECT_SPAN` texels wide and tall whose table
    answer may be off by more than :data:`DIRECT_RTOL` (1e-10) relative (a-posteriori estimate
    ``16 eps max|table| / area``: the table's absolute rounding over the query's
    divisor) is summed again directly from its texels with overlap weights taken
    relative to the centre: the same exact average with the relative precision of the
    texels themselves. That matters for high dynamic range: next to a 1e6 sun in a
    1e-6 sky the centred entries reach 2e7 and a dark region's table answer is off by
    ~1e-6 relative. Elsewhere the table answer is kept (bit for bit).
    """
    cx, cy = center[:, 0], center[:, 1]
    out = sat.rect_mean(cx - ex, cy - ey, cx + ex, cy + ey, center=center, half=(ex, ey))
    if texture is not None and out.size:
        big = sat.abs_max
        divisor = np.maximum(2.0 * ex, 1.0) * np.maximum(2.0 * ey, 1.0)
        est = 16.0 * np.finfo(np.float64).eps * big / divisor
        redo = (2.0 * ex <= DIRECT_SPAN) & (2.0 * ey <= DIRECT_SPAN) & \
            (est[:, None] > DIRECT_RTOL * np.abs(out)).any(axis=1)
        if redo.any():
            out[redo] = _direct_mean(texture, center[redo], ex[redo], ey[redo])
    return sat.clip_range(out)


#: Relative error above which :func:`box_mean` re-sums a small box from its texels.
DIRECT_RTOL = 1e-10

#: Boxes at most this many texels wide and tall are summed directly from the texels
#: by :func:`box_mean` (when given the texture).
DIRECT_SPAN = 8.0


def _axis_overlaps(c, e):
    """First cell and overlap weights (n, K) of [c - e, c + e] with cells j0 .. j0+K-1,
    relative to c; a zero-width interval puts weight 1 on the cell containing c."""
    j0 = np.floor(c - e)
    k = int(np.max(np.floor(c + e) - j0, initial=0)) + 1
    j = j0[:, None] + np.arange(k)[None, :]
    lo = np.maximum(j - c[:, None], -e[:, None])
    hi = np.minimum((j + 1.0) - c[:, None], e[:, None])
    w = np.clip(hi - lo, 0.0, None)
    zero = e == 0
    if zero.any():
        w[zero] = 0.0
        w[zero, 0] = 1.0
        j0 = np.where(zero, np.floor(c), j0)
    return j0, w


def _direct_mean(texture, center, ex, ey):
    """Overlap-weighted texel average over small boxes (see :func:`box_mean`)."""
    j0, wx = _axis_overlaps(center[:, 0], ex)
    i0, wy = _axis_overlaps(center[:, 1], ey)
    kx, ky = wx.shape[1], wy.shape[1]
    rows = floor_index(i0)[:, None, None] + np.arange(ky)[None, :, None]
    cols = floor_index(j0)[:, None, None] + np.arange(kx)[None, None, :]
    vals = fetch(texture.pixels, texture.wrap, np.broadcast_to(rows, (rows.shape[0], ky, kx)),
                 np.broadcast_to(cols, (cols.shape[0], ky, kx)))
    # normalise each axis first: the product of two tiny widths may underflow
    wx = wx / np.where(wx.sum(axis=1) > 0, wx.sum(axis=1), 1.0)[:, None]
    wy = wy / np.where(wy.sum(axis=1) > 0, wy.sum(axis=1), 1.0)[:, None]
    return np.einsum("ni,nj,nijc->nc", wy, wx, vals)


def filter_texels(texture, center, jacobian, **options):
    """Average over each footprint's bounding box.

    Parameters
    ----------
    texture, center, jacobian : Texture, ndarray (N, 2), ndarray (N, 2, 2)
        In texel units; the Jacobian spans the box that is averaged.
        (The signature of every filter: see :mod:`parasat.filters`.)
    **options
        None accepted (:class:`~parasat.filters.options.UnknownOptionError`).

    Returns
    -------
    ndarray (N, C) float64
    """
    check_options("sat", OPTIONS, options)
    center = np.asarray(center, dtype=np.float64)
    jac = np.asarray(jacobian, dtype=np.float64)
    sat = sat_for(texture)
    ex, ey = box_half_extents(jac)
    n = center.shape[0]
    if n <= _CHUNK:
        return box_mean(sat, center, ex, ey, texture)
    out = np.empty((n, texture.channels))
    for start in range(0, n, _CHUNK):  # small chunks keep temporaries in cache
        sl = slice(start, start + _CHUNK)
        out[sl] = box_mean(sat, center[sl], ex[sl], ey[sl], texture)
    return out


def table_reads(jacobian_texels, **options) -> np.ndarray:
    """SAT entries read per footprint: 16, or 64 for boxes thinner than a texel along
    either axis (4 texel-aligned boxes; measured with the benchmark's same-reads hook);
    float64 (N,)."""
    check_options("sat", OPTIONS, options)
    ex, ey = box_half_extents(np.asarray(jacobian_texels, dtype=np.float64))
    return np.where((2 * ex < 1.0) | (2 * ey < 1.0), 64.0, 16.0)
