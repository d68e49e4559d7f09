"""Scene -> camera-space triangles ready for rasterisation (no pixel work).

:func:`prepare_geometry` takes every mesh triangle to camera space; skips whole meshes
whose bounding box lies behind the camera, beyond ``clip_end`` or outside the frame;
drops triangles entirely beyond ``clip_end``; clips triangles crossing the near plane
``depth = clip_start`` as polygons *in camera space* (one triangle becomes zero, one
or two); projects the rest to pixels with :mod:`parasat.camera`; and drops zero-area,
off-frame and sub-pixel triangles (covering no pixel centre). For each surviving
triangle it stores the affine coefficients (in screen x, y) of ``1/w``, ``u/w``,
``v/w``, the camera position and the shading normal over ``w`` (``w`` = depth for
perspective, 1 for orthographic), so every per-pixel quantity is a ratio of two affine
functions of (x, y): the triangle's exact projective map. What was dropped and why is
counted in :class:`TriangleCounts`.

Pixel convention: pixel (i, j) covers [i, i+1) x [j, j+1), its centre is
(i + 0.5, j + 0.5), row 0 at the bottom. Triangles are two-sided (no back-face
culling, as Cycles).
"""
from __future__ import annotations

from dataclasses import dataclass, field, fields
from typing import List

import numpy as np

from . import camera as camlib
from .errors import SceneError
from .limits import check_scene_values, check_uv_range
from .nodes import transform_uvs
from .scene import Scene

#: Index of each per-triangle affine quantity in :attr:`Geometry.coef`: 1/w, u/w, v/w,
#: camera-space X/w, Y/w, Z/w and the world-space shading normal over w.
Q_W, Q_U, Q_V, Q_X, Q_Y, Q_Z, Q_NX, Q_NY, Q_NZ = range(9)


@dataclass
class MeshCounts:
    """Triangle bookkeeping of one mesh.

    Attributes
    ----------
    mesh : str, the mesh's name.
    triangles : int, its triangles.
    in_frame : int, its source triangles left to rasterise.
    clipped_near : int, its triangles clipped at the near plane.
    culled : str
        Why the whole mesh was skipped ("behind the camera", "beyond clip_end",
        "outside the frame", :data:`HIDDEN_FROM_CAMERA`), or "" when it was not.
    """

    mesh: str
    triangles: int
    in_frame: int = 0
    clipped_near: int = 0
    culled: str = ""

    def as_dict(self) -> dict:
        """Plain data (the ``culled`` key only for skipped meshes), as the plan lists it."""
        out = {"mesh": self.mesh, "triangles": self.triangles, "in_frame": self.in_frame,
               "clipped_near": self.clipped_near}
        if self.culled:
            out["culled"] = self.culled
        return out


@dataclass
class TriangleCounts:
    """Triangle bookkeeping of :func:`prepare_geometry`, for the whole scene.

    Attributes
    ----------
    input : int, triangles in the scene.
    dropped_far, dropped_behind, dropped_degenerate, dropped_outside, dropped_subpixel : int
        Triangles dropped beyond ``clip_end``, behind the near plane, with zero area,
        outside the frame, and between pixel centres (covering none).
    clipped_near : int, triangles clipped at the near plane.
    rasterised : int, triangles left to rasterise.
    meshes_culled : int, meshes skipped whole by their bounding box.
    hidden_from_camera : int, triangles of meshes the camera does not see
        (``Mesh.visible_camera`` off: they still block light, see :mod:`parasat.lighting`).
    per_mesh : list of MeshCounts, in scene order.
    """

    input: int = 0
    dropped_far: int = 0
    dropped_behind: int = 0
    clipped_near: int = 0
    dropped_degenerate: int = 0
    dropped_outside: int = 0
    dropped_subpixel: int = 0
    rasterised: int = 0
    meshes_culled: int = 0
    hidden_from_camera: int = 0
    per_mesh: List[MeshCounts] = field(default_factory=list)

    def totals(self) -> dict:
        """The scene-wide counts as a dict (field order, without ``per_mesh``)."""
        return {f.name: getattr(self, f.name) for f in fields(self) if f.name != "per_mesh"}


#: Why a mesh with ``Mesh.visible_camera`` off is skipped (the plan prints it).
HIDDEN_FROM_CAMERA = "hidden from the camera: Ray Visibility > Camera off"

