"""Tiles, triangle binning and z-buffered coverage at pixel centres.

:func:`make_tiles` splits the image into square tiles, :func:`bin_triangles` lists the
triangles whose pixel bounding box overlaps each tile, and :func:`rasterize_tile` finds
the nearest triangle at each pixel centre of a tile, vectorised over (triangles in the
tile) x (pixels) by scanline spans, in sub-chunks that bound memory.

Pixel convention: pixel (i, j) covers [i, i+1) x [j, j+1), its centre is
(i + 0.5, j + 0.5), row 0 at the bottom. A pixel is covered by a triangle when its
centre lies inside or on the triangle's edges (a relative tolerance of
:data:`EDGE_EPS` in barycentric units closes cracks along shared edges; the z-buffer
decides overlaps). Only surfaces with ``clip_start <= depth <= clip_end`` count.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import List

import numpy as np

from .geometry import Q_W, Q_Z, Geometry

#: Barycentric tolerance for the pixel-centre inside test (closes cracks on shared edges).
EDGE_EPS = 1e-9

#: Default number of (triangle, pixel) pairs evaluated at once in a tile.
DEFAULT_CHUNK_ELEMENTS = 1 << 18


@dataclass(frozen=True)
class Tile:
    """A rectangle of pixels: columns ``x0 <= i < x1``, rows ``y0 <= j < y1``."""

    index: int
    x0: int
    x1: int
    y0: int
    y1: int


def make_tiles(width: int, height: int, tile_size: int) -> List[Tile]:
    """Split a ``width`` x ``height`` image into square tiles of ``tile_size`` pixels
    (smaller at the right and top edges), row by row from the bottom."""
    if int(tile_size) != tile_size or tile_size < 1:
        raise ValueError(f"tile_size must be an integer >= 1, got {tile_size!r}")
    tiles = []
    for y0 in range(0, height, tile_size):
        for x0 in range(0, width, tile_size):
            tiles.append(Tile(len(tiles), x0, min(width, x0 + tile_size), y0, min(height, y0 + tile_size)))
    return tiles


def bin_triangles(geom: Geometry, tile_size: int):
    """Assign triangles to the tiles their pixel bounding box overlaps.

    Returns
    -------
    list of ndarray
        For each tile of :func:`make_tiles` (same order), the triangle indices
        overlapping it, ascending.
    """
    ntx = -(-geom.width // tile_size)
    nty = -(-geom.height // tile_size)
    b = geom.pixel_bbox
    tx0, tx1 = b[:, 0] // tile_size, b[:, 1] // tile_size
    ty0, ty1 = b[:, 2] // tile_size, b[:, 3] // tile_size
    nx = tx1 - tx0 + 1
    n = nx * (ty1 - ty0 + 1)
    tri = np.repeat(np.arange(b.shape[0]), n)
    start = np.repeat(np.cumsum(n) - n, n)
    local = np.arange(tri.size) - start
    nxr = np.repeat(nx, n)
    tile_id = (np.repeat(ty0, n) + local // nxr) * ntx + np.repeat(tx0, n) + local % nxr
    order = np.argsort(tile_id, kind="stable")
    tile_sorted = tile_id[order]
    tri_sorted = tri[order]
    bounds = np.searchsorted(tile_sorted, np.arange(ntx * nty + 1))
    return [tri_sorted[bounds[k]:bounds[k + 1]] for k in range(ntx * nty)]


def rasterize_tile(geom: Geometry, tile: Tile, triangles, chunk_elements: int = DEFAULT_CHUNK_ELEMENTS):
    """Z-buffered coverage of one tile at pixel centres.

    Parameters
    ----------
    geom : Geometry
    tile : Tile
    triangles : ndarray of int, triangles that may overlap the tile.
    chunk_elements : int
        At most this many (triangle, pixel) pairs are evaluated at once.

    Returns
    -------
    tri : ndarray (ny, nx) int64
        Index (into ``geom``) of the nearest triangle at each pixel centre, -1 where
        none. Row 0 is the tile's bottom row.
    depth : ndarray (ny, nx) float64
        Depth (distance along the view axis) of that surface, +inf where none. Only
        surfaces with ``clip_start <= depth <= clip_end`` count.
    """
    nx, ny = tile.x1 - tile.x0, tile.y1 - tile.y0
    best_tri = np.full(nx * ny, -1, dtype=np.int64)
    best_depth = np.full(nx * ny, np.inf)
    triangles = _tile_candidates(geom, tile, np.asarray(triangles, dtype=np.int64))
    if triangles.size == 0:
        return best_tri.reshape(ny, nx), best_depth.reshape(ny, nx)
    spans = _row_spans(geom, tile, triangles)
    ends = np.cumsum(spans.count)
    chunk = max(1, int(chunk_elements))
    s = 0
    while s < spans.row.size:
        # as many row spans as fit in one chunk of pixel pairs (at least one)
        e = max(s + 1, int(np.searchsorted(ends, (ends[s - 1] if s else 0) + chunk, side="right")))
        pi, pj, t, depth = _covered_pixels(geom, triangles, spans, slice(s, e))
        if pi.size:
            _keep_nearest(best_tri, best_depth, (pj - tile.y0) * nx + (pi - tile.x0), depth, t)
        s = e
    return best_tri.reshape(ny, nx), best_depth.reshape(ny, nx)


def _tile_candidates(geom: Geometry, tile: Tile, triangles: np.ndarray) -> np.ndarray:
    """*triangles* less those with the tile's whole pixel-centre rectangle outside one edge."""
    if not triangles.size:
        return triangles
    x_lo, x_hi, y_lo, y_hi = tile.x0 + 0.5, tile.x1 - 0.5, tile.y0 + 0.5, tile.y1 - 0.5
    cx = np.array([x_lo, x_hi, x_lo, x_hi])
    cy = np.array([y_lo, y_lo, y_hi, y_hi])
    bc = geom.bary[triangles]
    corner_b = bc[:, :, 0, None] * cx + bc[:, :, 1, None] * cy + bc[:, :, 2, None]  # (t, 3, 4)
    return triangles[~(corner_b < -EDGE_EPS).all(axis=2).any(axis=1)]


