"""Shading of lit surfaces at pixel centres: irradiance, and the radiance of DIFFUSE and
PRINCIPLED surfaces from lights and world with the plan's shadows.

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

import numpy as np

from . import lighting
from .parameters import normal_mapped
from .samples import shading_points
from .scene import Scene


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


def _view_facing(geom, tri, x, y, camera_to_world):
    """World points, shading and geometric normals turned to the camera, and the unit
    directions to the camera, at pixel centres (x, y) on triangles *tri*."""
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


def surface_irradiance(scene: Scene, geom, tri, x, y, camera_to_world) -> np.ndarray:
    """Irradiance (n, 3) at the surfaces seen at pixel centres, two-sided, no shadows.

    Parameters
    ----------
    scene : Scene
    geom : parasat.geometry.Geometry
    tri : (n,) int, triangle index per pixel; x, y : (n,) pixel-centre coordinates.
    camera_to_world : (4, 4) the camera's ``matrix_world``.

    Returns
    -------
    ndarray (n, 3)
        :func:`irradiance` at the surface points with the interpolated shading
        normal, flipped where the camera sees the triangle's back side.
    """
    pw, nrm, _geo, _wi = _view_facing(geom, tri, x, y, camera_to_world)
    return irradiance(scene, pw, nrm)


def surface_radiance(scene: Scene, plan, tri, x, y, mats, colour, camera_to_world, *,
                     pixel_shadow_edges: bool = True, parameters=None) -> np.ndarray:
    """Outgoing radiance (n, 3) of DIFFUSE and PRINCIPLED surfaces seen at pixel centres.

    Parameters
    ----------
    scene : Scene
    plan : parasat.plan.RenderPlan, its geometry and occlusion (``plan.occlusion``:
        None renders without shadows and with world visibility 1).
    tri : (n,) int, triangle index per pixel; x, y : (n,) pixel-centre coordinates
        (pixel (i, j) has centre (i + 0.5, j + 0.5)).
    mats : (n,) material index per pixel (each DIFFUSE or PRINCIPLED).
    colour : (n, 3) linear surface (base) colour.
    camera_to_world : (4, 4) the camera's ``matrix_world``.
    pixel_shadow_edges : bool, the points are whole pixels' centres: shadow-edge pixels
        are re-sampled at sub-pixel points of the same triangle's plane (False: one
        shadow ray per point and light, as for edge fragments).
    parameters : dict or None, per-point PRINCIPLED parameters from images (see
        :func:`parasat.lighting.shade`).

    Returns
    -------
    ndarray (n, 3), :func:`parasat.lighting.shade` at the view-facing surface points.
    """
    geom = plan.geometry
    occ = plan.occlusion
    pw, nrm, geo, wi = _view_facing(geom, tri, x, y, camera_to_world)
    nrm = normal_mapped(scene, geom, tri, x, y, mats, nrm, method=plan.method, options=plan.filter_options,
                        max_footprint=plan.options["max_footprint"])
    gid = occ.offsets[geom.mesh[tri]] + geom.source[tri] if occ is not None else None
    c2w = camera_to_world

    def subpixel_points(idx, dx, dy):  # world points at pixel offsets, on the pixel's triangle plane
        pcs, _ = shading_points(geom, tri[idx], x[idx] + dx, y[idx] + dy)
        return pcs @ c2w[:3, :3].T + c2w[:3, 3]

    if pixel_shadow_edges:
        pixel_ij = np.stack([np.floor(x), np.floor(y)], axis=1).astype(np.int64)
        surface = lighting.SurfacePoints(pw, gid, nrm, geo, wi, pixel_ij=pixel_ij, subpixel_points=subpixel_points)
    else:
        surface = lighting.SurfacePoints(pw, gid, nrm, geo, wi)
    return lighting.shade(scene, occ, mats, colour, surface, parameters=parameters)
