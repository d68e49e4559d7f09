"""Built-in scenes, generated in numpy (deterministic, no files needed).

* ``"checker-plane"``: the paper's figure 4. A black-and-white chessboard of 64 x 64
  squares (2 m each) on a 128 m ground plane, seen by a camera 1.5 m above it looking
  toward the horizon; EMISSION material (the texel value is the pixel value, so a
  perfect filter turns the far part 0.5 grey) with Closest interpolation. Point
  sampling turns the far squares into moire.
* ``"wood-cylinder"``: a procedural wood texture (growth rings bent by fractal value
  noise, fine grain streaks, colour variation; periodic, so it repeats seamlessly)
  on a half cylinder 40 m long receding from the camera; DIFFUSE material lit by a
  sun, Linear interpolation (bilinear when magnified).
"""
from __future__ import annotations

from typing import Optional, Tuple

import numpy as np

from ..imageio import srgb_to_linear
from ..scene import Camera, ImageTexture, Light, Material, Mesh, Scene
from ..texture import Texture

NAMES = ("checker-plane", "wood-cylinder")


def _rot_x(deg: float) -> np.ndarray:
    a = np.radians(deg)
    c, s = np.cos(a), np.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def _rot_z(deg: float) -> np.ndarray:
    a = np.radians(deg)
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def _matrix(rotation: np.ndarray, location) -> np.ndarray:
    m = np.eye(4)
    m[:3, :3] = rotation
    m[:3, 3] = location
    return m


def _grid(nx: int, ny: int):
    """Triangles of an (nx+1) x (ny+1) vertex grid, counter-clockwise seen from +z."""
    i, j = np.meshgrid(np.arange(nx), np.arange(ny), indexing="xy")
    v00 = (j * (nx + 1) + i).ravel()
    v10, v01, v11 = v00 + 1, v00 + nx + 1, v00 + nx + 2
    return np.concatenate([np.stack([v00, v10, v11], 1), np.stack([v00, v11, v01], 1)])


def checker_texture(squares: int = 2, texels_per_square: int = 8) -> np.ndarray:
    """A ``squares`` x ``squares`` chessboard, ``texels_per_square`` texels per square,
    values 0.0 (black) and 1.0 (white), float64 (H, W); texel (0, 0) is black."""
    n = squares * texels_per_square
    idx = np.arange(n) // texels_per_square
    return ((idx[:, None] + idx[None, :]) % 2).astype(np.float64)


def checker_plane(resolution: Optional[Tuple[int, int]] = None) -> Scene:
    """The checkerboard ground plane (see the module docstring)."""
    w, h = resolution or (512, 384)
    size, squares, y0 = 128.0, 256, -8.0
    n = 8
    xs = np.linspace(-size / 2, size / 2, n + 1)
    ys = np.linspace(y0, y0 + size, n + 1)
    gx, gy = np.meshgrid(xs, ys, indexing="xy")
    pos = np.stack([gx.ravel(), gy.ravel(), np.zeros(gx.size)], axis=1)
    tris = _grid(n, n)
    # texture = 2 x 2 squares per period, so 32 periods give 64 x 64 squares
    periods = squares / 2
    uv_vert = np.stack([(pos[:, 0] + size / 2) / size * periods, (pos[:, 1] - y0) / size * periods], axis=1)
    mesh = Mesh("checker_plane", pos, tris, uv_vert[tris])
    tex = Texture(checker_texture(2, 8), wrap="repeat", name="checker")
    mat = Material(name="checker", image=ImageTexture(tex, interpolation="Closest", colorspace="Non-Color",
                                                      source="builtin:checker"), shading="EMISSION")
    cam = Camera(matrix_world=_matrix(_rot_x(84.0), (0.0, 0.0, 1.2)), type="PERSP", lens=50.0,
                 sensor_width=36.0, sensor_height=24.0, clip_start=0.1, clip_end=1000.0,
                 resolution_x=int(w), resolution_y=int(h))
    return Scene(camera=cam, meshes=[mesh], materials=[mat], world_color=np.array([0.18, 0.24, 0.34]),
                 name="checker-plane")


def _periodic_noise(rng, size: int, cells: Tuple[int, int]) -> np.ndarray:
    """Smooth periodic value noise on a ``size`` x ``size`` grid with ``cells``
    (rows, columns) random lattice values, bilinear with smoothstep weights, in [0, 1]."""
    cy, cx = cells
    lattice = rng.random((cy, cx))
    t = np.arange(size) / size
    fy, fx = t * cy, t * cx
    iy, ix = np.floor(fy).astype(int), np.floor(fx).astype(int)
    sy, sx = fy - iy, fx - ix
    sy, sx = sy * sy * (3 - 2 * sy), sx * sx * (3 - 2 * sx)
    a = lattice[iy % cy][:, ix % cx]
    b = lattice[iy % cy][:, (ix + 1) % cx]
    c = lattice[(iy + 1) % cy][:, ix % cx]
    d = lattice[(iy + 1) % cy][:, (ix + 1) % cx]
    top = a + (b - a) * sx[None, :]
    bot = c + (d - c) * sx[None, :]
    return top + (bot - top) * sy[:, None]


