"""Edge pixels: exact visible fragments, each filtered over its own region.

The plan (:func:`prepare_edges`) projects the scene's feature edges
(:mod:`parasat.features`) and lists the pixels they cross. Per tile, the renderer
(:func:`shade_edge_pixels`)

1. drops crossings hidden behind a triangle that covers the whole pixel and lies in
   front of the edge at both ends of its piece in the pixel (exact: such a pixel
   shows one planar surface);
2. resolves every remaining edge pixel exactly (:mod:`parasat.coverage`): the pixel
   square clipped by every triangle that overlaps it (including sub-pixel triangles
   the centre-sampled rasteriser never sees), hidden parts removed by depth;
3. splits an edge pixel into n x n cells where a fragment's projective map is too
   non-linear for one linearisation (:mod:`parasat.subpixel`, same tolerance as the
   interior pixels, the non-linearity weighted by the fragment's visible share of
   the pixel, which bounds its share of the error) and resolves each cell;
4. gives each fragment the texture average over its own visible region: the
   triangle's map linearised at the fragment's centroid (the affine map the
   interior pixels use, so the screen-space weighting is exact to second order),
   each signed convex piece of the visible region mapped to texture space and
   integrated exactly (:func:`parasat.polygon_integral.average_polygons`) when it
   spans at most :data:`EXACT_SPAN_TEXELS` texels across; a larger one (minified:
   the texture is smooth at its scale) takes the filter over the rectangle with the
   visible region's centroid and second moments.
   Cheaper where a bound allows (both bounds are ``EDGE_SHARE * tolerance`` of the
   cell's area times the value range): fragments that fill their screen bounding box up to
   that area take the texture filter over the box's footprint; fragments so small
   that, smallest first, their areas add up to at most that take the filter's value
   at their centroid footprint scaled to their area;
5. returns the fragments as surface samples (:class:`EdgeSamples`): triangle, shading
   point (the fragment's polygon centroid), texture colour, visible area and pixel.
   The renderer colours them with the interior pixels' texel -> shade -> composite
   code (:func:`parasat.shading.colour_samples`, one shadow ray per light at the
   shading point) and sums them by area over the world colour (opaque film) or
   transparency (transparent film). Holdout meshes (``Mesh.holdout``) contribute
   fragments with zero surface: world or transparency.

Steps 2-5 take a tile's edge pixels in batches of whole pixels of at most
:data:`parasat.coverage.PAIRS_PER_BATCH` candidate (pixel, triangle) pairs (the
sub-cells and the clipping are batched the same way inside): pixels are independent,
so the batches give the image of one pass, and memory is bounded per batch rather
than growing with the triangles a tile's edge pixels overlap.

Adjacent triangles of one surface add up to the covered area exactly, so internal
mesh edges never show, and interior edges are not features: the pixels they cross
keep one footprint.
"""
from __future__ import annotations

import collections
from dataclasses import dataclass, replace
from typing import List, Optional

import numpy as np

from . import coverage as cov
from . import features as feat
from . import filters as filt
from . import subpixel as sub
from .geometry import Q_W, Q_Z, Geometry, prepare_geometry
from .plan import BOX_METHODS, MERGE_TOLERANCE  # noqa: F401 (MERGE_TOLERANCE re-exported)
from .polygon_integral import average_polygons
from .raster import bin_triangles
from .samples import surface_samples
from .shading import ShadingSamples
from .texel import bilinear_offsets, filtered_rgba, surface_rgba
from .wrap import reduce_to_period


#: Fragments whose texture-space region is wider than this many texels (in its
#: narrower direction) take the filter over their moment-matched footprint; smaller
#: ones the exact polygon integral (whose cost grows with the rows it crosses).
EXACT_SPAN_TEXELS = 4.0

#: Share of the renderer's tolerance (msat's units) that bounds the error the cheap
#: fragment rules may add to a cell, as a fraction of its area times the value range.
EDGE_SHARE = 0.02

#: Points per side of the deep cells (resolved by sampling, :func:`parasat.coverage.resolve_depth`)
#: from :data:`MERGE_TOLERANCE` on (16 below): the sampled area is then exact to about
#: 1/8 of a pixel row along each visible boundary.
DEEP_SAMPLES_COARSE = 8

#: Visible areas below this share of their cell's area are rounding residue of the
#: depth resolution's signed sums (hidden fragments): neither filtered nor shaded,
#: and counted as not covering (at most 1e-10 of the cell each).
VISIBLE_EPS = 1e-10


@dataclass
class EdgeSetup:
    """Everything the renderer needs for edge pixels, made once per plan.

    Attributes
    ----------
    crossings : parasat.features.PixelCrossings, sorted by tile.
    tile_start : ndarray (n_tiles + 1,), crossings of tile k are
        ``tile_start[k]:tile_start[k + 1]``.
    geometry : Geometry, the rasterised triangles followed by the fringe ones.
    n_main : int, number of rasterised triangles (fringe indices start here).
    candidate_bins : list of ndarray, per tile the triangles (combined indices) whose
        bounding box overlaps one of its pixel squares.
    planes : ndarray (T, 3, 3), inward edge planes of all triangles.
    nearness : ndarray (T, 3), affine nearness (1/depth or -depth) per triangle.
    candidates : dict, candidate edge pixels per reason before the occlusion test.
    surface_id : ndarray (T,) int, per triangle its mesh triangle's scene-wide index
        (mesh offset + index in the mesh; near-clip pieces share their triangle's).
    smooth_keys : ndarray (K,) int, sorted ``a * n + b`` (a < b scene-wide triangle
        indices, n their count) of the triangle pairs across an edge that is no
        feature: one smooth, continuously mapped surface.
    n_surfaces : int, n (triangles in the scene's meshes).
    box_lo, box_hi : ndarray (T, 2), screen bounding box of each triangle (pixels).
    """

    crossings: feat.PixelCrossings
    tile_start: np.ndarray
    geometry: Geometry
    n_main: int
    candidate_bins: List[np.ndarray]
    planes: np.ndarray
    nearness: np.ndarray
    candidates: dict
    surface_id: Optional[np.ndarray] = None
    smooth_keys: Optional[np.ndarray] = None
    n_surfaces: int = 0
    box_lo: Optional[np.ndarray] = None
    box_hi: Optional[np.ndarray] = None


