"""The Blender-free renderer: scene -> RGBA image, following a :class:`~parasat.plan.RenderPlan`.

Per tile (see :mod:`parasat.samples`): z-buffered coverage, perspective-correct UVs and
the UV Jacobian at each covered pixel, then per visible material the texture average
over the pixel footprint via :func:`parasat.filter_footprints` (or the exact average
over the true preimage quad via :func:`parasat.filter_quads` with
``jacobian="quad"``), shading (EMISSION, Lambert DIFFUSE or PRINCIPLED) and alpha, and the world
colour where no surface covers the pixel.

Shading
-------
* EMISSION: pixel = surface colour x ``emission_strength`` (the texture value is the
  pixel value).
* DIFFUSE: pixel = albedo / pi x sum of (irradiance x light visibility) + albedo x
  world colour x world visibility (Lambert, two-sided). PRINCIPLED: Blender 4.x's
  Principled BSDF (Lambert under a GGX specular layer, metallic lobe, emission) from
  the lights and the world (:mod:`parasat.brdf`, :mod:`parasat.lighting`,
  :func:`parasat.shading.surface_radiance`). Lights are in Blender's power units:
  SUN ``power`` is irradiance in W/m^2 (E = power cos(theta)); normals are the mesh's
  per-corner normals interpolated (smooth shading) or the flat triangle normal; POINT
  and SPOT ``power`` is watts, radiant intensity power / (4 pi) W/sr (E = power
  cos(theta) / (4 pi r^2)); SPOT multiplies by Blender's cone falloff (the checks
  against Cycles are in ``docs/precision.md``). Shadows and world occlusion are
  decided by the plan (``plan.shadows``): none for flat or convex meshes (exact
  rules, no rays), exact shadow rays otherwise.
* Colour: the texel colour step is :mod:`parasat.texel` (texture channels 1 -> grey,
  2 -> grey + alpha, 3 -> RGB, 4+ -> RGBA; 8/16-bit textures divided by their integer
  maximum; the material's ``texture_alpha`` use; colour filtered premultiplied;
  sRGB-encoded interpolation; UDIM tiles); untextured materials use ``base_color``.
  Surface alpha = texture opacity x material alpha.
* Holdout meshes (``Mesh.holdout``, see :mod:`parasat.scene`): where one is the
  nearest surface at the pixel centre the pixel is RGBA (0, 0, 0, 0), with either film.
* Opaque film: output RGB = alpha-composite of the surface over the world colour,
  A = 1. Transparent film (``scene.film_transparent``): premultiplied RGB, A = alpha,
  uncovered pixels (0, 0, 0, 0).
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Callable, Dict, Optional

import numpy as np

from . import filters as filt
from . import forked, fragments, subpixel, tables, texel
from .errors import ParasatError, SceneError
from .features import WORLD_SEEN_BIT
from .plan import RenderPlan, make_plan
from .raster import DEFAULT_CHUNK_ELEMENTS, bin_triangles, make_tiles, rasterize_tile
from .render_setup import MaterialTable, RenderSetup, prepare_render  # noqa: F401 (MaterialTable re-exported)
from .render_stats import RenderStats, Tally
from .samples import surface_samples
from .scene import Scene
from .settings import BY_NAME
from .shading import ShadingSamples, colour_samples
from .texel import surface_rgba, textures_of
from .threads import owns_blas_threads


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
    processes : int, how many processes rendered the tiles (1: this one).
    stats : parasat.render_stats.RenderStats
        What actually ran and how much (a dict: stages run, tables built, pixel and
        ray counts, seconds by stage; with an edge list also the
        :class:`~parasat.render_stats.EdgeStats` entries).
    """

    image: np.ndarray
    plan: RenderPlan
    seconds: float
    stats: RenderStats = field(default_factory=dict)
    processes: int = 1


#: The settings a plan passed to :func:`render` must share with the call (their defaults from
#: :data:`parasat.settings.SETTINGS`).
_RENDER_DEFAULTS = {name: BY_NAME[name].default for name in ("jacobian", "tile_size")}


