"""The render plan: what a render will do, decided before any pixel work.

:func:`make_plan` validates the scene and the options, culls and clips the geometry
(:func:`parasat.geometry.prepare_geometry`) and decides, from the visible materials,
which stages run:

* ``geometry``   world -> camera, near-plane clipping, projection, frustum culling.
* ``rasterise``  z-buffered coverage at pixel centres, tile by tile.
* ``linearise``  the UV Jacobian: per pixel (perspective) or once per triangle
  (orthographic camera: the screen-to-UV map of a triangle is affine, so its
  Jacobian is a constant and there is no per-pixel linearisation).
* ``filter``     the texture filter over footprints, only if a textured material is
  visible. Magnification rule per material: ``Closest`` keeps the filter (box
  average of the piecewise-constant texture even below a texel), ``Linear`` uses
  bilinear interpolation for magnified pixels (footprint within one texel).
* ``constant``   untextured visible materials (their base colour).
* ``lighting``   DIFFUSE (Lambert) and PRINCIPLED (:mod:`parasat.brdf`) shading from
  SUN / POINT / SPOT lights and the uniform world colour, only if a visible material
  is DIFFUSE or PRINCIPLED and the scene has lights or a non-black world. Shadows and
  world occlusion (``plan.shadows``, :mod:`parasat.lighting`): none when all meshes
  together are flat or convex (decided exactly, no ray is traced), exact shadow rays
  and sampled world visibility otherwise. EMISSION materials output their colour
  times the emission strength.
* ``alpha``      only if a visible material has alpha < 1, or a visible material uses
  its texture's alpha as opacity (``texture_alpha`` TRANSPARENCY) and that texture has
  an alpha value below 1 (or is a UDIM image: UVs on no tile are transparent).
* ``world``      the world colour where no surface covers the pixel.

Tables (summed-area tables, mip pyramids ...) come from
:func:`parasat.filters.tables_needed` and are listed only for visible textured
materials; a table is built lazily on first use, so a ``Linear`` material whose
pixels are all magnified builds none. What actually ran is recorded in
``RenderResult.stats``.
"""
from __future__ import annotations

import importlib.util
from dataclasses import dataclass, field
from typing import Dict, List, Optional

import numpy as np

from . import filters as filt
from .errors import SceneError
from .features import FOLD_SCALE
from .geometry import Geometry, prepare_geometry
from .limits import check_render_size
from .nodes import describe_image_nodes, describe_parameter_maps
from .samples import MAX_FOOTPRINT_UV
from .scene import MESH_FLAGS, Scene
from .shadows import NOT_LIT, ShadowDecision, decide_shadows
from .subpixel import MAX_SPLIT, nonlinearity, split_counts
from .threads import owns_blas_threads
# the settings' declaration; DEFAULT_TOLERANCE and the modes are re-exported here for the old import path
from .settings import (DEFAULT_TOLERANCE, JACOBIAN_MODES, MAGNIFICATION_MODES, SETTINGS,  # noqa: F401
                       RenderSettings, validate_settings)


#: What the renderer does not simulate. ``RenderPlan.not_simulated`` holds all of it (plus what
#: its scene needs on top, see :func:`make_plan`); the printed plan lists only the entries the
#: scene calls for (:meth:`RenderPlan.not_simulated_here`, rules in :data:`_NOT_SIMULATED_WHEN`).
NOT_SIMULATED = (
    "indirect light (light bounced between surfaces), reflections of other objects, refraction",
    "Principled BSDF coat, sheen, subsurface, transmission, anisotropy, thin film and diffuse roughness "
    "(Blender 3.x's Principled v1 is rendered with the 4.x model)",
    "transparency shows the world colour, not the objects behind",
    "shadows of transparent surfaces are opaque",
    "bump maps, object-space normal maps, and the widening of highlights by minified normal maps (tangent-space "
    "normal maps shade with the footprint's mean normal; per-corner mesh normals are interpolated when given, "
    "else flat normals)",
    "soft light and soft shadows of sun, point and spot lights (angle, radius), light falloff nodes (area "
    "lights are soft: exact diffuse light, glossy light and penumbrae from cells of the light)",
    "world textures other than one equirectangular Environment Texture into the Background (an HDRI world: its "
    "sun as key lights with shadow rays, the rest of its diffuse light from an irradiance table times the sampled "
    "world visibility, glossy light from GGX pre-convolved maps, unshadowed on flat and convex meshes)",
    "node-based materials beyond one image texture per material (its alpha as opacity, Mapping nodes, per-texel "
    "colour nodes; images combined by Mix, Math, Vector Math or Combine Color nodes, exact where affine) or colour "
    "attributes: other nodes are named in the warnings",
    "Cycles' shadow-terminator geometry offset for world light on smooth low-poly meshes (it is simulated for "
    "sun, point and spot lights)",
    "motion blur, depth of field",
    "surfaces interpenetrating inside a pixel away from feature edges (edge pixels are found from mesh feature "
    "edges, not from triangle-triangle intersections)",
    "Cubic/Smart interpolation (rendered as Linear), tinted Transparent BSDF (clear transparency only)",
)


