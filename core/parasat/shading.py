"""The colouring of surface samples, one path for interior pixels and edge fragments:
texel colour -> shading -> compositing (:func:`colour_samples`).

A sample (:class:`ShadingSamples`) is a point on a triangle: its shading point, the
point its base colour is read at, its material and its texel-step colour (the filtered
texture, premultiplied by the texture opacity, :mod:`parasat.texel`). Interior pixels
are one sample at the pixel centre; an edge pixel's visible fragments are one sample
each (:mod:`parasat.fragments`), summed by area by the renderer.

* Base colour (untextured materials): the material's base colour, or the mesh's corner
  colours at the sample's colour point; alpha 1 (as in Blender, the base colour's alpha
  is not transparency).
* Shading: EMISSION multiplies by the emission strength; DIFFUSE and PRINCIPLED
  surfaces get the radiance from lights and world with the plan's shadows
  (:func:`surface_radiance`); the material's alpha multiplies colour and alpha.
* Compositing: premultiplied colour and alpha (transparent film), or over the world
  colour with alpha 1 (opaque film).

Blender's power units: SUN ``power`` is irradiance in W/m^2 (E = power cos(theta));
POINT and SPOT ``power`` is watts, radiant intensity power / (4 pi) W/sr
(E = power cos(theta) / (4 pi r^2)); SPOT multiplies by Blender's cone falloff
``smoothstep((cos a - cos(size/2)) / ((1 - cos(size/2)) blend))``
(:func:`parasat.lighting.light_arrivals`). Surfaces are two-sided: the shading
normal is turned to the side the camera sees. The BSDFs are in :mod:`parasat.brdf`,
light visibility and world occlusion in :mod:`parasat.lighting`. Conventions checked
against Cycles are listed in ``docs/precision.md``.
"""
from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Optional

import numpy as np

from . import lighting
from .area_lights import PENUMBRA_CELLS
from .geometry import corner_color_at
from .parameters import (bump_mapped, emission_from_maps, normal_mapped, normal_parts, parameter_values,
                         widened_roughness)
from .samples import shading_points, surface_samples
from .scene import Scene


@dataclass
class ShadingSamples:
    """Surface samples to colour (n rows).

    Attributes
    ----------
    triangle : ndarray (n,) int, triangle of the render setup's geometry.
    x, y : ndarray (n,), the shading point, pixel coordinates (pixel (i, j) has centre
        (i + 0.5, j + 0.5)); a pixel centre for interior pixels, a fragment's polygon
        centroid (inside its triangle) for edge fragments.
    material : ndarray (n,) int, material index.
    rgba : ndarray (n, 4), the texel step's premultiplied colour and texture opacity for
        rows of textured materials (the other rows are filled by the base-colour rule).
    textured : ndarray (n,) bool, rows whose *rgba* comes from a texture.
    cx, cy : ndarray (n,) or None, where untextured materials read the mesh's corner
        colours (a fragment's visible centroid: the colour is linear over the triangle,
        so its average is its value there); None: (x, y).
    area : ndarray (n,) or None, an edge fragment's visible area (square pixels): its
        parameter, normal and bump maps are read over a footprint of that area around
        (x, y) instead of the whole pixel's; None: whole pixels.
    """

    triangle: np.ndarray
    x: np.ndarray
    y: np.ndarray
    material: np.ndarray
    rgba: np.ndarray
    textured: np.ndarray
    cx: Optional[np.ndarray] = None
    cy: Optional[np.ndarray] = None
    area: Optional[np.ndarray] = None

    def take(self, rows) -> "ShadingSamples":
        """The samples *rows* (an index or bool array)."""
        return ShadingSamples(self.triangle[rows], self.x[rows], self.y[rows], self.material[rows], self.rgba[rows],
                              self.textured[rows], None if self.cx is None else self.cx[rows],
                              None if self.cy is None else self.cy[rows],
                              None if self.area is None else self.area[rows])


