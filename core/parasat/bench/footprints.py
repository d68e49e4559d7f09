"""Per-pixel footprints of a scene, as the renderer computes them.

The benchmark needs the footprints themselves (not only rendered images): to feed other
texture engines (OpenImageIO) exactly the Jacobians parasat filters, to find the
strongly minified pixels where aliasing lives, and to size the scaling sweeps. This
module runs the renderer's own rasteriser (:mod:`parasat.raster` and :mod:`parasat.samples`: z-buffered coverage,
perspective-correct UV, analytic Jacobian, the same clamping) and returns one row per
covered pixel.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from ..plan import make_plan
from ..raster import bin_triangles, make_tiles, rasterize_tile
from ..samples import surface_samples
from ..scene import Scene


@dataclass
class PixelFootprints:
    """Footprints of the covered pixels of a render, one row per pixel.

    Attributes
    ----------
    width, height : int, image size in pixels.
    rows, cols : (n,) int64, pixel row (0 = bottom) and column of each footprint; the
        pixel centre is ``(cols + 0.5, rows + 0.5)``.
    uv : (n, 2) float64, UV at the pixel centre (origin bottom-left, u spans the width once).
    jacobian : (n, 2, 2) float64, ``[[du/dx, du/dy], [dv/dx, dv/dy]]`` in UV per pixel
        (x right, y up), clamped exactly as the renderer clamps it.
    material : (n,) int64, index into ``scene.materials``.
    """

    width: int
    height: int
    rows: np.ndarray
    cols: np.ndarray
    uv: np.ndarray
    jacobian: np.ndarray
    material: np.ndarray

    def mask(self) -> np.ndarray:
        """(height, width) bool, True at covered pixels."""
        m = np.zeros((self.height, self.width), dtype=bool)
        m[self.rows, self.cols] = True
        return m

    def scatter(self, values, fill=0.0) -> np.ndarray:
        """Put per-footprint *values* (n, ...) into an image (height, width, ...) filled with *fill*."""
        values = np.asarray(values)
        out = np.full((self.height, self.width) + values.shape[1:], fill, dtype=np.result_type(values, float))
        out[self.rows, self.cols] = values
        return out

    def select(self, keep) -> "PixelFootprints":
        """The footprints where the boolean (n,) array *keep* is True."""
        keep = np.asarray(keep, dtype=bool)
        return dataclasses.replace(self, rows=self.rows[keep], cols=self.cols[keep], uv=self.uv[keep],
                                   jacobian=self.jacobian[keep], material=self.material[keep])


def pixel_footprints(scene: Scene, tile_size: int = 64) -> PixelFootprints:
    """Rasterise *scene* and return the footprint of every covered pixel.

    Uses :func:`parasat.plan.make_plan`'s geometry, tiles of *tile_size* pixels and the
    analytic Jacobian (``jacobian="analytic"``), so the footprints are bit for bit the
    ones :func:`parasat.render.render` filters on the per-pixel path (``edges=False,
    split=False``: one footprint at each covered pixel centre; with edges and split, edge
    and split pixels are filtered per fragment or sub-pixel instead).
    """
    cam = scene.camera
    w, h = int(cam.resolution_x), int(cam.resolution_y)
    plan = make_plan(scene, "point", tile_size=tile_size)
    geom = plan.geometry
    bins = bin_triangles(geom, tile_size)
    parts = {"rows": [], "cols": [], "uv": [], "jacobian": [], "material": []}
    for tile in make_tiles(w, h, tile_size):
        tris = bins[tile.index]
        if not tris.size:
            continue
        tri_map, _ = rasterize_tile(geom, tile, tris)
        jj, ii = np.nonzero(tri_map >= 0)
        if not jj.size:
            continue
        tri = tri_map[jj, ii]
        smp = surface_samples(geom, tri, tile.x0 + ii + 0.5, tile.y0 + jj + 0.5)
        parts["rows"].append(tile.y0 + jj)
        parts["cols"].append(tile.x0 + ii)
        parts["uv"].append(smp.uv)
        parts["jacobian"].append(smp.jacobian)
        parts["material"].append(geom.material[tri])
    if not parts["rows"]:
        empty = np.zeros(0, dtype=np.int64)
        return PixelFootprints(w, h, empty, empty, np.zeros((0, 2)), np.zeros((0, 2, 2)), empty)
    cat = {k: np.concatenate(v) for k, v in parts.items()}
    return PixelFootprints(w, h, cat["rows"].astype(np.int64), cat["cols"].astype(np.int64),
                           cat["uv"].astype(np.float64), cat["jacobian"].astype(np.float64),
                           cat["material"].astype(np.int64))


def footprint_extent_texels(footprints: PixelFootprints, scene: Scene) -> np.ndarray:
    """Longer side of each footprint parallelogram in texels of its material's texture, (n,).

    Footprints on untextured materials get 0.
    """
    out = np.zeros(footprints.rows.size)
    for m, mat in enumerate(scene.materials):
        sel = footprints.material == m
        if mat.image is None or not sel.any():
            continue
        tex = mat.image.texture
        jt = footprints.jacobian[sel] * np.array([tex.width, tex.height], dtype=np.float64)[None, :, None]
        out[sel] = np.maximum(np.hypot(jt[:, 0, 0], jt[:, 1, 0]), np.hypot(jt[:, 0, 1], jt[:, 1, 1]))
    return out
