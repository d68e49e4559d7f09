"""Built-in mesh scenes: a textured (2, 3) torus knot, a closed mesh with UV seams,
silhouettes, self-occlusion and self-shadowing, in a coarse and a dense version.

* ``torus-knot``: 384 x 24 quads (18,432 triangles), Principled, a sun and the world.
* ``dense-knot``: the same knot at 2,048 x 64 quads (262,144 triangles, more triangles
  than the 512 x 384 frame has pixels).

Geometry: the tube of radius :data:`TUBE_RADIUS` around the curve
``((2 + cos 3t) cos 2t, (2 + cos 3t) sin 2t, sin 3t)``, t in [0, 2 pi), framed by the
curve's Frenet frame; vertices are shared across the UV seams (closed by index), UVs
are per corner: u = :data:`U_REPEATS` x t / (2 pi) along the tube, v = the angle around
it / (2 pi), so the texture repeats along the knot and both seams are UV seams.
Per-corner normals are the tube's own (smooth shading).
"""
from __future__ import annotations

from typing import Optional, Tuple

import numpy as np

from ..scene import Camera, ImageTexture, Light, Material, Mesh, Scene
from ..texture import Texture

#: Radius of the knot's tube (world units).
TUBE_RADIUS = 0.42
#: Texture repeats along the knot.
U_REPEATS = 12


def _curve(t):
    """Points (n, 3), first and second derivatives of the (2, 3) torus knot at *t*."""
    c3, s3, c2, s2 = np.cos(3 * t), np.sin(3 * t), np.cos(2 * t), np.sin(2 * t)
    rad = 2.0 + c3
    p = np.stack([rad * c2, rad * s2, s3], axis=1)
    d = np.stack([-3 * s3 * c2 - 2 * rad * s2, -3 * s3 * s2 + 2 * rad * c2, 3 * c3], axis=1)
    dd = np.stack([-9 * c3 * c2 + 12 * s3 * s2 - 4 * rad * c2, -9 * c3 * s2 - 12 * s3 * c2 - 4 * rad * s2,
                   -9 * s3], axis=1)
    return p, d, dd


def knot_mesh(along: int, around: int, name: str = "knot") -> Mesh:
    """The knot's tube as a closed mesh of ``2 along around`` triangles (see the module
    docstring for its UVs and normals)."""
    t = 2.0 * np.pi * np.arange(along) / along
    p, d, dd = _curve(t)
    tangent = d / np.linalg.norm(d, axis=1, keepdims=True)
    binormal = np.cross(d, dd)
    binormal /= np.linalg.norm(binormal, axis=1, keepdims=True)
    normal = np.cross(binormal, tangent)
    phi = 2.0 * np.pi * np.arange(around) / around
    ring = (np.cos(phi)[None, :, None] * normal[:, None, :] + np.sin(phi)[None, :, None] * binormal[:, None, :])
    positions = (p[:, None, :] + TUBE_RADIUS * ring).reshape(-1, 3)
    vertex_normals = ring.reshape(-1, 3)
    i, j = np.meshgrid(np.arange(along), np.arange(around), indexing="ij")
    i, j = i.ravel(), j.ravel()

    def vid(a, b):
        return (a % along) * around + (b % around)

    # two triangles per quad, wound so that the normal points out of the tube
    quads = [(i, j), (i + 1, j), (i + 1, j + 1), (i, j + 1)]
    corner_ij = [np.stack([quads[k][0], quads[k][1]], axis=1) for k in (0, 1, 2, 0, 2, 3)]
    first = np.stack([vid(*quads[0]), vid(*quads[1]), vid(*quads[2])], axis=1)
    second = np.stack([vid(*quads[0]), vid(*quads[2]), vid(*quads[3])], axis=1)
    triangles = np.concatenate([first, second])
    grid = np.concatenate([np.stack(corner_ij[:3], axis=1), np.stack(corner_ij[3:], axis=1)])  # (T, 3, 2)
    uvs = np.stack([grid[..., 0] / along * U_REPEATS, grid[..., 1] / around], axis=2).astype(np.float64)
    geo = np.cross(positions[triangles[:, 1]] - positions[triangles[:, 0]],
                   positions[triangles[:, 2]] - positions[triangles[:, 0]])
    if (geo * vertex_normals[triangles].mean(axis=1)).sum() < 0:  # keep the winding outward
        triangles = triangles[:, [0, 2, 1]]
        uvs = uvs[:, [0, 2, 1]]
    return Mesh(name, positions, triangles, uvs, normals=vertex_normals[triangles])


def _look_at(eye, target, up=(0.0, 0.0, 1.0)) -> np.ndarray:
    """Camera matrix_world looking from *eye* at *target* (Blender: the camera looks along -Z)."""
    eye, target, up = (np.asarray(v, dtype=np.float64) for v in (eye, target, up))
    z = eye - target
    z /= np.linalg.norm(z)
    x = np.cross(up, z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    m = np.eye(4)
    m[:3, 0], m[:3, 1], m[:3, 2], m[:3, 3] = x, y, z, eye
    return m


def knot_scene(name: str, along: int, around: int, texels, resolution: Optional[Tuple[int, int]] = None) -> Scene:
    """The knot (see :func:`knot_mesh`) textured with *texels* ((H, W, 3) linear, the
    built-in ground texture), Principled (roughness 0.45), lit by a sun and a grey-blue
    world, seen in perspective at *resolution* (default 512 x 384)."""
    w, h = resolution or (512, 384)
    tex = Texture(texels, wrap="repeat", name="ground")
    mat = Material(name="knot", image=ImageTexture(tex, interpolation="Linear", colorspace="sRGB",
                                                   source="builtin:ground"),
                   shading="PRINCIPLED", roughness=0.45)
    sun = Light(type="SUN", power=3.5, color=np.array([1.0, 0.96, 0.9]),
                matrix_world=_look_at((4.0, -3.0, 6.0), (0.0, 0.0, 0.0)))
    cam = Camera(matrix_world=_look_at((0.6, -7.2, 4.4), (0.0, 0.0, -0.2)), type="PERSP", lens=40.0,
                 clip_start=0.1, clip_end=100.0, resolution_x=int(w), resolution_y=int(h))
    return Scene(camera=cam, meshes=[knot_mesh(along, around)], materials=[mat], lights=[sun],
                 world_color=np.array([0.18, 0.2, 0.24]), name=name)
