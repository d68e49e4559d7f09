"""Feature edges: where the visible surface can change inside a pixel.

A mesh edge is a *feature* when the image can be discontinuous across it:

``silhouette``
    a boundary edge (one triangle), a non-manifold edge (three or more), or a
    contour edge (its two triangles face opposite ways as seen from the camera: a
    mesh folding away, in front of itself or of the world);
``near-clip``
    where a triangle crosses the camera's near plane (the cut is an outline);
``material``
    its two triangles have different materials;
``seam``
    its two triangles give its end vertices different UVs (a UV seam) or different corner
    colours (a colour seam, `Mesh.colors`);
``crease``
    lit (DIFFUSE) meshes only: the shading normals at its end vertices differ
    between its two triangles (flat shading or split normals), so lighting jumps;
``fold``
    when asked for (``fold_jump``, set by the renderer from the accuracy knob): the
    map from pixels to UV bends across it by more than ``fold_jump``
    (:func:`jacobian_jumps`; faceted surfaces seen at a slant, where the two
    triangles foreshorten the texture differently), so one footprint from the
    triangle at the pixel centre misplaces the texture on the other side.

Interior edges of one smooth, continuously mapped surface are not features: the
pixels they cross keep one footprint. Vertices are welded by exact position before
the edges are matched, so an unwelded export (one vertex per corner) gives the same
features as a welded mesh.

:func:`feature_segments` returns the projected feature edges (pixel coordinates,
clipped to the near plane); :func:`mark_pixels` lists every pixel whose square a
segment passes through, with the piece of the segment inside it (for the
renderer's visibility test). Pixel convention of :mod:`parasat.raster`: pixel
(i, j) covers [i, i+1) x [j, j+1), row 0 at the bottom.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import camera as camlib

#: Reason codes, in reporting order (index = code).
KINDS = ("silhouette", "near-clip", "material", "seam", "crease", "fold")
SILHOUETTE, NEAR_CLIP, MATERIAL, SEAM, CREASE, FOLD = range(6)
#: The bit of an edge pixel's reason mask (beside bit k = ``KINDS[k]``) set when the world
#: shows through the pixel (part of it is covered by no surface).
WORLD_SEEN_BIT = 7
#: Why edge pixels were resolved, as the render counts them: :data:`KINDS`, the silhouette
#: split into "silhouette" (the world shows) and "occlusion" (a surface in front of another).
EDGE_REASONS = ("silhouette", "occlusion") + KINDS[1:]

#: Fold threshold per unit of the accuracy knob: the renderer marks folds where the
#: relative Jacobian jump exceeds ``FOLD_SCALE * tolerance`` (0.48 at the default 0.06,
#: 0.24 at 0.03). Measured on rock-terrain's two bench crops against a k = 16 truth
#: (whole shading): RMSE 2.98e-3 without folds, 2.10e-3 at 0.5, 1.79e-3 at 0.25; below
#: 0.25 the extra fragments gain nothing (unlit texture: 1.23e-3 at 0.25, 1.26e-3 at
#: 0.06, 1.41e-3 with every edge a fold). Whole 512 x 384 frame: 7,958 edge pixels and
#: 26 s at 0.48, 13,928 and 39 s at 0.24, 4,767 and 18 s without folds.
FOLD_SCALE = 8.0

#: Two UVs (or unit normals) closer than this count as equal.
MATCH_EPS = 1e-9


@dataclass
class Segments:
    """Projected feature edges.

    Attributes
    ----------
    p0, p1 : ndarray (S, 2), end points in pixel coordinates.
    inv0, inv1 : ndarray (S,), the end points' nearness ``1/depth`` (perspective) or
        ``-depth`` (orthographic): larger is nearer; linear along the projected
        segment.
    kind : ndarray (S,) int, code into :data:`KINDS`.
    mesh : ndarray (S,) int, mesh index.
    smooth : list of (mesh index, t1, t2) or None, per mesh the triangle pairs (indices
        in the mesh, arrays) sharing an edge that is not a feature: one smooth,
        continuously mapped surface across it (:func:`mesh_feature_edges`).
    """

    p0: np.ndarray
    p1: np.ndarray
    inv0: np.ndarray
    inv1: np.ndarray
    kind: np.ndarray
    mesh: np.ndarray
    smooth: object = None


def mesh_feature_edges(mesh, camera, lit: bool, fold_jump=None, fold_materials=None, smooth_pairs: bool = False):
    """Feature edges of one mesh (world space) with their kinds.

    Parameters
    ----------
    mesh : parasat.scene.Mesh
    camera : parasat.scene.Camera, decides which triangles face the camera.
    lit : bool, report creases (the mesh's material is lit).
    fold_jump : float or None, report the other interior edges as folds where
        :func:`jacobian_jumps` exceeds it (None: no folds).
    fold_materials : collection of int or None, only edges of these materials can be
        folds (the textured ones: an untextured surface shows no texture map to bend);
        None: any material.

    smooth_pairs : bool, also return the triangle pairs across the other edges.

    Returns
    -------
    a, b : ndarray (E, 3), end points in world space; kind : ndarray (E,) int; with
    *smooth_pairs*, also t1, t2 : ndarray (P,) int, the two triangles of each interior
    edge that is no feature (a smooth, continuously mapped surface across it).
    """
    tri = mesh.triangles
    t = tri.shape[0]
    if t == 0:
        z, none = np.zeros((0, 3)), np.zeros(0, dtype=np.int64)
        return (z, z, none, none, none) if smooth_pairs else (z, z, none)
    tv, pw, front, solid, cn = _triangle_frame(mesh, camera)
    ti, c_lo, c_hi, gsize, first = _edge_groups(tv, solid)
    kinds = []
    ends = []
    # boundary and non-manifold edges
    odd = np.nonzero(gsize != 2)[0]
    sel = first[odd]
    ends.append((ti[sel], c_lo[sel], c_hi[sel]))
    kinds.append(np.full(sel.size, SILHOUETTE))
    pair = np.nonzero(gsize == 2)[0]
    s1 = first[pair]
    s2 = s1 + 1
    t1, t2 = ti[s1], ti[s2]
    uv = mesh.uvs
    seam = _differ(uv, t1, t2, (c_lo[s1], c_lo[s2]), MATCH_EPS) | _differ(uv, t1, t2, (c_hi[s1], c_hi[s2]), MATCH_EPS)
    colors = getattr(mesh, "colors", None)
    if colors is not None:  # corner colours that differ across the edge: a colour seam
        seam |= (_differ(colors, t1, t2, (c_lo[s1], c_lo[s2]), MATCH_EPS)
                 | _differ(colors, t1, t2, (c_hi[s1], c_hi[s2]), MATCH_EPS))
    material = mesh.material_index[t1] != mesh.material_index[t2]
    contour = front[t1] != front[t2]
    crease = np.zeros(t1.size, dtype=bool)
    if lit:
        crease = _differ(cn, t1, t2, (c_lo[s1], c_lo[s2]), 1e-6) | _differ(cn, t1, t2, (c_hi[s1], c_hi[s2]), 1e-6)
    plain = ~(contour | material | seam | crease)
    fold = _folds(mesh, camera, (t1, t2, c_lo[s1], c_hi[s1]), plain, fold_jump, fold_materials)
    for code, flag in ((SILHOUETTE, contour), (MATERIAL, material & ~contour),
                       (SEAM, seam & ~material & ~contour), (CREASE, crease & ~seam & ~material & ~contour),
                       (FOLD, fold)):
        idx = np.nonzero(flag)[0]
        ends.append((t1[idx], c_lo[s1[idx]], c_hi[s1[idx]]))
        kinds.append(np.full(idx.size, code))
    tt = np.concatenate([e[0] for e in ends])
    ca = np.concatenate([e[1] for e in ends])
    cb = np.concatenate([e[2] for e in ends])
    out = (pw[tt, ca], pw[tt, cb], np.concatenate(kinds).astype(np.int64))
    if smooth_pairs:
        smooth = plain & ~fold
        out = out + (t1[smooth], t2[smooth])
    return out


def _differ(corner_values, t1, t2, corners, eps: float) -> np.ndarray:
    """Per edge (E,) bool: the largest component of ``|corner_values[t1, c1] -
    corner_values[t2, c2]|`` exceeds *eps* (*corners* = (c1, c2); *corner_values* (T, 3, C)),
    one component at a time (a reduction over a short last axis is slow)."""
    c1, c2 = corners
    largest = None
    for k in range(corner_values.shape[2]):
        column = corner_values[:, :, k]
        d = np.abs(column[t1, c1] - column[t2, c2])
        largest = d if largest is None else np.maximum(largest, d)  # NaN propagates, as max() does
    return largest > eps


def _triangle_frame(mesh, camera):
    """Per-triangle data of *mesh* the feature test reads: welded vertex ids (T, 3), corner
    positions (T, 3, 3), facing the camera (T,) bool, non-degenerate (T,) bool and unit
    corner normals (T, 3, 3) (the flat normal where the mesh has none)."""
    tri = mesh.triangles
    pos = mesh.positions
    tv = _weld(pos)[tri]  # (T, 3) welded vertex ids
    pw = pos[tri]
    nrm = np.cross(pw[:, 1] - pw[:, 0], pw[:, 2] - pw[:, 0])
    m = np.asarray(camera.matrix_world, dtype=np.float64)
    if camera.type == "ORTHO":
        facing = nrm @ m[:3, 2]
    else:
        facing = ((m[:3, 3][None, :] - pw[:, 0]) * nrm).sum(axis=1)
    # zero-area triangles (collinear or repeated corners) cover nothing: their edges are
    # not features (the rasteriser gives them no pixel either)
    span = np.max([((pw[:, (k + 1) % 3] - pw[:, k]) ** 2).sum(axis=1) for k in range(3)], axis=0)
    solid = (nrm ** 2).sum(axis=1) > (1e-12 * span) ** 2
    if mesh.normals is not None:
        cn = mesh.normals / np.maximum(np.linalg.norm(mesh.normals, axis=2, keepdims=True), 1e-300)
    else:
        ln = np.maximum(np.linalg.norm(nrm, axis=1, keepdims=True), 1e-300)
        cn = np.repeat((nrm / ln)[:, None, :], 3, axis=1)
    return tv, pw, facing > 0, solid, cn


def _weld(pos) -> np.ndarray:
    """Welded vertex ids (V,) of positions *pos* (V, 3): equal positions share an id, ids
    numbered in the lexicographic order of the positions (those of
    ``np.unique(pos, axis=0, return_inverse=True)``, without its row-record sort)."""
    if pos.shape[0] == 0:
        return np.zeros(0, dtype=np.int64)
    order = np.lexsort((pos[:, 2], pos[:, 1], pos[:, 0]))
    p = pos[order]
    new = np.ones(p.shape[0], dtype=bool)
    new[1:] = (p[1:] != p[:-1]).any(axis=1)
    weld = np.empty(p.shape[0], dtype=np.int64)
    weld[order] = np.cumsum(new) - 1
    return weld


def _edge_groups(tv, solid):
    """The half-edges (corner k -> k+1) of the *solid* triangles grouped by welded edge.

    Returns ti, c_lo, c_hi (H,): each half-edge's triangle and the corners of its lower
    and higher vertex id, sorted by edge then triangle; gsize (G,): half-edges per edge;
    first (G,): index of each edge's first half-edge."""
    t = tv.shape[0]
    ka = np.tile(np.arange(3), t)
    kb = (ka + 1) % 3
    ti = np.repeat(np.arange(t), 3)
    va, vb = tv[ti, ka], tv[ti, kb]
    lo, hi = np.minimum(va, vb), np.maximum(va, vb)
    swap = va > vb  # corner of the low / high vertex
    c_lo = np.where(swap, kb, ka)
    c_hi = np.where(swap, ka, kb)
    keep = (lo != hi) & solid[ti]
    ti, lo, hi, c_lo, c_hi = ti[keep], lo[keep], hi[keep], c_lo[keep], c_hi[keep]
    # by edge (lo, hi), then triangle: ti is ascending already, so a stable sort keeps it
    order = np.argsort(lo * (int(hi.max(initial=0)) + 1) + hi, kind="stable")
    ti, lo, hi, c_lo, c_hi = ti[order], lo[order], hi[order], c_lo[order], c_hi[order]
    new = np.ones(lo.size, dtype=bool)
    new[1:] = (lo[1:] != lo[:-1]) | (hi[1:] != hi[:-1])
    gsize = np.bincount(np.cumsum(new) - 1)
    return ti, c_lo, c_hi, gsize, np.nonzero(new)[0]


def _folds(mesh, camera, pairs, plain, fold_jump, fold_materials) -> np.ndarray:
    """Which interior edges *pairs* = (t1, t2, ca, cb) (see :func:`jacobian_jumps`) are
    folds: *plain* (no other feature), of a material in *fold_materials* (None: any)
    and bending the map by more than *fold_jump* (None: no folds). Returns (E,) bool."""
    t1, t2, ca, cb = pairs
    fold = np.zeros(t1.size, dtype=bool)
    if fold_jump is None:
        return fold
    if fold_materials is not None:
        plain = plain & np.isin(mesh.material_index[t1], np.asarray(list(fold_materials), dtype=np.int64))
    sel = np.nonzero(plain)[0]
    fold[sel[jacobian_jumps(mesh, camera, t1[sel], t2[sel], ca[sel], cb[sel]) > fold_jump]] = True
    return fold


def jacobian_jumps(mesh, camera, t1, t2, ca, cb) -> np.ndarray:
    """Relative jump of the screen-space UV Jacobian across interior edges.

    The edge from corner *ca* to corner *cb* of triangle ``t1`` is shared with triangle
    ``t2`` (arrays of one entry per edge). At the edge's mid-point each triangle's map
    from pixels to UV has a Jacobian ``J = G (dX/ds)``: ``G`` (2 x 3) the triangle's UV
    gradient along its plane, ``dX/ds`` (3 x 2) how the point the pixel ray hits on that
    plane moves per pixel (perspective: ``depth (I - r n^T / (n . r)) R``, r the ray
    through the point with unit depth, R the pixel-to-ray derivative; orthographic:
    ``(I - r n^T / (n . r)) R``). The map is continuous across the edge (not a seam),
    so the jump is rank one, across the edge. Returns ``|J2 - J1|_F / max(|J1|_F,
    |J2|_F)`` (dimensionless, 0 on a flat, continuously mapped surface; 1 or more where
    the surface folds towards grazing); 0 where either triangle is degenerate, inf
    where either Jacobian is not finite (its plane seen edge-on at the edge).
    """
    w2c = camlib.world_to_camera(camera)
    sx, _ox, sy, _oy = camlib.camera_to_pixel_affine(camera)
    t1, t2 = np.asarray(t1, dtype=np.int64), np.asarray(t2, dtype=np.int64)
    n_e = t1.size
    if n_e == 0:
        return np.zeros(0)
    pv = mesh.positions @ w2c[:3, :3].T + w2c[:3, 3]  # camera space, once per vertex
    tri = mesh.triangles[t1]
    idx = np.arange(n_e)
    mid = 0.5 * (pv[tri[idx, ca]] + pv[tri[idx, cb]])
    if camera.type == "ORTHO":
        ray, scale = np.broadcast_to(np.array([0.0, 0.0, -1.0]), mid.shape), np.ones(n_e)
    else:
        scale = -mid[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            ray = mid / scale[:, None]
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        grad, nrm, ok = _map_gradients(mesh, pv)
        j1 = _edge_jacobian(grad[t1], nrm[t1], ray, scale, (sx, sy))
        j2 = _edge_jacobian(grad[t2], nrm[t2], ray, scale, (sx, sy))
        ok1, ok2 = ok[t1], ok[t2]
        size = np.maximum(_frobenius(j1), _frobenius(j2))
        rel = np.where(size > 0, _frobenius(j2 - j1) / np.where(size > 0, size, 1.0), 0.0)
    finite = np.isfinite(j1.reshape(-1, 4)).all(axis=1) & np.isfinite(j2.reshape(-1, 4)).all(axis=1)
    # a Jacobian that is not finite is a plane seen edge-on at the edge: as far from
    # linear as a fold gets
    return np.where(ok1 & ok2, np.where(finite, rel, np.inf), 0.0)


def _frobenius(m) -> np.ndarray:
    """Frobenius norms (n,) of 2 x 2 matrices *m* (n, 2, 2), entries summed in row order."""
    return np.sqrt(m[:, 0, 0] ** 2 + m[:, 0, 1] ** 2 + m[:, 1, 0] ** 2 + m[:, 1, 1] ** 2)


def _map_gradients(mesh, pv):
    """Per triangle of *mesh* (camera-space vertices *pv*): the UV gradient G (T, 2, 3)
    along its plane, its unnormalised normal n (T, 3) and whether it is not degenerate
    (T,) bool (G = 0 where it is)."""
    pc = pv[mesh.triangles]
    uv = mesh.uvs
    e1, e2 = pc[:, 1] - pc[:, 0], pc[:, 2] - pc[:, 0]
    nrm = np.cross(e1, e2)
    # G e1 = duv1, G e2 = duv2, G n = 0 in closed form, through the dual basis of
    # (e1, e2, n): a1 = e2 x n / |n|^2, a2 = n x e1 / |n|^2 (no LAPACK: a batched
    # 3 x 3 solve goes through the BLAS thread pool, see parasat.threads)
    nn = (nrm * nrm).sum(axis=1)
    ok = nn > 0
    inv = 1.0 / np.where(ok, nn, 1.0)
    a1 = np.cross(e2, nrm) * inv[:, None]
    a2 = np.cross(nrm, e1) * inv[:, None]
    grad = (uv[:, 1] - uv[:, 0])[:, :, None] * a1[:, None, :] + (uv[:, 2] - uv[:, 0])[:, :, None] * a2[:, None, :]
    grad[~ok] = 0.0
    return grad, nrm, ok


def _edge_jacobian(grad, nrm, ray, scale, pixel_scale):
    """The screen-space UV Jacobians (m, 2, 2) of triangles with UV gradients *grad*
    (m, 2, 3) and normals *nrm* (m, 3) (:func:`_map_gradients`) at the points of
    unit-depth rays *ray* (m, 3) and depths *scale* (m,) (:func:`jacobian_jumps`):
    ``J = s (G - (G r) n^T / (n . r))`` on the pixel axes, divided by the pixel scales
    *pixel_scale* (sx, sy), the plane-projected ray derivative multiplied out."""
    nr = (nrm * ray).sum(axis=1)
    gr = (grad * ray[:, None, :]).sum(axis=2)  # (m, 2): G r
    jac = grad[:, :, :2] - gr[:, :, None] * (nrm[:, None, :2] / nr[:, None, None])
    return jac * (scale[:, None, None] * np.array([1.0 / pixel_scale[0], 1.0 / pixel_scale[1]])[None, None, :])


def _project(cam, pc):
    sx, ox, sy, oy = camlib.camera_to_pixel_affine(cam)
    if cam.type == "ORTHO":
        return np.stack([sx * pc[:, 0] + ox, sy * pc[:, 1] + oy], axis=1), pc[:, 2]
    d = -pc[:, 2]
    return np.stack([sx * pc[:, 0] / d + ox, sy * pc[:, 1] / d + oy], axis=1), 1.0 / d


def _near_plane_cuts(q, dq, near):
    """Where triangles *q* (N, 3, 3) (camera space, depths *dq* (N, 3)) that straddle the
    near plane cross it: the two ends (M, 3) each of the cut segments, for the M
    triangles two of whose edges cross the plane (all but degenerate ones)."""
    pts = []
    for k in range(3):
        i0, i1 = k, (k + 1) % 3
        d0, d1 = dq[:, i0], dq[:, i1]
        crosses = (d0 >= near) != (d1 >= near)
        with np.errstate(divide="ignore", invalid="ignore"):
            tpar = np.where(crosses, (near - d0) / np.where(crosses, d1 - d0, 1.0), np.nan)
        pts.append((q[:, i0] + tpar[:, None] * (q[:, i1] - q[:, i0]), crosses))
    # exactly two edges cross the plane
    cut = np.zeros((q.shape[0], 2, 3))
    filled = np.zeros(q.shape[0], dtype=np.int64)
    for p, crosses in pts:
        for slot in (0, 1):
            put = crosses & (filled == slot)
            cut[put, slot] = p[put]
            filled = filled + put
            crosses = crosses & ~put
    ok = filled == 2
    return cut[ok, 0], cut[ok, 1]


def feature_segments(scene, lit_materials=(), fold_jump=None, fold_materials=None) -> Segments:
    """Every mesh's feature edges, clipped to the near plane and projected.

    Parameters
    ----------
    scene : parasat.scene.Scene
    lit_materials : collection of int, material indices shaded by lights (their
        meshes report creases).
    fold_jump : float or None, threshold of the fold edges, and fold_materials : the
        materials that can have them (see :func:`mesh_feature_edges`); None: no folds.

    Returns
    -------
    Segments
    """
    cam = scene.camera
    w2c = camlib.world_to_camera(cam)
    near = float(cam.clip_start)
    ortho = cam.type == "ORTHO"
    lit_materials = set(int(i) for i in lit_materials)
    parts = []
    smooth = []
    for mi, mesh in enumerate(scene.meshes):
        if mesh.triangles.shape[0] == 0 or not getattr(mesh, "visible_camera", True):
            continue  # a mesh the camera does not see has no edges in the image
        lit = bool(lit_materials & set(np.unique(mesh.material_index).tolist()))
        a, b, kind, t1, t2 = mesh_feature_edges(mesh, cam, lit, fold_jump, fold_materials, smooth_pairs=True)
        smooth.append((mi, t1, t2))
        pa = a @ w2c[:3, :3].T + w2c[:3, 3]
        pb = b @ w2c[:3, :3].T + w2c[:3, 3]
        # near-plane cuts of the mesh's triangles
        pc = mesh.positions[mesh.triangles] @ w2c[:3, :3].T + w2c[:3, 3]
        dep = -pc[:, :, 2]
        inside = dep >= near
        mixed = inside.any(axis=1) & ~inside.all(axis=1)
        if mixed.any():
            cut0, cut1 = _near_plane_cuts(pc[mixed], dep[mixed], near)
            pa = np.concatenate([pa, cut0])
            pb = np.concatenate([pb, cut1])
            kind = np.concatenate([kind, np.full(cut0.shape[0], NEAR_CLIP)])
        # clip each segment to depth >= near
        da, db = -pa[:, 2], -pb[:, 2]
        keep = (da >= near * (1 - 1e-12)) | (db >= near * (1 - 1e-12))
        pa, pb, da, db, kind = pa[keep], pb[keep], da[keep], db[keep], kind[keep]
        if not ortho:
            with np.errstate(divide="ignore", invalid="ignore"):
                # a segment parallel to the near plane, just inside the keep margin, is not cut
                ta = np.where((da < near) & (db > da), (near - da) / (db - da), 0.0)
                tb = np.where((db < near) & (da > db), (near - db) / (da - db), 0.0)
            pa2 = pa + ta[:, None] * (pb - pa)
            pb2 = pb + tb[:, None] * (pa - pb)
            pa, pb = pa2, pb2
        sa, ia = _project(cam, pa)
        sb, ib = _project(cam, pb)
        parts.append((sa, sb, ia, ib, kind, np.full(kind.size, mi)))
    if not parts:
        z2, z1 = np.zeros((0, 2)), np.zeros(0)
        return Segments(z2, z2, z1, z1, np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64), smooth=smooth)
    return Segments(*(np.concatenate([p[k] for p in parts]) for k in range(6)), smooth=smooth)


@dataclass
class PixelCrossings:
    """Pieces of feature segments inside pixels (one row per segment-pixel pair).

    Attributes
    ----------
    i, j : ndarray (K,) int, pixel column and row.
    p0, p1 : ndarray (K, 2), the piece's end points (pixel coordinates).
    inv0, inv1 : ndarray (K,), nearness at the end points (see :class:`Segments`).
    kind : ndarray (K,) int; mesh : ndarray (K,) int.
    """

    i: np.ndarray
    j: np.ndarray
    p0: np.ndarray
    p1: np.ndarray
    inv0: np.ndarray
    inv1: np.ndarray
    kind: np.ndarray
    mesh: np.ndarray


#: Segments cut into pixel pieces at once by :func:`mark_pixels` (bounds its temporaries).
SEGMENTS_PER_BATCH = 1 << 13


def mark_pixels(seg: Segments, width: int, height: int) -> PixelCrossings:
    """The pixels each segment passes through (exact, no sampling).

    Each segment is clipped to the frame [0, W] x [0, H], cut at every integer x and
    y it crosses, and every piece is assigned the pixel containing its mid-point.
    A segment lying exactly on a pixel boundary marks the pixels on one side only
    (the other side is covered uniformly); one lying on the frame's border marks none.
    Rows come in segment order, pieces along each segment in order; the segments are
    processed :data:`SEGMENTS_PER_BATCH` at a time (the same rows as all at once).
    """
    n = seg.p0.shape[0]
    if n <= SEGMENTS_PER_BATCH:
        return _mark_pixels(seg, width, height)
    rows = ("p0", "p1", "inv0", "inv1", "kind", "mesh")  # the per-segment fields (smooth is per mesh)
    parts = [_mark_pixels(Segments(**{k: getattr(seg, k)[s:s + SEGMENTS_PER_BATCH] for k in rows}), width, height)
             for s in range(0, n, SEGMENTS_PER_BATCH)]
    return join_crossings(parts)


def join_crossings(parts) -> PixelCrossings:
    """The crossings *parts* one after the other, joined field by field, each part's
    field freed once copied (the peak is the parts plus one field, not twice the rows).

    Parameters
    ----------
    parts : list of PixelCrossings, emptied by the call.

    Returns
    -------
    PixelCrossings
    """
    fields = {}
    for k in PixelCrossings.__dataclass_fields__:
        fields[k] = np.concatenate([getattr(p, k) for p in parts])
        for p in parts:
            setattr(p, k, None)
    parts.clear()
    return PixelCrossings(**fields)


def _clip_to_frame(p0, p1, width: int, height: int):
    """Liang-Barsky clip of the segments from *p0* to *p1* ((n, 2) pixel units), ``p0 + t d``
    with ``d = p1 - p0`` and t in [0, 1], to
    the frame [0, width] x [0, height]: the indices of the segments that cross it and their
    parameter ranges ``(idx, t0, t1)``."""
    d = p1 - p0
    t0 = np.zeros(p0.shape[0])
    t1 = np.ones(p0.shape[0])
    ok = np.all(np.isfinite(p0), axis=1) & np.all(np.isfinite(p1), axis=1)
    for axis, size in ((0, width), (1, height)):
        for sign, bound in ((-1.0, 0.0), (1.0, float(size))):
            pk = sign * d[:, axis]
            qk = sign * (bound - p0[:, axis]) * 1.0
            with np.errstate(divide="ignore", invalid="ignore"):
                r = qk / pk
            par = pk == 0
            ok &= ~(par & (qk < 0))
            t0 = np.where(~par & (pk < 0), np.maximum(t0, r), t0)
            t1 = np.where(~par & (pk > 0), np.minimum(t1, r), t1)
    ok &= t1 > t0
    idx = np.nonzero(ok)[0]
    return idx, t0[idx], t1[idx]


def _mark_pixels(seg: Segments, width: int, height: int) -> PixelCrossings:
    p0, p1 = seg.p0, seg.p1
    d = p1 - p0
    idx, t0, t1 = _clip_to_frame(p0, p1, width, height)
    p0, d = p0[idx], d[idx]
    inv0, dinv = seg.inv0[idx], seg.inv1[idx] - seg.inv0[idx]
    a = p0 + t0[:, None] * d
    b = p0 + t1[:, None] * d
    # integer crossings along x and y
    lo = np.floor(np.minimum(a, b))
    hi = np.ceil(np.maximum(a, b))
    nx = np.maximum(hi[:, 0] - lo[:, 0] - 1, 0).astype(np.int64)
    ny = np.maximum(hi[:, 1] - lo[:, 1] - 1, 0).astype(np.int64)
    n = nx + ny
    sid = np.repeat(np.arange(idx.size), n)
    local = np.arange(sid.size) - np.repeat(np.cumsum(n) - n, n)
    is_x = local < np.repeat(nx, n)
    k = np.where(is_x, local, local - np.repeat(nx, n)) + 1
    axis = np.where(is_x, 0, 1)
    line = lo[sid, axis] + k
    with np.errstate(divide="ignore", invalid="ignore"):
        tc = (line - p0[sid, axis]) / d[sid, axis]
    tc = np.clip(tc, t0[sid], t1[sid])
    # all cut parameters per segment: t0, crossings, t1, sorted
    allsid = np.concatenate([np.arange(idx.size), sid, np.arange(idx.size)])
    allt = np.concatenate([t0, tc, t1])
    order = np.lexsort((allt, allsid))
    allsid, allt = allsid[order], allt[order]
    same = allsid[1:] == allsid[:-1]
    ps, ta, tb = allsid[:-1][same], allt[:-1][same], allt[1:][same]
    nonzero = tb > ta
    ps, ta, tb = ps[nonzero], ta[nonzero], tb[nonzero]
    tm = 0.5 * (ta + tb)
    mid = p0[ps] + tm[:, None] * d[ps]
    # a piece lying on the frame's border separates the image from what is outside it:
    # no pixel changes surface there
    pa, pb = p0[ps] + ta[:, None] * d[ps], p0[ps] + tb[:, None] * d[ps]
    on_border = (((pa[:, 0] == pb[:, 0]) & ((pa[:, 0] == 0) | (pa[:, 0] == width)))
                 | ((pa[:, 1] == pb[:, 1]) & ((pa[:, 1] == 0) | (pa[:, 1] == height))))
    keep = ~on_border
    ps, ta, tb, mid = ps[keep], ta[keep], tb[keep], mid[keep]
    i = np.clip(np.floor(mid[:, 0]), 0, width - 1).astype(np.int64)
    j = np.clip(np.floor(mid[:, 1]), 0, height - 1).astype(np.int64)
    return PixelCrossings(i=i, j=j, p0=p0[ps] + ta[:, None] * d[ps], p1=p0[ps] + tb[:, None] * d[ps],
                          inv0=inv0[ps] + ta * dinv[ps], inv1=inv0[ps] + tb * dinv[ps], kind=seg.kind[idx][ps],
                          mesh=seg.mesh[idx][ps])


def pixel_reasons(cross: PixelCrossings, width: int, height: int, keep=None) -> np.ndarray:
    """Per pixel, a bit mask of the feature kinds crossing it (bit k = ``KINDS[k]``).

    Returns
    -------
    ndarray (height, width) uint8, row 0 at the bottom.
    """
    mask = np.zeros(width * height, dtype=np.uint8)
    sel = slice(None) if keep is None else keep
    flat = cross.j[sel] * width + cross.i[sel]
    bits = (1 << cross.kind[sel]).astype(np.uint8)
    np.bitwise_or.at(mask, flat, bits)
    return mask.reshape(height, width)


def count_edge_reasons(reasons) -> dict:
    """Edge pixels per :data:`EDGE_REASONS` entry from their reason masks (n,) uint8
    (bits ``KINDS`` and :data:`WORLD_SEEN_BIT`); a pixel can count under several."""
    reasons = np.asarray(reasons)
    outline = ((reasons >> SILHOUETTE) & 1) > 0
    world_seen = ((reasons >> WORLD_SEEN_BIT) & 1) > 0
    out = {"silhouette": int((outline & world_seen).sum()), "occlusion": int((outline & ~world_seen).sum())}
    out.update({name: int(((reasons >> k) & 1).sum()) for k, name in enumerate(KINDS) if k != SILHOUETTE})
    return out


def count_reasons(mask) -> dict:
    """Pixels per reason (a pixel can count under several) and in total."""
    mask = np.asarray(mask)
    out = {name: int(((mask >> k) & 1).sum()) for k, name in enumerate(KINDS)}
    out["total"] = int((mask > 0).sum())
    return out
