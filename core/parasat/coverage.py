"""Exact coverage of square cells by triangles, resolved by depth.

A *cell* is an axis-aligned square in pixel coordinates (a pixel, or one sub-pixel
of a split pixel): lower-left corner ``(x0, y0)``, side ``size``. A *fragment* is the
part of a cell covered by one triangle: the cell square clipped by the triangle's
three edge half-planes (Sutherland-Hodgman), a convex polygon of at most 7
vertices. Fragments of triangles that tile a surface add up to the covered area
exactly (no sample points, no conflation); where triangles overlap on screen the
nearer one hides the farther one:

``visible(c) = c - U_{b in front of c} (c & b)``

computed by inclusion-exclusion to second order,
``|c| - sum_b |c & b| + sum_{b1 < b2} |c & b1 & b2|``, each term a convex polygon
with a sign (exact when at most three surfaces overlap at a point of the cell;
cells with deeper stacks, and cells of more than :data:`MAX_EXACT_FRAGMENTS`
fragments, are resolved by sampling instead and counted in
:attr:`Resolution.deep_cells`). Which of two
overlapping triangles is in front is decided at the centroid of their overlap from
the triangles' depth planes (for perspective cameras ``1/depth`` is an affine
function of screen position, so the test is exact unless the two triangles
interpenetrate inside that overlap).

Conventions: pixel coordinates with the origin at the bottom-left of the image, x
right, y up (pixel (i, j) covers [i, i+1) x [j, j+1)); areas in square pixels;
float64 throughout. Polygons are stored padded: ``xv, yv`` of shape (N, V) and a
vertex count ``nv`` (N,); entries past ``nv`` repeat the last vertex, so the
shoelace formula and edge loops over all V entries give the same result.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: Largest vertex count of a square clipped by a triangle (4 + 3).
MAX_VERTICES = 7

#: Fragments and overlaps with less area than this (square pixels) are dropped:
#: slivers from rounding where two triangles share an edge.
AREA_EPS = 1e-13


def column_min_max(a):
    """Minimum and maximum of *a* over axis 1 (shape (N, V, ...) -> (N, ...) each), one
    column at a time: the same values as ``a.min(axis=1)``, faster for the few vertices
    of a polygon or triangle than numpy's reduction over a short middle axis."""
    lo, hi = a[:, 0].copy(), a[:, 0].copy()
    for k in range(1, a.shape[1]):
        np.minimum(lo, a[:, k], out=lo)
        np.maximum(hi, a[:, k], out=hi)
    return lo, hi


def polygon_area(xv, yv) -> np.ndarray:
    """Signed area (shoelace) of padded polygons; counter-clockwise positive.

    Parameters
    ----------
    xv, yv : ndarray (N, V), vertices in order, padded by repeating the last one.

    Returns
    -------
    ndarray (N,) float64, square units of the input coordinates.
    """
    xv = np.asarray(xv, dtype=np.float64)
    yv = np.asarray(yv, dtype=np.float64)
    if xv.shape[1] == 0:
        return np.zeros(xv.shape[0])
    # relative to the first vertex: no cancellation against large coordinates
    x = xv - xv[:, :1]
    y = yv - yv[:, :1]
    return 0.5 * (x * np.roll(y, -1, axis=1) - np.roll(x, -1, axis=1) * y).sum(axis=1)


def _shoelace(xv, yv):
    """Padded polygons relative to their first vertex: origin (ox, oy) (N, 1), vertices
    x, y and the next vertices xn, yn (N, V), the edge cross products, the signed area
    (N,) and the area with zeros replaced by 1 (for division)."""
    xv = np.asarray(xv, dtype=np.float64)
    yv = np.asarray(yv, dtype=np.float64)
    ox, oy = xv[:, :1], yv[:, :1]
    x, y = xv - ox, yv - oy
    xn, yn = np.roll(x, -1, axis=1), np.roll(y, -1, axis=1)
    cross = x * yn - xn * y
    a = 0.5 * cross.sum(axis=1)
    return ox, oy, x, y, xn, yn, cross, a, np.where(np.abs(a) > 0, a, 1.0)


def polygon_centroid(xv, yv):
    """Area centroid of padded polygons, with the vertex mean for zero-area ones.

    Returns
    -------
    cx, cy : ndarray (N,); area : ndarray (N,) signed area.
    """
    n = np.shape(xv)[0]
    if n > ROWS_PER_BATCH:  # row by row the same values, with bounded temporaries
        out = [_polygon_centroid(xv[k:k + ROWS_PER_BATCH], yv[k:k + ROWS_PER_BATCH])
               for k in range(0, n, ROWS_PER_BATCH)]
        return tuple(np.concatenate([o[m] for o in out]) for m in range(3))
    return _polygon_centroid(xv, yv)


#: Polygons handled at once by :func:`polygon_centroid` (its temporaries: about 10 arrays
#: of this many rows by the vertex count).
ROWS_PER_BATCH = 1 << 15


def _polygon_centroid(xv, yv):
    ox, oy, x, y, xn, yn, cross, a, safe = _shoelace(xv, yv)
    cx = ((x + xn) * cross).sum(axis=1) / (6.0 * safe)
    cy = ((y + yn) * cross).sum(axis=1) / (6.0 * safe)
    zero = np.abs(a) <= 0
    cx = np.where(zero, x.mean(axis=1), cx) + ox[:, 0]
    cy = np.where(zero, y.mean(axis=1), cy) + oy[:, 0]
    return cx, cy, a


def polygon_moments(xv, yv):
    """Area and first and second moments of padded polygons.

    Returns
    -------
    area : ndarray (N,), signed (counter-clockwise positive).
    mean : ndarray (N, 2), the centroid.
    second : ndarray (N, 2, 2), ``E[(p - mean)(p - mean)^T]`` over the polygon
        (uniform density), zero for zero-area polygons.
    """
    ox, oy, x, y, xn, yn, cr, a, safe = _shoelace(xv, yv)
    mx = ((x + xn) * cr).sum(axis=1) / (6.0 * safe)
    my = ((y + yn) * cr).sum(axis=1) / (6.0 * safe)
    sxx = ((x * x + x * xn + xn * xn) * cr).sum(axis=1) / (12.0 * safe)
    syy = ((y * y + y * yn + yn * yn) * cr).sum(axis=1) / (12.0 * safe)
    sxy = ((x * yn + 2 * x * y + 2 * xn * yn + xn * y) * cr).sum(axis=1) / (24.0 * safe)
    zero = np.abs(a) <= 0
    second = np.stack([np.stack([sxx - mx * mx, sxy - mx * my], 1), np.stack([sxy - mx * my, syy - my * my], 1)], 1)
    second[zero] = 0.0
    mean = np.stack([np.where(zero, x.mean(axis=1), mx) + ox[:, 0], np.where(zero, y.mean(axis=1), my) + oy[:, 0]], 1)
    return a, mean, second