def base_rgba(setup, samples: ShadingSamples, tally=None) -> np.ndarray:
    """RGBA (n, 4) of *samples*: their texel colour where textured, else the base colour
    (the mesh's corner colours at (cx, cy) for materials with a colour attribute), alpha 1.

    Parameters
    ----------
    setup : parasat.render_setup.RenderSetup
    samples : ShadingSamples
    tally : the render's tally or None; counts ``pixels_constant`` and the "constant" stage.
    """
    rgba = np.array(samples.rgba, dtype=np.float64)
    const = ~samples.textured
    if not const.any():
        return rgba
    table, mats = setup.materials, samples.material
    if tally is not None:
        tally.ran.add("constant")
        tally.count("pixels_constant", const.sum())
    rgba[const] = table.base_color[mats[const]]
    attribute = const & table.color_attribute[mats]
    if attribute.any():
        cx = samples.x if samples.cx is None else samples.cx
        cy = samples.y if samples.cy is None else samples.cy
        rgba[attribute] = corner_color_at(setup.geometry, samples.triangle[attribute], cx[attribute], cy[attribute])
    rgba[const, 3] = 1.0
    return rgba


def shaded_surface(setup, samples: ShadingSamples, rgba, tally=None, pixel_shadow_edges: bool = True):
    """Shaded surface colour (n, 3), premultiplied by the texture opacity and the
    material's alpha, and the clipped alpha (n,) (emission, Lambert or Principled).

    Parameters
    ----------
    setup : parasat.render_setup.RenderSetup
    samples : ShadingSamples; rgba : (n, 4) their colour from :func:`base_rgba`.
    tally : the render's tally or None (counts lit and alpha pixels).
    pixel_shadow_edges : bool, the shading points are whole pixels' centres: shadow-edge
        pixels are re-sampled over the pixel (False for edge fragments: one shadow ray
        per light at the fragment's point).
    """
    plan, table = setup.plan, setup.materials
    mats = samples.material
    n = mats.size
    rgb = rgba[:, :3] * table.strength[mats][:, None]
    lit = table.lit[mats]
    if lit.any():
        d = np.nonzero(lit)[0]
        if plan.lighting:
            if tally is not None:
                tally.ran.add("lighting")
                tally.count("pixels_lit", d.size)
            rgb[d] = surface_radiance(setup, samples.take(d), rgb[d], pixel_shadow_edges=pixel_shadow_edges)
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


def composite(setup, rgb, alpha, behind=None) -> np.ndarray:
    """RGBA (n, 4) of premultiplied surface colour *rgb* (n, 3) with *alpha* (n,):
    itself with the transparent film, over the world colour (alpha 1) otherwise: *behind*
    (n, 3), the world the camera sees at each sample's pixel
    (:meth:`parasat.render_setup.RenderSetup.world_behind`), or the uniform world colour."""
    out = np.empty((rgb.shape[0], 4))
    if setup.plan.film_transparent:
        out[:, :3] = rgb
        out[:, 3] = alpha
    else:
        world = setup.world[None, :3] if behind is None else behind
        out[:, :3] = rgb + world * (1.0 - alpha[:, None])
        out[:, 3] = 1.0
    return out


def colour_samples(setup, samples: ShadingSamples, tally=None, pixel_shadow_edges: bool = True) -> np.ndarray:
    """The composited RGBA (n, 4) of *samples*: base colour, shading, compositing
    (:func:`base_rgba`, :func:`shaded_surface`, :func:`composite`)."""
    rgba = base_rgba(setup, samples, tally)
    rgb, alpha = shaded_surface(setup, samples, rgba, tally, pixel_shadow_edges)
    behind = setup.world_behind(samples.x, samples.y) if getattr(setup, "background", None) is not None else None
    return composite(setup, rgb, alpha, behind)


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
    for arr in lighting.light_arrivals(scene, points_world):
        cos = np.maximum((normals_world * arr.direction).sum(axis=1), 0.0)
        e += arr.irradiance * cos[:, None]
    return e


