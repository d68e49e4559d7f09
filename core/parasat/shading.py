"""Lighting: irradiance from the scene's lights at surface points (Lambert, no shadows).

Blender's power units: SUN ``power`` is irradiance in W/m^2 (E = power cos(theta));
POINT and SPOT ``power`` is watts, radiant intensity power / (4 pi) W/sr
(E = power cos(theta) / (4 pi r^2)); SPOT multiplies by Blender's cone falloff
``smoothstep((cos a - cos(size/2)) / ((1 - cos(size/2)) blend))``. Surfaces are
two-sided: the shading normal is turned to the side the camera sees. Conventions
checked against Cycles are listed in ``docs/precision.md``.
"""
from __future__ import annotations

import numpy as np

from .samples import shading_points
from .scene import Scene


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


def surface_irradiance(scene: Scene, geom, tri, x, y, camera_to_world) -> np.ndarray:
    """Irradiance (n, 3) at the surfaces seen at pixel centres, two-sided.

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
    c2w = camera_to_world
    pc, nrm = shading_points(geom, tri, x, y)
    pw = pc @ c2w[:3, :3].T + c2w[:3, 3]
    geo = geom.normal_world[tri]
    view_axis = -c2w[:3, 2] / np.linalg.norm(c2w[:3, 2])
    view = (pw - c2w[:3, 3]) if not geom.ortho else np.broadcast_to(view_axis, pw.shape)
    flip = (geo * view).sum(axis=1) > 0  # back side seen: shade the side facing the camera
    nrm = np.where(flip[:, None], -nrm, nrm)
    return irradiance(scene, pw, nrm)
