"""The Blender-free renderer: scene -> RGBA image, following a :class:`~parasat.plan.RenderPlan`.

Per tile (see :mod:`parasat.raster`): z-buffered coverage, perspective-correct UVs and
the UV Jacobian at each covered pixel, then per visible material the texture average
over the pixel footprint via :func:`parasat.filter_footprints` (or the exact average
over the true preimage quad via :func:`parasat.filter_quads` with
``jacobian="quad"``), shading (EMISSION or Lambert DIFFUSE) and alpha, and the world
colour where no surface covers the pixel.

Shading
-------
* EMISSION: pixel = surface colour x ``emission_strength`` (the texture value is the
  pixel value).
* DIFFUSE: pixel = albedo / pi x sum of irradiances (Lambert, two-sided, no
  shadows), in Blender's power units: SUN ``power`` is irradiance in
  W/m^2 (E = power cos(theta)); normals are the mesh's per-corner normals
  interpolated (smooth shading) or the flat triangle normal; POINT and SPOT ``power`` is watts, radiant intensity
  power / (4 pi) W/sr (E = power cos(theta) / (4 pi r^2)); SPOT multiplies by
  Blender's cone falloff ``smoothstep((cos a - cos(size/2)) / ((1 - cos(size/2)) blend))``.
  Sun and point conventions were checked against Cycles (bpy 4.5, no bounces):
  a 3 W/m^2 sun over white gives 0.9549 (3/pi), a 100 W point light 2 m above gives
  the 1/(4 pi^2 r^2) falloff averaged over the view; a 100 W spot (60 degrees, blend
  0.5) matches the Cycles profile to 0.004 inside the cone and within Cycles' own
  pixel-filter blur across the blend edge (0.449 against 0.417 at the steepest pixel).
* Colour: texture channels 1 -> grey, 2 -> grey + alpha, 3 -> RGB, 4+ -> RGBA;
  8/16-bit textures are divided by their integer maximum; untextured materials use
  ``base_color``. Surface alpha = texture alpha x material alpha.
* Opaque film: output RGB = alpha-composite of the surface over the world colour,
  A = 1. Transparent film (``scene.film_transparent``): premultiplied RGB, A = alpha,
  uncovered pixels (0, 0, 0, 0).
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Callable, Optional

import numpy as np

from . import filters as filt
from . import fragments, subpixel
from .errors import ParasatError
from .plan import DEFAULT_TOLERANCE, METHOD_OPTIONS, RenderPlan, integer_scale, make_plan
from .raster import (DEFAULT_CHUNK_ELEMENTS, MAX_FOOTPRINT_UV, bin_triangles, make_tiles, rasterize_tile,
                     shading_points, surface_samples)
from .scene import Scene


class RenderCancelled(ParasatError):
    """Raised by :func:`render` when ``should_cancel()`` returned True between tiles."""


@dataclass
class RenderResult:
    """A finished render.

    Attributes
    ----------
    image : ndarray float32 (resolution_y, resolution_x, 4)
        Linear RGBA, row 0 = bottom.
    plan : RenderPlan
    seconds : float, wall-clock time of :func:`render` including planning.
    stats : dict
        What actually ran: ``stages_run`` (list), ``tables_built`` (list of
        ``"texture:table"``, built during this render), ``tables_existing`` (tables the
        visible textures already had before this render; reused if the method needs them), ``pixels``, ``pixels_covered``, ``pixels_filtered``
        (footprints sent to the filter or quad integrator), ``pixels_magnified``
        (footprints within one texel), ``pixels_bilinear`` (magnified pixels given
        bilinear), ``pixels_clamped`` (Jacobian clamped), ``pixels_jacobian_fallback``,
        ``pixels_lit``, ``pixels_alpha``, ``jacobian_evaluations`` ("per-pixel" or
        "per-triangle"), ``per_pixel_linearisation`` (bool), ``tiles``,
        ``triangle_tile_pairs``, ``seconds_by_stage``.
    """

    image: np.ndarray
    plan: RenderPlan
    seconds: float
    stats: dict = field(default_factory=dict)


def _texel_colour(values, tex):
    """Filtered texture values (n, C) -> RGBA (n, 4) in [0, 1] units."""
    v = values * integer_scale(tex)
    n, c = v.shape
    out = np.ones((n, 4))
    if c == 1:
        out[:, :3] = v[:, :1]
    elif c == 2:
        out[:, :3] = v[:, :1]
        out[:, 3] = v[:, 1]
    else:
        out[:, :3] = v[:, :3]
        if c >= 4:
            out[:, 3] = v[:, 3]
    return out


def _smoothstep(x):
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


def irradiance(scene: Scene, points_world, normals_world) -> np.ndarray:
    """Irradiance (W/m^2 per colour channel) from the scene's lights, no shadows.

    Parameters
    ----------
    scene : Scene
    points_world : (n, 3) surface points, world units.
    normals_world : (n, 3) unit normals facing the viewer.

    Returns
    -------
    ndarray (n, 3)
    """
    e = np.zeros((points_world.shape[0], 3))
    for light in scene.lights:
        m = light.matrix_world
        if light.type == "SUN":
            to_l = m[:3, 2] / np.linalg.norm(m[:3, 2])
            cos = np.maximum(normals_world @ to_l, 0.0)
            e += light.power * cos[:, None] * light.color[None, :]
            continue
        d = m[:3, 3][None, :] - points_world
        r2 = np.maximum((d * d).sum(axis=1), 1e-12)
        dn = d / np.sqrt(r2)[:, None]
        cos = np.maximum((normals_world * dn).sum(axis=1), 0.0)
        val = light.power / (4.0 * np.pi * r2) * cos
        if light.type == "SPOT":
            axis = -m[:3, 2] / np.linalg.norm(m[:3, 2])
            cos_a = -(dn @ axis)
            cos_half = np.cos(light.spot_size / 2.0)
            smooth = (1.0 - cos_half) * light.spot_blend
            if smooth > 0:
                fall = _smoothstep((cos_a - cos_half) / smooth)
            else:
                fall = (cos_a > cos_half).astype(np.float64)
            val = val * np.where(cos_a > cos_half, fall, 0.0)
        e += val[:, None] * light.color[None, :]
    return e


def render(scene: Scene, method: str = "msat", *, subdivisions=None, k=None, tolerance=DEFAULT_TOLERANCE,
           edges: bool = True, split: bool = True, jacobian: str = "analytic",
           central_step: float = 0.5, magnification: Optional[str] = None, tile_size: int = 64,
           progress: Optional[Callable[[float], None]] = None, should_cancel: Optional[Callable[[], bool]] = None,
           max_footprint: float = MAX_FOOTPRINT_UV, plan: Optional[RenderPlan] = None,
           chunk_elements: int = DEFAULT_CHUNK_ELEMENTS) -> RenderResult:
    """Render *scene* with texture filter *method*.

    Parameters
    ----------
    scene : Scene
    method : str
        Filter method, one of :data:`parasat.filters.METHODS`.
    subdivisions : (int, int) or None
        msat's (I, J) subdivision counts (passed to the filter as ``subdivisions``).
    k : float or None
        msat's area-ratio threshold (passed as ``k``).
    tolerance : float or None
        The accuracy knob (fraction of the texture's value range, default
        :data:`parasat.plan.DEFAULT_TOLERANCE`): msat's error-bounded staircase, the
        perspective subdivision and the cheap share of edge cells (see
        :func:`parasat.plan.make_plan`). None: msat's two-level rule, no subdivision.
    edges : bool
        Resolve pixels crossed by feature edges exactly (:mod:`parasat.fragments`).
    split : bool
        Split pixels where perspective makes one footprint inaccurate
        (:mod:`parasat.subpixel`).
    jacobian : {"analytic", "central", "quad"}
        How footprints are linearised (see :func:`parasat.raster.surface_samples`);
        ``"quad"`` filters the exact projective preimage quad of each pixel with
        :func:`parasat.filter_quads` instead of the parallelogram.
    central_step : float
        Central-difference step d in pixels (``jacobian="central"``).
    magnification : {None, "filter", "bilinear"}
        None: per material (Closest -> filter, Linear -> bilinear); else forced.
    tile_size : int
        Tile side in pixels (bounds memory).
    progress : callable(float) or None
        Called after each tile with the fraction done in (0, 1].
    should_cancel : callable() -> bool or None
        Checked before each tile; True raises :class:`RenderCancelled`.
    max_footprint : float
        Clamp of each Jacobian entry, UV units per pixel (see :mod:`parasat.raster`).
    plan : RenderPlan or None
        A plan from :func:`parasat.plan.make_plan` with the same settings, to reuse
        its prepared geometry; made here when None.
    chunk_elements : int
        (triangle, pixel) pairs evaluated at once while rasterising.

    Returns
    -------
    RenderResult

    Raises
    ------
    SceneError
        If the scene is invalid.
    ValueError
        On bad options.
    RenderCancelled
        If ``should_cancel()`` returned True.
    """
    t_start = time.perf_counter()
    if plan is None:
        plan = make_plan(scene, method, subdivisions=subdivisions, k=k, tolerance=tolerance, jacobian=jacobian,
                         central_step=central_step, magnification=magnification, tile_size=tile_size,
                         max_footprint=max_footprint, edges=edges, split=split)
    else:
        mismatch = [name for name, a, b in (("method", method, plan.method), ("jacobian", jacobian, plan.jacobian),
                                            ("tile_size", tile_size, plan.options["tile_size"]))
                    if a != b]
        if mismatch or plan.geometry is None:
            raise ValueError(f"the plan passed to render() was made with different settings "
                             f"({', '.join(mismatch) or 'no geometry'}); make it with the same arguments")
    geom = plan.geometry
    cam = scene.camera
    if plan.options.get("central_step") is not None:
        central_step = plan.options["central_step"]
    width, height = geom.width, geom.height
    transparent = plan.film_transparent
    world = np.append(scene.world_color, 1.0)
    image = np.zeros((height, width, 4), dtype=np.float32)
    if not transparent:
        image[:] = world.astype(np.float32)
    opts = {name: plan.options.get(name) for name in ("subdivisions", "k") if plan.options.get(name) is not None}
    tol = plan.options.get("tolerance")
    if tol is not None and plan.method in METHOD_OPTIONS["tolerance"]:
        opts["tolerance"] = tol
    split_tolerance = tol if plan.options.get("split") else None
    mat_info = {m["index"]: m for m in plan.materials}
    textures = {i: scene.materials[i].image.texture for i in mat_info if scene.materials[i].image is not None}
    built_before = {id(t): len(t.tables_built) for t in textures.values()}
    existing = [f"{t.name}:{n}" for t in {id(t): t for t in textures.values()}.values() for n in t.tables_built]
    stats = {"pixels": width * height, "pixels_covered": 0, "pixels_filtered": 0, "pixels_magnified": 0,
             "pixels_bilinear": 0, "pixels_clamped": 0, "pixels_jacobian_fallback": 0, "pixels_lit": 0,
             "pixels_alpha": 0, "pixels_constant": 0, "jacobian_evaluations": None,
             "per_pixel_linearisation": False, "tiles": 0, "triangle_tile_pairs": 0, "pixels_split": 0,
             "subpixels": 0}
    edge_setup = plan.edge_setup if plan.options.get("edges") else None
    edge_ctx = None
    if edge_setup is not None:
        stats.update({"edge_pixels": 0, "edge_pixels_by_reason": {k_: 0 for k_ in EDGE_REASONS}, "edge_cells": 0,
                      "edge_fragments": 0, "edge_pieces": 0, "edge_fragments_cheap": 0, "edge_fragments_boxed": 0,
                      "edge_fragments_moment": 0,
                      "edge_occluded_pairs": 0,
                      "edge_deep_cells": 0, "pixels_split_edge": 0, "subpixels_edge": 0})
        edge_ctx = fragments.EdgeContext(
            scene=scene, textures=textures, rules={i: m.get("magnification", "filter") for i, m in mat_info.items()},
            method=plan.method, filter_options=opts, tolerance=tol, max_footprint=plan.options["max_footprint"],
            world=world, transparent=transparent, texel_colour=_texel_colour,
            surface_colour=lambda t_, x_, y_, c_: _surface_colour(scene, plan, edge_setup.geometry, t_, x_, y_, c_,
                                                                  None, None, c2w, cam_pos, view_axis),
            holdout=np.array([bool(getattr(m_, "holdout", False)) for m_ in scene.meshes] + [False]))
    ran = {"geometry"}
    timing = {"rasterise": 0.0, "linearise": 0.0, "filter": 0.0, "shade": 0.0}
    if edge_setup is not None:
        timing["edges"] = 0.0
    tile_size = plan.options["tile_size"]
    tiles = make_tiles(width, height, tile_size)
    bins = bin_triangles(geom, tile_size)
    c2w = np.asarray(cam.matrix_world, dtype=np.float64)
    cam_pos = c2w[:3, 3]
    view_axis = -c2w[:3, 2] / np.linalg.norm(c2w[:3, 2])
    mf = plan.options["max_footprint"]
    for n_done, tile in enumerate(tiles):
        if should_cancel is not None and should_cancel():
            raise RenderCancelled(f"render cancelled after {n_done} of {len(tiles)} tiles")
        tris = bins[tile.index]
        stats["tiles"] += 1
        tri_map = None
        crossings = None
        if tris.size:
            stats["triangle_tile_pairs"] += int(tris.size)
            t0 = time.perf_counter()
            tri_map, _depth = rasterize_tile(geom, tile, tris, chunk_elements)
            ran.add("rasterise")
            jj, ii = np.nonzero(tri_map >= 0)
            t1 = time.perf_counter()
            timing["rasterise"] += t1 - t0
            if jj.size:
                skip = None
                if edge_setup is not None:
                    crossings = fragments.visible_crossings(edge_setup, tile, tri_map)
                    skip = np.zeros(tri_map.shape, dtype=bool)
                    skip[crossings.j - tile.y0, crossings.i - tile.x0] = True
                    skip = skip[jj, ii]
                _shade_tile(scene, plan, geom, tile, tri_map[jj, ii], ii, jj, image, stats, ran, timing, textures,
                            mat_info, opts, mf, cam_pos, view_axis, world, transparent, c2w, jacobian=plan.jacobian,
                            central_step=central_step, split_tolerance=split_tolerance, skip_split=skip)
        if edge_setup is not None and edge_setup.tile_start[tile.index + 1] > edge_setup.tile_start[tile.index]:
            t0 = time.perf_counter()
            if tri_map is None:
                tri_map = np.full((tile.y1 - tile.y0, tile.x1 - tile.x0), -1, dtype=np.int64)
            ei, ej, ergba, reasons = fragments.shade_edge_pixels(edge_setup, edge_ctx, tile, tri_map, tris, stats,
                                                                 crossings=crossings)
            if ei.size:
                ran.add("edges")
                image[ej, ei] = ergba.astype(np.float32)
                _count_edge_reasons(stats, reasons)
            timing["edges"] += time.perf_counter() - t0
        if progress is not None:
            progress((n_done + 1) / len(tiles))
    stats["pixels_world"] = stats["pixels"] - stats["pixels_covered"]
    if stats["pixels_world"]:
        ran.add("world")
    tables_built = []
    for i, tex in textures.items():
        if id(tex) in built_before:
            new = tex.tables_built[built_before.pop(id(tex)):]
            tables_built.extend(f"{tex.name}:{n}" for n in new)
    stats["tables_built"] = tables_built
    stats["tables_existing"] = existing
    stats["stages_run"] = [s for s in ("geometry", "rasterise", "linearise", "filter", "constant", "lighting",
                                       "alpha", "edges", "world") if s in ran]
    stats["seconds_by_stage"] = {k_: round(v, 6) for k_, v in timing.items()}
    seconds = time.perf_counter() - t_start
    return RenderResult(image=image, plan=plan, seconds=seconds, stats=stats)


#: Reasons an edge pixel is resolved exactly, as counted in ``RenderResult.stats``.
EDGE_REASONS = ("silhouette", "occlusion", "near-clip", "material", "seam", "crease")


def _count_edge_reasons(stats, reasons):
    """Add the tile's edge pixels to the stats: outline pixels where the world shows
    count as silhouette, the others as occlusion (a surface in front of another)."""
    stats["edge_pixels"] += int(reasons.size)
    by = stats["edge_pixels_by_reason"]
    outline = (reasons & 1) > 0
    world_seen = (reasons & 128) > 0
    by["silhouette"] += int((outline & world_seen).sum())
    by["occlusion"] += int((outline & ~world_seen).sum())
    for bit, name in ((1, "near-clip"), (2, "material"), (3, "seam"), (4, "crease")):
        by[name] += int(((reasons >> bit) & 1).sum())


def _shade_tile(scene, plan, geom, tile, tri, ii, jj, image, stats, ran, timing, textures, mat_info, opts, mf,
                cam_pos, view_axis, world, transparent, c2w, *, jacobian, central_step, split_tolerance=None,
                skip_split=None):
    """Colour the covered pixels (ii, jj are tile-local column/row indices) of one tile."""
    x = tile.x0 + ii + 0.5
    y = tile.y0 + jj + 0.5
    n = tri.size
    stats["pixels_covered"] += n
    mats = geom.material[tri]
    rgba = np.zeros((n, 4))
    textured_px = np.isin(mats, list(textures.keys()))
    if textured_px.any():
        t0 = time.perf_counter()
        sel = np.nonzero(textured_px)[0]
        smp = surface_samples(geom, tri[sel], x[sel], y[sel], jacobian=jacobian, central_step=central_step,
                              max_footprint=mf)
        ran.add("linearise")
        stats["jacobian_evaluations"] = "per-pixel" if not geom.ortho else "per-triangle"
        stats["per_pixel_linearisation"] = stats["per_pixel_linearisation"] or not geom.ortho
        stats["pixels_clamped"] += int(smp.clamped.sum())
        stats["pixels_jacobian_fallback"] += int(smp.fallback.sum())
        t1 = time.perf_counter()
        timing["linearise"] += t1 - t0
        sub_mats = mats[sel]
        for mi in np.unique(sub_mats):
            loc = np.nonzero(sub_mats == mi)[0]
            tex = textures[mi]
            rule = mat_info[mi]["magnification"]
            jac_tex = smp.jacobian[loc] * np.array([tex.width, tex.height], dtype=np.float64)[None, :, None]
            mag = filt.is_magnified(jac_tex)
            stats["pixels_magnified"] += int(mag.sum())
            vals = np.empty((loc.size, tex.channels))
            use_bilinear = mag if rule == "bilinear" else np.zeros(loc.size, dtype=bool)
            if use_bilinear.any():
                b = np.nonzero(use_bilinear)[0]
                vals[b] = filt.filter_footprints(tex, smp.uv[loc[b]], smp.jacobian[loc[b]], "bilinear")
                stats["pixels_bilinear"] += int(b.size)
            rest = np.nonzero(~use_bilinear)[0]
            if rest.size:
                if jacobian == "quad":
                    vals[rest] = filt.filter_quads(tex, smp.corners[loc[rest]])
                else:
                    vals[rest] = filt.filter_footprints(tex, smp.uv[loc[rest]], smp.jacobian[loc[rest]],
                                                        plan.method, **opts)
                    if split_tolerance is not None and not geom.ortho:
                        r = rest if skip_split is None else rest[~skip_split[sel[loc[rest]]]]
                        k_, v_, n_ = subpixel.split_values(geom, tex, tri[sel[loc[r]]], x[sel[loc[r]]],
                                                           y[sel[loc[r]]], split_tolerance, plan.method, opts, mf)
                        vals[r[k_]] = v_
                        stats["pixels_split"] += int(k_.size)
                        stats["subpixels"] += int((n_ ** 2).sum())
                stats["pixels_filtered"] += int(rest.size)
            ran.add("filter")
            rgba[sel[loc]] = _texel_colour(vals, tex)
        timing["filter"] += time.perf_counter() - t1
    t2 = time.perf_counter()
    const = ~textured_px
    if const.any():
        ran.add("constant")
        stats["pixels_constant"] += int(const.sum())
        base = np.array([scene.materials[m].base_color for m in range(len(scene.materials))])
        rgba[const] = base[mats[const]]
        rgba[const, 3] = 1.0  # as in Blender, the base colour's alpha is not transparency
    rgb, a = _surface_colour(scene, plan, geom, tri, x, y, rgba, stats, ran, c2w, cam_pos, view_axis)
    out = np.empty((n, 4))
    if transparent:
        out[:, :3] = rgb * a[:, None]
        out[:, 3] = a
    else:
        out[:, :3] = rgb * a[:, None] + world[None, :3] * (1.0 - a[:, None])
        out[:, 3] = 1.0
    image[tile.y0 + jj, tile.x0 + ii] = out.astype(np.float32)
    timing["shade"] += time.perf_counter() - t2


def _surface_colour(scene, plan, geom, tri, x, y, rgba, stats, ran, c2w, cam_pos, view_axis):
    """Shaded surface colour (n, 3) and clipped alpha (n,) of surface points on
    triangles *tri* at screen points (x, y) with texture/base colour *rgba*;
    ``stats``/``ran`` are updated unless None."""
    n = tri.size
    mats = geom.material[tri]
    strength = np.array([scene.materials[m].emission_strength if scene.materials[m].shading == "EMISSION"
                         else 1.0 for m in range(len(scene.materials))])
    diffuse_mat = np.array([scene.materials[m].shading == "DIFFUSE" for m in range(len(scene.materials))])
    diffuse = diffuse_mat[mats]
    rgb = rgba[:, :3] * strength[mats][:, None]
    if diffuse.any():
        d = np.nonzero(diffuse)[0]
        if plan.lighting:
            if stats is not None:
                ran.add("lighting")
                stats["pixels_lit"] += int(d.size)
            pc, nrm = shading_points(geom, tri[d], x[d], y[d])
            pw = pc @ c2w[:3, :3].T + c2w[:3, 3]
            geo = geom.normal_world[tri[d]]
            view = (pw - cam_pos) if not geom.ortho else np.broadcast_to(view_axis, pw.shape)
            flip = (geo * view).sum(axis=1) > 0  # back side seen: shade the side facing the camera
            nrm = np.where(flip[:, None], -nrm, nrm)
            rgb[d] = rgb[d] / np.pi * irradiance(scene, pw, nrm)
        else:
            rgb[d] = 0.0
    alpha_mat = np.array([scene.materials[m].alpha for m in range(len(scene.materials))])
    a = rgba[:, 3] * alpha_mat[mats] if plan.alpha else np.ones(n)
    if plan.alpha and stats is not None:
        ran.add("alpha")
        stats["pixels_alpha"] += int((a < 1.0).sum())
    return rgb, np.clip(a, 0.0, 1.0)