def view_facing(geom, tri, x, y, camera_to_world):
    """The surface points at screen positions (*x*, *y*) (pixel units, (n,)) on triangles
    *tri* (n,) of *geom*, as shading sees them.

    Returns
    -------
    points : (n, 3) world positions; normals : (n, 3) unit interpolated shading normals
    and geo : (n, 3) unit geometric normals, both turned to the camera (two-sided
    surfaces); wi : (n, 3) unit directions to the camera.
    """
    c2w = camera_to_world
    pc, nrm = shading_points(geom, tri, x, y)
    pw = pc @ c2w[:3, :3].T + c2w[:3, 3]
    geo = geom.normal_world[tri]
    view_axis = -c2w[:3, 2] / np.linalg.norm(c2w[:3, 2])
    view = (pw - c2w[:3, 3]) if not geom.ortho else np.broadcast_to(view_axis, pw.shape)
    flip = (geo * view).sum(axis=1) > 0  # back side seen: shade the side facing the camera
    nrm = np.where(flip[:, None], -nrm, nrm)
    geo = np.where(flip[:, None], -geo, geo)
    wi = -view / np.linalg.norm(view, axis=1)[:, None]
    return pw, nrm, geo, wi


def _map_footprints(setup, samples: ShadingSamples):
    """The analytic footprints of *samples* at their shading points when some material
    among them reads parameter, normal or bump maps (one linearisation for all), else None;
    an edge fragment's footprint is scaled to its visible area (``samples.area``)."""
    mats = setup.scene.materials
    if not any(mats[int(mi)].parameter_images or mats[int(mi)].normal_map is not None
               or mats[int(mi)].bump_map is not None for mi in np.unique(samples.material)):
        return None
    footprints = surface_samples(setup.geometry, samples.triangle, samples.x, samples.y, jacobian="analytic",
                                 max_footprint=setup.max_footprint)
    if samples.area is not None:  # an edge fragment's maps: over its visible area, not across the mesh border
        footprints.jacobian = footprints.jacobian * np.sqrt(np.clip(samples.area, 1e-6, 1.0))[:, None, None]
    return footprints


#: Sub-pixel points per side over which an environment map's glossy reflection is averaged
#: (a highlight smaller than the pixel is spread over it, as Cycles' box pixel filter does).
ENV_GLOSSY_SAMPLES = 4


def _pixel_reflections(setup, samples: ShadingSamples, nrm, centre_normals):
    """Unit mirror directions (n, k^2, 3) at k x k points spread over each sample's pixel
    (:data:`ENV_GLOSSY_SAMPLES`), on the sample's triangle: the view-facing interpolated
    normal there, offset by what normal mapping changed at the centre (*nrm* minus the
    interpolated *centre_normals*); None when no environment map lights glossy reflection
    of a Principled material among *samples*."""
    scene = setup.scene
    if getattr(scene, "environment", None) is None or not scene.world_glossy:
        return None
    if not any(scene.materials[int(mi)].shading == "PRINCIPLED" for mi in np.unique(samples.material)):
        return None
    k = ENV_GLOSSY_SAMPLES
    offs = (np.arange(k) + 0.5) / k - 0.5
    out = np.empty((samples.x.size, k * k, 3))
    for s, (dy, dx) in enumerate((dy, dx) for dy in offs for dx in offs):
        _, n_s, _, wi_s = view_facing(setup.geometry, samples.triangle, samples.x + dx, samples.y + dy,
                                       setup.camera_to_world)
        n_s = n_s + (nrm - centre_normals)
        n_s /= np.maximum(np.linalg.norm(n_s, axis=1), 1e-300)[:, None]
        r = 2.0 * (n_s * wi_s).sum(axis=1)[:, None] * n_s - wi_s
        out[:, s] = r / np.maximum(np.linalg.norm(r, axis=1), 1e-300)[:, None]
    return out


#: Largest distance between the points of edge fragments of one pixel that share their area-light
#: visibility, in units of the world size of a pixel there; and the smallest cosine between their
#: geometric normals.
SHADOW_GROUP_GAP = 1.0
SHADOW_GROUP_COSINE = 0.95


