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
from . import forked, fragments, subpixel, texel
from .errors import ParasatError, SceneError
from .geometry import corner_color_at
from .parameters import parameter_values
from .plan import LIT_MODELS, RenderPlan, make_plan, triangle_holdout
from .raster import DEFAULT_CHUNK_ELEMENTS, bin_triangles, make_tiles, rasterize_tile
from .samples import surface_samples
from .scene import Scene
from .shading import surface_radiance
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
    stats : dict
        What actually ran: ``stages_run`` (list), ``tables_built`` (list of
        ``"texture:table"``, built during this render), ``tables_existing`` (tables the
        visible textures already had before this render; reused if the method needs them), ``pixels``, ``pixels_covered``, ``pixels_filtered``
        (footprints sent to the filter or quad integrator), ``pixels_magnified``
        (footprints within one texel), ``pixels_bilinear`` (magnified pixels given
        bilinear), ``pixels_clamped`` (Jacobian clamped), ``pixels_jacobian_fallback``,
        ``pixels_lit``, ``pixels_alpha``, ``pixels_holdout`` (nearest surface a holdout mesh: RGBA 0),
        ``shadow_rays`` and ``world_rays`` (rays traced by this render, :mod:`parasat.lighting`),
        ``jacobian_evaluations`` ("per-pixel" or
        "per-triangle"), ``per_pixel_linearisation`` (bool), ``tiles``,
        ``triangle_tile_pairs``, ``seconds_by_stage``; ``pixels_split`` and
        ``subpixels`` (interior pixels split under perspective, sub-pixels filtered,
        :mod:`parasat.subpixel`); with an edge list (:mod:`parasat.fragments`):
        ``edge_pixels``, ``edge_pixels_by_reason`` (silhouette: world visible in the
        pixel; occlusion: an outline in front of another surface; near-clip,
        material, seam, crease), ``edge_cells``, ``edge_fragments``, ``edge_pieces``
        (polygons integrated exactly), ``edge_fragments_cheap`` / ``_boxed`` /
        ``_moment`` (fragments given a filter value under a bound), ``edge_fragments_shaded``
        (visible units coloured, each at one point: a fragment, or from
        :data:`parasat.fragments.MERGE_TOLERANCE` on the fragments of one smooth
        surface in a cell), ``edge_units``, ``edge_occluded_pairs``,
        ``edge_deep_cells`` (cells resolved by point sampling; these two count the
        whole-pixel pass and, where pixels split, their sub-cells' pass), ``pixels_split_edge``,
        ``subpixels_edge``.
    """

    image: np.ndarray
    plan: RenderPlan
    seconds: float
    stats: dict = field(default_factory=dict)
    processes: int = 1


@dataclass(frozen=True)
class MaterialTable:
    """What the per-tile work needs of the scene's materials, built once per render.

    Attributes
    ----------
    textures : dict material index -> Texture, the visible textured materials.
    magnification : dict material index -> {"filter", "bilinear"}, their rule for
        magnified pixels (from the plan).
    base_color : ndarray (M, 4), every material's base colour (untextured surfaces).
    strength : ndarray (M,), emission strength (EMISSION) or 1.
    diffuse : ndarray (M,) bool, Lambert-shaded materials.
    lit : ndarray (M,) bool, materials lit by lights and world (DIFFUSE, PRINCIPLED).
    alpha : ndarray (M,), material alpha.
    """

    textures: Dict[int, object]
    magnification: Dict[int, str]
    base_color: np.ndarray
    strength: np.ndarray
    diffuse: np.ndarray
    lit: np.ndarray
    alpha: np.ndarray
    color_attribute: np.ndarray = None

    @classmethod
    def build(cls, scene: Scene, plan: RenderPlan) -> "MaterialTable":
        """The table of *scene*'s materials under *plan* (visible materials only for textures)."""
        mats = scene.materials
        visible = {m["index"]: m for m in plan.materials}
        return cls(textures={i: mats[i].image.texture for i in visible if mats[i].image is not None},
                   magnification={i: m["magnification"] for i, m in visible.items() if m["textured"]},
                   base_color=np.array([m.base_color for m in mats]),
                   strength=np.array([m.emission_strength if m.shading == "EMISSION" else 1.0 for m in mats]),
                   diffuse=np.array([m.shading == "DIFFUSE" for m in mats]),
                   lit=np.array([m.shading in LIT_MODELS for m in mats]),
                   alpha=np.array([m.alpha for m in mats]),
                   color_attribute=np.array([bool(getattr(m, "color_attribute", False)) for m in mats]))


@dataclass(frozen=True)
class _Setup:
    """Everything constant during one render, for the per-tile work."""

    scene: Scene
    plan: RenderPlan
    materials: MaterialTable
    camera_to_world: np.ndarray
    world: np.ndarray
    central_step: float
    #: Per prepared triangle: its mesh is a holdout (:func:`parasat.plan.triangle_holdout`).
    holdout: np.ndarray = None
    split_tolerance: Optional[float] = None
    edges: Optional[object] = None  # fragments.EdgeSetup
    edge_context: Optional[object] = None  # fragments.EdgeContext


@dataclass
class _Tally:
    """What ran and how much: the render's stats, stages and stage timings."""

    stats: dict
    ran: set = field(default_factory=lambda: {"geometry"})
    timing: dict = field(default_factory=lambda: {"rasterise": 0.0, "linearise": 0.0, "filter": 0.0, "shade": 0.0})

    def count(self, key: str, n) -> None:
        """Add *n* to the stat *key*."""
        self.stats[key] += int(n)


def _new_stats(pixels: int) -> dict:
    return {"pixels": pixels, "pixels_covered": 0, "pixels_filtered": 0, "pixels_magnified": 0,
            "pixels_bilinear": 0, "pixels_clamped": 0, "pixels_jacobian_fallback": 0, "pixels_lit": 0,
            "pixels_alpha": 0, "pixels_constant": 0, "jacobian_evaluations": None,
            "per_pixel_linearisation": False, "tiles": 0, "triangle_tile_pairs": 0, "pixels_holdout": 0,
            "pixels_split": 0, "subpixels": 0}

#: Reasons an edge pixel is resolved exactly, as counted in ``RenderResult.stats``.
EDGE_REASONS = ("silhouette", "occlusion", "near-clip", "material", "seam", "crease", "fold")


def _edge_stats() -> dict:
    return {"edge_pixels": 0, "edge_pixels_by_reason": {k: 0 for k in EDGE_REASONS}, "edge_cells": 0,
            "edge_fragments": 0, "edge_pieces": 0, "edge_fragments_cheap": 0, "edge_fragments_boxed": 0,
            "edge_fragments_moment": 0, "edge_fragments_shaded": 0, "edge_units": 0, "edge_occluded_pairs": 0,
            "edge_deep_cells": 0, "pixels_split_edge": 0, "subpixels_edge": 0}


def _count_edge_reasons(stats, reasons):
    """Add a tile's edge pixels to the stats: outline pixels where the world shows
    count as silhouette, the others as occlusion (a surface in front of another)."""
    stats["edge_pixels"] += int(reasons.size)
    by = stats["edge_pixels_by_reason"]
    outline = (reasons & 1) > 0
    world_seen = (reasons & 128) > 0
    by["silhouette"] += int((outline & world_seen).sum())
    by["occlusion"] += int((outline & ~world_seen).sum())
    for bit, name in ((1, "near-clip"), (2, "material"), (3, "seam"), (4, "crease"), (5, "fold")):
        by[name] += int(((reasons >> bit) & 1).sum())


_RENDER_DEFAULTS = {"jacobian": "analytic", "tile_size": 128}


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
        The options of :func:`parasat.plan.make_plan`: ``jacobian`` ("analytic",
        "central" or "quad": how footprints are linearised, see
        :func:`parasat.samples.surface_samples`; "quad" filters the exact projective
        preimage quad of each pixel with :func:`parasat.filter_quads`),
        ``central_step`` (pixels), ``magnification`` (None: per material, Closest ->
        filter, Linear -> bilinear; else forced), ``tile_size`` (pixels, bounds
        memory), ``max_footprint`` (Jacobian clamp, UV units per pixel), the
        accuracy knob ``tolerance`` (default :data:`parasat.plan.DEFAULT_TOLERANCE`;
        msat's staircase bound, the perspective split and the edge fragments' cheap
        share; None: the two-level msat rule, no split) and the switches ``edges``
        (exact coverage of pixels crossed by feature edges, default True) and
        ``split`` (default True), see :func:`parasat.plan.make_plan`; and the
        options of the filter (:func:`parasat.filters.validate_options`, e.g.
        msat's ``subdivisions``, ``k``, ``tolerance``, EWA's ``max_anisotropy``,
        ``alpha``, exact's ``max_rows``), and ``max_pixels`` (render size limit in
        pixels, None: :data:`parasat.limits.MAX_RENDER_PIXELS`, 67.1 Mpx; see
        :func:`parasat.limits.check_render_size`).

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
    if plan is None:
        plan = make_plan(scene, method, **options)
    else:
        wanted = {"method": method, **{k: options.get(k, v) for k, v in _RENDER_DEFAULTS.items()}}
        found = {"method": plan.method, "jacobian": plan.jacobian, "tile_size": plan.options["tile_size"]}
        mismatch = [name for name in wanted if wanted[name] != found[name]]
        if mismatch or plan.geometry is None:
            raise ValueError(f"the plan passed to render() was made with different settings "
                             f"({', '.join(mismatch) or 'no geometry'}); make it with the same arguments")
    geom = plan.geometry
    width, height = geom.width, geom.height
    setup = _Setup(scene=scene, plan=plan, materials=MaterialTable.build(scene, plan),
                   camera_to_world=np.asarray(scene.camera.matrix_world, dtype=np.float64),
                   world=np.append(scene.world_color, 1.0), central_step=plan.options.get("central_step") or 0.5,
                   holdout=triangle_holdout(scene, geom))
    cov = plan.coverage or {}
    if cov.get("split_enabled") or plan.edge_setup is not None:
        setup = _with_accuracy(setup, cov)
    image = np.zeros((height, width, 4), dtype=np.float32)
    if not plan.film_transparent:
        image[:] = setup.world.astype(np.float32)
    textures = setup.materials.textures
    # every texture the lookups may filter (UDIM tiles, premultiplied copies), for the stats
    all_textures = {id(t): t for i in textures for t in textures_of(scene.materials[i])}
    built_before = {key: len(t.tables_built) for key, t in all_textures.items()}
    existing = [f"{t.name}:{n}" for t in all_textures.values() for n in t.tables_built]
    tally = _Tally(_new_stats(width * height))
    occ_before = dict(plan.occlusion.stats) if getattr(plan, "occlusion", None) is not None else None
    if setup.edges is not None:
        tally.stats.update(_edge_stats())
        tally.timing["edges"] = 0.0
    tile_size = plan.options["tile_size"]
    tiles = make_tiles(width, height, tile_size)
    bins = bin_triangles(geom, tile_size)
    n_processes = forked.processes_for(processes, len(tiles))

    def cancelled(n_done):
        return RenderCancelled(f"render cancelled after {n_done} of {len(tiles)} tiles")

    if n_processes > 1:
        job = forked.TileJob(lambda tile, img, tal: _render_tile(setup, tile, bins[tile.index], img, tal,
                                                                  chunk_elements),
                             _costliest_first(tiles, bins, setup.edges), image, tally, all_textures.values(),
                             getattr(plan, "occlusion", None))
        forked.render_tiles(job, n_processes, progress, should_cancel, cancelled)
    else:
        for n_done, tile in enumerate(tiles):
            if should_cancel is not None and should_cancel():
                raise cancelled(n_done)
            _render_tile(setup, tile, bins[tile.index], image, tally, chunk_elements)
            if progress is not None:
                progress((n_done + 1) / len(tiles))
    finite = np.isfinite(image)
    if not finite.all():  # never hand back NaN/Inf: every input is range-checked, so this is an overflow
        jj, ii = np.nonzero(~finite.all(axis=2))
        raise SceneError(f"the render produced {jj.size} pixel(s) with NaN/Inf values (first at pixel "
                         f"({int(ii[0])}, {int(jj[0])})): a value beyond the float32 range (3.4e38); lower "
                         f"texel values, emission strengths or light powers")
    stats = _finish_stats(tally, all_textures, built_before, existing)
    for name in ("shadow_rays", "world_rays"):  # traced by this render (the plan's Occlusion is shared)
        stats[name] = 0 if occ_before is None else plan.occlusion.stats[name] - occ_before[name]
    seconds = time.perf_counter() - t_start
    return RenderResult(image=image, plan=plan, seconds=seconds, stats=stats, processes=n_processes)


def _costliest_first(tiles, bins, edges):
    """The tiles in order of falling estimated cost (edge crossings plus half the
    triangles binned to the tile), so that shared among processes the last tiles
    handed out are short ones (the image does not depend on the order)."""
    crossings = np.zeros(len(tiles)) if edges is None else np.diff(edges.tile_start).astype(np.float64)
    cost = [crossings[t.index] + 0.5 * bins[t.index].size for t in tiles]
    return [tiles[k] for k in np.argsort(-np.asarray(cost), kind="stable")]


def _finish_stats(tally: _Tally, textures: dict, built_before: dict, existing: list) -> dict:
    """The render's stats with the world pixels, the tables built, the stages run and
    the stage timings added (*textures* and *built_before* are keyed by ``id`` of each
    visible texture, UDIM tiles included)."""
    stats = tally.stats
    stats["pixels_world"] = stats["pixels"] - stats["pixels_covered"] - stats["pixels_holdout"]
    if stats["pixels_world"]:
        tally.ran.add("world")
    tables_built = []
    for key, tex in textures.items():
        tables_built.extend(f"{tex.name}:{n}" for n in tex.tables_built[built_before[key]:])
    stats["tables_built"] = tables_built
    stats["tables_existing"] = existing
    stats["stages_run"] = [s for s in ("geometry", "rasterise", "linearise", "filter", "constant", "lighting",
                                       "alpha", "holdout", "edges", "world") if s in tally.ran]
    stats["seconds_by_stage"] = {k_: round(v, 6) for k_, v in tally.timing.items()}
    return stats


def _with_accuracy(setup: _Setup, coverage: dict) -> _Setup:
    """*setup* with the perspective split and the edge pass of the plan."""
    from dataclasses import replace

    plan, table = setup.plan, setup.materials
    edges = plan.edge_setup
    ctx = None
    if edges is not None:
        base = replace(setup, plan=replace(plan, geometry=edges.geometry))

        def surface(tri, x, y, rgba):
            # a fragment is shaded at its centroid, one shadow ray per light (the pixel
            # re-sampling of shadow edges works on whole pixels, not fragments)
            return _surface(base, tri, x, y, edges.geometry.material[tri], rgba, None, pixel_shadow_edges=False)

        mats = setup.scene.materials
        # the texel step (parasat.texel) per textured material: fragments filter the
        # texture in its filter space (premultiplied where alpha is used); UDIM images
        # have no single texture and go through surface_rgba at each fragment's footprint
        ftex = {mi: (None if mats[mi].image.udim_tiles else texel.filter_texture(mats[mi].image,
                                                                                 mats[mi].texture_alpha))
                for mi in table.textures}

        def texel_colour(values, tex, mi):
            rgba = texel._rgba(values, tex)
            if mats[mi].texture_alpha != "TRANSPARENCY":
                rgba[:, 3] = 1.0
            return rgba

        def lookup(mi, uv, jacobian):
            return surface_rgba(mats[mi], uv, jacobian, None, method=plan.method, options=plan.filter_options,
                                magnification=table.magnification.get(mi, "filter"))

        ctx = fragments.EdgeContext(
            scene=setup.scene, textures=ftex, rules=dict(table.magnification), method=plan.method,
            filter_options=dict(plan.filter_options), tolerance=coverage.get("tolerance"),
            merge_surfaces=bool(coverage.get("merge_surfaces")),
            max_footprint=plan.options["max_footprint"], world=setup.world, transparent=plan.film_transparent,
            surface_colour=surface, texel_colour=texel_colour, lookup=lookup,
            holdout=np.array([bool(getattr(m, "holdout", False)) for m in setup.scene.meshes] + [False]))
    return replace(setup, split_tolerance=coverage.get("tolerance") if coverage.get("split_enabled") else None,
                   edges=edges, edge_context=ctx)


def _render_tile(setup: _Setup, tile, tris, image, tally: _Tally, chunk_elements: int) -> None:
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
        if setup.holdout is not None and setup.holdout.any():
            held = tri_map >= 0
            held[held] = setup.holdout[tri_map[held]]
            if held.any():  # a holdout mesh is nearest: a hole, RGBA 0 (Blender's object holdout)
                hj, hi = np.nonzero(held)
                image[tile.y0 + hj, tile.x0 + hi] = 0.0
                tally.count("pixels_holdout", hj.size)
                tally.ran.add("holdout")
                tri_map = np.where(held, -1, tri_map)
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
        ei, ej, rgba, reasons = fragments.shade_edge_pixels(edges, setup.edge_context, tile, tri_map, tris,
                                                            tally.stats, crossings=crossings)
        if ei.size:
            tally.ran.add("edges")
            with np.errstate(over="ignore"):  # beyond float32 becomes Inf, which render() then refuses
                image[ej, ei] = rgba.astype(np.float32)
            _count_edge_reasons(tally.stats, reasons)
        tally.timing["edges"] += time.perf_counter() - t0


def _count_edge_centres(setup: _Setup, tri, xy, tally: _Tally) -> None:
    """Count edge pixels whose centre a triangle covers (*tri*, one per pixel, centres
    *xy* = (x, y)) as covered, filtered or constant, lit, clamped, as :func:`_shade_tile`
    would: their fragments are filtered and shaded by the edge pass."""
    plan = setup.plan
    mats = plan.geometry.material[tri]
    tally.count("pixels_covered", tri.size)
    textured = np.isin(mats, list(setup.materials.textures.keys()))
    tally.count("pixels_filtered", textured.sum())
    if textured.any():  # the clamp and fallback counts of their centre footprints
        t, x, y = tri[textured], xy[0][textured], xy[1][textured]
        smp = surface_samples(plan.geometry, t, x, y, jacobian=plan.jacobian, central_step=setup.central_step,
                              max_footprint=plan.options["max_footprint"])
        tally.count("pixels_clamped", smp.clamped.sum())
        tally.count("pixels_jacobian_fallback", smp.fallback.sum())
    tally.count("pixels_constant", (~textured).sum())
    if plan.lighting:
        tally.count("pixels_lit", setup.materials.lit[mats].sum())


def _shade_tile(setup: _Setup, tile, tri, ii, jj, image, tally: _Tally) -> None:
    """Colour the covered pixels (ii, jj are tile-local column/row indices) of one tile."""
    x = tile.x0 + ii + 0.5
    y = tile.y0 + jj + 0.5
    n = tri.size
    tally.count("pixels_covered", n)
    mats = setup.plan.geometry.material[tri]
    table = setup.materials
    rgba = np.zeros((n, 4))
    textured_px = np.isin(mats, list(table.textures.keys()))
    if textured_px.any():
        sel = np.nonzero(textured_px)[0]
        rgba[sel] = _textured_colour(setup, tri[sel], x[sel], y[sel], mats[sel], tally)
    t2 = time.perf_counter()
    const = ~textured_px
    if const.any():
        tally.ran.add("constant")
        tally.count("pixels_constant", const.sum())
        rgba[const] = table.base_color[mats[const]]
        attribute = const & table.color_attribute[mats]
        if attribute.any():  # the mesh's corner colours at the pixel centre (parasat.geometry)
            rgba[attribute] = corner_color_at(setup.plan.geometry, tri[attribute], x[attribute], y[attribute])
        rgba[const, 3] = 1.0  # as in Blender, the base colour's alpha is not transparency
    with np.errstate(over="ignore"):  # beyond float32 becomes Inf, which render() then refuses
        image[tile.y0 + jj, tile.x0 + ii] = _shade(setup, tri, x, y, mats, rgba, tally).astype(np.float32)
    tally.timing["shade"] += time.perf_counter() - t2


def _textured_colour(setup: _Setup, tri, x, y, mats, tally: _Tally) -> np.ndarray:
    """Filtered texture colour RGBA (n, 4) at pixels of textured materials."""
    plan, geom = setup.plan, setup.plan.geometry
    t0 = time.perf_counter()
    smp = surface_samples(geom, tri, x, y, jacobian=plan.jacobian, central_step=setup.central_step,
                          max_footprint=plan.options["max_footprint"])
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


def _split_pixels(setup: _Setup, mi, smp, loc, pixels, out, tally: _Tally) -> np.ndarray:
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
    plan = setup.plan

    def lookup(uv, jacobian):
        return surface_rgba(material, uv, jacobian, None, method=plan.method, options=plan.filter_options,
                            magnification=rule)

    k, v, n = subpixel.split_values(plan.geometry, lookup, tri[loc[r]], x[loc[r]], y[loc[r]],
                                    setup.split_tolerance, plan.options["max_footprint"])
    out[loc[r[k]]] = v
    tally.count("pixels_split", k.size)
    tally.count("subpixels", (n[:, 0] * n[:, 1]).sum())
    tally.count("pixels_filtered", k.size)
    tally.count("pixels_magnified", filt.is_magnified(jac[r[k]]).sum())
    return r[k]


def _surface(setup: _Setup, tri, x, y, mats, rgba, tally: Optional[_Tally], pixel_shadow_edges: bool = True):
    """Shaded surface colour (n, 3), premultiplied by the texture opacity and the
    material's alpha, and the clipped alpha (n,) (emission, Lambert or Principled);
    *rgba* is the texel step's premultiplied colour; *tally* is updated unless None;
    *pixel_shadow_edges*: (x, y) are pixel centres, re-sample shadow edges over the pixel."""
    plan, table = setup.plan, setup.materials
    n = tri.size
    rgb = rgba[:, :3] * table.strength[mats][:, None]
    lit = table.lit[mats]
    if lit.any():
        d = np.nonzero(lit)[0]
        if plan.lighting:
            if tally is not None:
                tally.ran.add("lighting")
                tally.count("pixels_lit", d.size)
            maps = parameter_values(setup.scene, plan.geometry, tri[d], x[d], y[d], mats[d], method=plan.method,
                                    options=plan.filter_options, max_footprint=plan.options["max_footprint"])
            rgb[d] = surface_radiance(setup.scene, plan, tri[d], x[d], y[d], mats[d], rgb[d],
                                      setup.camera_to_world, pixel_shadow_edges=pixel_shadow_edges,
                                      parameters=maps)
        else:
            rgb[d] = 0.0
    a = rgba[:, 3] * table.alpha[mats] if plan.alpha else np.ones(n)
    if plan.alpha and tally is not None:
        tally.ran.add("alpha")
        tally.count("pixels_alpha", (a < 1.0).sum())
    a = np.clip(a, 0.0, 1.0)
    # rgb is premultiplied by the texture opacity already (parasat.texel): the material's alpha remains
    factor = np.clip(table.alpha[mats], 0.0, 1.0) if plan.alpha else np.ones(n)
    return rgb * factor[:, None], a


def _shade(setup: _Setup, tri, x, y, mats, rgba, tally: _Tally) -> np.ndarray:
    """Shading (emission, Lambert or Principled), alpha and compositing: RGBA (n, 4) of covered pixels."""
    plan = setup.plan
    n = tri.size
    rgb, a = _surface(setup, tri, x, y, mats, rgba, tally)
    out = np.empty((n, 4))
    if plan.film_transparent:
        out[:, :3] = rgb
        out[:, 3] = a
    else:
        out[:, :3] = rgb + setup.world[None, :3] * (1.0 - a[:, None])
        out[:, 3] = 1.0
    return out