def clip_halfplane(xv, yv, nv, a, b, c):
    """Clip convex polygons by the half-planes ``a x + b y + c >= 0``.

    Parameters
    ----------
    xv, yv : ndarray (N, V), padded polygons; nv : ndarray (N,) int, vertex counts.
    a, b, c : ndarray (N,), one half-plane per polygon.

    Returns
    -------
    xv, yv : ndarray (N, V + 1); nv : ndarray (N,) int
        The clipped polygons, padded (an empty result has ``nv == 0`` and all
        vertices at the first input vertex).
    """
    n, v = xv.shape
    valid = np.arange(v)[None, :] < nv[:, None]
    f_all = a[:, None] * xv + b[:, None] * yv + c[:, None]
    # polygons with no vertex strictly outside are kept whole (the general path below
    # would emit exactly their vertices): only the others need the clipping
    rest = np.nonzero((~(f_all >= 0) & valid).any(axis=1))[0]
    if rest.size == n:
        return _clip_halfplane_general(xv, yv, nv, f_all)
    # whole polygons: their padded vertices and one more repeat of the last one
    last = np.maximum(nv - 1, 0)
    lx, ly = xv[np.arange(n), last], yv[np.arange(n), last]
    padded = (valid | ((xv == lx[:, None]) & (yv == ly[:, None]))).all(axis=1) | (nv == 0)
    if padded.all():  # as documented: one concatenation
        ox = np.concatenate([xv, lx[:, None]], axis=1)
        oy = np.concatenate([yv, ly[:, None]], axis=1)
        empty = nv == 0
        if empty.any():
            ox[empty] = xv[empty, :1]
            oy[empty] = yv[empty, :1]
    else:  # some rows not padded: pad them here
        pad = np.arange(v + 1)[None, :] >= nv[:, None]
        ox = np.where(pad, lx[:, None], np.concatenate([xv, lx[:, None]], axis=1))
        oy = np.where(pad, ly[:, None], np.concatenate([yv, ly[:, None]], axis=1))
    count = nv.copy()
    if rest.size:
        rx, ry, rc = _clip_halfplane_general(xv[rest], yv[rest], nv[rest], f_all[rest])
        ox[rest], oy[rest], count[rest] = rx, ry, rc
    return ox, oy, count


def _clip_halfplane_general(xv, yv, nv, f0):
    """:func:`clip_halfplane` given the half-plane's values *f0* at the vertices."""
    n, v = xv.shape
    idx = np.arange(v)
    valid = idx[None, :] < nv[:, None]
    nxt = np.where(idx[None, :] + 1 < nv[:, None], idx[None, :] + 1, 0)
    x1 = np.take_along_axis(xv, nxt, axis=1)
    y1 = np.take_along_axis(yv, nxt, axis=1)
    f1 = np.take_along_axis(f0, nxt, axis=1)
    in0 = f0 >= 0
    # strict sign change: a vertex on the line is kept once, never duplicated
    cross = (((f0 > 0) & (f1 < 0)) | ((f0 < 0) & (f1 > 0))) & valid
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(cross, f0 / np.where(cross, f0 - f1, 1.0), 0.0)
    ix = xv + t * (x1 - xv)
    iy = yv + t * (y1 - yv)
    # each input edge emits [its start vertex if inside] then [the crossing if any]
    keep0 = in0 & valid
    ex = np.stack([xv, ix], axis=2).reshape(n, 2 * v)
    ey = np.stack([yv, iy], axis=2).reshape(n, 2 * v)
    em = np.stack([keep0, cross], axis=2).reshape(n, 2 * v)
    out_v = v + 1
    # stable compaction: position of each emitted point in the output (a convex
    # polygon emits at most v + 1; rounding can make a nearly flat one emit more)
    pos = np.cumsum(em, axis=1) - 1
    em &= pos < out_v
    count = em.sum(axis=1)
    ox = np.empty((n, out_v))
    oy = np.empty((n, out_v))
    rows, cols = np.nonzero(em)
    p = pos[rows, cols]
    ox[:] = xv[:, :1]
    oy[:] = yv[:, :1]
    ox[rows, p] = ex[rows, cols]
    oy[rows, p] = ey[rows, cols]
    # pad with the last vertex
    last = np.maximum(count - 1, 0)
    lx = ox[np.arange(n), last]
    ly = oy[np.arange(n), last]
    pad = np.arange(out_v)[None, :] >= count[:, None]
    ox = np.where(pad, lx[:, None], ox)
    oy = np.where(pad, ly[:, None], oy)
    return ox, oy, count


def triangle_edge_planes(screen):
    """Inward half-planes of screen triangles.

    Parameters
    ----------
    screen : ndarray (T, 3, 2), vertices in pixel coordinates (either orientation).

    Returns
    -------
    ndarray (T, 3, 3): ``(a, b, c)`` per edge, ``a x + b y + c >= 0`` inside, with
    ``(a, b)`` of unit length so ``c`` is a distance in pixels.
    """
    s = np.asarray(screen, dtype=np.float64)
    p0 = s
    p1 = np.roll(s, -1, axis=1)
    area2 = ((s[:, 1, 0] - s[:, 0, 0]) * (s[:, 2, 1] - s[:, 0, 1])
             - (s[:, 2, 0] - s[:, 0, 0]) * (s[:, 1, 1] - s[:, 0, 1]))
    sgn = np.where(area2 >= 0, 1.0, -1.0)[:, None]
    dx = p1[:, :, 0] - p0[:, :, 0]
    dy = p1[:, :, 1] - p0[:, :, 1]
    a = -dy * sgn
    b = dx * sgn
    length = np.hypot(a, b)
    length = np.where(length > 0, length, 1.0)
    a, b = a / length, b / length
    c = -(a * p0[:, :, 0] + b * p0[:, :, 1])
    return np.stack([a, b, c], axis=2)


def clip_by_triangles(xv, yv, nv, planes):
    """Intersect convex polygons with triangles given by :func:`triangle_edge_planes`.

    The planes are unit-normal (``c`` a distance in pixels), so vertex coordinates
    far outside the frame (near-plane-clipped triangles) keep float64 precision.

    Returns
    -------
    xv, yv : ndarray (N, V + 3); nv : ndarray (N,)
    """
    for k in range(3):
        a, b, c = planes[:, k, 0], planes[:, k, 1], planes[:, k, 2]
        xv, yv, nv = clip_halfplane(xv, yv, nv, a, b, c)
    return xv, yv, nv


def outside_triangles(xv, yv, planes, margin: float = 0.0) -> np.ndarray:
    """Whether each padded polygon lies outside an edge of its triangle: every vertex
    on or outside one of the three half-planes (so the clipped polygon of
    :func:`clip_by_triangles` has no area and need not be computed).

    Parameters
    ----------
    xv, yv : ndarray (N, V), padded polygons; planes : ndarray (N, 3, 3), per polygon
        a triangle's :func:`triangle_edge_planes`.
    margin : float, pixels: vertices less than this far inside a half-plane count as
        on it (polygons that only touch a triangle along an edge, up to rounding).

    Returns
    -------
    ndarray (N,) bool
    """
    out = np.zeros(np.shape(xv)[0], dtype=bool)
    for k in range(3):
        a, b, c = planes[:, k, 0, None], planes[:, k, 1, None], planes[:, k, 2, None]
        out |= ~(a * xv + b * yv + c > margin).any(axis=1)
    return out


def square_polygons(x0, y0, size):
    """Cells as counter-clockwise 4-vertex polygons: ``xv, yv`` (N, 4) and ``nv``."""
    x0 = np.asarray(x0, dtype=np.float64)
    y0 = np.asarray(y0, dtype=np.float64)
    s = np.broadcast_to(np.asarray(size, dtype=np.float64), x0.shape)
    xv = np.stack([x0, x0 + s, x0 + s, x0], axis=1)
    yv = np.stack([y0, y0, y0 + s, y0 + s], axis=1)
    return xv, yv, np.full(x0.shape, 4, dtype=np.int64)


@dataclass
class Fragments:
    """The covered part of cells, one row per (cell, triangle) with positive area.

    Attributes
    ----------
    cell : ndarray (F,) int, index of the cell.
    triangle : ndarray (F,) int, the triangle (caller's index).
    xv, yv : ndarray (F, MAX_VERTICES), padded convex polygon, pixel coordinates.
    nv : ndarray (F,) int.
    area : ndarray (F,), square pixels (positive).
    """

    cell: np.ndarray
    triangle: np.ndarray
    xv: np.ndarray
    yv: np.ndarray
    nv: np.ndarray
    area: np.ndarray


