"""The render's setup stage: from a decided :class:`~parasat.plan.RenderPlan` to what the
per-tile work reads, prepared once per render.

The plan only decides (which stages run, the shadow mode, whether edges and the
perspective split are on). :func:`prepare_render` then does the preparation those
decisions call for, in this order:

* the material table (per material: texture, magnification rule, base colour,
  emission strength, lit or not, alpha);
* the occlusion (:func:`parasat.lighting.make_occlusion`, only when the plan lights the
  scene: joined world triangles, corner normals, and the BVH built on first ray; cached
  by geometry, so re-renders of the same meshes reuse it);
* the world behind the surfaces when it is an environment map (:mod:`parasat.environment`,
  only when the camera sees the world and the film is opaque): one footprint-filtered
  value per pixel (:func:`world_background`); and, when the plan lights the scene, its
  key lights, irradiance table and the glossy tables of the Principled materials' roughness;
* the edge pass's input (:func:`parasat.fragments.prepare_edges`, only when the plan
  turns edges on: the feature edges, the pixels they cross per tile, the fringe
  triangles), and the geometry every stage reads: the plan's prepared triangles, then
  the fringe ones (same indices for the first ``plan.geometry.triangle_count``);
* the world-visibility nodes (:func:`parasat.world_nodes.make_world_nodes`, only when the
  traced world light reaches a mesh whose seen triangles have more vertices than the
  pixels they cover): the world visibility is then sampled on a screen lattice.

Everything in a :class:`RenderSetup` is constant during the render (the occlusion's
ray caches grow, and :mod:`parasat.forked` merges them back through
:meth:`parasat.lighting.Occlusion.merge_world_cache` and
:meth:`~parasat.lighting.Occlusion.adopt_bvh`; the world nodes' values fill in as tiles ask
for them, in each process for itself: a node's value depends on the node alone).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Dict, Optional

import numpy as np

from . import environment, texel
from .area_lights import PENUMBRA_CELLS, penumbra_cells
from .camera import pixel_rays
from .fragments import EdgeContext, EdgeSetup, prepare_edges
from .geometry import Geometry
from .lighting import Occlusion, make_occlusion
from .plan import LIT_MODELS, RenderPlan, mesh_holdout, triangle_holdout
from .scene import Scene
from .settings import BY_NAME
from .world_nodes import WorldNodes, make_world_nodes

#: Central-difference step (pixels) when the plan has none (jacobian other than "central"):
#: the setting's default (:data:`parasat.settings.SETTINGS`).
DEFAULT_CENTRAL_STEP = BY_NAME["central_step"].default
#: Pixels whose environment background is computed at once (:func:`world_background`).
BACKGROUND_CHUNK = 65536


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
    color_attribute : ndarray (M,) bool, untextured materials coloured by the mesh's
        corner colours.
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
                   color_attribute=np.array([bool(m.color_attribute) for m in mats]))


@dataclass(frozen=True)
class RenderSetup:
    """Everything constant during one render, for the per-tile work.

    Attributes
    ----------
    scene : Scene; plan : RenderPlan.
    geometry : Geometry, the plan's prepared triangles followed by the edge pass's
        fringe triangles (the plan's geometry itself when edges are off).
    materials : MaterialTable.
    camera_to_world : ndarray (4, 4), the camera's ``matrix_world``.
    world : ndarray (4,), the world colour the camera sees (black when the world's camera
        ray visibility is off), alpha 1.
    central_step : float, central-difference step in pixels.
    holdout : ndarray (T,) bool, per triangle of :attr:`geometry`: its mesh is a holdout.
    mesh_holdout : ndarray (M + 1,) bool, per mesh (:func:`parasat.plan.mesh_holdout`).
    occlusion : parasat.lighting.Occlusion or None (None: nothing is lit).
    edges : parasat.fragments.EdgeSetup or None (None: edges off, or no feature edge
        crosses the frame).
    edge_context : parasat.fragments.EdgeContext or None, the edge pass's settings.
    split_tolerance : float or None, the perspective split's tolerance (None: no split).
    background : ndarray (H, W, 3) float32 or None, the environment map the camera sees at
        each pixel (row 0 at the bottom), in place of :attr:`world`; None: the uniform world.
    penumbra_cells : int, area lights' penumbra cells per side for the accuracy knob
        (:func:`parasat.area_lights.penumbra_cells`).
    world_nodes : parasat.world_nodes.WorldNodes or None, the screen lattice the traced
        world visibility is sampled on (None: per vertex, :mod:`parasat.lighting`).
    """

    scene: Scene
    plan: RenderPlan
    geometry: Geometry
    materials: MaterialTable
    camera_to_world: np.ndarray
    world: np.ndarray
    central_step: float
    holdout: np.ndarray
    mesh_holdout: np.ndarray
    occlusion: Optional[Occlusion] = None
    edges: Optional[EdgeSetup] = None
    edge_context: Optional[EdgeContext] = None
    split_tolerance: Optional[float] = None
    background: Optional[np.ndarray] = None
    penumbra_cells: int = PENUMBRA_CELLS
    world_nodes: Optional[WorldNodes] = None

    def world_behind(self, x, y) -> np.ndarray:
        """The world colour (n, 3) the camera sees at pixel positions (*x*, *y*) (pixel
        units; the pixel holding each point): :attr:`background` there, else :attr:`world`."""
        x = np.asarray(x, dtype=np.float64).reshape(-1)
        if self.background is None:
            return np.broadcast_to(self.world[:3], (x.size, 3))
        h, w = self.background.shape[:2]
        i = np.clip(np.floor(x).astype(np.int64), 0, w - 1)
        j = np.clip(np.floor(np.asarray(y, dtype=np.float64).reshape(-1)).astype(np.int64), 0, h - 1)
        return self.background[j, i]

    @property
    def method(self) -> str:
        """The plan's filter method."""
        return self.plan.method

    @property
    def filter_options(self) -> dict:
        """The plan's filter options (what the filter is called with)."""
        return self.plan.filter_options

    @property
    def max_footprint(self) -> float:
        """The Jacobian clamp, UV units per pixel."""
        return self.plan.options["max_footprint"]


def _edge_setup(scene: Scene, plan: RenderPlan) -> Optional[EdgeSetup]:
    """The edge pass's input when the plan turns edges on (None: off, or no feature edge
    crosses the frame)."""
    geom = plan.geometry
    cov = plan.coverage or {}
    if not cov.get("edges") or not geom.triangle_count:
        return None
    lit = [m["index"] for m in plan.materials if m["shading"] in LIT_MODELS] if plan.lighting else []
    textured = [m["index"] for m in plan.materials if m["textured"]]
    return prepare_edges(scene, geom, plan.options["tile_size"], lit, fold_jump=cov.get("fold_jump"),
                         fold_materials=textured)


def _edge_context(scene: Scene, plan: RenderPlan, table: MaterialTable) -> EdgeContext:
    """The edge pass's settings: per textured material the texture it filters (in its
    filter space; None for UDIM images, read through the texel step per fragment)."""
    mats = scene.materials
    # None: no single filter texture (UDIM tiles, images combined): the texel step per fragment
    textures = {mi: (None if _texel_step_only(mats[mi].image)
                     else texel.filter_texture(mats[mi].image, mats[mi].texture_alpha))
                for mi in table.textures}
    linear = frozenset(mi for mi, tex in textures.items() if tex is not None and texel.reads_bilinear_average(
        mats[mi].image, table.magnification.get(mi), plan.method))
    cov = plan.coverage or {}
    return EdgeContext(scene=scene, textures=textures, rules=dict(table.magnification), method=plan.method,
                       filter_options=dict(plan.filter_options), tolerance=cov.get("tolerance"),
                       max_footprint=plan.options["max_footprint"], holdout=mesh_holdout(scene),
                       merge_surfaces=bool(cov.get("merge_surfaces")), linear_images=linear)


def _texel_step_only(image) -> bool:
    """True when an image has no single filter texture whose box average is its pixel average, so
    that edge fragments read it through the texel step (:func:`parasat.texel.surface_rgba`): UDIM
    tiles, images combined with others, and 8-bit sRGB images with Linear interpolation (Cycles
    interpolates their encoded bytes: decode(bilinear) magnified, cell means minified)."""
    return bool(image.udim_tiles) or image.combination is not None or (
        image.srgb_encoded is not None and image.interpolation == "Linear")


def _glossy_roughnesses(scene: Scene, plan: RenderPlan) -> list:
    """The roughness constants of the visible Principled materials (the environment's glossy
    tables they read; the levels a roughness image mixes are made when first read)."""
    return sorted({float(scene.materials[m["index"]].roughness) for m in plan.materials
                   if m["shading"] == "PRINCIPLED"})


def world_background(scene: Scene, plan: RenderPlan) -> Optional[np.ndarray]:
    """The environment map behind every pixel, (H, W, 3) radiance averaged over each
    pixel's footprint by the plan's filter (:func:`parasat.environment.background`), row 0
    at the bottom; None when the scene has no map, the camera does not see the world or
    the film is transparent."""
    env = scene.environment
    if env is None or not scene.world_camera or plan.film_transparent:
        return None
    w, h = plan.geometry.width, plan.geometry.height
    out = np.empty((h, w, 3), dtype=np.float32)
    rows = max(1, BACKGROUND_CHUNK // w)  # bounded temporaries on large images
    for j0 in range(0, h, rows):
        y, x = np.mgrid[j0:min(h, j0 + rows), 0:w] + 0.5
        x, y = x.reshape(-1), y.reshape(-1)

        def directions_at(dx, dy, x=x, y=y):
            return pixel_rays(scene.camera, x + dx, y + dy)[1]

        values = environment.background(env, directions_at, plan.method, plan.filter_options)
        out[j0:j0 + rows] = values.reshape(-1, w, 3)
    return out


def prepare_render(scene: Scene, plan: RenderPlan) -> RenderSetup:
    """Prepare what the per-tile work of rendering *scene* under *plan* reads.

    Parameters
    ----------
    scene : Scene, the scene the plan was made for.
    plan : RenderPlan, from :func:`parasat.plan.make_plan`.

    Returns
    -------
    RenderSetup
    """
    table = MaterialTable.build(scene, plan)
    occlusion = make_occlusion(scene, plan.shadow_decision) if plan.lighting else None
    if plan.lighting and scene.environment is not None:  # its tables, shared by forked workers
        scene.environment.prepare(_glossy_roughnesses(scene, plan) if scene.world_glossy else [])
    edges = _edge_setup(scene, plan)
    geometry = edges.geometry if edges is not None else plan.geometry
    cov = plan.coverage or {}
    split = cov.get("tolerance") if cov.get("split_enabled") else None
    return RenderSetup(scene=scene, plan=plan, geometry=geometry, materials=table,
                       camera_to_world=np.asarray(scene.camera.matrix_world, dtype=np.float64),
                       world=np.append(scene.world_color if scene.world_camera else np.zeros(3), 1.0),
                       central_step=plan.options.get("central_step") or DEFAULT_CENTRAL_STEP,
                       holdout=triangle_holdout(scene, geometry), mesh_holdout=mesh_holdout(scene),
                       occlusion=occlusion, edges=edges,
                       edge_context=_edge_context(scene, plan, table) if edges is not None else None,
                       split_tolerance=split, background=world_background(scene, plan),
                       penumbra_cells=penumbra_cells(cov.get("tolerance")),
                       world_nodes=make_world_nodes(scene, plan.geometry, occlusion) if _world_lit(scene) else None)


def _world_lit(scene: Scene) -> bool:
    """True when the world lights the surfaces (a colour or environment map above zero,
    reaching diffuse or glossy closures)."""
    env = scene.environment
    world = np.asarray(scene.world_color, dtype=np.float64) if env is None else env.mean_radiance()
    return bool(np.any(world > 0)) and bool(scene.world_diffuse or scene.world_glossy)