def concat_geometry(a: Geometry, b: Geometry) -> Geometry:
    """Triangles of *a* followed by those of *b* (same camera and image)."""
    jc = None
    if a.jac_const is not None:
        jc = np.concatenate([a.jac_const, b.jac_const])
    cat = {k: np.concatenate([getattr(a, k), getattr(b, k)])
           for k in ("screen", "bary", "coef", "material", "mesh", "source", "normal_world", "pixel_bbox")}
    for k in ("color_coef", "tangent_coef"):  # None when no mesh of the scene has the attribute
        cat[k] = None if getattr(a, k) is None else np.concatenate([getattr(a, k), getattr(b, k)])
    return replace(a, jac_const=jc, **cat)


def _take(cross: feat.PixelCrossings, sel) -> feat.PixelCrossings:
    return feat.PixelCrossings(**{k: getattr(cross, k)[sel] for k in cross.__dataclass_fields__})


def prepare_edges(scene, geom: Geometry, tile_size: int, lit_materials=(), fold_jump=None,
                  fold_materials=None) -> Optional[EdgeSetup]:
    """Feature edges, the pixels they cross and the fringe triangles (no pixel work
    beyond marking the crossed pixels). Returns None when no feature edge crosses
    the frame (no edge list is built). *lit_materials*, *fold_jump* and
    *fold_materials*: see :func:`parasat.features.feature_segments`.
    """
    w, h = geom.width, geom.height
    seg = feat.feature_segments(scene, lit_materials, fold_jump, fold_materials)
    cross = feat.mark_pixels(seg, w, h)
    if cross.i.size == 0:
        return None
    ntx = -(-w // tile_size)
    tile = (cross.j // tile_size) * ntx + cross.i // tile_size
    order = np.argsort(tile, kind="stable")
    if (np.diff(order) < 0).any():  # not already in tile order: reorder field by field
        for k in cross.__dataclass_fields__:
            setattr(cross, k, getattr(cross, k)[order])
    n_tiles = ntx * -(-h // tile_size)
    tile_start = np.searchsorted(tile[order], np.arange(n_tiles + 1))
    fringe = prepare_geometry(scene, fringe=True)
    n_main = geom.triangle_count
    allg = concat_geometry(geom, fringe)
    # candidates per tile: every triangle whose bounding box overlaps a pixel square of it
    lo, hi = cov.column_min_max(allg.screen)
    squares = np.stack([np.clip(np.floor(lo[:, 0]), 0, w - 1), np.clip(np.ceil(hi[:, 0]) - 1, 0, w - 1),
                        np.clip(np.floor(lo[:, 1]), 0, h - 1), np.clip(np.ceil(hi[:, 1]) - 1, 0, h - 1)],
                       axis=1).astype(np.int64)
    fb = bin_triangles(replace(allg, pixel_bbox=squares), tile_size)
    planes = cov.triangle_edge_planes(allg.screen)
    nearness = allg.coef[:, Q_Z].copy() if allg.ortho else allg.coef[:, Q_W].copy()
    cand = feat.count_reasons(feat.pixel_reasons(cross, w, h))
    offsets = np.cumsum([0] + [m.triangles.shape[0] for m in scene.meshes])
    surface_id = offsets[allg.mesh] + allg.source
    n_all = int(offsets[-1])
    keys = []
    for mi, t1, t2 in seg.smooth or []:
        a, b = offsets[mi] + t1, offsets[mi] + t2
        keys.append(np.minimum(a, b) * n_all + np.maximum(a, b))
    smooth_keys = np.unique(np.concatenate(keys)) if keys else np.zeros(0, dtype=np.int64)
    return EdgeSetup(crossings=cross, tile_start=tile_start, geometry=allg, n_main=n_main, candidate_bins=fb,
                     planes=planes, nearness=nearness, candidates=cand, surface_id=surface_id,
                     smooth_keys=smooth_keys.astype(np.int64), n_surfaces=n_all, box_lo=lo, box_hi=hi)


def visible_crossings(setup: EdgeSetup, tile, tri_map) -> feat.PixelCrossings:
    """The tile's crossings not hidden by a triangle covering their whole pixel.

    Tested :data:`CROSSINGS_PER_BATCH` crossings at a time (bounded temporaries); when
    none is hidden the result is a view of ``setup.crossings`` (no copy).
    """
    s0, s1 = setup.tile_start[tile.index], setup.tile_start[tile.index + 1]
    cr = _take(setup.crossings, slice(s0, s1))
    if cr.i.size == 0:
        return cr
    hidden = np.zeros(cr.i.size, dtype=bool)
    full = _full_pixels(setup, tile, tri_map, cr)
    for b0 in range(0, cr.i.size, CROSSINGS_PER_BATCH):
        b1 = min(cr.i.size, b0 + CROSSINGS_PER_BATCH)
        hidden[b0:b1] = _hidden_crossings(setup, _take(cr, slice(b0, b1)), tile, (tri_map, full))
    if not hidden.any():
        return cr
    return _take(cr, ~hidden)


#: Crossings tested at once by :func:`visible_crossings` (about 0.1 KB of temporaries each).
CROSSINGS_PER_BATCH = 1 << 16


def _full_pixels(setup: EdgeSetup, tile, tri_map, cr: feat.PixelCrossings) -> np.ndarray:
    """Per pixel of the tile (bool, tri_map's shape): a pixel crossed by *cr* whose
    centre triangle covers the whole pixel square (its four corners inside the
    triangle's three edges); one test per pixel, not per crossing."""
    full = np.zeros(tri_map.shape, dtype=bool)
    full[cr.j - tile.y0, cr.i - tile.x0] = True
    jj, ii = np.nonzero(full & (tri_map >= 0))
    full[:] = False
    if not jj.size:
        return full
    pl = setup.planes[tri_map[jj, ii]]  # (n, 3, 3)
    inside = np.ones(jj.size, dtype=bool)
    for dx in (0.0, 1.0):
        for dy in (0.0, 1.0):
            px = (tile.x0 + ii + dx).astype(np.float64)
            py = (tile.y0 + jj + dy).astype(np.float64)
            inside &= (pl[:, :, 0] * px[:, None] + pl[:, :, 1] * py[:, None] + pl[:, :, 2] >= 0).all(axis=1)
    full[jj, ii] = inside
    return full


def _hidden_crossings(setup: EdgeSetup, cr: feat.PixelCrossings, tile, maps) -> np.ndarray:
    """Per crossing of *cr* (bool): hidden by its pixel's centre triangle, which covers
    the whole pixel and lies in front of the crossing's piece at both its ends. *maps*:
    the tile's centre triangles and :func:`_full_pixels`."""
    tri_map, full = maps
    hidden = np.zeros(cr.i.size, dtype=bool)
    hit = np.nonzero(full[cr.j - tile.y0, cr.i - tile.x0])[0]
    if not hit.size:
        return hidden
    t = tri_map[cr.j[hit] - tile.y0, cr.i[hit] - tile.x0]
    nc = setup.nearness[t]
    z0 = nc[:, 0] * cr.p0[hit, 0] + nc[:, 1] * cr.p0[hit, 1] + nc[:, 2]
    z1 = nc[:, 0] * cr.p1[hit, 0] + nc[:, 1] * cr.p1[hit, 1] + nc[:, 2]
    e0, e1 = cr.inv0[hit], cr.inv1[hit]
    margin = 1e-9
    hidden[hit] = (z0 > e0 + margin * np.abs(e0)) & (z1 > e1 + margin * np.abs(e1))
    return hidden


@dataclass(frozen=True)
class EdgeContext:
    """Per-render settings the edge pass needs (see :func:`edge_samples`).

    Attributes
    ----------
    scene : Scene.
    textures : dict material index -> Texture or None, per visible textured material the
        texture filtered in its filter space (:func:`parasat.texel.filter_texture`);
        None for UDIM images (read through :func:`parasat.texel.surface_rgba`).
    rules : dict material index -> {"filter", "bilinear"}, the magnification rule.
    method : str; filter_options : dict, the render's filter and its options.
    tolerance : float or None, the accuracy knob.
    max_footprint : float, the Jacobian clamp (UV units per pixel).
    holdout : ndarray (M + 1,) bool, per mesh (:func:`parasat.plan.mesh_holdout`).
    merge_surfaces : bool, colour the fragments of one smooth surface in a cell as one
        (:func:`surface_units`).
    """

    scene: object
    textures: dict
    rules: dict
    method: str
    filter_options: dict
    tolerance: Optional[float]
    max_footprint: float
    holdout: np.ndarray
    merge_surfaces: bool = False
    #: material indices of float images read by Cycles' Linear lookup (rule "bilinear"):
    #: their minified fragments average the bilinear interpolation, not the texels.
    linear_images: frozenset = frozenset()


@dataclass
class EdgeSamples:
    """A tile's edge pixels and the surface samples (units of visible fragments) that
    colour them (see :func:`edge_samples`).

    Attributes
    ----------
    i, j : ndarray (P,) int, image column and row of each edge pixel.
    reasons : ndarray (P,) uint8, bit masks of the feature kinds crossing each pixel
        (bit k = :data:`parasat.features.KINDS` [k]).
    covered : ndarray (P,), the area of each pixel that surfaces cover (square pixels;
        stacks deeper than the resolution's order may add up to more than 1).
    samples : parasat.shading.ShadingSamples (U rows), the units: triangle, shading
        point, texture point, material and texture colour (premultiplied; rows of
        untextured materials are for the base-colour rule).
    weight : ndarray (U,), each unit's visible area (square pixels).
    pixel : ndarray (U,) int, the edge pixel (index into i, j) of each unit.
    held : ndarray (U,) bool, units of holdout meshes (a hole: RGBA 0, no material).
    """

    i: np.ndarray
    j: np.ndarray
    reasons: np.ndarray
    covered: np.ndarray
    samples: ShadingSamples
    weight: np.ndarray
    pixel: np.ndarray
    held: np.ndarray


@dataclass
class Units:
    """What the edge pass colours: each visible fragment alone, or (merged) the visible
    fragments of one smooth surface in one cell together.

    Attributes
    ----------
    triangle : (U,) int, the unit's triangle (of a group: its largest fragment's),
        whose map, linearised at (cx, cy), serves the whole unit.
    cell : (U,) int; cx, cy : (U,) a fragment's polygon centroid, a group's visible
        centroid (pixels); shade_x, shade_y : (U,) where the unit is shaded: the
        polygon centroid of its (largest) fragment, inside its triangle.
    area : (U,) visible area, square pixels.
    xs, ys : (U, V) the vertices of the unit's fragment polygons (padded by repeats).
    of_fragment : (F,) int, the unit of each fragment (-1: hidden, in none).
    members : (U,) int, fragments in the unit.
    """

    triangle: np.ndarray
    cell: np.ndarray
    cx: np.ndarray
    cy: np.ndarray
    area: np.ndarray
    xs: np.ndarray
    ys: np.ndarray
    of_fragment: np.ndarray
    members: np.ndarray
    shade_x: np.ndarray
    shade_y: np.ndarray

    def take(self, rows) -> "Units":
        """The units *rows* (of_fragment renumbered, others -1)."""
        pos = np.full(self.triangle.size + 1, -1, dtype=np.int64)
        pos[rows] = np.arange(np.asarray(rows).size)
        return Units(self.triangle[rows], self.cell[rows], self.cx[rows], self.cy[rows], self.area[rows],
                     self.xs[rows], self.ys[rows], pos[self.of_fragment], self.members[rows], self.shade_x[rows],
                     self.shade_y[rows])


def _smooth_components(setup: EdgeSetup, res: cov.Resolution, f, joinable):
    """Component label (f.size,) of fragments *f* (indices into res.fragments): those
    of one cell whose triangles meet across a smooth edge (or are pieces of one
    triangle), both *joinable*, are joined."""
    fr = res.fragments
    label = np.arange(f.size)
    o = np.argsort(fr.cell[f], kind="stable")
    i, j = cov._pairs_within_groups(fr.cell[f][o])
    if not i.size:
        return label
    i, j = o[i], o[j]
    si, sj = setup.surface_id[fr.triangle[f[i]]], setup.surface_id[fr.triangle[f[j]]]
    smooth = np.isin(np.minimum(si, sj) * setup.n_surfaces + np.maximum(si, sj), setup.smooth_keys)
    join = ((si == sj) | smooth) & joinable[i] & joinable[j]
    i, j = i[join], j[join]
    while i.size:  # minimum-label propagation with pointer jumping
        new = label.copy()
        lab = np.minimum(label[i], label[j])
        np.minimum.at(new, i, lab)
        np.minimum.at(new, j, lab)
        new = new[new]
        if np.array_equal(new, label):
            break
        label = new
    return label


def surface_units(setup: EdgeSetup, res: cov.Resolution, live, joinable=None) -> Units:
    """The units of the visible fragments ``live`` (bool (F,)): each fragment alone, or
    where *joinable* (bool (F,), None: nowhere) the fragments of one cell connected
    across smooth edges (:attr:`EdgeSetup.smooth_keys`) as one unit, served by its
    largest fragment's triangle."""
    fr = res.fragments
    f = np.nonzero(live)[0]
    cx, cy, _ = cov.polygon_centroid(fr.xv[f], fr.yv[f])
    of_fragment = np.full(fr.cell.size, -1, dtype=np.int64)
    if joinable is None or f.size < 2 or not joinable[f].any():
        of_fragment[f] = np.arange(f.size)
        return Units(fr.triangle[f], fr.cell[f], cx, cy, res.visible_area[f], fr.xv[f], fr.yv[f], of_fragment,
                     np.ones(f.size, dtype=np.int64), cx, cy)
    label = _smooth_components(setup, res, f, joinable[f])
    _, gid = np.unique(label, return_inverse=True)  # units in order of their first fragment
    gid = gid.reshape(-1)
    n_units = int(gid.max()) + 1
    area = res.visible_area[f]
    order = np.lexsort((-area, gid))
    first = np.ones(order.size, dtype=bool)
    first[1:] = gid[order][1:] != gid[order][:-1]
    rep = order[first]  # largest fragment of each unit (positions in f)
    members = np.bincount(gid, minlength=n_units)
    rank = np.empty(f.size, dtype=np.int64)
    starts = np.flatnonzero(first)
    rank[order] = np.arange(order.size) - np.repeat(starts, np.diff(np.append(starts, order.size)))
    m, v = int(members.max()), fr.xv.shape[1]
    xs = np.repeat(fr.xv[f[rep]][:, None, :], m, axis=1)
    ys = np.repeat(fr.yv[f[rep]][:, None, :], m, axis=1)
    xs[gid, rank] = fr.xv[f]
    ys[gid, rank] = fr.yv[f]
    of_fragment[f] = gid
    # a group's map is linearised at its visible centroid (from the signed pieces)
    pc = res.pieces
    owner = of_fragment[pc.fragment]
    pk = np.nonzero(owner >= 0)[0]
    px, py, _ = cov.polygon_centroid(pc.xv[pk], pc.yv[pk])
    wgt = pc.sign[pk] * pc.area[pk]
    tot = np.bincount(owner[pk], weights=wgt, minlength=n_units)
    safe = np.where(tot > 0, tot, 1.0)
    gx = np.where(tot > 0, np.bincount(owner[pk], weights=wgt * px, minlength=n_units) / safe, cx[rep])
    gy = np.where(tot > 0, np.bincount(owner[pk], weights=wgt * py, minlength=n_units) / safe, cy[rep])
    single = members == 1
    gx[single], gy[single] = cx[rep][single], cy[rep][single]
    return Units(fr.triangle[f[rep]], fr.cell[f[rep]], gx, gy,
                 np.bincount(gid, weights=area, minlength=n_units), xs.reshape(n_units, m * v),
                 ys.reshape(n_units, m * v), of_fragment, members, cx[rep], cy[rep])


def _texture_values(ctx: EdgeContext, geom, res: cov.Resolution, cell_size, tex, mi, units: Units, stats):
    """Texture average over the visible region of each of *units* (all of material mi)."""
    smp = surface_samples(geom, units.triangle, units.cx, units.cy, jacobian="analytic",
                          max_footprint=ctx.max_footprint)
    n = units.triangle.size
    out = np.empty((n, tex.channels))
    rule = ctx.rules.get(mi, "filter")
    jac_tex = smp.jacobian * np.array([tex.width, tex.height], dtype=np.float64)[None, :, None]
    mag = filt.is_magnified(jac_tex) if rule == "bilinear" else np.zeros(n, dtype=bool)
    if mag.any():
        m = np.nonzero(mag)[0]
        out[m] = filt.filter_footprints(tex, smp.uv[m], smp.jacobian[m], "bilinear")
    if mi in ctx.linear_images:
        # Cycles' Linear lookup of a float image: the mean of the box averages over the
        # fragment moved by the offsets that give the bilinear interpolation's average
        acc = np.zeros_like(out)
        for k, shift in enumerate(bilinear_offsets(tex)):
            acc += 0.25 * _minified_values(ctx, res, cell_size, tex, units, replace(smp, uv=smp.uv - shift), mag,
                                           stats if k == 0 else collections.Counter())
        out[~mag] = acc[~mag]
    else:
        out[~mag] = _minified_values(ctx, res, cell_size, tex, units, smp, mag, stats)[~mag]
    return out


def _minified_values(ctx: EdgeContext, res, cell_size, tex, units: Units, smp, mag, stats) -> np.ndarray:
    """The texture average (n, C) over each unit's visible region (see :func:`_texture_values`)
    in the rows that are not magnified (*mag*; those rows are 0)."""
    n = units.triangle.size
    out = np.zeros((n, tex.channels))
    jac_tex = smp.jacobian * np.array([tex.width, tex.height], dtype=np.float64)[None, :, None]
    cheap = _cheap_fragments(ctx, units.cell, units.area, cell_size)
    if ctx.method not in BOX_METHODS:
        cheap[:] = True  # not a box filter: the method itself at each fragment's own footprint
    cheap &= ~mag
    # fragments that nearly fill their screen bounding box: the filter over the box's
    # footprint, wrong on at most (box - visible) area
    bx0, bx1 = cov.column_min_max(units.xs)
    by0, by1 = cov.column_min_max(units.ys)
    box_area = (bx1 - bx0) * (by1 - by0)
    vis = units.area
    boxed = np.zeros(n, dtype=bool)
    if ctx.tolerance is not None:
        boxed = ~mag & ~cheap & (box_area - vis <= EDGE_SHARE * ctx.tolerance * cell_size[units.cell] ** 2)
    if boxed.any():
        b = np.nonzero(boxed)[0]
        off = np.stack([0.5 * (bx0[b] + bx1[b]) - units.cx[b], 0.5 * (by0[b] + by1[b]) - units.cy[b]], axis=1)
        jb = smp.jacobian[b]
        uvb = smp.uv[b] + np.einsum("nij,nj->ni", jb, off)
        jbox = jb * np.stack([bx1[b] - bx0[b], by1[b] - by0[b]], axis=1)[:, None, :]
        out[b] = filt.filter_footprints(tex, uvb, jbox, ctx.method, **ctx.filter_options)
        stats["edge_fragments_boxed"] += int(b.size)
    cheap |= boxed
    if (cheap & ~boxed).any():
        c = np.nonzero(cheap & ~boxed)[0]
        scale = np.sqrt(np.maximum(units.area[c], 0.0))[:, None, None]
        out[c] = filt.filter_footprints(tex, smp.uv[c], smp.jacobian[c] * scale, ctx.method, **ctx.filter_options)
        stats["edge_fragments_cheap"] += int(c.size)
    hidden = vis <= cov.AREA_EPS * cell_size[units.cell] ** 2  # no weight in the pixel
    out[hidden] = 0.0
    exact = np.nonzero(~mag & ~cheap & ~hidden)[0]
    # large footprints: the exact integral costs rows; the filter over the
    # moment-matched footprint of the visible region instead
    if exact.size:
        rx = units.xs[exact] - units.cx[exact][:, None]
        ry = units.ys[exact] - units.cy[exact][:, None]
        jx = jac_tex[exact]
        ux = jx[:, 0, 0, None] * rx + jx[:, 0, 1, None] * ry
        uy = jx[:, 1, 0, None] * rx + jx[:, 1, 1, None] * ry
        span = np.minimum(np.ptp(ux, axis=1), np.ptp(uy, axis=1))
        big = span > EXACT_SPAN_TEXELS
        if big.any():
            m = exact[big]
            out[m] = _moment_footprint_values(ctx, res, tex, units, m, smp)
            stats["edge_fragments_moment"] += int(m.size)
            exact = exact[~big]
    if exact.size:
        out[exact] = _piece_values(ctx, res, tex, units, exact, smp, stats)
    return out


def _cheap_fragments(ctx: EdgeContext, cell, area, cell_size):
    """Fragments (cells *cell*, visible areas *area*) given the filter at their own
    footprint: the smallest of each cell first, while their areas add up to at most
    ``EDGE_SHARE * tolerance`` of the cell (none without a tolerance). Each cell's
    running sum starts from zero in that cell, so the choice does not depend on the
    other cells resolved with it (batches of pixels give the same fragments)."""
    cheap = np.zeros(cell.size, dtype=bool)
    if ctx.tolerance is None or not cell.size:
        return cheap
    o = np.lexsort((area, cell))
    a, c = area[o], cell[o]
    starts = np.flatnonzero(np.r_[True, c[1:] != c[:-1]])
    count = np.diff(np.r_[starts, c.size])
    limit = EDGE_SHARE * ctx.tolerance * cell_size[c[starts]] ** 2
    total = np.zeros(starts.size)
    active = np.arange(starts.size)
    rank = 0
    while active.size:  # rank by rank: areas ascend in a cell, so a cell stops at its first miss
        at = starts[active] + rank
        total[active] += a[at]
        fits = total[active] <= limit[active]
        cheap[o[at[fits]]] = True
        active = active[fits & (count[active] > rank + 1)]
        rank += 1
    return cheap


def _unit_pieces(res, units: Units, rows):
    """The pieces of units *rows*: piece indices and the position in *rows* of each
    piece's unit."""
    pos = np.full(units.triangle.size + 1, -1, dtype=np.int64)
    pos[rows] = np.arange(rows.size)
    owner = pos[units.of_fragment[res.pieces.fragment]]
    pk = np.nonzero(owner >= 0)[0]
    return pk, owner[pk]


def _piece_values(ctx: EdgeContext, res, tex, units: Units, rows, smp, stats):
    """The texture average over the visible region of units *rows* (their samples,
    at their centroids, are ``smp`` rows *rows*): each signed piece mapped to texture
    space by the map linearised there and integrated exactly, area-weighted."""
    size = np.array([tex.width, tex.height], dtype=np.float64)
    jac_tex = smp.jacobian[rows] * size[None, :, None]
    pk, owner = _unit_pieces(res, units, rows)
    rx = res.pieces.xv[pk] - units.cx[rows][owner][:, None]
    ry = res.pieces.yv[pk] - units.cy[rows][owner][:, None]
    jac = jac_tex[owner]
    ux = jac[:, 0, 0, None] * rx + jac[:, 0, 1, None] * ry
    uy = jac[:, 1, 0, None] * rx + jac[:, 1, 1, None] * ry
    centre = reduce_to_period(smp.uv[rows][owner] * size, size, tex.wrap)
    avg = average_polygons(tex, centre[:, 0], centre[:, 1], ux, uy)
    w = (res.pieces.sign[pk] * res.pieces.area[pk])[:, None]
    acc = np.zeros((rows.size, tex.channels))
    np.add.at(acc, owner, w * avg)
    vis = units.area[rows]
    good = vis > 0
    out = np.empty((rows.size, tex.channels))
    out[good] = acc[good] / vis[good, None]
    if (~good).any():
        bad = rows[~good]
        out[~good] = filt.filter_footprints(tex, smp.uv[bad], smp.jacobian[bad], ctx.method, **ctx.filter_options)
    stats["edge_pieces"] += int(pk.size)
    return out


def _moment_footprint_values(ctx, res, tex, units: Units, rows, smp):
    """The filter over the parallelogram with the visible region's centroid and second
    moments (a rectangle along the principal axes, half-axes sqrt(3 lambda)), for
    units *rows* (their samples are ``smp`` rows *rows*)."""
    pieces = res.pieces
    pk, owner = _unit_pieces(res, units, rows)
    ox = units.cx[rows][owner][:, None]
    oy = units.cy[rows][owner][:, None]
    _, mean, second = cov.polygon_moments(pieces.xv[pk] - ox, pieces.yv[pk] - oy)
    w = pieces.sign[pk] * pieces.area[pk]
    tot = np.bincount(owner, weights=w, minlength=rows.size)
    safe = np.where(tot > 0, tot, 1.0)
    m1 = np.stack([np.bincount(owner, weights=w * mean[:, k], minlength=rows.size) for k in range(2)], 1) / safe[:, None]
    raw = second + mean[:, :, None] * mean[:, None, :]
    m2 = np.stack([np.stack([np.bincount(owner, weights=w * raw[:, a, b], minlength=rows.size) for b in range(2)], 1)
                   for a in range(2)], 1) / safe[:, None, None]
    cv = m2 - m1[:, :, None] * m1[:, None, :]
    lam, vec = np.linalg.eigh(cv)
    half = np.sqrt(3.0 * np.maximum(lam, 0.0))  # (n, 2)
    axes = vec * (2.0 * half)[:, None, :]  # columns: full edge vectors of the rectangle, pixels
    jac = smp.jacobian[rows]
    uv = smp.uv[rows] + np.einsum("nij,nj->ni", jac, m1)
    return filt.filter_footprints(tex, uv, jac @ axes, ctx.method, **ctx.filter_options)




def _deep_samples(ctx: EdgeContext) -> int:
    """Points per side in the cells resolved by sampling: :data:`DEEP_SAMPLES_COARSE`
    where the fragments are merged (loose tolerances), else the default."""
    return DEEP_SAMPLES_COARSE if ctx.merge_surfaces else cov.DEEP_SAMPLES


def _split_counts_of_pixels(ctx: EdgeContext, geom, res, npix: int):
    """Sub-cells per side (npix,) of each whole edge pixel: the largest split count of
    its textured fragments, each weighted by its visible share (1 without a tolerance
    or for orthographic views)."""
    nsplit = np.ones(npix, dtype=np.int64)
    if not geom.ortho and ctx.tolerance is not None and res.fragments.cell.size:
        textured = np.isin(geom.material[res.fragments.triangle], list(ctx.textures.keys()))
        if textured.any():
            cx, cy, _ = cov.polygon_centroid(res.fragments.xv, res.fragments.yv)
            # a fragment's share of the pixel's error is its area times its non-linearity
            nl = sub.nonlinearity(geom.coef[res.fragments.triangle, Q_W], cx, cy) * res.visible_area
            ns = np.where(textured, sub.split_counts(nl, ctx.tolerance), 1)
            np.maximum.at(nsplit, res.fragments.cell, ns)
    return nsplit


def _sub_cells(pi, pj, nsplit):
    """Cells of the edge pixels (pi, pj) split n x n by *nsplit*: corner x0, y0, size
    and owning pixel index of each cell (unsplit pixels first)."""
    keep = nsplit == 1
    x0s, y0s = [pi[keep].astype(np.float64)], [pj[keep].astype(np.float64)]
    sizes, owners = [np.ones(int(keep.sum()))], [np.nonzero(keep)[0]]
    for n in np.unique(nsplit[nsplit > 1]):
        p = np.nonzero(nsplit == n)[0]
        g = np.arange(n) / n
        ox, oy = np.meshgrid(g, g, indexing="xy")
        x0s.append((pi[p, None] + ox.ravel()[None, :]).ravel())
        y0s.append((pj[p, None] + oy.ravel()[None, :]).ravel())
        sizes.append(np.full(p.size * n * n, 1.0 / n))
        owners.append(np.repeat(p, n * n))
    return np.concatenate(x0s), np.concatenate(y0s), np.concatenate(sizes), np.concatenate(owners)


def _edge_cells(setup: EdgeSetup, ctx: EdgeContext, pi, pj, pairs, stats):
    """Resolve the edge pixels (pi, pj) of a tile into visible fragments: whole pixels
    first, then, where perspective needs it, again as n x n sub-cells (the same cells
    for every method, so coverage never depends on the filter). *pairs*: the candidate
    (pixel index, triangle) pairs of the whole pixels, sorted by pixel.

    Returns
    -------
    res : coverage.Resolution of the cells; cell_pixel : (C,) owning pixel index of
    each cell; cell_size : (C,) cell side in pixels.
    """
    geom = setup.geometry
    npix = pi.size
    cells = (pi.astype(np.float64), pj.astype(np.float64), np.ones(npix))
    res = cov.resolve_pairs(pairs[0], pairs[1], cells, setup.planes, setup.nearness, _deep_samples(ctx),
                            setup.geometry.screen)
    nsplit = _split_counts_of_pixels(ctx, geom, res, npix)
    if not (nsplit > 1).any():
        return res, np.arange(npix), np.ones(npix)
    cx0, cy0, cell_size, cell_pixel = _sub_cells(pi, pj, nsplit)
    stats["pixels_split_edge"] += int((nsplit > 1).sum())
    stats["subpixels_edge"] += int((nsplit[nsplit > 1] ** 2).sum())
    # the unsplit pixels (the first cells) keep their whole-pixel resolution; only the
    # sub-cells are resolved, their candidates the triangles meeting their pixel (a deep
    # pixel's resolution holds only its visible fragments)
    keep = nsplit == 1
    split = nsplit[pairs[0]] > 1
    meet = np.nonzero(split)[0]
    meet = meet[cov.square_meets_triangle(pairs[0][meet], pairs[1][meet], *cells, setup.planes)]
    k = int(keep.sum())
    sub_pixel = cell_pixel[k:]
    first_cell = np.zeros(npix + 1, dtype=np.int64)
    order = np.argsort(sub_pixel, kind="stable")
    counts = np.bincount(sub_pixel, minlength=npix)
    first_cell[1:] = np.cumsum(counts)
    sub_res = _resolve_sub_cells(setup, ctx, (pairs[0][meet], pairs[1][meet]), counts, first_cell, order,
                                 (cx0[k:], cy0[k:], cell_size[k:]))
    return cov.concat_resolutions(cov.take_cells(res, keep), sub_res, k), cell_pixel, cell_size


def _resolve_sub_cells(setup: EdgeSetup, ctx: EdgeContext, candidates, counts, first_cell, order, cells):
    """Resolve the sub-cells *cells* (x0, y0, size, numbered as the sub-cells of
    :func:`_edge_cells`), each against the *candidates* (pixel index, triangle) (P,)
    of its pixel, sorted by pixel: the triangles meeting the whole pixel. Pixel p's
    sub-cells are ``order[first_cell[p]:first_cell[p + 1]]`` (``counts[p]`` of them).
    Whole pixels are taken in batches of at most :data:`parasat.coverage.PAIRS_PER_BATCH`
    (sub-cell, triangle) pairs, so the clipping's memory is bounded; the fragments keep
    the order of one pass over all pairs."""
    sx0, sy0, ssize = cells
    fp, ftri = candidates
    if fp.size > 1 and (np.diff(fp) < 0).any():
        raise RuntimeError("internal: the sub-cells' candidate pairs are not in pixel order")
    pairs_per_pixel = counts * np.bincount(fp, minlength=counts.size)
    parts, first = [], 0
    for last in cov._batch_ends(pairs_per_pixel, cov.PAIRS_PER_BATCH):
        f0, f1 = np.searchsorted(fp, [first, last])
        first = last
        if f0 == f1:
            continue
        fb = fp[f0:f1]
        nper = counts[fb]
        total = int(nper.sum())
        if total == 0:
            continue
        starts = np.cumsum(nper) - nper
        pair_cell = order[np.repeat(first_cell[fb], nper) + (np.arange(total) - np.repeat(starts, nper))]
        pair_tri = np.repeat(ftri[f0:f1], nper)
        pair_cell, pair_tri = _box_overlap(setup, pair_cell, pair_tri, cells)
        parts.append(cov.resolve_fragment_pairs(pair_cell, pair_tri, cells, setup.planes, setup.nearness,
                                                _deep_samples(ctx), setup.geometry.screen))
    if not parts:  # no pairs: an empty resolution
        none = np.zeros(0, dtype=np.int64)
        return cov.resolve_fragment_pairs(none, none, cells, setup.planes, setup.nearness, _deep_samples(ctx))
    return cov.join_resolutions(parts, [0] * len(parts))


def _box_overlap(setup: EdgeSetup, cell, tri, cells):
    """The (cell, triangle) pairs whose cell square and triangle bounding box overlap
    (strictly, as :func:`parasat.coverage.candidate_pairs` pairs them), in order."""
    x0, y0, size = (a[cell] for a in cells)
    lo, hi = setup.box_lo, setup.box_hi
    if lo is None:
        lo, hi = cov.column_min_max(setup.geometry.screen)
    lo, hi = lo[tri], hi[tri]
    ok = (lo[:, 0] < x0 + size) & (hi[:, 0] > x0) & (lo[:, 1] < y0 + size) & (hi[:, 1] > y0)
    return cell[ok], tri[ok]


def edge_samples(setup: EdgeSetup, ctx: EdgeContext, tile, tri_map, stats, crossings=None) -> EdgeSamples:
    """The visible fragments of the tile's edge pixels, as surface samples.

    Parameters
    ----------
    setup : EdgeSetup; ctx : EdgeContext; tile : parasat.raster.Tile
    tri_map : ndarray (ny, nx), centre triangle per pixel of the tile (-1: none).
    stats : dict, updated in place (``edge_*`` keys, ``pixels_split_edge``).
    crossings : PixelCrossings or None, :func:`visible_crossings` if already known.

    Returns
    -------
    EdgeSamples
        Whole pixels are resolved in batches of at most
        :data:`parasat.coverage.PAIRS_PER_BATCH` candidate (pixel, triangle) pairs
        (pixels are independent); the units keep the order of one pass.
    """
    cr = visible_crossings(setup, tile, tri_map) if crossings is None else crossings
    if cr.i.size == 0:
        return _no_edge_samples()
    w = setup.geometry.width
    flat = cr.j * w + cr.i
    pix, inv = np.unique(flat, return_inverse=True)
    reasons = np.zeros(pix.size, dtype=np.uint8)
    np.bitwise_or.at(reasons, inv.reshape(-1), (1 << cr.kind).astype(np.uint8))
    pi, pj = pix % w, pix // w
    geom = setup.geometry
    lo, hi = setup.box_lo, setup.box_hi
    if lo is None:
        lo, hi = cov.column_min_max(geom.screen)
    cell, tri = cov.candidate_pairs(pi.astype(np.float64), pj.astype(np.float64), np.ones(pix.size), lo, hi,
                                    setup.candidate_bins[tile.index])
    covered = np.zeros(pix.size)
    parts, first = [], 0
    for last in cov._batch_ends(np.bincount(cell, minlength=pix.size), cov.PAIRS_PER_BATCH):
        p0, p1 = np.searchsorted(cell, [first, last])
        part, covered[first:last] = _batch_samples(setup, ctx, pi[first:last], pj[first:last],
                                                   (cell[p0:p1] - first, tri[p0:p1]), stats)
        part["pixel"] += first
        parts.append(part)
        first = last
    cat = {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}
    samples = ShadingSamples(triangle=cat["triangle"], x=cat["x"], y=cat["y"], material=cat["material"],
                             rgba=cat["rgba"], textured=cat["textured"], cx=cat["cx"], cy=cat["cy"], area=cat["weight"])
    return EdgeSamples(i=pi, j=pj, reasons=reasons, covered=covered, samples=samples, weight=cat["weight"],
                       pixel=cat["pixel"], held=cat["held"])


def _no_edge_samples() -> EdgeSamples:
    none_i, none_f = np.zeros(0, dtype=np.int64), np.zeros(0)
    samples = ShadingSamples(triangle=none_i, x=none_f, y=none_f, material=none_i, rgba=np.zeros((0, 4)),
                             textured=np.zeros(0, dtype=bool), cx=none_f, cy=none_f)
    return EdgeSamples(i=none_i, j=none_i, reasons=np.zeros(0, dtype=np.uint8), covered=none_f, samples=samples,
                       weight=none_f, pixel=none_i, held=np.zeros(0, dtype=bool))


def shading_points(setup: EdgeSetup, res: cov.Resolution, units: Units):
    """Where each unit is shaded (x, y) (U,), pixels: the centroid of its visible region
    (from the signed pieces) where that lies inside the unit's triangle, else its
    (largest) fragment's polygon centroid. A fragment partly hidden by a nearer surface
    is lit where it is seen: shadow rays from the hidden part would start under the
    surface that hides it (a cube standing on the ground darkened the ground in front of
    it, measured against Cycles under an area light)."""
    pc = res.pieces
    owner = units.of_fragment[pc.fragment]
    pk = np.nonzero(owner >= 0)[0]
    n = units.triangle.size
    px, py, _ = cov.polygon_centroid(pc.xv[pk], pc.yv[pk])
    w = pc.sign[pk] * pc.area[pk]
    tot = np.bincount(owner[pk], weights=w, minlength=n)
    good = tot > VISIBLE_EPS
    safe = np.where(good, tot, 1.0)
    vx = np.where(good, np.bincount(owner[pk], weights=w * px, minlength=n) / safe, units.shade_x)
    vy = np.where(good, np.bincount(owner[pk], weights=w * py, minlength=n) / safe, units.shade_y)
    planes = setup.planes[units.triangle]  # (U, 3, 3) inward edge planes
    inside = (planes[:, :, 0] * vx[:, None] + planes[:, :, 1] * vy[:, None] + planes[:, :, 2] >= 0).all(axis=1)
    return np.where(inside, vx, units.shade_x), np.where(inside, vy, units.shade_y)


def _unit_texture_rgba(ctx: EdgeContext, geom, res, cell_size, units: Units, mats, held, stats):
    """Texture colour (U, 4), premultiplied, of the textured units (rows of untextured
    materials and holdouts stay 0), and the textured mask (U,)."""
    nu = units.triangle.size
    rgba = np.zeros((nu, 4))
    textured = np.zeros(nu, dtype=bool)
    for mi in np.unique(mats[~held]):
        if mi not in ctx.textures:
            continue
        usel = np.nonzero(mats == mi)[0]
        textured[usel] = True
        mine = units.take(usel)
        material = ctx.scene.materials[mi]
        if ctx.textures[mi] is None:
            # no single filter texture (UDIM tiles): the texel step at the unit's
            # own footprint (its centroid, scaled to its visible area)
            smp = surface_samples(geom, mine.triangle, mine.cx, mine.cy, jacobian="analytic",
                                  max_footprint=ctx.max_footprint)
            scale = np.sqrt(np.maximum(mine.area, 0.0))[:, None, None]
            rgba[usel] = surface_rgba(material, smp.uv, smp.jacobian * scale, None, method=ctx.method,
                                      options=ctx.filter_options, magnification=ctx.rules.get(mi, "filter"))
            stats["edge_fragments_cheap"] += int(usel.size)
        else:
            tex = ctx.textures[mi]
            vals = _texture_values(ctx, geom, res, cell_size, tex, mi, mine, stats)
            rgba[usel] = filtered_rgba(vals, tex, material.texture_alpha)
    return rgba, textured


def _batch_samples(setup: EdgeSetup, ctx: EdgeContext, pi, pj, pairs, stats):
    """The units of the edge pixels (pi, pj) (see :func:`edge_samples`; *pairs*: their
    candidate pairs, see :func:`_edge_cells`) as sample columns (dict of arrays, the
    ``pixel`` column indexing pi), and the covered area (n,) of each pixel."""
    geom = setup.geometry
    res, cell_pixel, cell_size = _edge_cells(setup, ctx, pi, pj, pairs, stats)
    fr = res.fragments
    nf = fr.cell.size
    stats["edge_cells"] += int(cell_size.size)
    stats["edge_fragments"] += int(nf)
    stats["edge_occluded_pairs"] += int(res.occluded_pairs)
    stats["edge_deep_cells"] += int(res.deep_cells)
    covered = np.zeros(pi.size)
    if not nf:
        empty = _no_edge_samples()
        return {"triangle": empty.samples.triangle, "x": empty.samples.x, "y": empty.samples.y,
                "cx": empty.samples.cx, "cy": empty.samples.cy, "material": empty.samples.material,
                "rgba": empty.samples.rgba, "textured": empty.samples.textured, "weight": empty.weight,
                "pixel": empty.pixel, "held": empty.held}, covered
    # a holdout fragment is a hole (its material is not used: it may not exist);
    # fragments hidden by nearer ones are neither filtered nor shaded: their visible
    # area is 0 up to the rounding of the signed inclusion-exclusion sums (below
    # VISIBLE_EPS of the cell; such residues are often back faces behind a silhouette)
    held_f = ctx.holdout[geom.mesh[fr.triangle]]
    live = res.visible_area > VISIBLE_EPS * cell_size[fr.cell] ** 2
    units = surface_units(setup, res, live, ~held_f if ctx.merge_surfaces else None)
    stats["edge_units"] += int(units.triangle.size)
    held = ctx.holdout[geom.mesh[units.triangle]]
    mats = np.where(held, -1, geom.material[units.triangle])
    rgba, textured = _unit_texture_rgba(ctx, geom, res, cell_size, units, mats, held, stats)
    stats["edge_fragments_shaded"] += int((~held).sum())
    owner = cell_pixel[units.cell]
    np.add.at(covered, owner, units.area)
    sx, sy = shading_points(setup, res, units)
    return {"triangle": units.triangle, "x": sx, "y": sy, "cx": units.cx, "cy": units.cy,
            "material": mats, "rgba": rgba, "textured": textured, "weight": units.area, "pixel": owner,
            "held": held}, covered