def cell_fragments(cell, triangle, cell_x0, cell_y0, cell_size, planes) -> Fragments:
    """Clip each candidate (cell, triangle) pair: the cell square inside the triangle.

    Parameters
    ----------
    cell : ndarray (P,) int, index into ``cell_x0``/``cell_y0``/``cell_size``.
    triangle : ndarray (P,) int, index into ``planes``.
    cell_x0, cell_y0, cell_size : ndarray (C,), lower-left corner and side, pixels.
    planes : ndarray (T, 3, 3), from :func:`triangle_edge_planes`.

    Returns
    -------
    Fragments
        Pairs whose intersection has area above :data:`AREA_EPS` times the cell area.
    """
    return _clip_pairs(cell, triangle, cell_x0, cell_y0, cell_size, planes)[0]


def _clip_pairs(cell, triangle, cell_x0, cell_y0, cell_size, planes):
    """:func:`cell_fragments` and the positions (in the pairs) of its fragments."""
    cell = np.asarray(cell, dtype=np.int64)
    triangle = np.asarray(triangle, dtype=np.int64)
    near = np.nonzero(square_meets_triangle(cell, triangle, cell_x0, cell_y0, cell_size, planes))[0]
    cell, triangle = cell[near], triangle[near]
    size = np.asarray(cell_size, dtype=np.float64)[cell]
    xv, yv, nv = square_polygons(np.asarray(cell_x0)[cell], np.asarray(cell_y0)[cell], size)
    xv, yv, nv = clip_by_triangles(xv, yv, nv, planes[triangle])
    area = polygon_area(xv, yv)
    keep = (nv >= 3) & (area > AREA_EPS * size * size)
    return Fragments(cell=cell[keep], triangle=triangle[keep], xv=xv[keep], yv=yv[keep], nv=nv[keep],
                     area=area[keep]), near[keep]


def square_meets_triangle(cell, triangle, cell_x0, cell_y0, cell_size, planes) -> np.ndarray:
    """Whether each (cell, triangle) pair's square reaches strictly inside all three
    edge half-planes of its triangle (separating-axis test on the triangle's edge
    normals; with the bounding-box overlap of :func:`candidate_pairs`, which tests the
    square's axes, the two interiors meet: the clipped fragment has positive area).

    Parameters
    ----------
    cell, triangle : ndarray (P,) int; cell_x0, cell_y0, cell_size : ndarray (C,);
    planes : ndarray (T, 3, 3), see :func:`cell_fragments`.

    Returns
    -------
    ndarray (P,) bool
    """
    size = np.asarray(cell_size, dtype=np.float64)[cell]
    pl = planes[triangle]
    x0, y0 = np.asarray(cell_x0, dtype=np.float64)[cell], np.asarray(cell_y0, dtype=np.float64)[cell]
    best = (pl[:, :, 0] * x0[:, None] + pl[:, :, 1] * y0[:, None] + pl[:, :, 2]
            + np.maximum(pl[:, :, 0], 0.0) * size[:, None] + np.maximum(pl[:, :, 1], 0.0) * size[:, None])
    return (best > 0).all(axis=1)


@dataclass
class Pieces:
    """Signed convex pieces whose sum is the visible region of each fragment.

    The visible integral of any function g over fragment f's visible region is
    ``sum(sign[k] * integral of g over polygon k for k with fragment[k] == f)``.

    Attributes
    ----------
    fragment : ndarray (K,) int, index into the :class:`Fragments`.
    sign : ndarray (K,) float, +1 or -1.
    xv, yv : ndarray (K, V); nv : ndarray (K,); area : ndarray (K,) unsigned area.
    """

    fragment: np.ndarray
    sign: np.ndarray
    xv: np.ndarray
    yv: np.ndarray
    nv: np.ndarray
    area: np.ndarray


@dataclass
class Resolution:
    """Visible fragments of a set of cells.

    Attributes
    ----------
    fragments : Fragments
    pieces : Pieces
    visible_area : ndarray (F,), visible area of each fragment (square pixels, >= 0).
    occluded_pairs : int, overlapping fragment pairs resolved by depth.
    deep_cells : int, cells resolved by point sampling (more than
        :data:`MAX_EXACT_FRAGMENTS` fragments, or three or more fragments in front
        of another one overlapping each other, where the second-order
        inclusion-exclusion would be wrong).
    """

    fragments: Fragments
    pieces: Pieces
    visible_area: np.ndarray
    occluded_pairs: int
    deep_cells: int


def take_cells(res: Resolution, keep) -> Resolution:
    """The part of *res* in the cells where *keep* (bool (C,)) holds, those cells
    renumbered 0, 1, ... in order (fragment and piece order kept). The counts
    (``occluded_pairs``, ``deep_cells``) are those of the whole *res*."""
    keep = np.asarray(keep, dtype=bool)
    new_cell = np.cumsum(keep) - 1
    fr = res.fragments
    f = np.nonzero(keep[fr.cell])[0]
    new_f = np.full(fr.cell.size, -1, dtype=np.int64)
    new_f[f] = np.arange(f.size)
    k = np.nonzero(new_f[res.pieces.fragment] >= 0)[0]
    pc = res.pieces
    return Resolution(
        fragments=Fragments(cell=new_cell[fr.cell[f]], triangle=fr.triangle[f], xv=fr.xv[f], yv=fr.yv[f], nv=fr.nv[f],
                            area=fr.area[f]),
        pieces=Pieces(fragment=new_f[pc.fragment[k]], sign=pc.sign[k], xv=pc.xv[k], yv=pc.yv[k], nv=pc.nv[k],
                      area=pc.area[k]),
        visible_area=res.visible_area[f], occluded_pairs=res.occluded_pairs, deep_cells=res.deep_cells)


def concat_resolutions(a: Resolution, b: Resolution, b_cells_from: int) -> Resolution:
    """*a* followed by *b*, whose cells are numbered from *b_cells_from* on (counts added)."""
    return join_resolutions([a, b], [0, b_cells_from])


def join_resolutions(parts, cells_from) -> Resolution:
    """The resolutions *parts* one after the other (one copy of each array), the cells
    of ``parts[k]`` numbered from ``cells_from[k]`` on (counts added).

    Parameters
    ----------
    parts : sequence of Resolution (at least one).
    cells_from : sequence of int, per part the offset added to its cell indices.

    Returns
    -------
    Resolution
    """
    frs = [r.fragments for r in parts]
    frags = Fragments(cell=np.concatenate([f.cell + off for f, off in zip(frs, cells_from)]),
                      **{k: np.concatenate([getattr(f, k) for f in frs]) for k in ("triangle", "xv", "yv", "nv",
                                                                                    "area")})
    frag_from = np.cumsum([0] + [f.cell.size for f in frs])
    pcs = [r.pieces for r in parts]
    pieces = Pieces(fragment=np.concatenate([p.fragment + off for p, off in zip(pcs, frag_from)]),
                    **{k: np.concatenate([getattr(p, k) for p in pcs]) for k in ("sign", "xv", "yv", "nv", "area")})
    return Resolution(fragments=frags, pieces=pieces, visible_area=np.concatenate([r.visible_area for r in parts]),
                      occluded_pairs=sum(r.occluded_pairs for r in parts), deep_cells=sum(r.deep_cells for r in parts))