_CULL_COUNT = {"behind the camera": "dropped_behind", "beyond clip_end": "dropped_far",
               "outside the frame": "dropped_outside"}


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
    counts : TriangleCounts
        Triangle bookkeeping (input, clipped, dropped by reason ...), per scene and per mesh.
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
    counts: TriangleCounts = field(default_factory=lambda: TriangleCounts())
    #: (T, 4, 3) affine coefficients in (x, y, 1) of the corner colours' RGBA over w (ones
    #: where the mesh has none), or None when no mesh has colours; see :func:`corner_color_at`.
    color_coef: object = None
    #: (T, 4, 3) the same for the corner tangents (zeros where the mesh has none), or None.
    tangent_coef: object = None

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
    if not ((n_in == 1) | (n_in == 2)).any():  # nothing crosses the plane: no copies to make
        n_behind = int((n_in == 0).sum())
        if not n_behind:
            return pc, uv, tri_ids, 0, 0
        return pc[keep], uv[keep], tri_ids[keep], 0, n_behind
    corners = np.concatenate([pc, uv], axis=2)  # position, then attributes, per corner
    out = [corners[keep]]
    out_id = [tri_ids[keep]]
    roll = np.arange(3)[None, :]

    def gather(sel, first):
        idx = (first[:, None] + roll) % 3
        return np.take_along_axis(corners[sel], idx[:, :, None], axis=1)

    def lerp(v, i, j):
        """The point of corners v[:, i] -> v[:, j] at depth = near."""
        d = -v[:, :, 2]
        t = ((d[:, i] - near) / (d[:, i] - d[:, j]))[:, None]
        return v[:, i] + (v[:, j] - v[:, i]) * t

    one = n_in == 1
    if one.any():
        v = gather(one, np.argmax(inside[one], axis=1))  # the inside vertex goes first
        out.append(np.stack([v[:, 0], lerp(v, 0, 1), lerp(v, 0, 2)], axis=1))
        out_id.append(tri_ids[one])
    two = n_in == 2
    if two.any():
        v = gather(two, np.argmin(inside[two], axis=1))  # the outside vertex goes first
        v01, v20 = lerp(v, 1, 0), lerp(v, 2, 0)
        # polygon P01, v1, v2, P20 -> (P01, v1, v2) and (P01, v2, P20)
        out.append(np.stack([v01, v[:, 1], v[:, 2]], axis=1))
        out.append(np.stack([v01, v[:, 2], v20], axis=1))
        out_id += [tri_ids[two], tri_ids[two]]
    n_clipped = int(one.sum() + two.sum())
    n_behind = int((n_in == 0).sum())
    out = np.concatenate(out)
    return out[:, :, :3], out[:, :, 3:], np.concatenate(out_id), n_clipped, n_behind


