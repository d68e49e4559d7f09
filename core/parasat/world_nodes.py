"""World visibility where the surface is seen, for meshes denser than the pixels.

:meth:`parasat.lighting.Occlusion.world_visibility` samples the world's visibility at the
mesh's vertices and interpolates it over each triangle: the cost follows the vertices. When
the triangles the camera sees have more vertices than the pixels they cover (a dense mesh),
this module samples it on the surface the camera sees instead, so that the cost follows the
pixels:

* Nodes: the pixel centres of a screen lattice of spacing ``s`` pixels (node (a, b) is
  pixel (a s, b s); the lattices of spacing s, s/2, ..., 1 are nested). A node's sample is
  the nearest surface at its pixel centre (the render's z-buffer of the whole frame), with
  the interpolated shading normal turned to the camera, and its visibility the same
  :data:`parasat.shadows.WORLD_RAYS` cosine-weighted rays a vertex gets
  (:meth:`parasat.lighting.Occlusion.sampled_visibility`), computed once when first
  needed. A node's value depends on the node alone, so tiles shaded in any order or
  process get the same values.
* A shading point at screen position (x, y) takes the bilinear interpolation of the four
  nodes around (x, y) that lie on its surface: within :data:`NODE_REACH` node spacings
  (the world size of the spacing at the point's depth) of it in space, with geometric
  normals agreeing to :data:`NODE_COSINE`; the weights are renormalised over those nodes.
  At a coarse spacing the nodes kept must carry :data:`NODE_MIN_WEIGHT` of the bilinear
  weight (else the point tries the next finer lattice); at spacing 1 any kept node serves.
  A point no node serves (a sliver of surface seen between others) is sampled itself.
* The coarsest spacing is the largest power of two, at most :data:`MAX_NODE_SPACING`,
  whose world size at the median seen depth is at most the world-visibility lattice
  spacing of large triangles (:data:`parasat.lighting.WORLD_SPACING` x the scene
  diagonal): the surface is sampled no coarser than large triangles are; and with at
  least :data:`NODES_ACROSS` spacings along the frame's shorter side (a scene's diagonal
  can be far larger than what the camera sees: rock-terrain at 16 x 12 on an 8-pixel
  lattice misses a crevice between nodes by 0.09 in visibility, on a 4-pixel one by 0.04,
  as per vertex). Below 2 the lattice is not used (:func:`make_world_nodes`).
* Where the nodes around a point disagree by more than :data:`NODE_SPREAD` the point
  takes the next finer lattice.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Optional

import numpy as np

from .camera import pixel_rays
from .geometry import Geometry
from .lighting import T_MIN_REL, WORLD_SPACING, Occlusion, SurfacePoints
from .raster import Tile, rasterize_tile
from .shading import view_facing

#: The coarsest node spacing in pixels (a power of two).
MAX_NODE_SPACING = 8
#: Triangles whose median screen area is at least this (square pixels) keep their world
#: visibility per vertex without a look at the frame (:func:`make_world_nodes`).
LARGE_TRIANGLE_PIXELS = 8.0
#: The frame's shorter side holds at least this many node spacings.
NODES_ACROSS = 48
#: A node serves a point within this many node spacings of it (world size at the point).
NODE_REACH = 2.0
#: ... and whose geometric normal agrees with the point's to this cosine.
NODE_COSINE = 0.8
#: At spacings above 1, the serving nodes must carry this share of the bilinear weight,
NODE_MIN_WEIGHT = 0.5
#: ... and their values differ by at most this much (else the next finer lattice).
NODE_SPREAD = 0.25


@dataclass
class WorldNodes:
    """The screen lattice of world-visibility samples of one render (see module docstring).

    Attributes
    ----------
    geometry : Geometry, the render's prepared triangles.
    tri_map : ndarray (H, W) int64, the nearest triangle of *geometry* at each pixel
        centre, -1 where none (row 0 at the bottom).
    gid : ndarray (T,) int64, per triangle of *geometry* its global (joined-mesh)
        triangle id in the :class:`parasat.lighting.Occlusion`.
    camera : parasat.scene.Camera; camera_to_world : ndarray (4, 4).
    spacing : int, the coarsest node spacing in pixels (a power of two).
    """

    geometry: Geometry
    tri_map: np.ndarray
    gid: np.ndarray
    camera: object
    camera_to_world: np.ndarray
    spacing: int
    _values: dict = field(default_factory=dict, repr=False)

    def visibility(self, occlusion: Occlusion, surface: SurfacePoints, weight=None, tag=None) -> np.ndarray:
        """World visibility (n,) at the points of *surface* (its ``screen_xy`` and ``gid``
        set), interpolated from the nodes on their surface (rays weighted by *weight*,
        values kept under *tag*: :meth:`parasat.lighting.Occlusion.world_visibility`)."""
        n = surface.points.shape[0]
        out = np.full(n, np.nan)
        if n == 0:
            return out
        xy = np.asarray(surface.screen_xy, dtype=np.float64)
        size = _pixel_size(self.camera, xy, surface.points)
        todo = np.arange(n)
        sp = self.spacing
        while todo.size and sp >= 1:
            served, value = self._interpolate(occlusion, surface, todo, xy[todo], size[todo], sp, (weight, tag))
            out[todo[served]] = value
            todo = todo[~served]
            sp //= 2
        if todo.size:  # no node on its surface: the point itself
            out[todo] = occlusion.sampled_visibility(surface.points[todo], surface.n_shading[todo],
                                                     skip=surface.gid[todo], weight=weight)
        return out

    def _interpolate(self, occlusion, surface, rows, xy, size, sp: int, weighting):
        """The points *rows* (screen positions *xy*, world pixel sizes *size*) that the
        nodes of spacing *sp* serve (bool mask) and their interpolated values."""
        h, w = self.tri_map.shape
        u, v = (xy[:, 0] - 0.5) / sp, (xy[:, 1] - 0.5) / sp
        a0, b0 = np.floor(u).astype(np.int64), np.floor(v).astype(np.int64)
        fu, fv = u - a0, v - b0
        ia = np.stack([a0, a0 + 1, a0, a0 + 1], axis=1) * sp
        jb = np.stack([b0, b0, b0 + 1, b0 + 1], axis=1) * sp
        bil = np.stack([(1 - fu) * (1 - fv), fu * (1 - fv), (1 - fu) * fv, fu * fv], axis=1)
        ok = (ia >= 0) & (ia < w) & (jb >= 0) & (jb < h) & (bil > 0)
        ids = np.where(ok, jb * w + ia, 0)
        ok &= self.tri_map.reshape(-1)[ids] >= 0
        uniq, inv = np.unique(ids[ok], return_inverse=True)
        pts, geo = self._node_surface(uniq)
        k = np.nonzero(ok)
        near = np.linalg.norm(pts[inv] - surface.points[rows[k[0]]], axis=1) <= NODE_REACH * self.spacing * size[k[0]]
        near &= (geo[inv] * surface.ng_view[rows[k[0]]]).sum(axis=1) >= NODE_COSINE
        ok[k[0][~near], k[1][~near]] = False
        wsum = (bil * ok).sum(axis=1)
        served = wsum >= (NODE_MIN_WEIGHT if sp > 1 else 1e-12)
        ok &= served[:, None]
        vals = np.zeros(ids.shape)
        if ok.any():
            vals[ok] = self._node_values(occlusion, ids[ok], *weighting)
        if sp > 1:  # the nodes disagree: the visibility varies inside the cell, refine
            spread = np.where(ok, vals, -np.inf).max(axis=1) - np.where(ok, vals, np.inf).min(axis=1)
            served &= spread <= NODE_SPREAD
            ok &= served[:, None]
        value = (bil * ok * vals).sum(axis=1)[served] / wsum[served]
        return served, np.clip(value, 0.0, 1.0)

    def _node_surface(self, ids):
        """World points (m, 3) and camera-facing unit geometric normals (m, 3) of the
        surfaces at node pixels *ids* (flat pixel indices j W + i)."""
        return self._node_frame(ids)[:2]

    def _node_frame(self, ids):
        """(points, geometric normals, shading normals, triangles) of the node pixels *ids*,
        the normals turned to the camera (:func:`parasat.shading.view_facing`)."""
        w = self.tri_map.shape[1]
        tri = self.tri_map.reshape(-1)[ids]
        pw, nrm, geo, _ = view_facing(self.geometry, tri, ids % w + 0.5, ids // w + 0.5, self.camera_to_world)
        return pw, geo, nrm, tri

    def _node_values(self, occlusion, ids, weight, tag) -> np.ndarray:
        """World visibility at node pixels *ids* (repeats allowed), sampling those not yet known."""
        key = None if weight is None else tag
        values = self._values.get(key)
        if values is None:
            values = self._values[key] = np.full(self.tri_map.size, np.nan)
        new = np.unique(ids[np.isnan(values[ids])])
        if new.size:
            pw, _, nrm, tri = self._node_frame(new)
            values[new] = occlusion.sampled_visibility(pw, nrm, skip=self.gid[tri], weight=weight)
        return values[ids]


def _pixel_size(camera, xy, points) -> np.ndarray:
    """World size (n,) of one pixel at *points* (world, (n, 3)) seen at screen positions
    *xy* (n, 2): the distance between the pixel's ray and its right neighbour's at the
    point's distance along the ray (perspective), or between their origins (orthographic)."""
    o0, d0 = pixel_rays(camera, xy[:, 0], xy[:, 1])
    o1, d1 = pixel_rays(camera, xy[:, 0] + 1.0, xy[:, 1])
    t = ((points - o0) * d0).sum(axis=1) / np.maximum((d0 * d0).sum(axis=1), 1e-300)
    return np.linalg.norm(o1 - o0, axis=1) + np.abs(t) * np.linalg.norm(d1 - d0, axis=1)


