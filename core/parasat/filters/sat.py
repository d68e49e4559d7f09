"""Crow (1984) summed-area-table filter: the average over the footprint's bounding box.

The pixel parallelogram ``c + J [s, t]``, s, t in [-1/2, 1/2] (texel units), is replaced
by its axis-aligned bounding box with half-extents ``ex = (|J00| + |J01|) / 2`` and
``ey = (|J10| + |J11|) / 2``; the result is the exact average of the piecewise-constant
texture over that box (fractional corners by bilinear interpolation of the SAT, any
wrap mode, any size; see :mod:`parasat.sat_table`). It over-blurs thin diagonal
footprints; :mod:`parasat.filters.msat` corrects that.

Degenerate boxes: a box narrower than one texel along an axis is evaluated as the
overlap-weighted average of the whole texel columns/rows it touches (exact, and precise
for tiny boxes), so a zero-width box gives the average along the segment and a point
footprint the point sample of the texel containing it; never a division by zero.
Results are clipped into the texture's [min, max] (with 0 under clip); that clip only
removes rounding overshoots.

Table reads (``table_reads``): entries of the 2-D SAT read, 16 per box (4 corners, each
a bilinear interpolation of 4 entries), 32 when the box is thinner than a texel along one
axis and 64 along both (2 or 4 texel-aligned boxes). The 1-D margin tables (W+1 and H+1
entries, cache resident) are not counted.
"""
from __future__ import annotations

import numpy as np

from ..sat_table import sat_for

TABLES = ("sat",)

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


def box_mean(sat, center, ex, ey):
    """Mean over boxes ``[cx-ex, cx+ex] x [cy-ey, cy+ey]`` (texel units), clipped to range."""
    cx, cy = center[:, 0], center[:, 1]
    out = sat.rect_mean(cx - ex, cy - ey, cx + ex, cy + ey, center=center, half=(ex, ey))
    return sat.clip_range(out)


def filter_texels(texture, center, jacobian, **options):
    """Average over each footprint's bounding box.

    Parameters
    ----------
    texture : Texture
    center : ndarray (N, 2)
        Footprint centres, texel units.
    jacobian : ndarray (N, 2, 2)
        Texel units per pixel.
    **options
        None are used; unknown options raise.

    Returns
    -------
    ndarray (N, C) float64
    """
    if options:
        raise ValueError(f"sat filter takes no options, got {sorted(options)}")
    center = np.asarray(center, dtype=np.float64)
    jac = np.asarray(jacobian, dtype=np.float64)
    sat = sat_for(texture)
    ex, ey = box_half_extents(jac)
    n = center.shape[0]
    if n <= _CHUNK:
        return box_mean(sat, center, ex, ey)
    out = np.empty((n, texture.channels))
    for start in range(0, n, _CHUNK):  # small chunks keep temporaries in cache
        sl = slice(start, start + _CHUNK)
        out[sl] = box_mean(sat, center[sl], ex[sl], ey[sl])
    return out


def table_reads(jacobian, **options) -> np.ndarray:
    """SAT entries read per footprint: 16, or 32 / 64 for boxes thinner than a texel."""
    ex, ey = box_half_extents(np.asarray(jacobian, dtype=np.float64))
    return 16.0 * np.where(2 * ex < 1.0, 2.0, 1.0) * np.where(2 * ey < 1.0, 2.0, 1.0)