@owns_blas_threads
def render(scene: Scene, method: str = "msat", *, plan: Optional[RenderPlan] = None,
           progress: Optional[Callable[[float], None]] = None, should_cancel: Optional[Callable[[], bool]] = None,
           chunk_elements: int = DEFAULT_CHUNK_ELEMENTS, processes: Optional[int] = None,
           **options) -> RenderResult:
    """Render *scene* with texture filter *method*.

    Parameters
    ----------
    scene : Scene
    method : str
        Filter method, one of :data:`parasat.filters.METHODS`.
    plan : RenderPlan or None
        A plan from :func:`parasat.plan.make_plan` with the same settings, to reuse
        its prepared geometry (its filter options are used); made here when None.
    progress : callable(float) or None
        Called after each tile with the fraction done in (0, 1].
    should_cancel : callable() -> bool or None
        Checked before each tile; True raises :class:`RenderCancelled`.
    chunk_elements : int
        (triangle, pixel) pairs evaluated at once while rasterising.
    processes : int or None
        How many processes share the tiles (:mod:`parasat.forked`): 1 renders in this
        process; N > 1 forks up to N workers; None (default) one per CPU core when the
        render has at least 4 tiles. Forking happens only where it is safe (not inside
        Blender, not in a process running other threads), else one process is used.
        The image is the same either way; ``stats["seconds_by_stage"]`` is then summed
        over the processes. numpy's BLAS pool is held at one thread during the render
        (:mod:`parasat.threads`): parallelism comes from the processes.
    **options
        The render settings, as :data:`parasat.settings.SETTINGS` declares them
        (``docs/settings.md``: names, defaults, ranges, what each drives) and
        :func:`parasat.plan.make_plan` takes them: ``jacobian``, ``central_step``,
        ``magnification``, ``tile_size``, ``max_footprint``, ``max_pixels``, the
        accuracy knob ``tolerance`` (the perspective split, folds and the edge
        fragments' cheap share; it does not set msat's staircase bound, which is
        ``staircase_tolerance``), the switches ``edges`` and ``split``, and the options of
        the filter (msat's ``subdivisions``, ``k``, ``staircase_tolerance``, EWA's
        ``max_anisotropy``, ``alpha``, exact's ``max_rows``). Passing a default is the
        same as leaving it out.

    Returns
    -------
    RenderResult

    Raises
    ------
    SceneError
        If the scene is invalid, over the size limit (:class:`parasat.limits.LimitError`),
        or the result would hold NaN/Inf pixels (values beyond float32).
    ValueError
        On bad options (:class:`~parasat.filters.OptionError` for filter options).
    RenderCancelled
        If ``should_cancel()`` returned True.
    """
    t_start = time.perf_counter()
    forked.processes_for(processes, 0)  # a bad value fails before any work
    plan = _plan_for(scene, method, plan, options)
    setup = prepare_render(scene, plan)
    geom = plan.geometry
    width, height = geom.width, geom.height
    image = np.zeros((height, width, 4), dtype=np.float32)
    if not plan.film_transparent:
        image[:] = setup.world.astype(np.float32)
        if setup.background is not None:  # an environment map: its footprint average per pixel
            image[:, :, :3] = setup.background.astype(np.float32)
    # every texture the lookups may filter (UDIM tiles, premultiplied copies), for the stats
    all_textures = {id(t): t for i in setup.materials.textures for t in textures_of(scene.materials[i])}
    built_before = {key: len(t.tables_built) for key, t in all_textures.items()}
    existing = [f"{t.name}:{n}" for t in all_textures.values() for n in t.tables_built]
    tally = Tally.for_render(width * height, setup.edges is not None)
    occ_before = dict(setup.occlusion.stats) if setup.occlusion is not None else None
    n_processes = _render_tiles(setup, image, tally, (progress, should_cancel), chunk_elements, processes)
    finite = np.isfinite(image)
    if not finite.all():  # never hand back NaN/Inf: every input is range-checked, so this is an overflow
        jj, ii = np.nonzero(~finite.all(axis=2))
        raise SceneError(f"the render produced {jj.size} pixel(s) with NaN/Inf values (first at pixel "
                         f"({int(ii[0])}, {int(jj[0])})): a value beyond the float32 range (3.4e38); lower "
                         f"texel values, emission strengths or light powers")
    stats = tally.finish(all_textures, built_before, existing)
    for name in ("shadow_rays", "world_rays"):  # traced by this render (the Occlusion is cached and shared)
        stats[name] = 0 if occ_before is None else setup.occlusion.stats[name] - occ_before[name]
    seconds = time.perf_counter() - t_start
    return RenderResult(image=image, plan=plan, seconds=seconds, stats=stats, processes=n_processes)


def _plan_for(scene, method, plan, options) -> RenderPlan:
    """The plan of this render: *plan* checked against the call's settings, or made."""
    if plan is None:
        return make_plan(scene, method, **options)
    wanted = {"method": method, **{k: options.get(k, v) for k, v in _RENDER_DEFAULTS.items()}}
    found = {"method": plan.method, "jacobian": plan.jacobian, "tile_size": plan.options["tile_size"]}
    mismatch = [name for name in wanted if wanted[name] != found[name]]
    if mismatch or plan.geometry is None:
        raise ValueError(f"the plan passed to render() was made with different settings "
                         f"({', '.join(mismatch) or 'no geometry'}); make it with the same arguments")
    return plan


