"""The exact box filter: the average of the piecewise-constant texture over the
pixel's parallelogram (or over any convex quad), by Green's theorem over per-row
prefix sums. The ground truth the other filters are measured against.

See :mod:`parasat.polygon_integral` for the method, the wrap-mode closed forms,
the precision measures and the documented fallback for footprints spanning more
than ``max_rows`` texels under repeat/mirror.
"""
from __future__ import annotations

import numpy as np

from ..wrap import reduce_to_period
from .options import Option, check_options
from ..polygon_integral import (DEFAULT_MAX_ROWS, average_parallelograms,
                                average_polygons)

TABLES = ("row_integrals", "column_integrals")

OPTIONS = (
    Option("max_rows", DEFAULT_MAX_ROWS, "int", 4,
           help="under repeat/mirror, footprints crossing more texels than this along both axes "
                "return the texture mean"),
)

#: Table entries read per (edge, row) piece (texel values, F and G knots).
READS_PER_PIECE = 10


def filter_texels(texture, center, jacobian, **options) -> np.ndarray:
    """Exact average over the pixel parallelograms.

    Parameters
    ----------
    texture, center, jacobian : Texture, ndarray (N, 2), ndarray (N, 2, 2)
        Texel units; the pixel square maps to ``center + J @ [s, t]``, s, t in
        [-1/2, 1/2].
        (The signature of every filter: see :mod:`parasat.filters`.)
    **options
        ``max_rows`` (int >= 4, default 2**18): under repeat/mirror, footprints
        crossing more texels than this along both axes return the texture mean
        (the limit; bound in :mod:`parasat.polygon_integral`). Extend and clip are
        exact at any size.

    Returns
    -------
    ndarray (N, C) float64
        Averages within the texel range. Rank-one Jacobians return the exact
        limit (trapezoid-weighted average along the segment), a zero Jacobian the
        texel containing the centre.
    """
    max_rows = check_options("exact", OPTIONS, options)["max_rows"]
    center = np.asarray(center, dtype=np.float64)
    jac = np.asarray(jacobian, dtype=np.float64)
    return average_parallelograms(texture, center, 0.5 * jac[:, :, 0], 0.5 * jac[:, :, 1], max_rows=max_rows)


def filter_quads_uv(texture, corners_uv, **options) -> np.ndarray:
    """Exact average over quadrilaterals given by their corners in UV units.

    Parameters
    ----------
    texture : parasat.texture.Texture
    corners_uv : array_like (N, 4, 2)
        Corners in UV units, in order around the quad (either orientation).
        Convex quads are the intended input (projected pixel squares); simple
        non-convex quads are also integrated exactly. Triangles (a repeated
        corner) are fine.
    **options
        As :func:`filter_texels` (``max_rows``).

    Returns
    -------
    ndarray (N, C) float64
        Averages within the texel range; a quad of zero area gives the average
        along its longest extent (the farthest pair of corners) or the point
        sample.

    Raises
    ------
    ValueError
        If the shape is not (N, 4, 2), a corner is not finite, or a quad crosses
        itself (bow-tie: corners not in order around the quad).
    """
    max_rows = check_options("exact", OPTIONS, options)["max_rows"]
    corners = np.asarray(corners_uv, dtype=np.float64)
    if corners.ndim != 3 or corners.shape[1:] != (4, 2):
        raise ValueError(f"corners must have shape (N, 4, 2), got {corners.shape}")
    bad = ~np.isfinite(corners).all(axis=(1, 2))
    if bad.any():
        raise ValueError(f"{int(bad.sum())} quad(s) have non-finite corners (first at index "
                         f"{int(np.nonzero(bad)[0][0])}); corners must be finite UV coordinates")
    w, h = texture.width, texture.height
    pts = corners * np.array([w, h], dtype=np.float64)
    centre = pts.mean(axis=1)
    rel = pts - centre[:, None, :]
    # Reduce the centre into the first period (the corners move with it).
    centre = reduce_to_period(centre, np.array([w, h], dtype=np.float64), texture.wrap)
    xv, yv = rel[:, :, 0], rel[:, :, 1]
    # Bow-tie check: turn directions of consecutive edges.
    ex = np.roll(xv, -1, axis=1) - xv
    ey = np.roll(yv, -1, axis=1) - yv
    turn = ex * np.roll(ey, -1, axis=1) - ey * np.roll(ex, -1, axis=1)
    scale = (xv.max(axis=1) - xv.min(axis=1)) ** 2 + (yv.max(axis=1) - yv.min(axis=1)) ** 2
    tol = 1e-9 * scale[:, None]
    pos = (turn > tol).sum(axis=1)
    neg = (turn < -tol).sum(axis=1)
    # Area from the diagonals (no cancellation against the corners' offsets).
    area = 0.5 * ((xv[:, 2] - xv[:, 0]) * (yv[:, 3] - yv[:, 1]) - (yv[:, 2] - yv[:, 0]) * (xv[:, 3] - xv[:, 1]))
    bowtie = (pos == 2) & (neg == 2)
    if bowtie.any():
        raise ValueError(f"{int(bowtie.sum())} quad(s) cross themselves (first at index "
                         f"{int(np.nonzero(bowtie)[0][0])}); give the corners in order around each quad")
    return average_polygons(texture, centre[:, 0], centre[:, 1], xv, yv, max_rows=max_rows, area=area)


def table_reads(jacobian_texels, **options) -> np.ndarray:
    """Approximate table entries read per footprint, float64 (N,).

    Each footprint is integrated along its cheaper axis: about
    ``2 (extent + 2)`` (edge, row) pieces with ``extent`` the smaller of its
    bounding-box width and height in texels (capped at ``max_rows``), each reading
    about :data:`READS_PER_PIECE` entries.
    """
    max_rows = check_options("exact", OPTIONS, options)["max_rows"]
    j = np.abs(np.asarray(jacobian_texels, dtype=np.float64))
    ext = np.minimum(j[:, 0, 0] + j[:, 0, 1], j[:, 1, 0] + j[:, 1, 1])
    ext = np.minimum(np.ceil(ext), max_rows)
    return READS_PER_PIECE * 2 * (ext + 2)