def _shadows_can_fall(plan) -> bool:
    return plan.lighting and plan.shadows.get("mode") in ("convex", "traced") and plan.shadows.get("lights") != \
        "off (no lights)"


def _may_interpenetrate(plan) -> bool:
    """Two meshes in frame, or one of more than two triangles not known to be flat or convex."""
    in_frame = [m for m in plan.meshes if m.get("in_frame")]
    return len(in_frame) > 1 or (bool(in_frame) and in_frame[0]["in_frame"] > 2
                                 and plan.shadows.get("mode") not in ("flat", "convex"))


#: When an entry of :data:`NOT_SIMULATED` concerns a plan's scene (a predicate on the plan);
#: entries without a rule here are always listed. Motion blur, depth of field, Cubic/Smart
#: interpolation and tinted Transparent BSDFs are not in the core's scene: the exporter
#: (the add-on) warns when a Blender scene uses them, so the plan does not list them.
_NOT_SIMULATED_WHEN = {
    NOT_SIMULATED[0]: lambda p: p.lighting,
    NOT_SIMULATED[1]: lambda p: any(m["shading"] == "PRINCIPLED" for m in p.materials),
    NOT_SIMULATED[2]: lambda p: p.alpha,
    NOT_SIMULATED[3]: lambda p: p.alpha and _shadows_can_fall(p),
    NOT_SIMULATED[4]: lambda p: p.lighting,
    NOT_SIMULATED[5]: lambda p: p.lighting and p.lights > 0,
    NOT_SIMULATED[6]: lambda p: not p.film_transparent or p.shadows.get("world", "off") != "off",
    NOT_SIMULATED[7]: lambda p: bool(p.materials),
    NOT_SIMULATED[8]: lambda p: p.lighting and p.shadows.get("world", "off") != "off",
    NOT_SIMULATED[9]: lambda p: False,
    NOT_SIMULATED[10]: lambda p: bool((p.coverage or {}).get("edges")) and _may_interpenetrate(p),
    NOT_SIMULATED[11]: lambda p: False,
}

#: Shading models lit by lights and the world.
LIT_MODELS = ("DIFFUSE", "PRINCIPLED")

def integer_scale(texture) -> float:
    """Factor that maps the texture's stored values to [0, 1] (1/255 for uint8,
    1/65535 for uint16, 1/127 and 1/32767 for int8/int16, 1 for float data)."""
    return texture.integer_scale


def texture_has_alpha(texture) -> bool:
    """True if the texture carries alpha (2 or >= 4 channels) with some value below 1."""
    c = texture.channels
    if c not in (2,) and c < 4:
        return False
    a = texture.pixels[:, :, 1 if c == 2 else 3]
    return bool(a.min() * integer_scale(texture) < 1.0)


def _image_has_alpha(image) -> bool:
    """True if a texture of *image* (any UDIM tile) has alpha below 1, or UVs can miss its tiles."""
    if image.udim_tiles:
        return True  # UVs on no tile are transparent
    return texture_has_alpha(image.texture)


def method_available(method: str) -> bool:
    """True if the module ``parasat.filters.<method>`` is installed."""
    return method in filt.METHODS and importlib.util.find_spec(f"parasat.filters.{method}") is not None


#: Filters whose value is a box average (the perspective split, the edge fragments'
#: exact polygon integral and the accuracy knob apply to them).
BOX_METHODS = ("sat", "msat", "exact")

