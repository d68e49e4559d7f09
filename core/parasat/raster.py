"""Vectorised, tiled triangle rasteriser with exact screen-to-UV Jacobians.

Pipeline
--------
1. :func:`prepare_geometry` (no pixel work): every mesh triangle goes to camera
   space; triangles entirely beyond ``clip_end`` are dropped; triangles crossing the
   near plane ``depth = clip_start`` are clipped as polygons *in camera space* (one
   triangle becomes zero, one or two); the rest are projected to pixels with
   :mod:`parasat.camera`; zero-area, off-frame and sub-pixel triangles (covering no
   pixel centre) are dropped. For each surviving triangle the rasteriser stores the
   affine coefficients (in screen x, y) of ``1/w``, ``u/w``, ``v/w`` and the camera
   position over ``w`` (``w`` = depth for perspective, 1 for orthographic), so that
   every per-pixel quantity is a ratio of two affine functions of (x, y): the
   triangle's exact projective map.
2. :func:`rasterize_tile`: z-buffered coverage at pixel centres, vectorised over
   (triangles in the tile) x (pixels), in sub-chunks that bound memory.
3. :func:`surface_samples`: perspective-correct UVs, camera-space positions and the
   UV Jacobian ``J = [[du/dx, du/dy], [dv/dx, dv/dy]]`` (UV units per pixel) at the
   covered pixels, either analytic (exact derivative of the projective map),
   central differences with step ``d`` pixels (the paper's section 1), or the four
   mapped pixel corners (the true preimage quad).

Pixel convention: pixel (i, j) covers [i, i+1) x [j, j+1), its centre is
(i + 0.5, j + 0.5), row 0 at the bottom. A pixel is covered by a triangle when its
centre lies inside or on the triangle's edges (a relative tolerance of
:data:`EDGE_EPS` in barycentric units closes cracks along shared edges; the z-buffer
decides overlaps). Triangles are two-sided (no back-face culling, as Cycles).

Footprint clamp
---------------
At silhouettes and the horizon the footprint grows without bound (``1/w -> 0``).
Each column of the Jacobian (the image of one pixel edge in UV) is scaled down,
keeping its direction, until neither of its entries exceeds ``max_footprint`` UV
units per pixel (default :data:`MAX_FOOTPRINT_UV` = 64 texture periods); non-finite
entries are first replaced by ``+-max_footprint``. Scaling whole columns instead of
clipping entries matters: clipping only the large entry of a grazing footprint
rotates it, and the average over a few periods along the wrong direction leaves
visible moire (checker plane at 128 x 96, msat, far field 80-110 m: standard
deviation 0.16 with entrywise clipping at 1 UV, 0.057 with column scaling at 1 UV,
0.004 at 64 UV, the same as unclamped). For
a periodic texture a footprint of 64 periods averages to the texture mean within
about 1/64, so the clamp does not change the image visibly while bounding the work
of filters whose cost grows with the footprint (exact, EWA). Clamped pixels are
counted in the render stats.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Dict, List

import numpy as np

from . import camera as camlib
from .errors import SceneError
from .scene import Scene

#: Default clamp of each Jacobian entry, UV units (texture periods) per pixel.
MAX_FOOTPRINT_UV = 64.0

#: Barycentric tolerance for the pixel-centre inside test (closes cracks on shared edges).
EDGE_EPS = 1e-9

#: Default number of (triangle, pixel) pairs evaluated at once in a tile.
DEFAULT_CHUNK_ELEMENTS = 1 << 18

#: Index of each per-triangle affine quantity in :attr:`Geometry.coef`: 1/w, u/w, v/w,
#: camera-space X/w, Y/w, Z/w and the world-space shading normal over w.
Q_W, Q_U, Q_V, Q_X, Q_Y, Q_Z, Q_NX, Q_NY, Q_NZ = range(9)


@dataclass
class Geometry:
    """Triangles ready for rasterisation (after culling, near clipping, projection).

    Attributes
    ----------
    screen : ndarray (T, 3, 2)
        Vertex positions in pixel coordinates.
    bary : ndarray (T, 3, 3)
        Barycentric coordinate ``b_i(x, y) = bary[t, i] @ (x, y, 1)``.
    coef : ndarray (T, 9, 3)
        Affine coefficients in (x, y, 1) of ``1/w, u/w, v/w, X/w, Y/w, Z/w, N/w`` (X, Y,
        Z camera space, N the world-space shading normal: the mesh's per-corner
        normals, or the flat normal; w = depth for perspective, w = 1 for
        orthographic). Any attribute at a pixel is
        ``(coef[t, k] @ p) / (coef[t, 0] @ p)``.
    jac_const : ndarray (T, 2, 2) or None
        Orthographic cameras only: the constant UV Jacobian of each triangle
        (UV units per pixel), computed once per triangle.
    material : ndarray (T,) int64, index into ``Scene.materials``.
    mesh : ndarray (T,) int64, index into ``Scene.meshes``.
    source : ndarray (T,) int64, triangle index in its mesh.
    normal_world : ndarray (T, 3), unit geometric normal of the source triangle.
    pixel_bbox : ndarray (T, 4) int64
        ``(i0, i1, j0, j1)``: inclusive column and row range of pixel centres the
        triangle can cover, clipped to the image.
    ortho : bool
    width, height : int
    clip_start, clip_end : float
    counts : dict
        Triangle bookkeeping (input, clipped, dropped_* ...), per scene and per mesh.
    """

    screen: np.ndarray
    bary: np.ndarray
    coef: np.ndarray
    jac_const: object
    material: np.ndarray
    mesh: np.ndarray
    source: np.ndarray
    normal_world: np.ndarray
    pixel_bbox: np.ndarray
    ortho: bool
    width: int
    height: int
    clip_start: float
    clip_end: float
    counts: Dict[str, object] = field(default_factory=dict)

    @property
    def triangle_count(self) -> int:
        """Number of triangles left to rasterise."""
        return int(self.screen.shape[0])


def _clip_near(pc, uv, tri_ids, near):
    """Clip camera-space triangles against the plane depth = near.

    Parameters
    ----------
    pc : (T, 3, 3) camera-space vertices; uv : (T, 3, K) per-corner attributes
    (UVs, normals), interpolated linearly along the clipped edges; tri_ids : (T,) source ids.
    near : float, depth of the near plane (depth = -z).

    Returns
    -------
    pc, uv, ids : the kept and clipped triangles (orientation preserved);
    n_clipped : triangles that crossed the plane; n_behind : triangles entirely in front of it.
    """
    depth = -pc[:, :, 2]
    inside = depth >= near
    n_in = inside.sum(axis=1)
    keep = n_in == 3
    out_pc = [pc[keep]]
    out_uv = [uv[keep]]
    out_id = [tri_ids[keep]]
    roll = np.arange(3)[None, :]

    def gather(arr, sel, first):
        idx = (first[:, None] + roll) % 3
        return np.take_along_axis(arr[sel], idx[:, :, None], axis=1)

    def lerp(a, b, da, db):
        t = ((da - near) / (da - db))[:, None]
        return a + (b - a) * t

    one = n_in == 1
    if one.any():
        first = np.argmax(inside[one], axis=1)  # the inside vertex goes first
        p = gather(pc, one, first)
        q = gather(uv, one, first)
        d = -p[:, :, 2]
        pab = lerp(p[:, 0], p[:, 1], d[:, 0], d[:, 1])
        pac = lerp(p[:, 0], p[:, 2], d[:, 0], d[:, 2])
        qab = lerp(q[:, 0], q[:, 1], d[:, 0], d[:, 1])
        qac = lerp(q[:, 0], q[:, 2], d[:, 0], d[:, 2])
        out_pc.append(np.stack([p[:, 0], pab, pac], axis=1))
        out_uv.append(np.stack([q[:, 0], qab, qac], axis=1))
        out_id.append(tri_ids[one])
    two = n_in == 2
    if two.any():
        first = np.argmin(inside[two], axis=1)  # the outside vertex goes first
        p = gather(pc, two, first)
        q = gather(uv, two, first)
        d = -p[:, :, 2]
        p01 = lerp(p[:, 1], p[:, 0], d[:, 1], d[:, 0])
        p20 = lerp(p[:, 2], p[:, 0], d[:, 2], d[:, 0])
        q01 = lerp(q[:, 1], q[:, 0], d[:, 1], d[:, 0])
        q20 = lerp(q[:, 2], q[:, 0], d[:, 2], d[:, 0])
        # polygon P01, v1, v2, P20 -> (P01, v1, v2) and (P01, v2, P20)
        out_pc.append(np.stack([p01, p[:, 1], p[:, 2]], axis=1))
        out_pc.append(np.stack([p01, p[:, 2], p20], axis=1))
        out_uv.append(np.stack([q01, q[:, 1], q[:, 2]], axis=1))
        out_uv.append(np.stack([q01, q[:, 2], q20], axis=1))
        out_id.append(tri_ids[two])
        out_id.append(tri_ids[two])
    n_clipped = int(one.sum() + two.sum())
    n_behind = int((n_in == 0).sum())
    return (np.concatenate(out_pc), np.concatenate(out_uv), np.concatenate(out_id), n_clipped, n_behind)


def validate_scene(scene: Scene) -> None:
    """Raise :class:`~parasat.errors.SceneError` if *scene* cannot be rendered.

    Checks the camera (:func:`parasat.camera.validate_camera`), that every mesh has
    finite positions and UVs and material indices in range, and that every light has
    finite non-negative power.
    """
    if scene is None or not hasattr(scene, "camera"):
        raise SceneError("render needs a parasat.scene.Scene with a camera")
    camlib.validate_camera(scene.camera)
    nmat = len(scene.materials)
    for mesh in scene.meshes:
        if not np.all(np.isfinite(mesh.positions)):
            raise SceneError(f"mesh {mesh.name!r}: vertex positions contain NaN or Inf")
        if not np.all(np.isfinite(mesh.uvs)):
            raise SceneError(f"mesh {mesh.name!r}: UVs contain NaN or Inf")
        if mesh.triangles.shape[0] and (mesh.material_index.min() < 0 or mesh.material_index.max() >= max(nmat, 1)
                                        or nmat == 0):
            raise SceneError(f"mesh {mesh.name!r}: material index out of range (scene has {nmat} material(s)); "
                             f"add materials or fix material_index")
    for k, light in enumerate(scene.lights):
        if not np.isfinite(light.power) or light.power < 0:
            raise SceneError(f"light {k} ({light.type}): power must be finite and >= 0, got {light.power}")
        if not np.all(np.isfinite(light.matrix_world)) or not np.all(np.isfinite(light.color)):
            raise SceneError(f"light {k} ({light.type}): matrix or colour has non-finite entries")
    for mat in scene.materials:
        if not np.all(np.isfinite(mat.base_color)) or not np.isfinite(mat.alpha):
            raise SceneError(f"material {mat.name!r}: base_color and alpha must be finite")


def _cull_mesh_bbox(mesh, w2c, near, far, ortho, affine, width, height):
    """Whole-mesh frustum test on the 8 corners of the mesh's bounding box.

    Returns ``"behind the camera"``, ``"beyond clip_end"``, ``"outside the frame"`` or
    ``""`` (may be visible). Conservative: a mesh is only culled when all corners are
    on the outer side of one plane.
    """
    used = mesh.positions[np.unique(mesh.triangles)]
    lo, hi = used.min(axis=0), used.max(axis=0)
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
    pc = corners @ w2c[:3, :3].T + w2c[:3, 3]
    depth = -pc[:, 2]
    if np.all(depth < near):
        return "behind the camera"
    if np.all(depth > far):
        return "beyond clip_end"
    if ortho or np.all(depth > 0):
        sx, ox, sy, oy = affine
        d = np.ones_like(depth) if ortho else depth
        xp = sx * pc[:, 0] / d + ox
        yp = sy * pc[:, 1] / d + oy
        if np.all(xp < 0) or np.all(xp > width) or np.all(yp < 0) or np.all(yp > height):
            return "outside the frame"
    return ""


def prepare_geometry(scene: Scene, fringe: bool = False) -> Geometry:
    """Cull, clip and project every triangle of *scene* (no pixel work).

    Parameters
    ----------
    scene : Scene
    fringe : bool
        False: the triangles to rasterise (they cover at least one pixel centre).
        True: only the others that still overlap a pixel square (sub-pixel
        triangles and slivers between pixel centres, at the frame border or
        anywhere), for exact edge coverage (:mod:`parasat.coverage`); their
        ``pixel_bbox`` is the range of pixel squares their bounding box overlaps.

    Returns
    -------
    Geometry

    Raises
    ------
    SceneError
        If the scene fails :func:`validate_scene`.
    """
    validate_scene(scene)
    cam = scene.camera
    w, h = int(cam.resolution_x), int(cam.resolution_y)
    ortho = cam.type == "ORTHO"
    near, far = float(cam.clip_start), float(cam.clip_end)
    w2c = camlib.world_to_camera(cam)
    sx, ox, sy, oy = camlib.camera_to_pixel_affine(cam)
    parts = {k: [] for k in ("screen", "pc", "uv", "cn", "mat", "mesh", "src", "normal")}
    counts = {"input": 0, "dropped_far": 0, "dropped_behind": 0, "clipped_near": 0, "dropped_degenerate": 0,
              "dropped_outside": 0, "dropped_subpixel": 0, "rasterised": 0, "meshes_culled": 0, "per_mesh": []}
    for mi, mesh in enumerate(scene.meshes):
        t = mesh.triangles.shape[0]
        counts["input"] += t
        entry = {"mesh": mesh.name, "triangles": t, "in_frame": 0, "clipped_near": 0}
        if t == 0:
            counts["per_mesh"].append(entry)
            continue
        culled = _cull_mesh_bbox(mesh, w2c, near, far, ortho, (sx, ox, sy, oy), w, h)
        if culled:
            entry["culled"] = culled
            counts["meshes_culled"] += 1
            counts[{"behind the camera": "dropped_behind", "beyond clip_end": "dropped_far",
                    "outside the frame": "dropped_outside"}[culled]] += t
            counts["per_mesh"].append(entry)
            continue
        pw = mesh.positions[mesh.triangles]  # (T, 3, 3) world
        nrm = np.cross(pw[:, 1] - pw[:, 0], pw[:, 2] - pw[:, 0])
        nlen = np.linalg.norm(nrm, axis=1)
        pc = pw @ w2c[:3, :3].T + w2c[:3, 3]
        ids = np.arange(t)
        depth = -pc[:, :, 2]
        beyond = (depth > far).all(axis=1)
        counts["dropped_far"] += int(beyond.sum())
        zero3d = nlen <= 1e-300
        counts["dropped_degenerate"] += int((zero3d & ~beyond).sum())
        sel = ~beyond & ~zero3d
        flat = nrm / np.where(nlen > 0, nlen, 1.0)[:, None]
        corner_n = mesh.normals if getattr(mesh, "normals", None) is not None else np.repeat(flat[:, None], 3, 1)
        attrs = np.concatenate([mesh.uvs, corner_n], axis=2)
        pc_k, attr_k, id_k, n_clip, n_behind = _clip_near(pc[sel], attrs[sel], ids[sel], near)
        uv_k, n_k = attr_k[:, :, :2], attr_k[:, :, 2:]
        counts["clipped_near"] += n_clip
        counts["dropped_behind"] += n_behind
        entry["clipped_near"] = n_clip
        if ortho:
            scr = np.stack([sx * pc_k[:, :, 0] + ox, sy * pc_k[:, :, 1] + oy], axis=-1)
        else:
            d = -pc_k[:, :, 2]
            scr = np.stack([sx * pc_k[:, :, 0] / d + ox, sy * pc_k[:, :, 1] / d + oy], axis=-1)
        parts["screen"].append(scr)
        parts["pc"].append(pc_k)
        parts["uv"].append(uv_k)
        parts["cn"].append(n_k)
        parts["mat"].append(mesh.material_index[id_k])
        parts["mesh"].append(np.full(id_k.shape[0], mi, dtype=np.int64))
        parts["src"].append(id_k)
        parts["normal"].append(nrm[id_k] / nlen[id_k, None])
        counts["per_mesh"].append(entry)
    if parts["screen"]:
        scr = np.concatenate(parts["screen"])
        pc = np.concatenate(parts["pc"])
        uv = np.concatenate(parts["uv"])
        cn = np.concatenate(parts["cn"])
        mat = np.concatenate(parts["mat"])
        mesh_id = np.concatenate(parts["mesh"])
        src = np.concatenate(parts["src"])
        normal = np.concatenate(parts["normal"])
    else:
        scr = np.zeros((0, 3, 2))
        pc = np.zeros((0, 3, 3))
        uv = np.zeros((0, 3, 2))
        cn = np.zeros((0, 3, 3))
        mat = mesh_id = src = np.zeros(0, dtype=np.int64)
        normal = np.zeros((0, 3))

    # edge functions: e_i(x, y) = A_i x + B_i y + C_i, with (i, j, k) cyclic
    xj, yj = scr[:, [1, 2, 0], 0], scr[:, [1, 2, 0], 1]
    xk, yk = scr[:, [2, 0, 1], 0], scr[:, [2, 0, 1], 1]
    ea, eb, ec = yj - yk, xk - xj, xj * yk - xk * yj
    area2 = ((scr[:, 1, 0] - scr[:, 0, 0]) * (scr[:, 2, 1] - scr[:, 0, 1])
             - (scr[:, 2, 0] - scr[:, 0, 0]) * (scr[:, 1, 1] - scr[:, 0, 1]))
    ext = np.maximum(np.ptp(scr[:, :, 0], axis=1), np.ptp(scr[:, :, 1], axis=1)) if scr.shape[0] else np.zeros(0)
    finite = np.all(np.isfinite(scr), axis=(1, 2))
    degenerate = ~finite | (np.abs(area2) <= 1e-12 * np.maximum(1.0, ext) ** 2)
    # pixel centres the bbox can cover: i with i + 0.5 in [xmin, xmax]
    with np.errstate(invalid="ignore"):
        i0 = np.ceil(np.nan_to_num(scr[:, :, 0].min(axis=1), nan=0.0) - 0.5)
        i1 = np.floor(np.nan_to_num(scr[:, :, 0].max(axis=1), nan=-1.0) - 0.5)
        j0 = np.ceil(np.nan_to_num(scr[:, :, 1].min(axis=1), nan=0.0) - 0.5)
        j1 = np.floor(np.nan_to_num(scr[:, :, 1].max(axis=1), nan=-1.0) - 0.5)
    outside = (i1 < 0) | (i0 > w - 1) | (j1 < 0) | (j0 > h - 1)
    bbox = np.stack([np.clip(i0, 0, w - 1), np.clip(i1, 0, w - 1), np.clip(j0, 0, h - 1), np.clip(j1, 0, h - 1)],
                    axis=1).astype(np.int64) if scr.shape[0] else np.zeros((0, 4), dtype=np.int64)
    subpixel = ~outside & ((i0 > i1) | (j0 > j1))
    counts["dropped_degenerate"] += int((degenerate & ~outside).sum())
    counts["dropped_outside"] += int(outside.sum())
    counts["dropped_subpixel"] += int((subpixel & ~degenerate).sum())
    keep = ~degenerate & ~outside & ~subpixel
    if fringe and scr.shape[0]:
        with np.errstate(invalid="ignore"):
            lo = np.nan_to_num(scr.min(axis=1), nan=np.inf)
            hi = np.nan_to_num(scr.max(axis=1), nan=-np.inf)
        off = (hi[:, 0] <= 0) | (lo[:, 0] >= w) | (hi[:, 1] <= 0) | (lo[:, 1] >= h)
        keep = ~degenerate & ~off & ~keep
        bbox = np.stack([np.clip(np.floor(lo[:, 0]), 0, w - 1), np.clip(np.ceil(hi[:, 0]) - 1, 0, w - 1),
                         np.clip(np.floor(lo[:, 1]), 0, h - 1), np.clip(np.ceil(hi[:, 1]) - 1, 0, h - 1)],
                        axis=1).astype(np.int64)
    for entry_idx, entry in enumerate(counts["per_mesh"]):
        entry["in_frame"] = int(np.unique(src[keep & (mesh_id == entry_idx)]).size)
    scr, pc, uv, cn, area2 = scr[keep], pc[keep], uv[keep], cn[keep], area2[keep]
    ea, eb, ec = ea[keep], eb[keep], ec[keep]
    bary = np.stack([ea, eb, ec], axis=-1) / area2[:, None, None]  # (T, 3, 3)
    wv = np.ones(pc.shape[:2]) if ortho else -pc[:, :, 2]
    q = np.concatenate([np.ones(pc.shape[:2])[:, :, None], uv, pc, cn], axis=2) / wv[:, :, None]  # (T, 3, 9)
    coef = np.einsum("tik,tij->tkj", q, bary)
    jac_const = coef[:, Q_U:Q_V + 1, :2].copy() if ortho else None
    counts["rasterised"] = int(keep.sum())
    return Geometry(screen=scr, bary=bary, coef=coef, jac_const=jac_const, material=mat[keep], mesh=mesh_id[keep],
                    source=src[keep], normal_world=normal[keep], pixel_bbox=bbox[keep], ortho=ortho, width=w,
                    height=h, clip_start=near, clip_end=far, counts=counts)


# ------------------------------------------------------------------- tiles
@dataclass(frozen=True)
class Tile:
    """A rectangle of pixels: columns ``x0 <= i < x1``, rows ``y0 <= j < y1``."""

    index: int
    x0: int
    x1: int
    y0: int
    y1: int

    @property
    def pixel_count(self) -> int:
        """Number of pixels in the tile."""
        return (self.x1 - self.x0) * (self.y1 - self.y0)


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
    xs = np.arange(tile.x0, tile.x1) + 0.5
    ys = np.arange(tile.y0, tile.y1) + 0.5
    npx = nx * ny
    best_tri = np.full(npx, -1, dtype=np.int64)
    best_depth = np.full(npx, np.inf)
    triangles = np.asarray(triangles, dtype=np.int64)
    if triangles.size:
        # reject triangles with the whole tile (its pixel-centre rectangle) outside one edge
        cx = np.array([xs[0], xs[-1], xs[0], xs[-1]])
        cy = np.array([ys[0], ys[0], ys[-1], ys[-1]])
        bc = geom.bary[triangles]
        corner_b = bc[:, :, 0, None] * cx + bc[:, :, 1, None] * cy + bc[:, :, 2, None]  # (t, 3, 4)
        triangles = triangles[~(corner_b < -EDGE_EPS).all(axis=2).any(axis=1)]
    near_tol = geom.clip_start * (1 - 1e-9)
    far_tol = geom.clip_end
    if triangles.size == 0:
        return best_tri.reshape(ny, nx), best_depth.reshape(ny, nx)
    # scanline spans: per (triangle, row) the x-range the three edge functions allow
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
    span = np.where(empty, 0, np.maximum(stop - start + 1, 0))
    ends = np.cumsum(span)
    chunk = max(1, int(chunk_elements))
    s = 0
    while s < rt.size:
        # as many row spans as fit in one chunk of pixel pairs (at least one)
        e = max(s + 1, int(np.searchsorted(ends, (ends[s - 1] if s else 0) + chunk, side="right")))
        n = span[s:e]
        total = int(n.sum())
        if total:
            rep = np.repeat(np.arange(s, e), n)
            pi = start[rep] + (np.arange(total) - np.repeat(np.cumsum(n) - n, n))
            pj = row[rep]
            t = triangles[rt[rep]]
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
            inside &= (depth >= near_tol) & (depth <= far_tol)
            if inside.any():
                pix = ((pj - tile.y0) * nx + (pi - tile.x0))[inside]
                d = depth[inside]
                t = t[inside]
                order = np.lexsort((t, d, pix))  # by pixel, then depth, then triangle index
                pix, d, t = pix[order], d[order], t[order]
                first = np.ones(pix.size, dtype=bool)
                first[1:] = pix[1:] != pix[:-1]
                pix, d, t = pix[first], d[first], t[first]
                better = d < best_depth[pix]
                best_depth[pix[better]] = d[better]
                best_tri[pix[better]] = t[better]
        s = e
    return best_tri.reshape(ny, nx), best_depth.reshape(ny, nx)


def _eval(coef_rows, x, y):
    """Evaluate affine rows (n, K, 3) at points (n,) -> (n, K)."""
    return coef_rows[:, :, 0] * x[:, None] + coef_rows[:, :, 1] * y[:, None] + coef_rows[:, :, 2]


def _uv_at(cf, x, y):
    """Projective map of each triangle at (x, y): (uv (n, 2), denominator (n,))."""
    v = _eval(cf[:, :Q_V + 1], x, y)
    den = v[:, 0]
    with np.errstate(divide="ignore", invalid="ignore"):
        uv = v[:, 1:3] / den[:, None]
    return uv, den


@dataclass
class Samples:
    """Surface quantities at covered pixels (one row per pixel).

    Attributes
    ----------
    uv : (n, 2) perspective-correct UV at the pixel centre.
    jacobian : (n, 2, 2) clamped UV Jacobian, UV units per pixel.
    corners : (n, 4, 2) or None, mapped pixel corners (``jacobian="quad"``), in the
        order (x-, y-), (x+, y-), (x+, y+), (x-, y+).
    position_camera : (n, 3) camera-space surface point.
    clamped : (n,) bool, the Jacobian (or quad) was clamped.
    fallback : (n,) bool, central differences or a quad corner crossed the horizon of
        the triangle's plane, so the analytic Jacobian / its parallelogram was used.
    """

    uv: np.ndarray
    jacobian: np.ndarray
    corners: object
    position_camera: np.ndarray
    clamped: np.ndarray
    fallback: np.ndarray


def shading_points(geom: Geometry, tri, x, y):
    """Camera-space surface points and unit world-space shading normals at pixel centres.

    The normal is the perspective-correct interpolation of the mesh's per-corner
    normals (flat normal when the mesh has none), normalised, and flipped to the side
    facing the camera when the triangle's geometric normal faces away (two-sided
    shading as in Cycles).

    Parameters
    ----------
    geom : Geometry
    tri : (n,) int; x, y : (n,) pixel-centre coordinates.

    Returns
    -------
    position_camera : (n, 3); normal_world : (n, 3)
    """
    tri = np.asarray(tri, dtype=np.int64)
    x = np.asarray(x, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    vals = _eval(geom.coef[tri], x, y)
    den = np.where(vals[:, Q_W] > 0, vals[:, Q_W], 1.0)[:, None]
    pos = vals[:, Q_X:Q_Z + 1] / den
    nrm = vals[:, Q_NX:Q_NZ + 1] / den
    length = np.linalg.norm(nrm, axis=1, keepdims=True)
    geo = geom.normal_world[tri]
    nrm = np.where(length > 1e-12, nrm / np.where(length > 1e-12, length, 1.0), geo)
    return pos, nrm


def clamp_jacobian(jac, max_footprint: float = MAX_FOOTPRINT_UV):
    """Limit the footprint: scale each Jacobian column so no entry exceeds
    ``max_footprint`` UV units per pixel, keeping the column's direction.

    Non-finite entries are first replaced by ``+max_footprint`` (NaN) or
    ``+-max_footprint`` (Inf).

    Parameters
    ----------
    jac : array_like (n, 2, 2), ``[[du/dx, du/dy], [dv/dx, dv/dy]]``.
    max_footprint : float > 0.

    Returns
    -------
    jac : ndarray (n, 2, 2), clamped copy.
    clamped : ndarray (n,) bool, True where the footprint was changed.
    """
    jac = np.asarray(jac, dtype=np.float64)
    bad = ~np.isfinite(jac)
    out = np.nan_to_num(jac, nan=max_footprint, posinf=max_footprint, neginf=-max_footprint)
    peak = np.abs(out).max(axis=1, keepdims=True)  # (n, 1, 2): largest entry of each column
    scale = np.where(peak > max_footprint, max_footprint / np.where(peak > 0, peak, 1.0), 1.0)
    out = out * scale
    clamped = (scale < 1.0).reshape(out.shape[0], -1).any(axis=1) | bad.reshape(out.shape[0], -1).any(axis=1)
    return out, clamped


def surface_samples(geom: Geometry, tri, x, y, jacobian: str = "analytic", central_step: float = 0.5,
                    max_footprint: float = MAX_FOOTPRINT_UV) -> Samples:
    """UVs, Jacobians and positions at pixel centres.

    Parameters
    ----------
    geom : Geometry
    tri : (n,) int, triangle index per pixel (from :func:`rasterize_tile`, no -1).
    x, y : (n,) float, pixel-centre coordinates.
    jacobian : {"analytic", "central", "quad"}
        ``analytic``: the exact derivative of the triangle's projective map
        ``uv = N(x, y) / D(x, y)`` (N, D affine): ``d uv/dx = (N_x - uv D_x) / D``.
        For orthographic cameras it is the per-triangle constant
        :attr:`Geometry.jac_const` (no per-pixel linearisation).
        ``central``: ``(h(x + d) - h(x - d)) / 2d`` with ``d = central_step`` pixels,
        of the same projective map (the paper's section 1).
        ``quad``: analytic Jacobian plus the four mapped pixel corners (the true
        preimage quadrilateral) in :attr:`Samples.corners`.
    central_step : float, d in pixels (> 0).
    max_footprint : float, clamp of each Jacobian entry (UV units per pixel).

    Returns
    -------
    Samples
    """
    tri = np.asarray(tri, dtype=np.int64)
    x = np.asarray(x, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    n = tri.size
    cf = geom.coef[tri]
    vals = _eval(cf, x, y)
    den = vals[:, Q_W]
    safe = np.where(den > 0, den, 1.0)
    uv = vals[:, Q_U:Q_V + 1] / safe[:, None]
    pos = vals[:, Q_X:Q_Z + 1] / safe[:, None]
    fallback = np.zeros(n, dtype=bool)
    if geom.ortho:
        jac = geom.jac_const[tri]
    else:
        jac = (cf[:, Q_U:Q_V + 1, :2] - uv[:, :, None] * cf[:, Q_W, None, :2]) / safe[:, None, None]
    if jacobian == "central" and not geom.ortho:
        d = float(central_step)
        cols = []
        ok = np.ones(n, dtype=bool)
        for dx, dy in ((d, 0.0), (0.0, d)):
            up, dp = _uv_at(cf, x + dx, y + dy)
            um, dm = _uv_at(cf, x - dx, y - dy)
            ok &= (dp > 0) & (dm > 0)
            with np.errstate(invalid="ignore"):
                cols.append((up - um) / (2.0 * d))
        cen = np.stack(cols, axis=2)  # (n, 2 uv, 2 xy)
        ok &= np.isfinite(cen).all(axis=(1, 2))
        jac = np.where(ok[:, None, None], cen, jac)
        fallback = ~ok
    jac, clamped = clamp_jacobian(jac, max_footprint)
    corners = None
    if jacobian == "quad":
        offs = ((-0.5, -0.5), (0.5, -0.5), (0.5, 0.5), (-0.5, 0.5))
        cs = []
        ok = ~clamped
        for ox_, oy_ in offs:
            if geom.ortho:
                c = uv + jac @ np.array([ox_, oy_])
                dc = np.ones(n)
            else:
                c, dc = _uv_at(cf, x + ox_, y + oy_)
            ok &= dc > 0
            cs.append(c)
        corners = np.stack(cs, axis=1)
        ok &= np.isfinite(corners).all(axis=(1, 2))
        ok &= (np.ptp(corners, axis=1) <= 2.0 * max_footprint).all(axis=1)
        para = uv[:, None, :] + np.einsum("nij,kj->nki", jac, np.array(offs))
        corners = np.where(ok[:, None, None], corners, para)
        fallback |= ~ok & ~clamped
        clamped = clamped | ~ok
    return Samples(uv=uv, jacobian=jac, corners=corners, position_camera=pos, clamped=clamped, fallback=fallback)
