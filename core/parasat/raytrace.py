"""Exact ray-triangle visibility for shadows and world occlusion, vectorised in numpy.

* :func:`build_bvh`: a bounding-volume hierarchy over world-space triangles (median
  split on the longest centroid axis, float64 boxes).
* :func:`occluded`: any-hit shadow rays, traversed breadth first for all rays at once
  (a frontier of (ray, node) pairs: slab test, then leaves expand to (ray, triangle)
  pairs tested with Moller-Trumbore in float64). A ray is occluded when a triangle
  other than its own (``skip``) is hit at distance ``t_min < t < t_max``; triangle
  edges are inclusive (barycentric tolerance :data:`EDGE_EPS`) so rays through
  shared edges cannot slip between two triangles.
* :func:`convexity`: decides whether a set of triangles can shadow itself, exactly:
  every vertex is on the inner side of every triangle's plane within a tolerance of
  :data:`CONVEX_RTOL` x the bounding-box diagonal.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

EDGE_EPS = 1e-9
#: Relative tolerance (of the bounding-box diagonal) of the convexity test.
CONVEX_RTOL = 1e-6
#: The exact convexity test is skipped above this many (triangle, vertex) pairs
#: (the mesh is then treated as possibly self-shadowing: correct, only slower).
CONVEX_MAX_PAIRS = 400_000_000
#: (ray, node) pairs processed at once in :func:`occluded`.
RAY_CHUNK = 16384


@dataclass
class TriangleBVH:
    """Bounding-volume hierarchy of world-space triangles.

    Attributes
    ----------
    v0, e1, e2 : (T, 3) float64, first vertex and edges v1 - v0, v2 - v0.
    lo, hi : (N, 3) float64 node boxes; left, right : (N,) children (-1 in leaves).
    start, count : (N,) leaf ranges into ``order``; order : (T,) triangle ids.
    """

    v0: np.ndarray
    e1: np.ndarray
    e2: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    left: np.ndarray
    right: np.ndarray
    start: np.ndarray
    count: np.ndarray
    order: np.ndarray

    @property
    def triangle_count(self) -> int:
        return int(self.v0.shape[0])


def build_bvh(triangles, leaf_size: int = 4) -> TriangleBVH:
    """BVH of *triangles* ((T, 3, 3) float64 world positions, any winding).

    Degenerate triangles are kept (they never report a hit).
    """
    tri = np.asarray(triangles, dtype=np.float64).reshape(-1, 3, 3)
    t = tri.shape[0]
    tlo, thi = tri.min(axis=1), tri.max(axis=1)
    cen = 0.5 * (tlo + thi)
    order = np.arange(t)
    lo, hi, left, right, start, count = [], [], [], [], [], []
    stack = [(0, t, -1, 0)]  # (begin, end, parent, side)
    while stack:
        b, e, parent, side = stack.pop()
        node = len(lo)
        ids = order[b:e]
        lo.append(tlo[ids].min(axis=0) if e > b else np.zeros(3))
        hi.append(thi[ids].max(axis=0) if e > b else np.zeros(3))
        left.append(-1)
        right.append(-1)
        start.append(b)
        count.append(e - b)
        if parent >= 0:
            (left if side == 0 else right)[parent] = node
        if e - b <= leaf_size:
            continue
        c = cen[ids]
        axis = int(np.argmax(c.max(axis=0) - c.min(axis=0)))
        mid = (e - b) // 2
        part = np.argpartition(c[:, axis], mid)
        order[b:e] = ids[part]
        count[node] = 0
        stack.append((b + mid, e, node, 1))
        stack.append((b, b + mid, node, 0))
    return TriangleBVH(v0=tri[:, 0].copy(), e1=tri[:, 1] - tri[:, 0], e2=tri[:, 2] - tri[:, 0],
                       lo=np.array(lo), hi=np.array(hi), left=np.array(left, dtype=np.int64),
                       right=np.array(right, dtype=np.int64), start=np.array(start, dtype=np.int64),
                       count=np.array(count, dtype=np.int64), order=order)


def ray_triangle(origins, dirs, v0, e1, e2):
    """Moller-Trumbore distances of rays to triangles, pairwise ((m, 3) each).

    Returns ``t`` (m,): the hit distance in units of ``|dir|``, ``inf`` where the ray's
    line misses the triangle (edges inclusive within :data:`EDGE_EPS`) or is parallel.
    """
    p = np.cross(dirs, e2)
    det = (e1 * p).sum(axis=1)
    ok = np.abs(det) > 1e-300
    inv = 1.0 / np.where(ok, det, 1.0)
    s = origins - v0
    u = (s * p).sum(axis=1) * inv
    q = np.cross(s, e1)
    v = (dirs * q).sum(axis=1) * inv
    t = (e2 * q).sum(axis=1) * inv
    hit = ok & (u >= -EDGE_EPS) & (v >= -EDGE_EPS) & (u + v <= 1.0 + EDGE_EPS)
    return np.where(hit, t, np.inf)


def occluded(bvh: TriangleBVH, origins, dirs, t_max, *, t_min=0.0, skip=None) -> np.ndarray:
    """Any-hit test: True where a triangle lies on the ray between t_min and t_max.

    Parameters
    ----------
    bvh : TriangleBVH
    origins, dirs : (n, 3) float64; distances are in units of ``|dirs|``.
    t_max : float or (n,), e.g. ``inf`` for a sun, the light distance for a point light.
    t_min : float or (n,), hits at ``t <= t_min`` are ignored (self-intersection guard).
    skip : (n,) int or None, a triangle id per ray that is never reported (the
        triangle the ray starts on).

    Returns
    -------
    ndarray (n,) bool
    """
    origins = np.asarray(origins, dtype=np.float64).reshape(-1, 3)
    dirs = np.asarray(dirs, dtype=np.float64).reshape(-1, 3)
    n = origins.shape[0]
    t_max = np.broadcast_to(np.asarray(t_max, dtype=np.float64), (n,))
    t_min = np.broadcast_to(np.asarray(t_min, dtype=np.float64), (n,))
    skip = np.full(n, -1, dtype=np.int64) if skip is None else np.asarray(skip, dtype=np.int64).reshape(n)
    hit = np.zeros(n, dtype=bool)
    if n == 0 or bvh.triangle_count == 0:
        return hit
    with np.errstate(divide="ignore", invalid="ignore"):
        inv_d = 1.0 / dirs
    for c0 in range(0, n, RAY_CHUNK):
        rays = np.arange(c0, min(n, c0 + RAY_CHUNK))
        nodes = np.zeros(rays.size, dtype=np.int64)
        while rays.size:
            live = ~hit[rays]
            rays, nodes = rays[live], nodes[live]
            if not rays.size:
                break
            o, idv = origins[rays], inv_d[rays]
            with np.errstate(invalid="ignore"):
                t1 = (bvh.lo[nodes] - o) * idv
                t2 = (bvh.hi[nodes] - o) * idv
            # NaN (0 * inf: ray in a slab plane) counts as inside that slab
            tn = np.nanmax(np.where(np.isnan(t1), -np.inf, np.minimum(t1, t2)), axis=1)
            tf = np.nanmin(np.where(np.isnan(t1), np.inf, np.maximum(t1, t2)), axis=1)
            keep = (tn <= tf) & (tf >= t_min[rays]) & (tn <= t_max[rays])
            rays, nodes = rays[keep], nodes[keep]
            leaf = bvh.left[nodes] < 0
            if leaf.any():
                lr, ln = rays[leaf], nodes[leaf]
                cnt = bvh.count[ln]
                pr = np.repeat(lr, cnt)
                first = np.repeat(bvh.start[ln] - np.cumsum(cnt) + cnt, cnt) + np.arange(cnt.sum())
                tri = bvh.order[first]
                th = ray_triangle(origins[pr], dirs[pr], bvh.v0[tri], bvh.e1[tri], bvh.e2[tri])
                good = (th > t_min[pr]) & (th < t_max[pr]) & (tri != skip[pr])
                hit[pr[good]] = True
            inner = ~leaf
            rays = np.concatenate([rays[inner], rays[inner]])
            nodes = np.concatenate([bvh.left[nodes[inner]], bvh.right[nodes[inner]]])
    return hit


def occluded_brute(triangles, origins, dirs, t_max, *, t_min=0.0, skip=None) -> np.ndarray:
    """Reference for :func:`occluded`: every ray against every triangle (small inputs)."""
    tri = np.asarray(triangles, dtype=np.float64).reshape(-1, 3, 3)
    origins = np.asarray(origins, dtype=np.float64).reshape(-1, 3)
    dirs = np.asarray(dirs, dtype=np.float64).reshape(-1, 3)
    n, t = origins.shape[0], tri.shape[0]
    t_max = np.broadcast_to(np.asarray(t_max, dtype=np.float64), (n,))
    t_min = np.broadcast_to(np.asarray(t_min, dtype=np.float64), (n,))
    skip = np.full(n, -1) if skip is None else np.asarray(skip)
    ri, ti = np.repeat(np.arange(n), t), np.tile(np.arange(t), n)
    th = ray_triangle(origins[ri], dirs[ri], tri[ti, 0], tri[ti, 1] - tri[ti, 0], tri[ti, 2] - tri[ti, 0])
    good = (th > t_min[ri]) & (th < t_max[ri]) & (ti != skip[ri])
    return np.bincount(ri[good], minlength=n) > 0


@dataclass
class Convexity:
    """Result of :func:`convexity`.

    Attributes
    ----------
    convex : bool, every vertex on the inner side of every triangle plane (within tol).
    flat : bool, all vertices in one plane (then nothing can shadow anything).
    closed : bool, every edge shared by exactly two triangles (by vertex index).
    outward : (T, 3) or None, unit outward normals of a convex, non-flat set.
    reason : str, a sentence for the plan.
    """

    convex: bool
    flat: bool
    closed: bool
    outward: object
    reason: str


def _closed(triangles) -> bool:
    e = np.concatenate([triangles[:, [0, 1]], triangles[:, [1, 2]], triangles[:, [2, 0]]])
    e = np.sort(e, axis=1)
    _, cnt = np.unique(e, axis=0, return_counts=True)
    return bool(cnt.size) and bool(np.all(cnt == 2))


def convexity(positions, triangles, *, rtol: float = CONVEX_RTOL, max_pairs: int = CONVEX_MAX_PAIRS) -> Convexity:
    """Decide whether the triangles (indices into *positions*, (V, 3) float64) bound a
    convex set, so that no triangle can shadow another.

    Exact test: for every non-degenerate triangle plane, all vertices lie on one side
    within ``rtol`` x the bounding-box diagonal. The outward normal of each triangle is
    the side without vertices. Above ``max_pairs`` (triangles x vertices) the test is
    not run and the mesh counts as non-convex (shadows are traced: correct, slower).
    """
    pos = np.asarray(positions, dtype=np.float64).reshape(-1, 3)
    tris = np.asarray(triangles, dtype=np.int64).reshape(-1, 3)
    used = np.unique(tris)
    pts = pos[used]
    closed = _closed(tris) if tris.size else False
    if tris.shape[0] == 0:
        return Convexity(True, True, False, None, "no triangles")
    diag = float(np.linalg.norm(pts.max(axis=0) - pts.min(axis=0)))
    tol = rtol * max(diag, 1e-300)
    p = pos[tris]
    nrm = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    ln = np.linalg.norm(nrm, axis=1)
    good = ln > 1e-300
    nrm = np.where(good[:, None], nrm / np.where(good, ln, 1.0)[:, None], 0.0)
    d = (nrm * p[:, 0]).sum(axis=1)
    if tris.shape[0] * pts.shape[0] > max_pairs:
        return Convexity(False, False, closed, None,
                         f"convexity not tested ({tris.shape[0]} triangles x {pts.shape[0]} vertices is above "
                         f"{max_pairs:.0e} pairs): treated as able to shadow itself")
    side = np.zeros(tris.shape[0])
    flat = True
    step = max(1, int(2_000_000 // max(pts.shape[0], 1)))
    for a in range(0, tris.shape[0], step):
        dist = nrm[a:a + step] @ pts.T - d[a:a + step, None]
        hi, lo = dist.max(axis=1), dist.min(axis=1)
        above, below = hi > tol, lo < -tol
        bad = above & below & good[a:a + step]
        if bad.any():
            k = a + int(np.argmax(bad))
            return Convexity(False, False, closed, None,
                             f"not convex: triangle {k} has vertices {hi[k - a]:.3g} in front of and "
                             f"{-lo[k - a]:.3g} behind its plane")
        flat = flat and not (above | below)[good[a:a + step]].any()
        side[a:a + step] = np.where(above, -1.0, 1.0)  # vertices in front: outward is -n
    if flat:
        return Convexity(True, True, closed, None, "all vertices lie in one plane: nothing can cast a shadow")
    outward = nrm * side[:, None]
    return Convexity(True, False, closed, outward,
                     f"convex ({'closed' if closed else 'open'}): every vertex is on the inner side of every "
                     f"triangle plane within {tol:.2g}")