#: From this tolerance on, the visible fragments of one smooth, continuously mapped
#: surface in an edge cell are coloured as one unit (:mod:`parasat.fragments`). Measured on
#: the bench crops (merged against per-fragment, same run): wood-cylinder at tolerance 0.25
#: RMSE 2.36e-3 -> 2.45e-3 with the frame 1.22 -> 0.80 s; rock-terrain 5.64e-3 -> 6.03e-3,
#: 9.8 -> 7.4 s; at the default 0.06 it would cost checker-plane 8.7e-4 -> 9.4e-4 (the
#: horizon's fragments are each better served by their own moments), hence a threshold.
MERGE_TOLERANCE = 0.2


@dataclass(frozen=True)
class RenderPlan:
    """What a render will do (see the module docstring for the stages): a description
    decided without pixel work. The render's setup stage (:mod:`parasat.render_setup`)
    prepares what it needs (occlusion, edge lists, material tables) from it.

    Attributes
    ----------
    scene_name, method, jacobian : str
    resolution : (int, int), ``(resolution_x, resolution_y)``.
    camera_type : "PERSP" or "ORTHO".
    per_pixel_linearisation : bool, False for orthographic cameras.
    options : dict, the filter options (every option of the method, defaults filled
        in), central step, tile size, footprint clamp.
    filter_options : dict, the filter options alone (what the filter is called with).
    stages : list of str, the stages that will run, in order.
    triangles : dict, triangle counts (input, clipped, dropped by reason, rasterised).
    meshes : list of dict, per mesh: name, triangles, in_frame, clipped_near, holdout
        (True: the mesh only hides what is behind it, see :mod:`parasat.scene`), and
        ``ray_visibility_off`` (the names of its ray-visibility flags that are off,
        "camera", "shadow", "diffuse", "glossy": :data:`RAY_VISIBILITY_RULES`) when any is.
    materials : list of dict, per visible material: index, name, shading, textured,
        texture, magnification, tables.
    tables : list of dict, per table to build: texture, table, when
        ("always" or "if any footprint is minified").
    lights : int, number of lights; lighting : bool.
    shadows : dict, ``mode`` ("off": nothing lit; "flat", "convex": no shadow can
        fall, "traced": shadow rays), ``closed``, ``reason``, ``lights`` and ``world``
        (how light and world visibility are computed): :attr:`shadow_decision` summarised.
    shadow_decision : parasat.shadows.ShadowDecision.
    coverage : dict, ``edges`` (bool: pixels crossed by feature edges are resolved
        exactly), ``fold_jump`` (the fold threshold, or None), ``merge_surfaces``,
        ``split_enabled``, ``split`` (a sentence), ``tolerance``.
    alpha : bool, film_transparent : bool.
    settings : RenderSettings, every render setting as validated (:mod:`parasat.settings`).
    not_simulated : tuple of str.
    warnings : list of str.
    """

    scene_name: str
    method: str
    jacobian: str
    resolution: tuple
    camera_type: str
    per_pixel_linearisation: bool
    options: Dict[str, object]
    stages: List[str]
    triangles: Dict[str, int]
    meshes: List[dict]
    materials: List[dict]
    tables: List[dict]
    lights: int
    lighting: bool
    alpha: bool
    film_transparent: bool
    not_simulated: tuple = NOT_SIMULATED
    warnings: List[str] = field(default_factory=list)
    geometry: Optional[Geometry] = field(default=None, repr=False)
    filter_options: Dict[str, object] = field(default_factory=dict)
    shadows: Dict[str, object] = field(default_factory=lambda: NOT_LIT.summary())
    shadow_decision: ShadowDecision = field(default=NOT_LIT, repr=False)
    coverage: Dict[str, object] = field(default_factory=dict)
    settings: Optional[RenderSettings] = None

    def to_dict(self) -> dict:
        """The plan as plain JSON-serialisable data (without the prepared geometry)."""
        out = {}
        for k in ("scene_name", "method", "jacobian", "camera_type", "per_pixel_linearisation", "options",
                  "stages", "triangles", "meshes", "materials", "tables", "lights", "lighting", "alpha",
                  "film_transparent", "warnings", "shadows", "coverage"):
            out[k] = getattr(self, k)
        out["resolution"] = list(self.resolution)
        out["not_simulated"] = list(self.not_simulated)
        return _plain(out)

    def not_simulated_here(self) -> List[str]:
        """The entries of :attr:`not_simulated` this plan's scene calls for: what it has that
        parasat does not simulate (lit surfaces, Principled materials, transparency, lights,
        the world ...), nothing about effects it does not have."""
        return [t for t in self.not_simulated if _NOT_SIMULATED_WHEN.get(t, lambda p: True)(self)]

    def _shadows_line(self) -> str:
        mode, lights, world = self.shadows["mode"], self.shadows["lights"], self.shadows["world"]
        what = {"flat": "none can fall: the lit surfaces lie in one plane",
                "convex": "only self-shadowing of one convex shape, decided without tracing",
                "traced": "cast: the surfaces can shadow each other, so shadow rays are traced"}.get(mode, mode)
        return f"  shadows      {what}; lights: {lights}; world light: {world}"

    def _alpha_line(self) -> str:
        parts = ["materials with alpha below 1 are blended over the world colour" if self.alpha
                 else "every visible material is opaque"]
        if "holdout" in self.stages:
            parts.append("holdout meshes leave alpha 0 where they are nearest")
        if self.film_transparent:
            parts.append("transparent film: alpha 0 where no surface is")
        return "  alpha        " + "; ".join(parts)

    def _edges_line(self) -> str:
        cv = self.coverage or {}
        if not cv.get("edges"):
            return "  edges        off (one coverage sample per pixel)"
        kinds = "silhouettes, occlusion, near-plane cuts, material borders, UV seams, creases"
        if cv.get("fold_jump") is not None:
            kinds += f", folds (Jacobian jumps above {cv['fold_jump']:.3g})"
        return (f"  edges        pixels crossed by feature edges ({kinds}) get exact coverage; "
                + (f"the visible fragments of one smooth surface in a pixel are coloured as one "
                   f"(tolerance >= {MERGE_TOLERANCE})" if cv.get("merge_surfaces")
                   else "each visible fragment coloured over its own region"))

    def summary(self) -> str:
        """A one-line summary: resolution, method, stages, triangles, tables."""
        tabs = ",".join(sorted({t["table"] for t in self.tables})) or "none"
        return (f"{self.resolution[0]}x{self.resolution[1]} {self.camera_type.lower()} {self.method}/"
                f"{self.jacobian}; stages {'+'.join(self.stages)}; {self.triangles['rasterised']} of "
                f"{self.triangles['input']} triangles; tables {tabs}"
                + (f"; shadows {self.shadows.get('mode')}" if self.lighting else ""))

    def __str__(self) -> str:
        t = self.triangles
        lines = [f"Render plan for scene {self.scene_name!r}",
                 f"  image        {self.resolution[0]} x {self.resolution[1]} px, camera {self.camera_type}, "
                 f"{'transparent film' if self.film_transparent else 'opaque world background'}",
                 f"  filter       {self.method} "
                 + " ".join(f"{k}={v}" for k, v in self.options.items() if v is not None),
                 f"  jacobian     {self.jacobian}, "
                 + ("per pixel" if self.per_pixel_linearisation else "once per triangle (orthographic: affine map)"),
                 f"  triangles    {t['input']} in scene, {t['rasterised']} to rasterise "
                 f"({t['clipped_near']} clipped at the near plane, {t['dropped_behind']} behind the camera, "
                 f"{t['dropped_far']} beyond clip_end, {t['dropped_outside']} outside the frame, "
                 f"{t['dropped_degenerate']} degenerate, {t['dropped_subpixel']} between pixel centres"
                 + (f", {t['hidden_from_camera']} hidden from the camera" if t.get("hidden_from_camera") else "")
                 + ")"]
        for m in self.meshes:
            if m.get("culled"):
                lines.append(f"    mesh {m['mesh']!r}: {m['triangles']} triangles, skipped whole ({m['culled']})")
            else:
                role = ", holdout (hides what is behind it; RGBA 0 where nearest)" if m.get("holdout") else ""
                lines.append(f"    mesh {m['mesh']!r}: {m['in_frame']} of {m['triangles']} triangles in frame{role}")
            for flag in m.get("ray_visibility_off", []):
                lines.append(f"      ray visibility {flag} off: {RAY_VISIBILITY_RULES[flag]}")
        if not self.materials:
            lines.append("  materials    none visible")
        for m in self.materials:
            desc = f"    material {m['name']!r}: {m['shading']}, "
            if m["textured"]:
                desc += (f"texture {m['texture']} ({m['interpolation']}, magnified pixels: {m['magnification']}), "
                         f"tables {', '.join(m['tables']) or 'none'}")
            else:
                desc += "constant base colour"
            lines.append(desc)
            if m.get("nodes"):
                lines.append(f"      nodes: {m['nodes']}")
            if m.get("maps"):
                lines.append(f"      maps: {m['maps']}")
        if self.tables:
            lines.append("  tables       " + "; ".join(f"{d['table']} of {d['texture']} ({d['when']})"
                                                    for d in self.tables))
        else:
            lines.append("  tables       none")
        if self.lighting:
            models = sorted({m["shading"] for m in self.materials if m["shading"] in LIT_MODELS})
            lines.append(f"  lighting     {' and '.join(models)} from {self.lights} light(s)"
                         f"{' and the world colour' if self.shadows.get('world') != 'off' else ''}")
            lines.append(self._shadows_line())
        else:
            lines.append("  lighting     off")
        lines.append(self._alpha_line())
        lines.append(self._edges_line())
        lines.append(f"  split        {(self.coverage or {}).get('split', 'off')}")
        if self.settings is not None:
            lines.append(f"  settings     {self.settings.describe()}")
        lines.append(f"  stages       {' -> '.join(self.stages)}")
        here = self.not_simulated_here()
        lines.append("  not simulated: " + ("; ".join(here) if here else "nothing this scene uses"))
        for w in self.warnings:
            lines.append(f"  WARNING: {w}")
        return "\n".join(lines)