def _render_tiles(setup: RenderSetup, image, tally, callbacks, chunk_elements: int, processes) -> int:
    """Colour every tile of the image, in this process or in forked workers; returns
    how many processes rendered. *callbacks*: (progress, should_cancel) of :func:`render`."""
    progress, should_cancel = callbacks
    tile_size = setup.plan.options["tile_size"]
    tiles = make_tiles(setup.plan.geometry.width, setup.plan.geometry.height, tile_size)
    bins = bin_triangles(setup.plan.geometry, tile_size)
    n_processes = forked.processes_for(processes, len(tiles))

    def cancelled(n_done):
        return RenderCancelled(f"render cancelled after {n_done} of {len(tiles)} tiles")

    if n_processes > 1:
        _build_shared(setup)
        textures = [t for i in setup.materials.textures for t in textures_of(setup.scene.materials[i])]
        job = forked.TileJob(lambda tile, img, tal: _render_tile(setup, tile, bins[tile.index], img, tal,
                                                                  chunk_elements),
                             _costliest_first(tiles, bins, setup.edges), image, tally, textures, setup.occlusion)
        forked.render_tiles(job, n_processes, progress, should_cancel, cancelled)
        return n_processes
    for n_done, tile in enumerate(tiles):
        if should_cancel is not None and should_cancel():
            raise cancelled(n_done)
        _render_tile(setup, tile, bins[tile.index], image, tally, chunk_elements)
        if progress is not None:
            progress((n_done + 1) / len(tiles))
    return 1


def _build_shared(setup: RenderSetup) -> None:
    """Before forking: build here what every worker would otherwise build for itself
    and send back (the texture tables the filter and the edge pass read, the shadow
    rays' BVH), so that the workers share one copy (copy-on-write) instead of each
    building it and pickling hundreds of MB back (rock-terrain 512 x 384: 0.5 GB)."""
    names = set(filt.tables_needed(setup.plan.method))
    edge_tables = {"row_integrals", "column_integrals"} if setup.edges is not None else set()
    if setup.plan.method not in fragments.BOX_METHODS:
        edge_tables = set()
    for mi in setup.materials.textures:
        material = setup.scene.materials[mi]
        image = material.image
        if image is None or image.udim_tiles:
            continue  # UDIM tiles: built where a tile is first read
        if image.srgb_encoded is not None and image.interpolation == "Linear":
            tables.build_tables(texel.cell_mean_texture(image, material.texture_alpha), names)
        else:
            tables.build_tables(texel.filter_texture(image, material.texture_alpha), names)
    ctx = setup.edge_context
    if ctx is not None and edge_tables:
        for tex in ctx.textures.values():
            if tex is not None:
                tables.build_tables(tex, edge_tables)
    if setup.occlusion is not None and setup.occlusion.mode == "traced":
        setup.occlusion.bvh  # noqa: B018 (the property builds it)


def _costliest_first(tiles, bins, edges):
    """The tiles in order of falling estimated cost (edge crossings plus half the
    triangles binned to the tile), so that shared among processes the last tiles
    handed out are short ones (the image does not depend on the order)."""
    crossings = np.zeros(len(tiles)) if edges is None else np.diff(edges.tile_start).astype(np.float64)
    cost = [crossings[t.index] + 0.5 * bins[t.index].size for t in tiles]
    return [tiles[k] for k in np.argsort(-np.asarray(cost), kind="stable")]