def _pairs_within_groups(group):
    """All index pairs (i, j), i < j, of rows sharing a value of *group* (sorted)."""
    n = group.size
    if n == 0:
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    end = np.searchsorted(group, group, side="right")
    i_idx = np.arange(n)
    cnt = end - i_idx - 1
    i = np.repeat(i_idx, cnt)
    offs = np.arange(i.size) - np.repeat(np.cumsum(cnt) - cnt, cnt)
    j = i + 1 + offs
    return i, j


def _pad_to(xv, yv, width):
    if xv.shape[1] >= width:
        return xv, yv
    extra = width - xv.shape[1]
    return (np.concatenate([xv, np.repeat(xv[:, -1:], extra, axis=1)], axis=1),
            np.concatenate([yv, np.repeat(yv[:, -1:], extra, axis=1)], axis=1))


#: Cells with more fragments than this are resolved by point sampling (see
#: :func:`resolve_depth`): the exact pairwise method costs the square of the count.
MAX_EXACT_FRAGMENTS = 10

#: Samples per side of a cell resolved by point sampling.
DEEP_SAMPLES = 16


def _sample_cells(frags: Fragments, sel, planes, inverse_depth, cell_x0, cell_y0, cell_size,
                  n: int = None) -> np.ndarray:
    """Visible area of fragments ``sel`` (all fragments of their cells) from n x n
    stratified points per cell, each point given to the nearest triangle containing it
    (ties: the first fragment of the cell in *sel*'s order by cell).

    Each fragment is tested only on the rows of points its polygon's height spans (a
    fragment is its cell square clipped by its triangle: no point of another row is
    inside it), and all cells' (fragment, row) pairs are taken together, in batches of
    at most :data:`SAMPLE_ROWS_PER_BATCH` of them (whole cells). Of *frags* only
    ``cell``, ``triangle`` and the y-extent of ``yv`` are used: any vertices whose
    y-range holds the fragment's in its cell give the same areas (points are tested
    against the triangle's edges; :func:`resolve_fragment_pairs` passes the triangle's
    y-range within the cell, so the hidden fragments need not be clipped).
    """
    n = DEEP_SAMPLES if n is None else int(n)
    g = (np.arange(n) + 0.5) / n
    sel = np.asarray(sel, dtype=np.int64)
    if sel.size == 0:
        return np.zeros(0)
    o = np.argsort(frags.cell[sel], kind="stable")
    fs = sel[o]
    cell = frags.cell[fs]
    size, x0, y0 = cell_size[cell], cell_x0[cell], cell_y0[cell]
    row_lo, row_hi = _sample_rows(frags.yv[fs], y0, size, n)
    count = np.maximum(row_hi - row_lo + 1, 0)
    # the (fragment, row) pairs, ordered by cell, then row, then fragment (a stable sort
    # of the fragment-major list keeps each cell's fragment order within a row)
    frag_of = np.repeat(np.arange(fs.size), count)
    row = row_lo[frag_of] + (np.arange(frag_of.size) - np.repeat(np.cumsum(count) - count, count))
    key = cell[frag_of] * n + row
    order = np.argsort(key, kind="stable")
    frag_of, row, key = frag_of[order], row[order], key[order]
    wins = np.zeros(fs.size)
    cum_pairs = np.searchsorted(cell[frag_of], np.unique(cell), side="right") if frag_of.size else []
    start = 0
    for stop in _budget_ends(cum_pairs, SAMPLE_ROWS_PER_BATCH):
        part = slice(start, stop)
        won = _row_winners(frag_of[part], row[part], key[part], g, (x0, y0, size),
                           planes[frags.triangle[fs]], inverse_depth[frags.triangle[fs]])
        wins += np.bincount(frag_of[part], weights=won, minlength=fs.size)
        start = stop
    out = np.empty(sel.size)
    out[o] = wins * (size * size) / (n * n)
    return out


#: (fragment, row of points) pairs tested at once by :func:`_sample_cells` (whole cells;
#: temporaries about a dozen arrays of this many rows by the points per row).
SAMPLE_ROWS_PER_BATCH = 1 << 16


def _budget_ends(cum, budget: int) -> list:
    """Ends (indices into the rows counted by the ascending cumulative counts *cum*, one
    per group) of consecutive batches of whole groups of at most *budget* rows each (a
    larger group is a batch of its own)."""
    ends, start_rows = [], 0
    cum = np.asarray(cum, dtype=np.int64)
    k = 0
    while k < cum.size:
        stop = max(int(np.searchsorted(cum, start_rows + budget, side="right")), k + 1)
        ends.append(int(cum[stop - 1]))
        start_rows, k = ends[-1], stop
    return ends


def _sample_rows(yv, y0, size, n):
    """First and last row (0..n-1) of a cell's sample points, row r at height
    ``y0 + (r + 0.5) / n * size``, within the y-range of each polygon *yv* (padded
    rows); the range is widened by a relative 1e-9 of the cell so that rounding never
    drops a row a point of which is inside."""
    margin = 1e-9 * n
    ymin, ymax = column_min_max(yv)
    lo = (ymin - y0) / size * n - 0.5
    hi = (ymax - y0) / size * n - 0.5
    row_lo = np.clip(np.ceil(lo - margin), 0, n).astype(np.int64)
    row_hi = np.clip(np.floor(hi + margin), -1, n - 1).astype(np.int64)
    return row_lo, row_hi