def _plain(obj):
    if isinstance(obj, dict):
        return {str(k): _plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_plain(v) for v in obj]
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    return obj


def mesh_holdout(scene: Scene) -> np.ndarray:
    """Per mesh of *scene*, True when it is a holdout (``Mesh.holdout``), plus a last
    False entry (indexed by the mesh id -1 of no mesh).

    Returns
    -------
    ndarray (M + 1,) bool.
    """
    return np.array([bool(m.holdout) for m in scene.meshes] + [False], dtype=bool)


def triangle_holdout(scene: Scene, geom: Geometry) -> np.ndarray:
    """Per prepared triangle of *geom*: True when its mesh is a holdout (``Mesh.holdout``).

    Returns
    -------
    ndarray (T,) bool, aligned with ``geom.mesh``.
    """
    return mesh_holdout(scene)[geom.mesh] if geom.mesh.size else np.zeros(0, dtype=bool)


#: The render (not filter) options of :func:`make_plan` and their defaults, and the accuracy
#: knob and switches: derived from :data:`parasat.settings.SETTINGS` (kept for the old import path).
RENDER_OPTIONS = {s.name: s.default for s in SETTINGS
                  if s.name in ("jacobian", "central_step", "magnification", "tile_size", "max_footprint", "max_pixels")}
