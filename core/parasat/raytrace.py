"""Exact ray-triangle visibility for shadows and world occlusion, vectorised in numpy.

* :func:`build_bvh`: a bounding-volume hierarchy over world-space triangles (linear
  BVH over the Morton order of the triangles, float64 boxes).
* :func:`occluded`: any-hit shadow rays, traversed breadth first for all rays at once
  (a frontier of (ray, node) pairs: slab test, then leaves expand to (ray, triangle)
  pairs tested with Moller-Trumbore in float64). A ray is occluded when a triangle
  other than its own (``skip``) is hit at distance ``t_min < t < t_max``; triangle
  edges are inclusive (barycentric tolerance :data:`EDGE_EPS`) so rays through
  shared edges cannot slip between two triangles.
* whether triangles can shadow each other at all is decided without rays in
  :mod:`parasat.shadows` (re-exported here).
"""
from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from .shadows import CONVEX_MAX_PAIRS, CONVEX_RTOL, Convexity, convexity  # noqa: F401 (re-exported)

EDGE_EPS = 1e-9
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

    @functools.cached_property
    def box_axes(self):
        """The node boxes one axis at a time: ``((lo_x, hi_x), (lo_y, hi_y), (lo_z, hi_z))``,
        contiguous (N,) float64 copies (the slab test gathers one axis at a time)."""
        return tuple((np.ascontiguousarray(self.lo[:, k]), np.ascontiguousarray(self.hi[:, k])) for k in range(3))

    @functools.cached_property
    def triangle_axes(self):
        """``(v0, e1, e2)``, each three contiguous (T,) float64 arrays (x, y, z)."""
        return tuple(tuple(np.ascontiguousarray(a[:, k]) for k in range(3)) for a in (self.v0, self.e1, self.e2))


def _morton3(q):
    """Interleave the bits of three 21-bit unsigned integer columns (n, 3) into one uint64."""
    def spread(x):
        x = x.astype(np.uint64) & np.uint64(0x1FFFFF)
        for shift, mask in ((32, 0x1F00000000FFFF), (16, 0x1F0000FF0000FF), (8, 0x100F00F00F00F00F),
                            (4, 0x10C30C30C30C30C3), (2, 0x1249249249249249)):
            x = (x | (x << np.uint64(shift))) & np.uint64(mask)
        return x
    return spread(q[:, 0]) | (spread(q[:, 1]) << np.uint64(1)) | (spread(q[:, 2]) << np.uint64(2))