def _fragment_shadow_groups(setup, samples: ShadingSamples, pw, geo, subpixel_points):
    """Labels (n,) grouping the edge fragments of each pixel into pieces of one surface, for
    :attr:`parasat.lighting.SurfacePoints.shadow_groups`, or None when no area light casts
    shadows. Within a pixel, fragments sorted by distance to the camera chain into one group
    while each is within :data:`SHADOW_GROUP_GAP` pixel widths (world size of a pixel on its
    triangle's plane, the smaller of the two pixel axes) of the one before and their
    geometric normals *geo* agree to :data:`SHADOW_GROUP_COSINE`: neighbouring triangles of
    one surface, not a silhouette over what lies behind it. At the default accuracy knob only
    (:func:`parasat.area_lights.penumbra_cells`)."""
    if setup.occlusion is None or not any(li.type == "AREA" and li.cast_shadow for li in setup.scene.lights):
        return None
    if setup.penumbra_cells != PENUMBRA_CELLS:  # a finer accuracy knob: every fragment its own
        return None
    n = samples.x.size
    if n < 2:
        return None
    idx = np.arange(n)
    width = np.minimum(np.linalg.norm(subpixel_points(idx, 1.0, 0.0) - pw, axis=1),
                       np.linalg.norm(subpixel_points(idx, 0.0, 1.0) - pw, axis=1))
    columns = setup.scene.camera.resolution_x + 1
    pixel = np.floor(samples.y).astype(np.int64) * columns + np.floor(samples.x).astype(np.int64)
    depth = np.linalg.norm(pw - setup.camera_to_world[:3, 3][None, :], axis=1)
    order = np.lexsort((depth, pixel))
    p, w, g = pw[order], width[order], geo[order]
    split = np.ones(n, dtype=bool)
    split[1:] = ((pixel[order][1:] != pixel[order][:-1])
                 | (np.linalg.norm(p[1:] - p[:-1], axis=1) > SHADOW_GROUP_GAP * np.maximum(w[1:], w[:-1]))
                 | ((g[1:] * g[:-1]).sum(axis=1) < SHADOW_GROUP_COSINE))
    labels = np.empty(n, dtype=np.int64)
    labels[order] = np.cumsum(split) - 1
    return labels


def surface_radiance(setup, samples: ShadingSamples, colour, *, pixel_shadow_edges: bool = True) -> np.ndarray:
    """Outgoing radiance (n, 3) of DIFFUSE and PRINCIPLED surfaces at the shading points.

    Parameters
    ----------
    setup : parasat.render_setup.RenderSetup, its geometry and occlusion (None: no
        shadows, world visibility 1).
    samples : ShadingSamples, each of a DIFFUSE or PRINCIPLED material.
    colour : (n, 3) linear surface (base) colour.
    pixel_shadow_edges : bool, the points are whole pixels' centres: shadow-edge pixels
        are re-sampled at sub-pixel points of the same triangle's plane (False: one
        shadow ray per point and light, as for edge fragments).

    Returns
    -------
    ndarray (n, 3), :func:`parasat.lighting.shade` at the view-facing surface points,
    with the materials' parameter maps (:func:`parasat.parameters.parameter_values`,
    :func:`parasat.parameters.emission_from_maps`), normal maps
    (:func:`parasat.parameters.normal_mapped`) and bump maps read at each point's footprint;
    an environment map's glossy light averaged over the pixel (:func:`_pixel_reflections`)
    when the points are whole pixels.
    """
    geom, occ, c2w = setup.geometry, setup.occlusion, setup.camera_to_world
    tri, x, y, mats = samples.triangle, samples.x, samples.y, samples.material
    footprints = _map_footprints(setup, samples)
    pw, nrm, geo, wi = view_facing(geom, tri, x, y, c2w)
    centre_normals = nrm

    def subpixel_points(idx, dx, dy):  # world points at pixel offsets, on the pixel's triangle plane
        pcs, _ = shading_points(geom, tri[idx], x[idx] + dx, y[idx] + dy)
        return pcs @ c2w[:3, :3].T + c2w[:3, 3]

    nrm = normal_mapped(setup, samples, nrm, footprints)
    nrm = bump_mapped(setup, samples, nrm, footprints, subpixel_points)
    maps = parameter_values(setup, samples, footprints)
    gid = occ.offsets[geom.mesh[tri]] + geom.source[tri] if occ is not None else None

    nodes = {"screen_xy": np.stack([x, y], axis=1), "world_nodes": getattr(setup, "world_nodes", None)}
    if pixel_shadow_edges:
        pixel_ij = np.stack([np.floor(x), np.floor(y)], axis=1).astype(np.int64)
        surface = lighting.SurfacePoints(pw, gid, nrm, geo, wi, pixel_ij=pixel_ij, subpixel_points=subpixel_points,
                                         reflections=_pixel_reflections(setup, samples, nrm, centre_normals),
                                         penumbra_cells=setup.penumbra_cells, **nodes)
    else:
        surface = lighting.SurfacePoints(pw, gid, nrm, geo, wi, penumbra_cells=setup.penumbra_cells,
                                         shadow_groups=_fragment_shadow_groups(setup, samples, pw, geo, subpixel_points),
                                         **nodes)
    parts = normal_parts(setup, samples, centre_normals, footprints)
    if parts is None:
        out = lighting.shade(setup.scene, occ, mats, colour, surface, parameters=maps)
    else:
        out = _shade_with_parts(setup, samples, colour, surface, maps, parts, footprints)
    return out if footprints is None else out + emission_from_maps(setup, samples, footprints)