def wood_texture(size: int = 512, seed: int = 7) -> np.ndarray:
    """Procedural wood, linear RGB float64 (size, size, 3), periodic in u and v.

    Growth rings run along v (the grain direction), bent by fractal value noise;
    thin dark pores streak along the grain; a slow colour variation breaks the
    regularity. Deterministic for a given *seed*.
    """
    rng = np.random.default_rng(seed)
    u = (np.arange(size) + 0.5) / size
    fbm = sum(_periodic_noise(rng, size, (2 ** o, 2 ** (o + 1))) * 0.5 ** o for o in range(1, 6)) / 0.97
    ring_coord = u[None, :] * 14.0 + 1.6 * fbm + 0.35 * np.sin(2 * np.pi * (u[None, :] * 2 + fbm * 0.5))
    ring = ring_coord - np.floor(ring_coord)
    late = np.clip((ring - 0.62) / 0.38, 0, 1) ** 0.7  # dark latewood at the end of each ring
    streak_noise = _periodic_noise(rng, size, (4, size // 2))
    pores = np.clip((streak_noise - 0.72) * 6.0, 0, 1)
    tone = _periodic_noise(rng, size, (3, 3))
    light = np.array([0.78, 0.55, 0.33])
    dark = np.array([0.42, 0.24, 0.11])
    mix = np.clip(0.15 + 0.75 * late + 0.25 * pores, 0, 1)[:, :, None]
    srgb = light * (1 - mix) + dark * mix
    srgb = srgb * (0.88 + 0.24 * tone[:, :, None])
    return srgb_to_linear(np.clip(srgb, 0, 1))


def wood_cylinder(resolution: Optional[Tuple[int, int]] = None) -> Scene:
    """A half cylinder of procedural wood receding from the camera, lit by a sun."""
    w, h = resolution or (512, 384)
    radius, length, around, along = 1.5, 40.0, 48, 8
    ang = np.linspace(0.0, np.pi, around + 1)
    ys = np.linspace(0.0, length, along + 1)
    ga, gy = np.meshgrid(ang, ys, indexing="xy")
    pos = np.stack([radius * np.cos(ga.ravel()), gy.ravel(), radius * np.sin(ga.ravel())], axis=1)
    tris = _grid(around, along)
    # outward-facing: the grid is CCW in (angle, y); flip for an outward normal
    tris = tris[:, [0, 2, 1]]
    uv = np.stack([ga.ravel() / np.pi * 2.0, gy.ravel() / length * 10.0], axis=1)
    radial = pos * np.array([1.0, 0.0, 1.0]) / radius  # smooth shading: the cylinder's own normals
    mesh = Mesh("wood_cylinder", pos, tris, uv[tris], normals=radial[tris])
    tex = Texture(wood_texture(512), wrap="repeat", name="wood")
    mat = Material(name="wood", image=ImageTexture(tex, interpolation="Linear", colorspace="sRGB",
                                                   source="builtin:wood"), shading="DIFFUSE")
    sun = Light(type="SUN", power=4.0, color=np.array([1.0, 0.97, 0.92]),
                matrix_world=_matrix(_rot_z(-35.0) @ _rot_x(40.0), (0, 0, 10)))
    cam = Camera(matrix_world=_matrix(_rot_z(-14.0) @ _rot_x(74.0), (-1.6, -3.5, 3.0)), type="PERSP", lens=30.0,
                 clip_start=0.1, clip_end=200.0, resolution_x=int(w), resolution_y=int(h))
    return Scene(camera=cam, meshes=[mesh], materials=[mat], lights=[sun],
                 world_color=np.array([0.05, 0.05, 0.06]), name="wood-cylinder")


def builtin(name: str, resolution=None) -> Scene:
    """Return the built-in scene *name* (one of :data:`NAMES`).

    Parameters
    ----------
    name : str
    resolution : (int, int) or None
        ``(width, height)`` in pixels; the scene's default (512 x 384) when None.

    Raises
    ------
    ValueError
        On an unknown name or a resolution that is not two integers >= 1.
    """
    if resolution is not None:
        if len(resolution) != 2 or any(int(r) != r or int(r) < 1 for r in resolution):
            raise ValueError(f"resolution must be two integers >= 1 (width, height), got {resolution!r}")
        resolution = (int(resolution[0]), int(resolution[1]))
    if name == "checker-plane":
        return checker_plane(resolution)
    if name == "wood-cylinder":
        return wood_cylinder(resolution)
    raise ValueError(f"unknown built-in scene {name!r}; expected one of {', '.join(NAMES)}")
