"""Exact ray-triangle visibility for shadows and world occlusion, vectorised in numpy.

* :func:`build_bvh`: a bounding-volume hierarchy over world-space triangles (the Morton
  order of the triangles cut where the surface area heuristic is least, float64 boxes).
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
#: Rays traversed together in :func:`occluded` (their (ray, node) pairs processed at once):
#: small enough that the pairs' arrays stay in the CPU caches (torus knot under an area
#: light, 10^4-ray batches on a shared 2-core machine: 1.6 s at 2048, 2.6 s at 16384).
RAY_CHUNK = 2048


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

    The triangles are sorted along the Morton curve of their box centres; each node's run
    of that order is then cut, top down and all nodes of a level at once, where the
    surface area heuristic is least (:func:`_sah_cuts`: ``A_left N_left + A_right N_right``,
    the cut kept between a quarter and three quarters of the run so the depth stays
    logarithmic), until a run holds at most ``leaf_size`` triangles. Node 0 is the root;
    children come after their parent. Degenerate triangles are kept (they never report a
    hit). Cutting where the boxes' areas are least (rather than at the run's middle) lets
    shadow rays visit about 2.2 times fewer nodes (torus knot under an area light).
    """
    tri = np.asarray(triangles, dtype=np.float64).reshape(-1, 3, 3)
    t = tri.shape[0]
    leaf_size = max(int(leaf_size), 1)
    tlo, thi = tri.min(axis=1), tri.max(axis=1)
    order = np.arange(t)
    if t > leaf_size:
        cen = 0.5 * (tlo + thi)
        c0, c1 = cen.min(axis=0), cen.max(axis=0)
        extent = float((c1 - c0).max())  # one scale for all axes: cells stay cubes
        q = np.floor((cen - c0) / (extent if extent > 0 else 1.0) * ((1 << 21) - 1)).astype(np.int64)
        order = np.argsort(_morton3(q), kind="stable")
    start, count, left, levels = _split_runs(tlo[order], thi[order], leaf_size)
    leaf = left < 0
    lo, hi = np.empty((start.size, 3)), np.empty((start.size, 3))
    lid = np.nonzero(leaf)[0]
    lid = lid[np.argsort(start[lid])]
    if t:
        lo[lid] = np.minimum.reduceat(tlo[order], start[lid], axis=0)
        hi[lid] = np.maximum.reduceat(thi[order], start[lid], axis=0)
    else:
        lo[:], hi[:] = 0.0, 0.0
    for parents in reversed(levels):  # children's boxes are known before their parents'
        lo[parents] = np.minimum(lo[left[parents]], lo[left[parents] + 1])
        hi[parents] = np.maximum(hi[left[parents]], hi[left[parents] + 1])
    right = np.where(leaf, -1, left + 1)
    return TriangleBVH(v0=tri[:, 0].copy(), e1=tri[:, 1] - tri[:, 0], e2=tri[:, 2] - tri[:, 0], lo=lo, hi=hi,
                       left=left, right=right, start=np.where(leaf, start, 0), count=np.where(leaf, count, 0),
                       order=order)


def _split_runs(lo, hi, leaf_size: int):
    """The nodes of :func:`build_bvh` over triangles whose boxes *lo*, *hi* ((T, 3)) are in
    tree order: per node its run's start and length, its left child (-1: a leaf; the right
    child is ``left + 1``), and per level the inner nodes made there (root level first)."""
    t = lo.shape[0]
    start, count, left = [np.zeros(1, dtype=np.int64)], [np.array([t])], [np.array([-1])]
    levels = []
    todo, todo_start, todo_count, n_nodes = np.zeros(1, dtype=np.int64), start[0], count[0], 1
    while True:
        cut = todo_count > leaf_size
        todo, todo_start, todo_count = todo[cut], todo_start[cut], todo_count[cut]
        if not todo.size:
            break
        k = _sah_cuts(lo, hi, todo_start, todo_count)
        kids = n_nodes + 2 * np.arange(todo.size)
        levels.append((todo, kids))
        todo_start = np.stack([todo_start, todo_start + k], axis=1).ravel()
        todo_count = np.stack([k, todo_count - k], axis=1).ravel()
        todo = np.stack([kids, kids + 1], axis=1).ravel()
        start.append(todo_start)
        count.append(todo_count)
        left.append(np.full(todo.size, -1))
        n_nodes += todo.size
    start, count, left = np.concatenate(start), np.concatenate(count), np.concatenate(left)
    for parents, kids in levels:
        left[parents] = kids
    return start, count, left, [parents for parents, _ in levels]


def _sah_cuts(lo, hi, run_start, run_count):
    """Per run ``[run_start, run_start + run_count)`` of the boxes *lo*, *hi* ((T, 3), in
    order), the length of its left part where ``area(left) n_left + area(right) n_right``
    is least (half surface areas of the parts' bounding boxes; the first such cut), with
    ``n_left`` between ``max(1, n // 4)`` and ``n - max(1, n // 4)``."""
    m = run_start.size
    first = np.cumsum(run_count) - run_count  # each run's first row in the concatenation
    seg = np.repeat(np.arange(m), run_count)
    local = np.arange(seg.size) - first[seg]
    rows = run_start[seg] + local
    b_lo, b_hi = lo[rows], hi[rows]
    span = 2.0 * float(np.max(b_hi) - np.min(b_lo)) + 1.0
    # running maxima within each run: the run label times span added keeps runs apart
    shift = seg * span
    back = shift[-1] - shift[::-1]  # the labels of the reversed rows

    def extent(rev: bool):  # the (T,) sides x, y, z of the boxes of each run's prefixes (suffixes)
        step = back if rev else shift
        sides = []
        for k in range(3):
            top, bottom = (b_hi[::-1, k], b_lo[::-1, k]) if rev else (b_hi[:, k], b_lo[:, k])
            high = np.maximum.accumulate(top + step) - step
            low = np.maximum.accumulate(step - bottom) - step  # minus the running minimum
            side = np.maximum(high + low, 0.0)
            sides.append(side[::-1] if rev else side)
        return sides

    def half_area(d):
        return d[0] * d[1] + d[1] * d[2] + d[2] * d[0]

    area_left = half_area(extent(False))
    area_right = half_area(extent(True))
    n = run_count[seg]
    n_left = local + 1
    least = np.maximum(1, n // 4)
    valid = (n_left >= least) & (n_left <= n - least)
    cost = np.full(seg.size, np.inf)
    at = np.nonzero(valid)[0]
    c = area_left[at] * n_left[at] + area_right[at + 1] * (n[at] - n_left[at])
    cost[at] = np.where(np.isfinite(c), c, np.finfo(np.float64).max)
    best = np.minimum.reduceat(cost, first)
    hit = np.nonzero(cost == best[seg])[0]
    keep = np.ones(hit.size, dtype=bool)
    keep[1:] = seg[hit[1:]] != seg[hit[:-1]]
    return n_left[hit[keep]]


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