def _surface_rows(surface, rows):
    """The :class:`parasat.lighting.SurfacePoints` of *surface*'s points *rows* (repeats allowed)."""
    def take(a):
        return None if a is None else a[rows]

    sub = None if surface.subpixel_points is None else (lambda idx, dx, dy: surface.subpixel_points(rows[idx], dx, dy))
    return lighting.SurfacePoints(surface.points[rows], take(surface.gid), surface.n_shading[rows],
                                  surface.ng_view[rows], surface.wi[rows], pixel_ij=take(surface.pixel_ij),
                                  subpixel_points=sub, reflections=take(surface.reflections),
                                  shadow_groups=take(surface.shadow_groups), penumbra_cells=surface.penumbra_cells,
                                  screen_xy=take(surface.screen_xy), world_nodes=surface.world_nodes)


def _shade_with_parts(setup, samples, colour, surface, maps, parts, footprints):
    """:func:`parasat.lighting.shade` with the points of *parts* (:func:`parasat.parameters.normal_parts`)
    shaded once per part of their footprint, at the part's mean normal with the roughness widened
    by the part's slope variance, and averaged; the other points as they are."""
    idx, part_normals, part_variance = parts
    n, p = samples.material.size, part_normals.shape[1]
    out = np.zeros((n, 3))
    rest = np.setdiff1d(np.arange(n), idx)
    if rest.size:
        out[rest] = lighting.shade(setup.scene, setup.occlusion, samples.material[rest], colour[rest],
                                   _surface_rows(surface, rest), parameters={k: v[rest] for k, v in maps.items()})
    rows = np.repeat(idx, p)
    sub = replace(_surface_rows(surface, rows), n_shading=part_normals.reshape(-1, 3))
    base = parameter_values(setup, samples, footprints, widen=False)
    s = next(iter(base.values())).shape[1] if base else 1
    constant = np.array([m.roughness for m in setup.scene.materials])[samples.material[rows]]
    rough = base["roughness"][rows] if "roughness" in base else np.full((rows.size, s), np.nan)
    rough = np.where(np.isnan(rough), constant[:, None], rough)
    params = {k: v[rows] for k, v in base.items() if k != "roughness"}
    params["roughness"] = widened_roughness(rough, part_variance.reshape(-1, 1))
    shaded = lighting.shade(setup.scene, setup.occlusion, samples.material[rows], colour[rows], sub,
                            parameters=params)
    out[idx] = shaded.reshape(idx.size, p, 3).mean(axis=1)
    return out