def make_world_nodes(scene, geometry: Geometry, occlusion: Optional[Occlusion], chunk_elements: int = 1 << 18):
    """The :class:`WorldNodes` of a render of *scene* (its prepared *geometry*, the plan's,
    whose triangles are rasterised at the pixel centres), or None when the world
    visibility stays per vertex: no traced occlusion, the seen triangles have no more
    vertices than the pixels they cover, or the coarsest spacing would be 1 pixel (as
    many nodes as pixels: no fewer rays than the vertices take, whose values, averaged
    over each triangle, carry more rays per pixel).

    Parameters
    ----------
    scene : Scene; geometry : Geometry (triangle ids as in the render's geometry).
    occlusion : parasat.lighting.Occlusion or None.
    chunk_elements : int, (triangle, pixel) pairs rasterised at once.
    """
    if occlusion is None or occlusion.mode != "traced" or not geometry.triangle_count:
        return None
    scr = geometry.screen
    area = 0.5 * np.abs((scr[:, 1, 0] - scr[:, 0, 0]) * (scr[:, 2, 1] - scr[:, 0, 1])
                        - (scr[:, 2, 0] - scr[:, 0, 0]) * (scr[:, 1, 1] - scr[:, 0, 1]))
    if np.median(area) >= LARGE_TRIANGLE_PIXELS:
        return None  # triangles this large have fewer corners than pixels: no frame to rasterise
    frame = Tile(0, 0, geometry.width, 0, geometry.height)
    tri_map, depth = rasterize_tile(geometry, frame, np.arange(geometry.triangle_count), chunk_elements)
    gid = occlusion.offsets[geometry.mesh] + geometry.source
    covered = tri_map >= 0
    pixels = int(covered.sum())
    if not pixels or np.unique(occlusion.indices[gid[tri_map[covered]]]).size <= pixels:
        return None
    jj, ii = np.nonzero(covered)
    pts = np.stack([ii + 0.5, jj + 0.5], axis=1).astype(np.float64)
    o, d = pixel_rays(scene.camera, pts[:, 0], pts[:, 1])
    size = _pixel_size(scene.camera, pts, o + d * depth[covered][:, None])
    target = WORLD_SPACING * occlusion.t_min / T_MIN_REL / max(float(np.median(size)), 1e-300)
    spacing = 1
    while spacing * 2 <= min(target, MAX_NODE_SPACING, min(geometry.width, geometry.height) / NODES_ACROSS):
        spacing *= 2
    if spacing < 2:  # a lattice as fine as the pixels: no fewer samples than the vertices' cache
        return None
    return WorldNodes(geometry=geometry, tri_map=tri_map, gid=gid, camera=scene.camera,
                      camera_to_world=np.asarray(scene.camera.matrix_world, dtype=np.float64), spacing=spacing)