def validate_scene(scene: Scene) -> None:
    """Raise :class:`~parasat.errors.SceneError` if *scene* cannot be rendered.

    Checks the camera (:func:`parasat.camera.validate_camera`), that every mesh has
    finite positions and UVs and material indices in range (holdout meshes: positions
    and UVs only), and that every light has finite non-negative power; then the
    numeric ranges of :func:`parasat.camera.check_camera_values` and
    :func:`parasat.limits.check_scene_values`.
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
        if getattr(mesh, "holdout", False):
            continue  # a holdout mesh's materials are not used (see parasat.scene)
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
    camlib.check_camera_values(scene.camera)  # lens shift and a resolvable view plane
    check_scene_values(scene)  # numeric ranges (light directions, world colour, UVs)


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


def texture_uvs(mesh, materials) -> np.ndarray:
    """The mesh's corner UVs (T, 3, 2) as each triangle's material image reads them.

    A material whose image has a ``uv_transform`` (a Mapping node, :mod:`parasat.nodes`)
    gets its triangles' UVs mapped by it: an affine map of the UV is affine across the
    triangle, so interpolating the mapped corners is exactly the mapped UV everywhere,
    and every footprint, edge fragment and quad downstream reads the image exactly where
    Cycles does. Other triangles keep their UVs (the array is shared when none changes).
    """
    uvs = mesh.uvs
    for index, material in enumerate(materials):
        transform = material.image.uv_transform if material.image is not None else None
        if transform is None:
            continue
        tri = np.nonzero(mesh.material_index == index)[0]
        if tri.size:
            if uvs is mesh.uvs:
                uvs = np.array(mesh.uvs, dtype=np.float64)
            uvs[tri] = transform_uvs(uvs[tri], transform)
            if np.all(np.isfinite(uvs[tri])):
                check_uv_range(uvs[tri], f"mesh {mesh.name!r} UVs through material {material.name!r}'s Mapping")
    return uvs


def _mesh_parts(mesh, mesh_index, frame, counts: TriangleCounts, uvs):
    """One mesh's triangles in camera space, near-clipped and projected (or None if culled).

    *uvs* are the mesh's corner UVs as its materials' images read them (:func:`texture_uvs`).

    *frame* is ``(w2c, (sx, ox, sy, oy), near, far, ortho, width, height)``. Returns a
    dict of per-triangle arrays: ``screen`` (T, 3, 2), ``pc`` camera-space corners,
    ``uv``, ``cn`` corner normals, ``mat``, ``mesh``, ``src``, ``normal`` (unit
    geometric normal); updates *counts*.
    """
    w2c, affine, near, far, ortho, w, h = frame
    t = mesh.triangles.shape[0]
    counts.input += t
    entry = MeshCounts(mesh=mesh.name, triangles=t)
    counts.per_mesh.append(entry)
    if t == 0:
        return None
    if not getattr(mesh, "visible_camera", True):  # Cycles' camera rays pass through it
        entry.culled = HIDDEN_FROM_CAMERA
        counts.hidden_from_camera += t
        return None
    culled = _cull_mesh_bbox(mesh, w2c, near, far, ortho, affine, w, h)
    if culled:
        entry.culled = culled
        counts.meshes_culled += 1
        setattr(counts, _CULL_COUNT[culled], getattr(counts, _CULL_COUNT[culled]) + t)
        return None
    pw = mesh.positions[mesh.triangles]  # (T, 3, 3) world
    nrm = np.cross(pw[:, 1] - pw[:, 0], pw[:, 2] - pw[:, 0])
    nlen = np.linalg.norm(nrm, axis=1)
    pc = pw @ w2c[:3, :3].T + w2c[:3, 3]
    ids = np.arange(t)
    depth = -pc[:, :, 2]
    beyond = (depth > far).all(axis=1)
    counts.dropped_far += int(beyond.sum())
    zero3d = nlen <= 1e-300
    counts.dropped_degenerate += int((zero3d & ~beyond).sum())
    sel = ~beyond & ~zero3d
    flat = nrm / np.where(nlen > 0, nlen, 1.0)[:, None]
    corner_n = mesh.normals if getattr(mesh, "normals", None) is not None else np.repeat(flat[:, None], 3, 1)
    colors, tangents = getattr(mesh, "colors", None), getattr(mesh, "tangents", None)
    # corner colours and tangents are clipped with the rest only where the mesh has them
    attrs = np.concatenate([a for a in (uvs, corner_n, colors, tangents) if a is not None], axis=2)
    pc_k, attr_k, id_k, n_clip, n_behind = _clip_near(pc[sel], attrs[sel], ids[sel], near)
    counts.clipped_near += n_clip
    counts.dropped_behind += n_behind
    entry.clipped_near = n_clip
    sx, ox, sy, oy = affine
    if ortho:
        scr = np.stack([sx * pc_k[:, :, 0] + ox, sy * pc_k[:, :, 1] + oy], axis=-1)
    else:
        d = -pc_k[:, :, 2]
        scr = np.stack([sx * pc_k[:, :, 0] / d + ox, sy * pc_k[:, :, 1] / d + oy], axis=-1)
    col = attr_k[:, :, 5:9] if colors is not None else None
    tan = None if tangents is None else attr_k[:, :, 5:9] if colors is None else attr_k[:, :, 9:13]
    return {"screen": scr, "pc": pc_k, "uv": attr_k[:, :, :2], "cn": attr_k[:, :, 2:5], "col": col, "tan": tan,
            "mat": mesh.material_index[id_k], "mesh": np.full(id_k.shape[0], mesh_index, dtype=np.int64),
            "src": id_k, "normal": nrm[id_k] / nlen[id_k, None]}


_EMPTY_PARTS = {"screen": (0, 3, 2), "pc": (0, 3, 3), "uv": (0, 3, 2), "cn": (0, 3, 3), "col": (0, 3, 4),
                "tan": (0, 3, 4),
                "normal": (0, 3)}


#: What a mesh without corner colours (ones) or tangents (zeros) reads for them.
_ABSENT = {"col": 1.0, "tan": 0.0}


def _concatenate_parts(parts: list) -> dict:
    """The meshes' per-triangle arrays joined (empty arrays of the right shapes for none);
    corner colours and tangents None where no mesh has them, their :data:`_ABSENT` values
    for the meshes without them otherwise."""
    if parts:
        out = {}
        for key in parts[0]:
            arrays = [p[key] for p in parts]
            if key in _ABSENT:
                if all(a is None for a in arrays):
                    out[key] = None
                    continue
                arrays = [np.full((p["src"].shape[0], 3, 4), _ABSENT[key]) if a is None else a
                          for a, p in zip(arrays, parts)]
            out[key] = arrays[0] if len(arrays) == 1 else np.concatenate(arrays)
        return out
    out = {key: np.zeros(shape) for key, shape in _EMPTY_PARTS.items()}
    out["mat"] = out["mesh"] = out["src"] = np.zeros(0, dtype=np.int64)
    return out


def _corner_values(tri: dict, key: str, keep) -> np.ndarray:
    """The kept triangles' (K, 3, 4) corner colours or tangents (*key* "col" or "tan") of the
    joined parts *tri*, their :data:`_ABSENT` values where no kept mesh has them."""
    values = tri[key]
    if values is None:
        return np.full((int(np.count_nonzero(keep)), 3, 4), _ABSENT[key])
    return values[keep]


def _screen_tests(scr, w: int, h: int):
    """Edge functions, doubled signed areas, drop reasons and pixel bounding boxes.

    Returns ``(ea, eb, ec), area2, degenerate, outside, subpixel, bbox`` for screen
    triangles (T, 3, 2): edge ``i`` is ``e_i(x, y) = ea_i x + eb_i y + ec_i`` with
    (i, j, k) cyclic; ``bbox`` (T, 4) int64 is ``(i0, i1, j0, j1)``, the pixel centres
    the triangle's bounding box can cover, clipped to the image.
    """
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
    return (ea, eb, ec), area2, degenerate, outside, subpixel, bbox


def _fringe(scr, degenerate, rasterised, w: int, h: int):
    """Triangles that overlap a pixel square but are not rasterised, and the pixel
    squares their bounding boxes overlap ``(i0, i1, j0, j1)``."""
    with np.errstate(invalid="ignore"):
        lo = np.nan_to_num(scr.min(axis=1), nan=np.inf)
        hi = np.nan_to_num(scr.max(axis=1), nan=-np.inf)
    off = (hi[:, 0] <= 0) | (lo[:, 0] >= w) | (hi[:, 1] <= 0) | (lo[:, 1] >= h)
    with np.errstate(invalid="ignore"):
        bbox = np.stack([np.clip(np.floor(lo[:, 0]), 0, w - 1), np.clip(np.ceil(hi[:, 0]) - 1, 0, w - 1),
                         np.clip(np.floor(lo[:, 1]), 0, h - 1), np.clip(np.ceil(hi[:, 1]) - 1, 0, h - 1)],
                        axis=1).astype(np.int64)
    return ~degenerate & ~off & ~rasterised, bbox


def _select_triangles(scr, size, fringe: bool, src, mesh_id, counts: "TriangleCounts"):
    """The screen-space triangles *scr* that :func:`prepare_geometry` keeps (see its
    *fringe*), with the drop and in-frame tallies added to *counts*.

    Returns
    -------
    keep : ndarray (T,) bool
    bbox : ndarray (T, 4) int, pixel bounding boxes (all triangles).
    bary : ndarray (K, 3, 3), barycentric edge functions of the kept triangles.
    """
    w, h = size
    (ea, eb, ec), area2, degenerate, outside, subpixel, bbox = _screen_tests(scr, w, h)
    counts.dropped_degenerate += int((degenerate & ~outside).sum())
    counts.dropped_outside += int(outside.sum())
    counts.dropped_subpixel += int((subpixel & ~degenerate).sum())
    keep = ~degenerate & ~outside & ~subpixel
    if fringe and scr.shape[0]:
        keep, bbox = _fringe(scr, degenerate, keep, w, h)
    for entry_idx, entry in enumerate(counts.per_mesh):
        entry.in_frame = int(np.count_nonzero(np.bincount(src[keep & (mesh_id == entry_idx)])))
    ea, eb, ec, area2 = ea[keep], eb[keep], ec[keep], area2[keep]
    return keep, bbox, np.stack([ea, eb, ec], axis=-1) / area2[:, None, None]  # (K, 3, 3)


def prepare_geometry(scene: Scene, fringe: bool = False) -> Geometry:
    """Cull, clip and project every triangle of *scene* (no pixel work).

    Parameters
    ----------
    scene : Scene
    fringe : bool
        False: the triangles to rasterise (they cover at least one pixel centre).
        True: only the others that still overlap a pixel square (sub-pixel
        triangles and slivers between pixel centres, at the frame border or
        anywhere), for exact edge coverage (:mod:`parasat.fragments`); their
        ``pixel_bbox`` is the range of pixel squares their bounding box overlaps.

    Returns
    -------
    Geometry

    Raises
    ------
    SceneError
        If the scene fails :func:`validate_scene`.
    """
    validate_scene(scene)  # meshes hidden from the camera are skipped (``Mesh.visible_camera``)
    cam = scene.camera
    w, h = int(cam.resolution_x), int(cam.resolution_y)
    ortho = cam.type == "ORTHO"
    near, far = float(cam.clip_start), float(cam.clip_end)
    frame = (camlib.world_to_camera(cam), camlib.camera_to_pixel_affine(cam), near, far, ortho, w, h)
    counts = TriangleCounts()
    parts = [p for p in (_mesh_parts(mesh, mi, frame, counts, texture_uvs(mesh, scene.materials))
                         for mi, mesh in enumerate(scene.meshes))
             if p is not None]
    tri = _concatenate_parts(parts)
    src, mesh_id = tri["src"], tri["mesh"]
    keep, bbox, bary = _select_triangles(tri["screen"], (w, h), fringe, src, mesh_id, counts)
    scr, pc, uv, cn = tri["screen"][keep], tri["pc"][keep], tri["uv"][keep], tri["cn"][keep]
    wv = np.ones(pc.shape[:2]) if ortho else -pc[:, :, 2]
    q = np.concatenate([np.ones(pc.shape[:2])[:, :, None], uv, pc, cn], axis=2) / wv[:, :, None]  # (T, 3, 9)
    coef = np.einsum("tik,tij->tkj", q, bary)
    # the corner colours' and tangents' maps only where some mesh has them (a dense mesh without
    # them would keep 2 x 96 bytes per triangle for nothing)
    color_coef = tangent_coef = None
    if any(getattr(m, "colors", None) is not None for m in scene.meshes):
        color_coef = np.einsum("tik,tij->tkj", _corner_values(tri, "col", keep) / wv[:, :, None], bary)
    if any(getattr(m, "tangents", None) is not None for m in scene.meshes):
        tangent_coef = np.einsum("tik,tij->tkj", _corner_values(tri, "tan", keep) / wv[:, :, None], bary)
    jac_const = coef[:, Q_U:Q_V + 1, :2].copy() if ortho else None
    counts.rasterised = int(keep.sum())
    return Geometry(screen=scr, bary=bary, coef=coef, jac_const=jac_const, material=tri["mat"][keep],
                    mesh=mesh_id[keep], source=src[keep], normal_world=tri["normal"][keep], pixel_bbox=bbox[keep],
                    ortho=ortho, width=w, height=h, clip_start=near, clip_end=far, counts=counts,
                    color_coef=color_coef, tangent_coef=tangent_coef)


def corner_color_at(geom: "Geometry", tri, x, y) -> np.ndarray:
    """The mesh's corner colours (``Mesh.colors``) interpolated at screen points, RGBA (n, 4).

    Perspective-correct, as every attribute (``(color_coef[t] @ p) / (coef[t, 0] @ p)``,
    p = (x, y, 1) in pixels); a mesh without colours gives 1. The colour is linear across
    the triangle in 3D, so over a pixel (or an edge fragment) its average is the value at
    the region's centroid up to the perspective division's variation across it.
    """
    if geom.color_coef is None:
        return np.ones((np.size(tri), 4))
    return _attribute_at(geom.color_coef, geom, tri, x, y)


def corner_tangent_at(geom: "Geometry", tri, x, y) -> np.ndarray:
    """The mesh's corner tangents (``Mesh.tangents``: xyz world space, w the bitangent sign)
    interpolated perspective-correctly at screen points, (n, 4); zeros where there are none."""
    if geom.tangent_coef is None:
        return np.zeros((np.size(tri), 4))
    return _attribute_at(geom.tangent_coef, geom, tri, x, y)


def _attribute_at(attribute_coef, geom, tri, x, y) -> np.ndarray:
    tri = np.asarray(tri, dtype=np.int64)
    p = np.stack([np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64), np.ones(tri.size)], axis=1)
    num = np.einsum("nkj,nj->nk", attribute_coef[tri], p)
    den = np.einsum("nj,nj->n", geom.coef[tri, Q_W], p)
    return num / den[:, None]
