"""Shared builders for the renderer tests (plain functions, imported by the tests)."""
from __future__ import annotations

import importlib.util

import numpy as np
import pytest

from parasat.scene import Camera, ImageTexture, Light, Material, Mesh, Scene
from parasat.texture import Texture


def available(method: str) -> bool:
    """True if ``parasat.filters.<method>`` is installed."""
    return importlib.util.find_spec(f"parasat.filters.{method}") is not None


def need(*methods):
    """Skip the calling test unless every filter module in *methods* is installed."""
    missing = [m for m in methods if not available(m)]
    if missing:
        pytest.skip(f"filter module(s) not installed yet: {', '.join(missing)}")


def first_available(*methods):
    """The first installed method of *methods*, or skip."""
    for m in methods:
        if available(m):
            return m
    pytest.skip(f"none of the filter modules {methods} is installed")


def look_at(eye, target, up=(0.0, 0.0, 1.0)) -> np.ndarray:
    """Camera-to-world matrix of a camera at *eye* looking at *target* (camera -Z
    toward the target, +Y as close to *up* as possible)."""
    eye = np.asarray(eye, dtype=float)
    f = np.asarray(target, dtype=float) - eye
    f /= np.linalg.norm(f)
    r = np.cross(f, up)
    if np.linalg.norm(r) < 1e-9:
        r = np.cross(f, (0.0, 1.0, 0.0))
    r /= np.linalg.norm(r)
    u = np.cross(r, f)
    m = np.eye(4)
    m[:3, 0], m[:3, 1], m[:3, 2], m[:3, 3] = r, u, -f, eye
    return m


def quad_mesh(corners, uv_corners, name="quad", material=0) -> Mesh:
    """Two triangles (0, 1, 2), (0, 2, 3) over four corners with per-corner UVs."""
    pos = np.asarray(corners, dtype=float)
    uv = np.asarray(uv_corners, dtype=float)
    tris = np.array([[0, 1, 2], [0, 2, 3]])
    return Mesh(name, pos, tris, uv[tris], material_index=np.full(2, material))


def plane_uv(points, origin, eu, ev):
    """UV of world *points* on a plane: u = (p - origin) . eu / |eu|^2, likewise v."""
    d = np.asarray(points, dtype=float) - origin
    return np.stack([d @ eu / (eu @ eu), d @ ev / (ev @ ev)], axis=-1)


def textured(pixels, wrap="repeat", interpolation="Closest", shading="EMISSION", name="m", **kw) -> Material:
    """A material with an image texture."""
    return Material(name=name, image=ImageTexture(Texture(pixels, wrap=wrap, name=name + "_tex"),
                                                  interpolation=interpolation), shading=shading, **kw)


def slanted_plane_scene(res=(48, 36), cam_type="PERSP", interpolation="Closest", tex=None):
    """A textured plane z = 0 spanning [-4, 4] x [-1, 12], UV = world xy / 2, seen at
    an angle by a camera at (0.3, -3, 2.5)."""
    origin = np.array([-4.0, -1.0, 0.0])
    eu, ev = np.array([2.0, 0.0, 0.0]), np.array([0.0, 2.0, 0.0])
    corners = np.array([[-4, -1, 0], [4, -1, 0], [4, 12, 0], [-4, 12, 0]], dtype=float)
    mesh = quad_mesh(corners, plane_uv(corners, origin, eu, ev))
    cam = Camera(matrix_world=look_at((0.3, -3.0, 2.5), (0.0, 4.0, 0.0)), type=cam_type, lens=30.0,
                 ortho_scale=10.0, resolution_x=res[0], resolution_y=res[1], clip_start=0.1, clip_end=100.0)
    if tex is None:
        tex = np.indices((8, 8)).sum(axis=0) % 2 * 1.0
    scene = Scene(camera=cam, meshes=[mesh], materials=[textured(tex, interpolation=interpolation)],
                  world_color=np.array([0.2, 0.3, 0.4]))
    return scene, (origin, eu, ev)


def ray_plane_uv(scene, x_pix, y_pix, plane):
    """UV and depth where the camera rays through pixel positions hit the plane."""
    from parasat.camera import pixel_rays

    origin, eu, ev = plane
    n = np.cross(eu, ev)
    o, d = pixel_rays(scene.camera, x_pix, y_pix)
    t = ((origin - o) @ n) / (d @ n)
    p = o + t[..., None] * d
    return plane_uv(p, origin, eu, ev), t


__all__ = ["available", "need", "first_available", "look_at", "quad_mesh", "plane_uv", "textured",
           "slanted_plane_scene", "ray_plane_uv", "Camera", "Light", "Material", "Mesh", "Scene", "Texture",
           "ImageTexture"]