def _render_tile(setup: RenderSetup, tile, tris, image, tally: Tally, chunk_elements: int) -> None:
    """Rasterise one tile, colour its covered pixels into *image*, then its edge pixels."""
    tally.count("tiles", 1)
    edges = setup.edges
    has_edges = edges is not None and edges.tile_start[tile.index + 1] > edges.tile_start[tile.index]
    if not tris.size and not has_edges:
        return
    tri_map = np.full((tile.y1 - tile.y0, tile.x1 - tile.x0), -1, dtype=np.int64)
    crossings = None
    if tris.size:
        tally.count("triangle_tile_pairs", tris.size)
        t0 = time.perf_counter()
        tri_map, _depth = rasterize_tile(setup.plan.geometry, tile, tris, chunk_elements)
        tally.ran.add("rasterise")
        tri_map = _holdout_holes(setup, tile, tri_map, image, tally)
        jj, ii = np.nonzero(tri_map >= 0)
        tally.timing["rasterise"] += time.perf_counter() - t0
        if jj.size and has_edges:
            # edge pixels are coloured by the edge pass alone: not shaded here
            crossings = fragments.visible_crossings(edges, tile, tri_map)
            skip = np.zeros(tri_map.shape, dtype=bool)
            skip[crossings.j - tile.y0, crossings.i - tile.x0] = True
            skip = skip[jj, ii]
            _count_edge_centres(setup, tri_map[jj[skip], ii[skip]],
                                (tile.x0 + ii[skip] + 0.5, tile.y0 + jj[skip] + 0.5), tally)
            jj, ii = jj[~skip], ii[~skip]
        if jj.size:
            _shade_tile(setup, tile, tri_map[jj, ii], ii, jj, image, tally)
    if has_edges:
        t0 = time.perf_counter()
        _colour_edge_pixels(setup, fragments.edge_samples(edges, setup.edge_context, tile, tri_map, tally.stats,
                                                          crossings=crossings), image, tally)
        tally.timing["edges"] += time.perf_counter() - t0


def _holdout_holes(setup: RenderSetup, tile, tri_map, image, tally: Tally):
    """Where a holdout mesh is nearest at the pixel centre the pixel is a hole, RGBA 0
    (Blender's object holdout); returns *tri_map* without those pixels."""
    if not setup.holdout.any():
        return tri_map
    held = tri_map >= 0
    held[held] = setup.holdout[tri_map[held]]
    if not held.any():
        return tri_map
    hj, hi = np.nonzero(held)
    image[tile.y0 + hj, tile.x0 + hi] = 0.0
    tally.count("pixels_holdout", hj.size)
    tally.ran.add("holdout")
    return np.where(held, -1, tri_map)


def _colour_edge_pixels(setup: RenderSetup, es: fragments.EdgeSamples, image, tally: Tally) -> None:
    """Write the tile's edge pixels: each the area-weighted sum of its fragments' colours
    (:func:`parasat.shading.colour_samples`, one shadow ray per light at each fragment's
    point; holdout fragments are holes, RGBA 0) over the world colour or transparency."""
    if not es.i.size:
        return
    col = np.zeros((es.weight.size, 4))
    shown = np.nonzero(~es.held)[0]
    if shown.size:
        col[shown] = colour_samples(setup, es.samples.take(shown), None, pixel_shadow_edges=False)
    out = np.zeros((es.i.size, 4))
    np.add.at(out, es.pixel, es.weight[:, None] * col)
    covered = es.covered.copy()
    # stacks deeper than the inclusion-exclusion order (or sampling noise) can add up to
    # more than the pixel: normalise those to full coverage
    over = covered > 1.0
    out[over] /= covered[over, None]
    covered = np.minimum(covered, 1.0)
    if not setup.plan.film_transparent:
        out[:, :3] += (1.0 - covered)[:, None] * setup.world_behind(es.i + 0.5, es.j + 0.5)
        out[:, 3] += 1.0 - covered
    reasons = es.reasons | np.where(covered < 1.0 - 1e-9, np.uint8(1 << WORLD_SEEN_BIT), np.uint8(0))
    tally.ran.add("edges")
    with np.errstate(over="ignore"):  # beyond float32 becomes Inf, which render() then refuses
        image[es.j, es.i] = out.astype(np.float32)
    tally.count_edge_pixels(reasons)


def _count_edge_centres(setup: RenderSetup, tri, xy, tally: Tally) -> None:
    """Count edge pixels whose centre a triangle covers (*tri*, one per pixel, centres
    *xy* = (x, y)) as covered, filtered or constant, lit, clamped, as :func:`_shade_tile`
    would: their fragments are filtered and shaded by the edge pass."""
    plan, geom = setup.plan, setup.geometry
    mats = geom.material[tri]
    tally.count("pixels_covered", tri.size)
    textured = np.isin(mats, list(setup.materials.textures.keys()))
    tally.count("pixels_filtered", textured.sum())
    if textured.any():  # the clamp and fallback counts of their centre footprints
        t, x, y = tri[textured], xy[0][textured], xy[1][textured]
        smp = surface_samples(geom, t, x, y, jacobian=plan.jacobian, central_step=setup.central_step,
                              max_footprint=setup.max_footprint)
        tally.count("pixels_clamped", smp.clamped.sum())
        tally.count("pixels_jacobian_fallback", smp.fallback.sum())
    tally.count("pixels_constant", (~textured).sum())
    if plan.lighting:
        tally.count("pixels_lit", setup.materials.lit[mats].sum())