def build_bvh(triangles, leaf_size: int = 4) -> TriangleBVH:
    """BVH of *triangles* ((T, 3, 3) float64 world positions, any winding).

    A linear BVH, built without a Python loop per node: triangles are sorted along the
    Morton curve of their box centres, cut into 2^L leaves of ``leaf_size / 2`` to
    ``leaf_size`` consecutive triangles, and the complete binary tree over the leaves
    (heap order: node i has children 2i + 1 and 2i + 2) gets its boxes bottom up.
    Degenerate triangles are kept (they never report a hit).
    """
    tri = np.asarray(triangles, dtype=np.float64).reshape(-1, 3, 3)
    t = tri.shape[0]
    tlo, thi = tri.min(axis=1), tri.max(axis=1)
    if t <= leaf_size:
        lo = tlo.min(axis=0, keepdims=True) if t else np.zeros((1, 3))
        hi = thi.max(axis=0, keepdims=True) if t else np.zeros((1, 3))
        return TriangleBVH(v0=tri[:, 0].copy(), e1=tri[:, 1] - tri[:, 0], e2=tri[:, 2] - tri[:, 0], lo=lo, hi=hi,
                           left=np.array([-1]), right=np.array([-1]), start=np.array([0]), count=np.array([t]),
                           order=np.arange(t))
    cen = 0.5 * (tlo + thi)
    c0, c1 = cen.min(axis=0), cen.max(axis=0)
    extent = float((c1 - c0).max())  # one scale for all axes: cells stay cubes
    q = np.floor((cen - c0) / (extent if extent > 0 else 1.0) * ((1 << 21) - 1)).astype(np.int64)
    order = np.argsort(_morton3(q), kind="stable")
    levels = int(np.ceil(np.log2(np.ceil(t / leaf_size))))
    n_leaves = 1 << levels
    first = (np.arange(n_leaves) * t) // n_leaves  # every leaf gets leaf_size/2 .. leaf_size triangles
    count = np.diff(np.append(first, t))
    n_nodes = 2 * n_leaves - 1
    lo, hi = np.empty((n_nodes, 3)), np.empty((n_nodes, 3))
    lo[n_leaves - 1:] = np.minimum.reduceat(tlo[order], first, axis=0)
    hi[n_leaves - 1:] = np.maximum.reduceat(thi[order], first, axis=0)
    for level in range(levels - 1, -1, -1):
        i = np.arange((1 << level) - 1, (1 << (level + 1)) - 1)
        lo[i] = np.minimum(lo[2 * i + 1], lo[2 * i + 2])
        hi[i] = np.maximum(hi[2 * i + 1], hi[2 * i + 2])
    inner = np.arange(n_nodes) < n_leaves - 1
    left = np.where(inner, 2 * np.arange(n_nodes) + 1, -1)
    right = np.where(inner, 2 * np.arange(n_nodes) + 2, -1)
    start = np.zeros(n_nodes, dtype=np.int64)
    cnt = np.zeros(n_nodes, dtype=np.int64)
    start[n_leaves - 1:] = first
    cnt[n_leaves - 1:] = count
    return TriangleBVH(v0=tri[:, 0].copy(), e1=tri[:, 1] - tri[:, 0], e2=tri[:, 2] - tri[:, 0], lo=lo, hi=hi,
                       left=left, right=right, start=start, count=cnt, order=order)


def _dot3(a, b) -> np.ndarray:
    """Row-wise dot products of (m, 3) arrays, summed left to right as ``(a * b).sum(axis=1)``
    sums three terms, but without numpy's slow reduction over a short axis."""
    return a[:, 0] * b[:, 0] + a[:, 1] * b[:, 1] + a[:, 2] * b[:, 2]


def ray_triangle(origins, dirs, v0, e1, e2):
    """Moller-Trumbore distances of rays to triangles, pairwise ((m, 3) each).

    Returns ``t`` (m,): the hit distance in units of ``|dir|``, ``inf`` where the ray's
    line misses the triangle (edges inclusive within :data:`EDGE_EPS`) or is parallel.
    """
    p = np.cross(dirs, e2)
    det = _dot3(e1, p)
    ok = np.abs(det) > 1e-300
    inv = 1.0 / np.where(ok, det, 1.0)
    s = origins - v0
    u = _dot3(s, p) * inv
    q = np.cross(s, e1)
    v = _dot3(dirs, q) * inv
    t = _dot3(e2, q) * inv
    hit = ok & (u >= -EDGE_EPS) & (v >= -EDGE_EPS) & (u + v <= 1.0 + EDGE_EPS)
    return np.where(hit, t, np.inf)