ACCURACY_OPTIONS = {s.name: s.default for s in SETTINGS if s.name in ("tolerance", "edges", "split")}


def _check_render_options(scene, settings: RenderSettings) -> None:
    """Check the scene has a camera and the render size (before anything is allocated)."""
    if scene is None or not hasattr(scene, "camera"):
        raise SceneError("render needs a parasat.scene.Scene with a camera")
    check_render_size(scene.camera.resolution_x, scene.camera.resolution_y, settings.max_pixels)


def _material_entries(scene: Scene, visible, filter_method: str, magnification):
    """The plan's per-material entries and the tables to build, for the visible materials."""
    mats = []
    tables = []
    seen_tex = set()
    for i in visible:
        mat = scene.materials[i]
        entry = {"index": i, "name": mat.name, "shading": mat.shading, "textured": mat.image is not None,
                 "alpha": float(mat.alpha), "maps": describe_parameter_maps(mat)}
        if mat.image is not None:
            tex = mat.image.texture
            rule = magnification or ("bilinear" if mat.image.interpolation == "Linear" else "filter")
            names = list(filt.tables_needed(filter_method))
            desc = f"{tex.name} {tex.width}x{tex.height}x{tex.channels} {tex.wrap}"
            tiles = [t.texture for _, t in sorted(mat.image.udim_tiles.items())] if mat.image.udim_tiles else [tex]
            if mat.image.udim_tiles:
                desc = f"UDIM {len(tiles)} tiles " + ", ".join(
                    f"{n}: {t.texture.width}x{t.texture.height}" for n, t in sorted(mat.image.udim_tiles.items()))
            entry.update({"texture": desc, "interpolation": mat.image.interpolation, "magnification": rule,
                          "tables": names, "texture_alpha": mat.texture_alpha,
                          "interpolates_srgb_encoded": mat.image.srgb_encoded is not None,
                          "nodes": describe_image_nodes(mat.image)})
            for t in tiles:
                if id(t) not in seen_tex:
                    seen_tex.add(id(t))
                    when = "if any footprint is minified" if rule == "bilinear" else "always"
                    tables.extend({"texture": t.name, "table": n, "when": when} for n in names)
        mats.append(entry)
    return mats, tables