def _row_winners(frag_of, row, key, g, cells, planes, nearness):
    """Per (fragment, row) pair, how many of the row's n points the fragment takes:
    inside its triangle and nearest there of the fragments of its cell (ties: the first
    pair of the (cell, row) group). *cells* = (x0, y0, size) per fragment; *planes*,
    *nearness*: per fragment its triangle's.

    Along a row, the points ``x = x0 + (k + 0.5) / n * size`` inside a triangle are the
    columns k of an interval (its three edge half-planes solved for k) and the nearness
    is affine in k, so each pair needs two comparisons and one multiply-add per point."""
    n = g.size
    x0, y0, size = (a[frag_of] for a in cells)
    y = y0 + g[row] * size
    xc = x0 + g[0] * size  # column 0
    step = size / n
    pl = planes[frag_of]
    k_lo = np.zeros(frag_of.size)
    k_hi = np.full(frag_of.size, n - 1.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        for k in range(3):
            a = pl[:, k, 0]
            h = a * xc + pl[:, k, 1] * y + pl[:, k, 2]  # the half-plane at column 0
            slope = a * step
            bound = -h / np.where(slope != 0, slope, 1.0)
            k_lo = np.where(slope > 0, np.maximum(k_lo, np.ceil(bound)), k_lo)
            k_hi = np.where(slope < 0, np.minimum(k_hi, np.floor(bound)), k_hi)
            k_hi = np.where((slope == 0) & ~(h >= 0), -1.0, k_hi)
    cols = np.arange(n, dtype=np.float64)
    inside = (cols[None, :] >= k_lo[:, None]) & (cols[None, :] <= k_hi[:, None])
    dz = nearness[frag_of]
    near0 = dz[:, 0] * xc + dz[:, 1] * y + dz[:, 2]
    near = np.where(inside, near0[:, None] + (dz[:, 0] * step)[:, None] * cols[None, :], -np.inf)
    new = np.r_[True, key[1:] != key[:-1]]
    first = np.flatnonzero(new)
    best = np.maximum.reduceat(near, first, axis=0)
    win = inside & (near == best[np.cumsum(new) - 1])
    # ties (shared edges, coincident triangles): more winners than points covered
    if np.count_nonzero(win) > np.count_nonzero(best > -np.inf):
        taken = np.cumsum(win, axis=0)
        base = np.maximum.accumulate(np.where(new[:, None], taken - win, 0), axis=0)
        win &= (taken - base) == 1
    return win.sum(axis=1)


def _overlap_pieces(frags: Fragments, planes, inverse_depth, i, j, vmax, sample_third: bool = False):
    """The signed pieces of the inclusion-exclusion for fragment pairs (i, j) of the
    same cell: minus each overlap for the farther fragment, plus each overlap of two
    nearer fragments within it.

    Returns
    -------
    occluded : int, overlapping pairs; pieces : list of (fragment, sign, xv, yv, nv,
    area) arrays; third : ndarray, cells where a fragment has three or more such
    second-order pieces (the truncated sum is not exact there). With *sample_third*
    (those cells will be sampled), the second-order pieces of cells where the
    separating-axis test already finds three are not clipped (their pieces are then
    incomplete; the caller drops them).
    """
    none = np.zeros(0, dtype=np.int64)
    if not i.size:
        return 0, [], none
    # overlap of fragment i with triangle j (= fragment j, both are inside the cell);
    # pairs with i outside an edge of j's triangle have none (no clipping needed)
    near = ~outside_triangles(frags.xv[i], frags.yv[i], planes[frags.triangle[j]])
    i, j = i[near], j[near]
    ox, oy, onv = clip_by_triangles(frags.xv[i], frags.yv[i], frags.nv[i], planes[frags.triangle[j]])
    oa = polygon_area(ox, oy)
    hit = (onv >= 3) & (oa > AREA_EPS)
    i, j, ox, oy, onv, oa = i[hit], j[hit], ox[hit], oy[hit], onv[hit], oa[hit]
    if not i.size:
        return 0, [], none
    cx, cy, _ = polygon_centroid(ox, oy)
    di = inverse_depth[frags.triangle[i]]
    dj = inverse_depth[frags.triangle[j]]
    zi = di[:, 0] * cx + di[:, 1] * cy + di[:, 2]
    zj = dj[:, 0] * cx + dj[:, 1] * cy + dj[:, 2]
    # the farther fragment loses the overlap; ties go to the lower triangle index
    i_front = (zi > zj) | ((zi == zj) & (frags.triangle[i] < frags.triangle[j]))
    back = np.where(i_front, j, i)
    front = np.where(i_front, i, j)
    ox, oy = _pad_to(ox, oy, vmax)
    pieces = [(back, -np.ones(back.size), ox[:, :vmax], oy[:, :vmax], onv, oa)]
    # second order: two front fragments of the same back fragment that overlap
    o2 = np.lexsort((front, back))
    p, q = _pairs_within_groups(back[o2])
    third = none
    if p.size:
        p, q = o2[p], o2[q]
        near = ~outside_triangles(ox[p], oy[p], planes[frags.triangle[front[q]]])
        p, q = p[near], q[near]
        if sample_third:
            # cells to be sampled need no second-order pieces: a fragment whose nearer
            # overlaps meet in three pairs or more (separating-axis test, no clipping)
            third = _likely_third(frags, planes, back, front, p, q)
            if third.size:
                keep = ~np.isin(frags.cell[back[p]], third)
                p, q = p[keep], q[keep]
        tx, ty, tnv = clip_by_triangles(ox[p], oy[p], onv[p], planes[frags.triangle[front[q]]])
        ta = polygon_area(tx, ty)
        hit2 = (tnv >= 3) & (ta > AREA_EPS)
        if hit2.any():
            p = p[hit2]
            tx, ty = _pad_to(tx[hit2], ty[hit2], vmax)
            pieces.append((back[p], np.ones(p.size), tx[:, :vmax], ty[:, :vmax], tnv[hit2], ta[hit2]))
            counts = np.bincount(back[p], minlength=frags.cell.size)
            third = np.union1d(third, frags.cell[np.nonzero(counts >= 3)[0]])
    return int(i.size), pieces, third


#: Pixels: a fragment less than this far inside an overlap piece's triangle only touches it
#: (:func:`_likely_third`; fronts that tile a surface share edges up to rounding).
THIRD_MARGIN = 1e-9


def _likely_third(frags: Fragments, planes, back, front, p, q):
    """Cells where a back fragment's overlap pieces p (with front[p]) meet the front
    fragments front[q] in three pairs or more, by the separating-axis test of the
    convex piece (inside the triangles of back[p] and front[p]) against fragment
    front[q] (the pieces p already meet front[q]'s triangle): the second-order pieces
    there would be three or more (up to slivers of no area), the cell is sampled."""
    g = front[q]
    gx, gy = frags.xv[g], frags.yv[g]
    meet = ~(outside_triangles(gx, gy, planes[frags.triangle[back[p]]], THIRD_MARGIN)
             | outside_triangles(gx, gy, planes[frags.triangle[front[p]]], THIRD_MARGIN))
    counts = np.bincount(back[p[meet]], minlength=frags.cell.size)
    return np.unique(frags.cell[np.nonzero(counts >= 3)[0]])


def _deep_split(frags: Fragments, sampling: bool, sampled_cells=None):
    """Fragments ordered by (cell, triangle), split into those resolved exactly and
    those of cells resolved by sampling (deeper than :data:`MAX_EXACT_FRAGMENTS`, or
    in *sampled_cells*; none unless *sampling*): (exact order, sampled fragments)."""
    order = np.lexsort((frags.triangle, frags.cell))
    deep_sel = np.zeros(0, dtype=np.int64)
    if sampling and order.size:
        f_cell = frags.cell[order]
        count = np.bincount(frags.cell, minlength=int(frags.cell.max()) + 1)
        is_deep = count[f_cell] > MAX_EXACT_FRAGMENTS
        if sampled_cells is not None and len(sampled_cells):
            is_deep |= np.isin(f_cell, sampled_cells)
        if is_deep.any():
            deep_sel = order[is_deep]
            order = order[~is_deep]
    return order, deep_sel


def resolve_depth(frags: Fragments, planes, inverse_depth, cell_x0=None, cell_y0=None, cell_size=None,
                  deep_samples: int = None) -> Resolution:
    """Hide the parts of fragments that lie behind other fragments of the same cell.

    Cells with at most :data:`MAX_EXACT_FRAGMENTS` fragments are resolved exactly
    (signed pieces, module docstring) up to the second order of the
    inclusion-exclusion; a cell where some fragment lies behind three or more
    mutually overlapping nearer ones needs the third order, and is resolved again by
    sampling like the deep cells. Deeper cells (e.g. the horizon of a terrain,
    where dozens of far triangles stack in one pixel) are resolved by
    :data:`DEEP_SAMPLES` x :data:`DEEP_SAMPLES` stratified points, each given to the
    nearest triangle that contains it (exact depth per point): the visible area is
    then exact to about one point's area along each visible boundary, and each such
    fragment has one piece, its whole polygon, weighted by its visible area. Needs
    the cells (``cell_x0``, ``cell_y0``, ``cell_size``) for that; *deep_samples*
    (None: :data:`DEEP_SAMPLES`) points per side.

    Parameters
    ----------
    frags : Fragments
    planes : ndarray (T, 3, 3), the triangles' inward edge planes.
    inverse_depth : ndarray (T, 3)
        Per triangle, affine coefficients ``(a, b, c)`` of a quantity that grows
        towards the camera at screen point (x, y): ``a x + b y + c`` (``1/depth`` for
        perspective cameras, ``-depth`` for orthographic ones).

    Returns
    -------
    Resolution
    """
    order, deep_sel = _deep_split(frags, cell_x0 is not None)
    f_cell = frags.cell[order]
    i, j = _pairs_within_groups(f_cell)
    i, j = order[i], order[j]
    vmax = MAX_VERTICES + 3
    pos_x, pos_y = _pad_to(frags.xv, frags.yv, vmax)
    piece_frag = [np.arange(frags.cell.size)]
    piece_sign = [np.ones(frags.cell.size)]
    piece_x, piece_y = [pos_x], [pos_y]
    piece_nv = [frags.nv]
    piece_area = [frags.area]
    deep = 0
    occluded, extra, third = _overlap_pieces(frags, planes, inverse_depth, i, j, vmax, cell_x0 is not None)
    if third.size and cell_x0 is not None:
        # a third overlapping front fragment would need the next term: those cells
        # are sampled instead (the other cells' pieces stand: the test is per cell)
        _, deep_sel = _deep_split(frags, True, third)
        extra = [tuple(a[~np.isin(frags.cell[piece[0]], third)] for a in piece) for piece in extra]
        occluded = int(extra[0][0].size)
    for fr_, sg_, x_, y_, nv_, ar_ in extra:
        piece_frag.append(fr_)
        piece_sign.append(sg_)
        piece_x.append(x_)
        piece_y.append(y_)
        piece_nv.append(nv_)
        piece_area.append(ar_)
    deep_vis = None
    if deep_sel.size:
        deep_vis = _sample_cells(frags, deep_sel, planes, inverse_depth, np.asarray(cell_x0, dtype=np.float64),
                                 np.asarray(cell_y0, dtype=np.float64), np.asarray(cell_size, dtype=np.float64),
                                 deep_samples)
        deep = int(np.unique(frags.cell[deep_sel]).size)
        # one piece per deep fragment, weighted by its sampled visible area; the
        # positive pieces above already include these fragments' own polygons
        keep = np.ones(piece_frag[0].size, dtype=bool)
        keep[deep_sel] = False
        piece_area[0] = np.where(keep, frags.area, 0.0)
        piece_area.append(deep_vis)
        piece_frag.append(deep_sel)
        piece_sign.append(np.ones(deep_sel.size))
        piece_x.append(pos_x[deep_sel])
        piece_y.append(pos_y[deep_sel])
        piece_nv.append(frags.nv[deep_sel])
    fragment = np.concatenate(piece_frag)
    sign = np.concatenate(piece_sign)
    pieces = Pieces(fragment=fragment, sign=sign, xv=np.concatenate(piece_x), yv=np.concatenate(piece_y),
                    nv=np.concatenate(piece_nv), area=np.concatenate(piece_area))
    live = pieces.area > 0
    if not live.all():
        pieces = Pieces(fragment=pieces.fragment[live], sign=pieces.sign[live], xv=pieces.xv[live],
                        yv=pieces.yv[live], nv=pieces.nv[live], area=pieces.area[live])
    visible = np.bincount(pieces.fragment, weights=pieces.sign * pieces.area, minlength=frags.cell.size)
    visible = np.clip(visible, 0.0, frags.area)
    if deep_vis is not None:
        visible[deep_sel] = deep_vis  # sampled: not bounded by the polygon's own area
    return Resolution(fragments=frags, pieces=pieces, visible_area=visible, occluded_pairs=occluded,
                      deep_cells=deep)


def candidate_pairs(cell_x0, cell_y0, cell_size, tri_lo, tri_hi, triangles):
    """(cell, triangle) pairs whose bounding boxes overlap.

    Parameters
    ----------
    cell_x0, cell_y0, cell_size : ndarray (C,), cells.
    tri_lo, tri_hi : ndarray (T, 2), screen bounding boxes of all triangles.
    triangles : ndarray (M,) int, the triangles to test (indices into tri_lo).

    Returns
    -------
    cell, triangle : ndarray (P,) int, sorted by cell, then by position in *triangles*.
    """
    triangles = np.asarray(triangles, dtype=np.int64)
    ncell = np.asarray(cell_x0).size
    if ncell == 0 or triangles.size == 0:
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    lo, hi = tri_lo[triangles], tri_hi[triangles]
    cx0 = np.asarray(cell_x0, dtype=np.float64)
    cy0 = np.asarray(cell_y0, dtype=np.float64)
    cs = np.asarray(cell_size, dtype=np.float64)
    small = np.zeros(triangles.size, dtype=bool)
    if _distinct_pixels(cx0, cy0, cs):  # small boxes list their own pixels instead
        ext = _listed_pixels(cx0, cy0, lo, hi)
        # listing costs about 16 box tests per listed pixel, the box test one per cell:
        # with many cells, larger boxes are listed too
        small = np.isfinite(ext) & (ext <= SMALL_BOX_PIXELS * max(1.0, ncell / 1024))
    big = np.nonzero(~small)[0]
    out_c, out_t = [], []
    chunk = max(1, (1 << 21) // max(1, big.size))
    for s in range(0, ncell if big.size else 0, chunk):
        sl = slice(s, min(ncell, s + chunk))
        x0, y0, sz = cx0[sl, None], cy0[sl, None], cs[sl, None]
        ov = ((lo[None, big, 0] < x0 + sz) & (hi[None, big, 0] > x0) & (lo[None, big, 1] < y0 + sz)
              & (hi[None, big, 1] > y0))
        c, t = np.nonzero(ov)
        out_c.append(c + s)
        out_t.append(big[t])
    rows = np.nonzero(small)[0]
    if rows.size:  # the listed pixels in batches of about LISTED_PIXELS_PER_BATCH
        cum = np.cumsum(ext[rows])
        cut = np.searchsorted(cum, np.arange(LISTED_PIXELS_PER_BATCH, cum[-1], LISTED_PIXELS_PER_BATCH), side="right")
        for part in np.split(rows, cut):
            if part.size:
                c, t = _small_box_pairs(cx0, cy0, lo, hi, part)
                out_c.append(c)
                out_t.append(t)
    cell, pos = np.concatenate(out_c), np.concatenate(out_t)
    if rows.size and len(out_c) > 1:  # the box test's chunks come in cell order
        order = np.lexsort((pos, cell))
        cell, pos = cell[order], pos[order]
    return cell, triangles[pos]


#: Triangles whose bounding box spans at most this many pixels (times the cells / 1024
#: where there are more cells: a 16th of them) are paired with unit pixel cells by
#: listing the pixels of their box (:func:`candidate_pairs`; negative: none).
SMALL_BOX_PIXELS = 64

#: Box pixels listed at once by :func:`candidate_pairs` (about ten int64 temporaries each).
LISTED_PIXELS_PER_BATCH = 1 << 21


def _listed_pixels(cx0, cy0, lo, hi):
    """Pixels of each box (lo, hi) (T, 2) within the cells' range (integer corners
    cx0, cy0): what :func:`_small_box_pairs` lists (inf for unbounded boxes)."""
    with np.errstate(invalid="ignore"):
        a = np.maximum(np.floor(lo), [cx0.min(), cy0.min()])
        b = np.minimum(np.ceil(hi) - 1, [cx0.max(), cy0.max()])
        n = np.maximum(b - a + 1, 0)
    return np.where(np.isfinite(lo).all(axis=1) & np.isfinite(hi).all(axis=1), n[:, 0] * n[:, 1], np.inf)


def _distinct_pixels(cx0, cy0, cs) -> bool:
    """Whether the cells are distinct whole pixels (integer corners, side 1)."""
    if not (cs == 1.0).all() or (np.floor(cx0) != cx0).any() or (np.floor(cy0) != cy0).any():
        return False
    if cx0.max() - cx0.min() > 1 << 20 or cy0.max() - cy0.min() > 1 << 20:
        return False
    key = (cy0 - cy0.min()) * (cx0.max() - cx0.min() + 1) + (cx0 - cx0.min())
    return np.unique(key).size == key.size


def _small_box_pairs(cx0, cy0, lo, hi, rows):
    """The (cell, row) pairs of :func:`candidate_pairs` for the boxes *rows* (of lo, hi)
    and distinct unit pixel cells, sorted by cell then row: for a pixel at integer
    (x, y), ``lo < x + 1`` and ``hi > x`` hold exactly when ``floor(lo) <= x <= ceil(hi) - 1``."""
    xmin, ymin = int(cx0.min()), int(cy0.min())
    xmax, ymax = int(cx0.max()), int(cy0.max())
    table = np.full((ymax - ymin + 1, xmax - xmin + 1), -1, dtype=np.int64)
    table[cy0.astype(np.int64) - ymin, cx0.astype(np.int64) - xmin] = np.arange(cx0.size)
    a = np.maximum(np.floor(lo[rows]), [xmin, ymin]).astype(np.int64)
    b = np.minimum(np.ceil(hi[rows]) - 1, [xmax, ymax]).astype(np.int64)
    n = np.maximum(b - a + 1, 0)
    count = n[:, 0] * n[:, 1]
    k = np.repeat(np.arange(rows.size), count)
    idx = np.arange(k.size) - np.repeat(np.cumsum(count) - count, count)
    x = a[k, 0] + idx % np.maximum(n[k, 0], 1)
    y = a[k, 1] + idx // np.maximum(n[k, 0], 1)
    cell = table[y - ymin, x - xmin]
    hit = cell >= 0
    cell, row = cell[hit], rows[k[hit]]
    order = np.lexsort((row, cell))
    return cell[order], row[order]


def resolve_cells(cell_x0, cell_y0, cell_size, screen, inverse_depth, triangles=None, planes=None,
                  deep_samples: int = None) -> Resolution:
    """Exact visible coverage of cells by triangles: candidates, clipping, depth.

    Parameters
    ----------
    cell_x0, cell_y0, cell_size : array_like (C,), cells in pixel coordinates.
    screen : ndarray (T, 3, 2), triangle vertices in pixel coordinates.
    inverse_depth : ndarray (T, 3), see :func:`resolve_depth`.
    triangles : ndarray (M,) int or None, the candidate triangles (default all).
    planes : ndarray (T, 3, 3) or None, precomputed :func:`triangle_edge_planes`.
    deep_samples : int or None, points per side of the cells resolved by sampling
        (:func:`resolve_depth`).

    Returns
    -------
    Resolution
    """
    screen = np.asarray(screen, dtype=np.float64)
    if planes is None:
        planes = triangle_edge_planes(screen)
    if triangles is None:
        triangles = np.arange(screen.shape[0])
    lo, hi = column_min_max(screen)
    x0, y0 = np.asarray(cell_x0, dtype=np.float64), np.asarray(cell_y0, dtype=np.float64)
    size, depth = np.asarray(cell_size, dtype=np.float64), np.asarray(inverse_depth, dtype=np.float64)
    cell, tri = candidate_pairs(x0, y0, size, lo, hi, triangles)
    return resolve_pairs(cell, tri, (x0, y0, size), planes, depth, deep_samples, screen)


def resolve_pairs(cell, triangle, cells, planes, inverse_depth, deep_samples: int = None,
                  screen=None) -> Resolution:
    """:func:`resolve_cells` given its candidate pairs (from :func:`candidate_pairs`).

    Cells are resolved independently: batches of whole cells of at most
    :data:`PAIRS_PER_BATCH` candidate pairs (one cell may exceed it alone) bound the
    clipping's memory, and the result is that of one pass over all pairs
    (:func:`resolve_fragment_pairs` per batch).

    Parameters
    ----------
    cell, triangle : ndarray (P,) int, the pairs, sorted by cell.
    cells : tuple (cell_x0, cell_y0, cell_size) of ndarray (C,) float, the cells.
    planes : ndarray (T, 3, 3), :func:`triangle_edge_planes` of all triangles.
    inverse_depth : ndarray (T, 3), see :func:`resolve_depth`.
    deep_samples : int or None, see :func:`resolve_depth`.
    screen : ndarray (T, 3, 2) or None, see :func:`resolve_fragment_pairs`.

    Returns
    -------
    Resolution
    """
    x0, y0, size = cells
    ends = _batch_ends(np.bincount(cell, minlength=x0.size), PAIRS_PER_BATCH)
    parts, offsets, first = [], [], 0
    for last in ends:
        sel = slice(*np.searchsorted(cell, [first, last]))
        parts.append(resolve_fragment_pairs(cell[sel] - first, triangle[sel], (x0[first:last], y0[first:last],
                                            size[first:last]), planes, inverse_depth, deep_samples, screen))
        offsets.append(first)
        first = last
    if not parts:  # no cells
        return resolve_fragment_pairs(cell, triangle, cells, planes, inverse_depth, deep_samples, screen)
    return parts[0] if len(parts) == 1 else join_resolutions(parts, offsets)


def resolve_fragment_pairs(cell, triangle, cells, planes, inverse_depth, deep_samples: int = None,
                           screen=None) -> Resolution:
    """Clip the candidate (cell, triangle) pairs and resolve them by depth
    (:func:`cell_fragments`, then :func:`resolve_depth`), without clipping the
    fragments that deep cells hide.

    A cell met by more than :data:`MAX_EXACT_FRAGMENTS` triangles (the interiors
    meet: :func:`square_meets_triangle`, given the pairs' bounding boxes overlap, as
    those of :func:`candidate_pairs` do) is resolved by sampling as in
    :func:`resolve_depth`, but its points are given to the triangles directly (a
    point of the cell inside a triangle is inside their fragment, so the winners are
    those of sampling the clipped fragments), and only the fragments that take a
    point are clipped: the others are hidden (no area, no colour) and are left out
    of the result. The one difference from clipping every pair first: a triangle
    meeting the cell in a sliver of at most :data:`AREA_EPS` of its area counts
    towards the depth of the cell (the fragment itself is dropped as before).

    Parameters
    ----------
    cell, triangle : ndarray (P,) int, distinct pairs whose bounding boxes overlap
        (strictly); cells : (x0, y0, size) (C,) each.
    planes, inverse_depth, deep_samples : see :func:`resolve_depth`.
    screen : ndarray (T, 3, 2) or None, the triangles' vertices (pixels): deep cells
        test only the rows of points a triangle spans over the cell's columns
        (:func:`slab_y_extent`; None: every row, the same areas with more work).

    Returns
    -------
    Resolution, fragments in the order of the pairs.
    """
    x0, y0, size = (np.asarray(a, dtype=np.float64) for a in cells)
    cell = np.asarray(cell, dtype=np.int64)
    triangle = np.asarray(triangle, dtype=np.int64)
    near = square_meets_triangle(cell, triangle, x0, y0, size, planes)
    count = np.bincount(cell[near], minlength=x0.size)
    shallow = count[cell] <= MAX_EXACT_FRAGMENTS
    if shallow.all():
        return resolve_depth(cell_fragments(cell, triangle, x0, y0, size, planes), planes, inverse_depth, x0, y0,
                             size, deep_samples)
    exact = resolve_depth(cell_fragments(cell[shallow], triangle[shallow], x0, y0, size, planes), planes,
                          inverse_depth, x0, y0, size, deep_samples)
    deep = near & ~shallow
    sampled = _sampled_resolution(cell[deep], triangle[deep], (x0, y0, size), planes, inverse_depth,
                                  deep_samples, screen)
    return _in_pair_order(join_resolutions([exact, sampled], [0, 0]), cell * planes.shape[0] + triangle,
                          planes.shape[0])


def _sampled_resolution(cell, triangle, cells, planes, inverse_depth, n, screen) -> Resolution:
    """The deep cells' part of :func:`resolve_fragment_pairs`: the pairs (cell, triangle)
    (all the triangles meeting those cells) sampled by :func:`_sample_cells` (ties
    to the lower triangle index, as in :func:`resolve_depth`), then the winners
    clipped; one piece per fragment, its polygon, weighted by its sampled area."""
    x0, y0, size = cells
    lo, hi = y0[cell], y0[cell] + size[cell]
    if screen is not None:
        ylo, yhi = slab_y_extent(screen[triangle], x0[cell], x0[cell] + size[cell])
        lo, hi = np.maximum(lo, ylo), np.minimum(hi, yhi)
    extent = np.stack([lo, hi], axis=1)
    probe = Fragments(cell=cell, triangle=triangle, xv=extent, yv=extent, nv=np.full(cell.size, 2), area=hi - lo)
    sel = np.lexsort((triangle, cell))
    vis = np.empty(cell.size)
    vis[sel] = _sample_cells(probe, sel, planes, inverse_depth, x0, y0, size, n)
    won = np.nonzero(vis > 0)[0]
    frags, kept = _clip_met_pairs(cell[won], triangle[won], cells, planes, screen)
    vis = vis[won][kept]
    vmax = MAX_VERTICES + 3
    px, py = _pad_to(frags.xv, frags.yv, vmax)
    pieces = Pieces(fragment=np.arange(vis.size), sign=np.ones(vis.size), xv=px, yv=py, nv=frags.nv, area=vis)
    return Resolution(fragments=frags, pieces=pieces, visible_area=vis, occluded_pairs=0,
                      deep_cells=int(np.unique(cell).size))


def _clip_met_pairs(cell, triangle, cells, planes, screen):
    """:func:`_clip_pairs` of pairs known to meet (no separating-axis test); with
    *screen*, a triangle inside its cell square is its own fragment (its vertices,
    counter-clockwise, no clipping)."""
    x0, y0, size = cells
    if screen is None:
        return _clip_pairs(cell, triangle, x0, y0, size, planes)
    tri = screen[triangle]
    (lo, hi), cx, cy, cs = column_min_max(tri), x0[cell], y0[cell], size[cell]
    whole = (lo[:, 0] >= cx) & (hi[:, 0] <= cx + cs) & (lo[:, 1] >= cy) & (hi[:, 1] <= cy + cs)
    xv, yv = np.empty((cell.size, MAX_VERTICES)), np.empty((cell.size, MAX_VERTICES))
    nv = np.zeros(cell.size, dtype=np.int64)
    cut = np.nonzero(~whole)[0]
    if cut.size:
        sx, sy, snv = square_polygons(cx[cut], cy[cut], cs[cut])
        xv[cut], yv[cut], nv[cut] = clip_by_triangles(sx, sy, snv, planes[triangle[cut]])
    inside = np.nonzero(whole)[0]
    if inside.size:
        t = tri[inside]
        e1, e2 = t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]
        ccw = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0] >= 0
        k = np.where(ccw[:, None], [0, 1, 2], [0, 2, 1])
        xv[inside] = np.take_along_axis(t[:, :, 0], k, axis=1)[:, [0, 1, 2, 2, 2, 2, 2]]
        yv[inside] = np.take_along_axis(t[:, :, 1], k, axis=1)[:, [0, 1, 2, 2, 2, 2, 2]]
        nv[inside] = 3
    area = polygon_area(xv, yv)
    keep = np.nonzero((nv >= 3) & (area > AREA_EPS * cs * cs))[0]
    return Fragments(cell=cell[keep], triangle=triangle[keep], xv=xv[keep], yv=yv[keep], nv=nv[keep],
                     area=area[keep]), keep