def occluded(bvh: TriangleBVH, origins, dirs, t_max, *, t_min=0.0, skip=None, mask=None) -> np.ndarray:
    """Any-hit test: True where a triangle lies on the ray between t_min and t_max.

    Parameters
    ----------
    bvh : TriangleBVH
    origins, dirs : (n, 3) float64; distances are in units of ``|dirs|``.
    t_max : float or (n,), e.g. ``inf`` for a sun, the light distance for a point light.
    t_min : float or (n,), hits at ``t <= t_min`` are ignored (self-intersection guard).
    skip : (n,) int or None, a triangle id per ray that is never reported (the
        triangle the ray starts on).
    mask : (T,) bool or None, per triangle of the BVH (its input order): only triangles
        marked True can occlude (the others are transparent to these rays: an object's
        ray visibility off); None: every triangle.

    Returns
    -------
    ndarray (n,) bool
    """
    rs = _Rays.of(origins, dirs, t_max, t_min, skip)
    if mask is not None:
        mask = np.asarray(mask, dtype=bool).reshape(-1)
        if mask.size != bvh.triangle_count:
            raise ValueError(f"occluded: mask has {mask.size} entries, the BVH {bvh.triangle_count} triangles")
        if not mask.any():
            return np.zeros(rs.origins.shape[0], dtype=bool)
        if mask.all():
            mask = None
    n = rs.origins.shape[0]
    hit = np.zeros(n, dtype=bool)
    if n == 0 or bvh.triangle_count == 0:
        return hit
    for c0 in range(0, n, RAY_CHUNK):
        rays = np.arange(c0, min(n, c0 + RAY_CHUNK))
        nodes = np.zeros(rays.size, dtype=np.int64)
        new_hits = False
        while rays.size:
            if new_hits:  # drop the pairs of rays found occluded
                live = ~hit[rays]
                rays, nodes = rays[live], nodes[live]
                new_hits = False
                if not rays.size:
                    break
            keep = _enters_box(bvh, rs, rays, nodes)
            rays, nodes = rays[keep], nodes[keep]
            leaf = bvh.left[nodes] < 0
            if leaf.any():
                blocked = _leaf_hits(bvh, rs, rays[leaf], nodes[leaf], mask)
                if blocked.size:
                    hit[blocked] = True
                    new_hits = True
            inner = ~leaf
            ni = nodes[inner]
            rays = np.concatenate([rays[inner], rays[inner]])
            nodes = np.concatenate([bvh.left[ni], bvh.right[ni]])
    return hit


@dataclass(frozen=True)
class _Rays:
    """The rays of one :func:`occluded` call, as (n,)-broadcast arrays, with the
    reciprocal direction the slab test uses (``zero``: components below 1e-300)."""

    origins: np.ndarray
    dirs: np.ndarray
    t_max: np.ndarray
    t_min: np.ndarray
    skip: np.ndarray
    inv_d: np.ndarray
    zero: np.ndarray
    any_zero: bool
    origin_axes: tuple  #: the origins' x, y, z as contiguous (n,) arrays
    inv_d_axes: tuple  #: the same of inv_d
    dir_axes: tuple  #: the same of dirs

    @classmethod
    def of(cls, origins, dirs, t_max, t_min, skip) -> "_Rays":
        origins = np.asarray(origins, dtype=np.float64).reshape(-1, 3)
        dirs = np.asarray(dirs, dtype=np.float64).reshape(-1, 3)
        n = origins.shape[0]
        t_max = np.broadcast_to(np.asarray(t_max, dtype=np.float64), (n,))
        t_min = np.broadcast_to(np.asarray(t_min, dtype=np.float64), (n,))
        skip = np.full(n, -1, dtype=np.int64) if skip is None else np.asarray(skip, dtype=np.int64).reshape(n)
        # zero direction components: that slab is "origin between the planes" (tested apart)
        zero = np.abs(dirs) < 1e-300
        inv_d = 1.0 / np.where(zero, 1.0, dirs)
        return cls(origins, dirs, t_max, t_min, skip, inv_d, zero, bool(zero.any()),
                   tuple(np.ascontiguousarray(origins[:, k]) for k in range(3)),
                   tuple(np.ascontiguousarray(inv_d[:, k]) for k in range(3)),
                   tuple(np.ascontiguousarray(dirs[:, k]) for k in range(3)))