def _stages(triangles: int, visible: int, textured: int, lighting: bool, alpha: bool) -> List[str]:
    """The stages that will run, in order (see the module docstring)."""
    stages = ["geometry"]
    if triangles:
        stages += ["rasterise", "linearise"] if textured else ["rasterise"]
        if textured:
            stages.append("filter")
        if textured < visible:
            stages.append("constant")
        if lighting:
            stages.append("lighting")
        if alpha:
            stages.append("alpha")
    stages.append("world")
    return stages


@owns_blas_threads
def make_plan(scene: Scene, method: str = "msat", **options) -> RenderPlan:
    """Decide what rendering *scene* involves, without touching a pixel.

    Parameters
    ----------
    scene : Scene
    method : str, one of :data:`parasat.filters.METHODS`.
    **options
        Render settings, as :data:`parasat.settings.SETTINGS` declares them (names,
        defaults, ranges and what each drives: ``docs/settings.md``) and
        :func:`parasat.settings.validate_settings` checks them: ``tolerance`` (the
        accuracy knob: perspective split, edge fragments, folds; it does not set msat's
        staircase bound, ``staircase_tolerance`` does), ``edges``, ``split``,
        ``jacobian``, ``central_step``, ``magnification``, ``tile_size``,
        ``max_footprint``, ``max_pixels`` and the filter options (msat's
        ``subdivisions``, ``k``, ``staircase_tolerance``; EWA's ``max_anisotropy``,
        ``alpha``; exact's ``max_rows``). A default given explicitly behaves exactly as
        leaving the setting out; None means the default for the filter options.

    Returns
    -------
    RenderPlan

    Raises
    ------
    SceneError
        If the scene is invalid (see :func:`parasat.geometry.validate_scene`).
    ValueError
        On unknown or unavailable methods and bad options (filter options:
        :class:`~parasat.filters.OptionValueError` for a bad value,
        :class:`~parasat.filters.UnknownOptionError` for an option *method* does
        not take).
    """
    if method not in filt.METHODS:
        raise ValueError(f"unknown filter method {method!r}; expected one of {', '.join(filt.METHODS)}")
    settings = validate_settings(options, method=method)
    _check_render_options(scene, settings)
    filter_options = settings.filter_options() if method_available(method) else {}
    jacobian, central_step, magnification = settings.jacobian, settings.central_step, settings.magnification
    tile_size, max_footprint = settings.tile_size, settings.max_footprint
    tolerance, edges, split = settings.tolerance, settings.edges, settings.split

    geom = prepare_geometry(scene)
    scene_part = _scene_decisions(scene, geom, method, jacobian, magnification)
    coverage = _coverage_plan(scene, geom, {"method": method, "jacobian": jacobian, "tolerance": tolerance,
                                            "edges": bool(edges), "split": bool(split)},
                              scene_part["textured"])
    stages = scene_part.pop("stages")
    if coverage["edges"] and geom.triangle_count:
        stages.insert(stages.index("world"), "edges")
    scene_part.pop("textured")
    cam = scene.camera
    return RenderPlan(scene_name=scene.name, method=method, jacobian=jacobian,
                      resolution=(int(cam.resolution_x), int(cam.resolution_y)), camera_type=cam.type,
                      per_pixel_linearisation=cam.type == "PERSP",
                      options={**filter_options,
                               "central_step": central_step if jacobian == "central" else None,
                               "tile_size": int(tile_size), "max_footprint": float(max_footprint)},
                      stages=stages, triangles=geom.counts.totals(), lights=len(scene.lights),
                      film_transparent=bool(scene.film_transparent), geometry=geom,
                      filter_options=filter_options, coverage=coverage, settings=settings, **scene_part)