def _shade_tile(setup: RenderSetup, tile, tri, ii, jj, image, tally: Tally) -> None:
    """Colour the covered pixels (ii, jj are tile-local column/row indices) of one tile."""
    x = tile.x0 + ii + 0.5
    y = tile.y0 + jj + 0.5
    n = tri.size
    tally.count("pixels_covered", n)
    mats = setup.geometry.material[tri]
    rgba = np.zeros((n, 4))
    textured = np.isin(mats, list(setup.materials.textures.keys()))
    if textured.any():
        sel = np.nonzero(textured)[0]
        rgba[sel] = _textured_colour(setup, tri[sel], x[sel], y[sel], mats[sel], tally)
    t2 = time.perf_counter()
    samples = ShadingSamples(triangle=tri, x=x, y=y, material=mats, rgba=rgba, textured=textured)
    with np.errstate(over="ignore"):  # beyond float32 becomes Inf, which render() then refuses
        image[tile.y0 + jj, tile.x0 + ii] = colour_samples(setup, samples, tally).astype(np.float32)
    tally.timing["shade"] += time.perf_counter() - t2


def _textured_colour(setup: RenderSetup, tri, x, y, mats, tally: Tally) -> np.ndarray:
    """Filtered texture colour RGBA (n, 4) at pixels of textured materials."""
    plan, geom = setup.plan, setup.geometry
    t0 = time.perf_counter()
    smp = surface_samples(geom, tri, x, y, jacobian=plan.jacobian, central_step=setup.central_step,
                          max_footprint=setup.max_footprint)
    tally.ran.add("linearise")
    stats = tally.stats
    stats["jacobian_evaluations"] = "per-pixel" if not geom.ortho else "per-triangle"
    stats["per_pixel_linearisation"] = stats["per_pixel_linearisation"] or not geom.ortho
    tally.count("pixels_clamped", smp.clamped.sum())
    tally.count("pixels_jacobian_fallback", smp.fallback.sum())
    t1 = time.perf_counter()
    tally.timing["linearise"] += t1 - t0
    out = np.empty((tri.size, 4))
    for mi in np.unique(mats):
        loc = np.nonzero(mats == mi)[0]
        material, rule = setup.scene.materials[mi], setup.materials.magnification[mi]
        if setup.split_tolerance is not None and not geom.ortho:
            # split pixels are filtered as sub-pixels only: their one-footprint lookup is skipped
            split = _split_pixels(setup, mi, smp, loc, (tri, x, y), out, tally)
            loc = np.delete(loc, split)
        corners = smp.corners[loc] if plan.jacobian == "quad" else None
        # the texel colour step (parasat.texel): premultiplied colour + texture opacity
        out[loc] = surface_rgba(material, smp.uv[loc], smp.jacobian[loc], corners,
                                method=plan.method, options=plan.filter_options,
                                magnification=rule, stats=stats)
        tally.ran.add("filter")
    tally.timing["filter"] += time.perf_counter() - t1
    return out


def _split_pixels(setup: RenderSetup, mi, smp, loc, pixels, out, tally: Tally) -> np.ndarray:
    """Write into *out* the RGBA of those pixels *loc* (of material *mi*; *pixels* = the
    triangle and centre (tri, x, y) of every pixel *smp* covers) where perspective
    makes one footprint inaccurate (:mod:`parasat.subpixel`): the average over nx x ny
    sub-pixel footprints, each through the texel step :func:`parasat.texel.surface_rgba`.
    Returns their positions in *loc* (the caller filters the others); the render stats
    count them as filtered (and magnified) pixels, as their one-footprint lookup would."""
    tri, x, y = pixels
    material, rule = setup.scene.materials[mi], setup.materials.magnification[mi]
    tex = material.image.texture
    jac = smp.jacobian[loc] * np.array([tex.width, tex.height], dtype=np.float64)[None, :, None]
    ok = ~filt.is_magnified(jac) if rule == "bilinear" else np.ones(loc.size, dtype=bool)
    r = np.nonzero(ok)[0]
    if not r.size:
        return r

    def lookup(uv, jacobian):
        return surface_rgba(material, uv, jacobian, None, method=setup.method, options=setup.filter_options,
                            magnification=rule)

    k, v, n = subpixel.split_values(setup.geometry, lookup, tri[loc[r]], x[loc[r]], y[loc[r]],
                                    setup.split_tolerance, setup.max_footprint)
    out[loc[r[k]]] = v
    tally.count("pixels_split", k.size)
    tally.count("subpixels", (n[:, 0] * n[:, 1]).sum())
    tally.count("pixels_filtered", k.size)
    tally.count("pixels_magnified", filt.is_magnified(jac[r[k]]).sum())
    return r[k]