def _enters_box(bvh: TriangleBVH, rs: _Rays, rays, nodes) -> np.ndarray:
    """Slab test: True where ray ``rays[i]`` meets the box of ``nodes[i]`` within its
    ``(t_min, t_max)``.

    One axis at a time on contiguous (n,) gathers (about twice as fast as gathering
    (n, 3) rows); the entry distance is ``max(max(near_x, near_y), near_z)`` and the exit
    ``min(min(far_x, far_y), far_z)``, the values the (n, 3) form gives."""
    tn = tf = None
    for k, (lo_k, hi_k) in enumerate(bvh.box_axes):
        o_k, idv_k = rs.origin_axes[k][rays], rs.inv_d_axes[k][rays]
        b_lo, b_hi = lo_k[nodes], hi_k[nodes]
        t1 = (b_lo - o_k) * idv_k
        t2 = (b_hi - o_k) * idv_k
        near, far = np.minimum(t1, t2), np.maximum(t1, t2)
        if rs.any_zero:  # a zero direction component: "origin between the planes" decides
            z = rs.zero[rays, k]
            inside = (o_k >= b_lo) & (o_k <= b_hi)
            near = np.where(z, np.where(inside, -np.inf, np.inf), near)
            far = np.where(z, np.where(inside, np.inf, -np.inf), far)
        tn = near if tn is None else np.maximum(tn, near)
        tf = far if tf is None else np.minimum(tf, far)
    return (tn <= tf) & (tf >= rs.t_min[rays]) & (tn <= rs.t_max[rays])


def _leaf_hits(bvh: TriangleBVH, rs: _Rays, rays, leaves, mask=None) -> np.ndarray:
    """The rays (with repeats) among *rays* that hit a triangle of their leaf node
    within ``(t_min, t_max)``, other than their ``skip`` triangle (and, given a *mask*,
    only triangles it marks True)."""
    cnt = bvh.count[leaves]
    pr = np.repeat(rays, cnt)
    first = np.repeat(bvh.start[leaves] - np.cumsum(cnt) + cnt, cnt) + np.arange(cnt.sum())
    tri = bvh.order[first]
    th = _ray_triangle_axes([axis[pr] for axis in rs.origin_axes], [axis[pr] for axis in rs.dir_axes],
                            [[axis[tri] for axis in arrays] for arrays in bvh.triangle_axes])
    good = (th > rs.t_min[pr]) & (th < rs.t_max[pr]) & (tri != rs.skip[pr])
    if mask is not None:
        good &= mask[tri]
    return pr[good]


def _cross_axes(a, b):
    """Cross product of vectors given as three (m,) component arrays (the values of
    ``np.cross`` on the (m, 3) form)."""
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def _dot_axes(a, b):
    """Dot product of vectors given as three (m,) component arrays (left to right)."""
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _ray_triangle_axes(origins, dirs, triangle):
    """:func:`ray_triangle` on component arrays: *origins*, *dirs* three (m,) arrays each,
    *triangle* = (v0, e1, e2) three (m,) arrays each; the same distances."""
    v0, e1, e2 = triangle
    p = _cross_axes(dirs, e2)
    det = _dot_axes(e1, p)
    ok = np.abs(det) > 1e-300
    inv = 1.0 / np.where(ok, det, 1.0)
    s = (origins[0] - v0[0], origins[1] - v0[1], origins[2] - v0[2])
    u = _dot_axes(s, p) * inv
    q = _cross_axes(s, e1)
    v = _dot_axes(dirs, q) * inv
    t = _dot_axes(e2, q) * inv
    hit = ok & (u >= -EDGE_EPS) & (v >= -EDGE_EPS) & (u + v <= 1.0 + EDGE_EPS)
    return np.where(hit, t, np.inf)


def occluded_brute(triangles, origins, dirs, t_max, *, t_min=0.0, skip=None, mask=None) -> np.ndarray:
    """Reference for :func:`occluded`: every ray against every triangle (small inputs);
    *mask* (T,) bool or None: only the triangles it marks True occlude."""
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
    if mask is not None:
        good &= np.asarray(mask, dtype=bool)[ti]
    return np.bincount(ri[good], minlength=n) > 0