def _scene_decisions(scene, geom, method, jacobian, magnification) -> dict:
    """What the visible part of *scene* calls for: the plan's materials, tables,
    lighting, shadows, alpha, stages, meshes, warnings and not-simulated list (as
    :class:`RenderPlan` fields), plus ``textured`` (the visible textured materials)."""
    # what the exporter found that is not simulated comes first
    warnings: List[str] = [str(w) for w in scene.warnings]
    holdout = triangle_holdout(scene, geom)
    visible = sorted(set(np.unique(geom.material[~holdout]).tolist()))
    textured = [i for i in visible if scene.materials[i].image is not None]
    filter_method = "exact" if jacobian == "quad" else method
    if textured:
        for m in {method, filter_method} | ({"bilinear"} if magnification != "filter" else set()):
            if not method_available(m):
                raise ValueError(f"filter method {m!r} is not available: module parasat.filters.{m} is not "
                                 f"installed (available: {', '.join(x for x in filt.METHODS if method_available(x))})")
    mats, tables = _material_entries(scene, visible, filter_method, magnification)
    not_simulated = list(NOT_SIMULATED)
    lighting, decision = _lighting_plan(scene, visible, warnings)
    not_simulated.extend(decision.not_simulated)
    alpha = any(scene.materials[i].alpha < 1.0 for i in visible) or any(
        _image_has_alpha(scene.materials[i].image) for i in textured
        if scene.materials[i].texture_alpha == "TRANSPARENCY")
    stages = _stages(geom.triangle_count, len(visible), len(textured), lighting, alpha)
    if geom.triangle_count and holdout.any():
        stages.insert(stages.index("world"), "holdout")
    warnings.extend(ray_visibility_warnings(scene, lighting, [scene.materials[i].shading for i in visible]))
    if geom.triangle_count == 0:
        warnings.append("no triangle is in the frame: the image is the world colour only")
    held = mesh_holdout(scene)
    meshes = [dict(m.as_dict(), holdout=bool(held[i])) for i, m in enumerate(geom.counts.per_mesh)]
    for entry, mesh in zip(meshes, scene.meshes):
        off = [flag[len("visible_"):] for flag in MESH_FLAGS if not getattr(mesh, flag, True)]
        if off:
            entry["ray_visibility_off"] = off
    return {"materials": mats, "tables": tables, "lighting": lighting, "alpha": alpha, "stages": stages,
            "meshes": meshes, "warnings": warnings, "not_simulated": tuple(not_simulated),
            "shadows": decision.summary(), "shadow_decision": decision, "textured": textured}


#: What each of a mesh's ray-visibility flags off does (``Mesh.visible_*``; the plan's mesh lines).
RAY_VISIBILITY_RULES = {
    "camera": "not seen by the camera (not rasterised, no coverage or edges), still blocks light as its other "
              "flags say",
    "shadow": "blocks no light's shadow rays (sun, point, spot, area, an HDRI's key lights)",
    "diffuse": "does not occlude the world light of diffuse reflection",
    "glossy": "nothing changes (parasat shows no reflections of objects)",
}


def ray_visibility_warnings(scene: Scene, lighting: bool, shadings) -> List[str]:
    """Warnings about the meshes' own ray-visibility flags (``Mesh.visible_*``).

    Parameters
    ----------
    scene : Scene, its ``meshes[0]`` the main (active) mesh.
    lighting : bool, the plan lights the scene.
    shadings : list of str, the shading models of the visible materials.

    Returns
    -------
    list of str
        The main mesh hidden from the camera (Cycles shows nothing of it); where parasat
        departs from Cycles: a glossy flag unlike the diffuse one when the specular world
        term is lit (it uses the diffuse visibility), and an HDRI world with a shadow flag
        unlike the diffuse one (Cycles mixes both by multiple importance sampling).
    """
    out = []
    if scene.meshes and not getattr(scene.meshes[0], "visible_camera", True):
        out.append(f"the main mesh {scene.meshes[0].name!r} is hidden from the camera (Object > Visibility > Ray "
                   f"Visibility > Camera off): Cycles does not show it, so neither does parasat; the image shows "
                   f"only the world and the other objects (it still casts shadows); turn Camera on to see it")
    if not lighting:
        return out
    world_glossy = scene.world_glossy and "PRINCIPLED" in shadings
    for mesh in scene.meshes:
        if world_glossy and mesh.visible_glossy != mesh.visible_diffuse:
            out.append(f"mesh {mesh.name!r}: Ray Visibility Glossy {'on' if mesh.visible_glossy else 'off'} but "
                       f"Diffuse {'on' if mesh.visible_diffuse else 'off'}: the specular world light is occluded "
                       f"with the diffuse flag (Cycles uses the glossy one)")
        if scene.environment is not None and scene.world_diffuse and mesh.visible_shadow != mesh.visible_diffuse:
            out.append(f"mesh {mesh.name!r}: Ray Visibility Shadow and Diffuse differ under an HDRI world: Cycles "
                       f"mixes the two by multiple importance sampling; parasat occludes the map's key lights with "
                       f"the shadow flag and the rest of its light with the diffuse flag")
    return out