@dataclass(frozen=True)
class _RowSpans:
    """Per (triangle, row) pair: the triangle's position in the candidate list, the pixel
    row, and the first pixel column and number of columns its edge functions may allow."""

    triangle: np.ndarray
    row: np.ndarray
    start: np.ndarray
    count: np.ndarray


def _row_spans(geom: Geometry, tile: Tile, triangles: np.ndarray) -> _RowSpans:
    """Scanline spans: per (triangle, row) the x-range the three edge functions allow,
    widened by one pixel (the exact test in :func:`_covered_pixels` decides)."""
    bb = geom.pixel_bbox[triangles]
    j0, j1 = np.maximum(bb[:, 2], tile.y0), np.minimum(bb[:, 3], tile.y1 - 1)
    i_lo, i_hi = np.maximum(bb[:, 0], tile.x0), np.minimum(bb[:, 1], tile.x1 - 1)
    nrows = np.maximum(j1 - j0 + 1, 0)
    rt = np.repeat(np.arange(triangles.size), nrows)  # row pairs -> position in `triangles`
    row = np.repeat(j0, nrows) + (np.arange(rt.size) - np.repeat(np.cumsum(nrows) - nrows, nrows))
    y_row = row + 0.5
    bc = geom.bary[triangles][rt]  # (rows, 3 edges, 3)
    a, c = bc[:, :, 0], bc[:, :, 1] * y_row[:, None] + bc[:, :, 2] + EDGE_EPS  # edge k: a x + c >= 0
    with np.errstate(divide="ignore", invalid="ignore"):
        bound = -c / np.where(a != 0, a, 1.0)
    lo = np.where(a > 0, bound, -np.inf).max(axis=1)
    hi = np.where(a < 0, bound, np.inf).min(axis=1)
    empty = ((a == 0) & (c < 0)).any(axis=1)
    # pixel i (centre i + 0.5) in [lo, hi]; widened by one pixel, the exact test decides
    start = np.maximum(np.ceil(np.clip(lo, -1e15, 1e15) - 0.5) - 1, i_lo[rt]).astype(np.int64)
    stop = np.minimum(np.floor(np.clip(hi, -1e15, 1e15) - 0.5) + 1, i_hi[rt]).astype(np.int64)
    return _RowSpans(rt, row, start, np.where(empty, 0, np.maximum(stop - start + 1, 0)))


def _covered_pixels(geom: Geometry, triangles: np.ndarray, spans: _RowSpans, part: slice):
    """The (column, row, triangle, depth) pairs of the spans *part* whose pixel centre is
    inside the triangle and between the clip distances."""
    n = spans.count[part]
    total = int(n.sum())
    if not total:
        empty = np.zeros(0, dtype=np.int64)
        return empty, empty, empty, np.zeros(0)
    rep = np.repeat(np.arange(part.start, part.stop), n)
    pi = spans.start[rep] + (np.arange(total) - np.repeat(np.cumsum(n) - n, n))
    pj = spans.row[rep]
    t = triangles[spans.triangle[rep]]
    x = pi + 0.5
    y = pj + 0.5
    bt = geom.bary[t]
    inside = np.ones(total, dtype=bool)
    for k in range(3):
        inside &= bt[:, k, 0] * x + bt[:, k, 1] * y + bt[:, k, 2] >= -EDGE_EPS
    cw = geom.coef[t, Q_W]
    cz = geom.coef[t, Q_Z]
    if geom.ortho:
        depth = -(cz[:, 0] * x + cz[:, 1] * y + cz[:, 2])
    else:
        den = cw[:, 0] * x + cw[:, 1] * y + cw[:, 2]
        num = cz[:, 0] * x + cz[:, 1] * y + cz[:, 2]
        inside &= den > 0
        with np.errstate(divide="ignore", invalid="ignore"):
            depth = -num / np.where(inside, den, 1.0)
    inside &= (depth >= geom.clip_start * (1 - 1e-9)) & (depth <= geom.clip_end)
    return pi[inside], pj[inside], t[inside], depth[inside]


def _keep_nearest(best_tri: np.ndarray, best_depth: np.ndarray, pix, depth, tri) -> None:
    """Z-buffer update in place: per pixel the nearest of the candidates (ties: the lower
    triangle index) replaces the current surface if it is nearer."""
    order = np.lexsort((tri, depth, pix))  # by pixel, then depth, then triangle index
    pix, d, t = pix[order], depth[order], tri[order]
    first = np.ones(pix.size, dtype=bool)
    first[1:] = pix[1:] != pix[:-1]
    pix, d, t = pix[first], d[first], t[first]
    better = d < best_depth[pix]
    best_depth[pix[better]] = d[better]
    best_tri[pix[better]] = t[better]