def slab_y_extent(tri, xa, xb):
    """Lowest and highest y of each triangle within the vertical slab ``xa <= x <= xb``.

    The part of a triangle in a slab is convex; its extreme heights are at the ends of
    its edges clipped to the slab. The range is widened by 1e-9 of its scale (pixels)
    against rounding, so it holds every point of the triangle in the slab; an empty
    part gives ``lo > hi``.

    Parameters
    ----------
    tri : ndarray (N, 3, 2), vertices (pixels); xa, xb : ndarray (N,), the slab.

    Returns
    -------
    lo, hi : ndarray (N,), pixels.
    """
    lo = np.full(xa.shape, np.inf)
    hi = np.full(xa.shape, -np.inf)
    for k in range(3):
        (px, py), (qx, qy) = tri[:, k].T, tri[:, (k + 1) % 3].T
        dx = qx - px
        with np.errstate(divide="ignore", invalid="ignore"):
            ta, tb = (xa - px) / dx, (xb - px) / dx
        flat = dx == 0
        t0 = np.where(flat, np.where((px >= xa) & (px <= xb), 0.0, np.inf), np.maximum(np.minimum(ta, tb), 0.0))
        t1 = np.where(flat, 1.0, np.minimum(np.maximum(ta, tb), 1.0))
        hit = t0 <= t1
        y0, y1 = py + t0 * (qy - py), py + t1 * (qy - py)
        lo = np.where(hit, np.minimum(lo, np.minimum(y0, y1)), lo)
        hi = np.where(hit, np.maximum(hi, np.maximum(y0, y1)), hi)
    ylo, yhi = column_min_max(tri[:, :, 1])
    pad = 1e-9 * (1.0 + np.maximum(np.abs(ylo), np.abs(yhi)) + (xb - xa))
    return lo - pad, hi + pad