def _lighting_plan(scene, visible, warnings: List[str]):
    """Whether the lighting pass runs and how shadows and world occlusion are computed:
    ``(lighting, ShadowDecision)`` (no ray is traced to decide); appends to *warnings*
    what the user should know."""
    lit_visible = any(scene.materials[i].shading in LIT_MODELS for i in visible)
    env = getattr(scene, "environment", None)
    bright = np.any(np.asarray(scene.world_color) > 0) if env is None else np.any(env.mean_radiance() > 0)
    world_lit = bool(bright) and (scene.world_diffuse or scene.world_glossy)
    lighting = lit_visible and (bool(scene.lights) or world_lit)
    if lit_visible and not lighting:
        warnings.append("DIFFUSE/PRINCIPLED material(s) visible but the scene has no lights and a black world: "
                        "they render black")
    if not lighting:
        return False, NOT_LIT
    if env is not None and world_lit:
        keys = env.key_lights()[0].shape[0] if scene.world_diffuse else 0
        warnings.append(f"the world is the environment map {env.name!r} (an HDRI): "
                        + (f"its brightest texels (a sun) light diffuse reflection as {keys} distant key light(s) "
                           f"with shadow rays, " if keys else "")
                        + "the rest by an irradiance table x the world visibility (rays weighted by the map), "
                          "glossy reflection from the map pre-convolved with each roughness' GGX lobe")
    return True, decide_shadows(scene, world_lit)


def _split_sentence(scene, geom, tolerance) -> str:
    """The plan's sentence on the perspective split (enabled): where it may split."""
    if scene.camera.type == "ORTHO":
        return "never (orthographic: the map is affine)"
    # the bound is largest at a triangle's farthest vertex (D = 1/depth smallest)
    sv = geom.screen.reshape(-1, 2)
    nl = nonlinearity(np.repeat(geom.coef[:, 0], 3, axis=0), sv[:, 0], sv[:, 1]).reshape(-1, 3).max(axis=1)
    need = split_counts(nl, tolerance)
    top = int(need.max(initial=1))
    return (f"pixels where the bound exceeds the tolerance: {int((need > 1).sum())} of "
            f"{geom.triangle_count} triangles may split, at most {top}x{top} "
            f"(cap {MAX_SPLIT}x{MAX_SPLIT}; cut across the depth gradient: 1 x n on a level ground plane)")


def _coverage_plan(scene, geom, settings, textured) -> dict:
    """The edge and split decisions (the plan's ``coverage``); *settings*: method,
    jacobian, tolerance, edges, split (as make_plan got them). The edge list itself is
    made by the render's setup stage (:func:`parasat.render_setup.prepare_render`)."""
    method, jacobian, tolerance, edges, split = (
        settings[k] for k in ("method", "jacobian", "tolerance", "edges", "split"))
    coverage = {"edges": bool(edges), "split": "off", "tolerance": tolerance, "fold_jump": None,
                "merge_surfaces": False}
    if edges:
        # folds (faceted surfaces bending the texture map) are a tolerance-driven refinement, like the split
        coverage["fold_jump"] = None if tolerance is None else FOLD_SCALE * tolerance
        coverage["merge_surfaces"] = tolerance is not None and tolerance >= MERGE_TOLERANCE
    split = split and tolerance is not None and bool(textured) and method in BOX_METHODS and jacobian != "quad"
    coverage["split_enabled"] = split
    if split:
        coverage["split"] = _split_sentence(scene, geom, tolerance)
    return coverage