def _in_pair_order(res: Resolution, pair_key, n_triangles: int) -> Resolution:
    """*res* with its fragments in the order of the pairs whose keys (cell *
    n_triangles + triangle, distinct) are *pair_key* (pieces renumbered, kept in order)."""
    fr = res.fragments
    by_key = np.argsort(pair_key, kind="stable")
    pos = by_key[np.searchsorted(pair_key[by_key], fr.cell * n_triangles + fr.triangle)]
    if fr.cell.size < 2 or (np.diff(pos) > 0).all():
        return res
    order = np.argsort(pos, kind="stable")
    new = np.empty_like(order)
    new[order] = np.arange(order.size)
    frags = Fragments(cell=fr.cell[order], triangle=fr.triangle[order], xv=fr.xv[order], yv=fr.yv[order],
                      nv=fr.nv[order], area=fr.area[order])
    pc = res.pieces
    pieces = Pieces(fragment=new[pc.fragment], sign=pc.sign, xv=pc.xv, yv=pc.yv, nv=pc.nv, area=pc.area)
    return Resolution(fragments=frags, pieces=pieces, visible_area=res.visible_area[order],
                      occluded_pairs=res.occluded_pairs, deep_cells=res.deep_cells)


#: Candidate (cell, triangle) pairs clipped and resolved at once by :func:`resolve_cells`:
#: about 0.1 GB of temporary arrays (needle or coincident meshes otherwise asked for GBs).
PAIRS_PER_BATCH = 1 << 16


def _batch_ends(pairs_per_cell, budget: int) -> list:
    """End cell indices of consecutive batches of whole cells, each at most *budget* pairs
    (a cell with more is a batch of its own)."""
    ends, total = [], 0
    cum = np.cumsum(pairs_per_cell)
    start = 0
    n = pairs_per_cell.size
    while start < n:
        limit = (cum[start - 1] if start else 0) + budget
        stop = max(int(np.searchsorted(cum, limit, side="right")), start + 1)
        ends.append(min(stop, n))
        start = ends[-1]
    return ends
