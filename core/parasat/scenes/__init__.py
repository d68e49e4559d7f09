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
* ``"rock-terrain"``: rolling hills receding to the horizon, a smooth heightfield
  (96 x 96 quads, 420 m deep, rising to about 65 m at the far edge, smooth per-corner
  normals) under a 1024 x 1024 procedural ground texture (:func:`ground_texture`:
  soil with pebbles, cracked stratified rock, grass, per-texel grain) repeated 52.5
  times along the depth, so the foreground is about one texel per pixel and the far
  hills are minified by thousands of texels per pixel; camera 2.4 m above the ground
  with a band of sky; DIFFUSE lit by a sun, Closest interpolation. Point sampling
  turns the distance into noise.
"""
from __future__ import annotations

from typing import Optional, Tuple

import numpy as np

from ..imageio import srgb_to_linear
from ..scene import Camera, ImageTexture, Light, Material, Mesh, Scene
from ..texture import Texture
from .knot import knot_scene

#: The knot scenes' quads along and around the tube (:mod:`parasat.scenes.knot`).
KNOTS = {"torus-knot": (384, 24), "dense-knot": (2048, 64)}

NAMES = ("checker-plane", "wood-cylinder", "rock-terrain", "torus-knot", "dense-knot")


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


def _image_material(name: str, pixels, interpolation: str, colorspace: str, shading: str,
                    source: str) -> Material:
    """A material called *name* with a repeat-wrapped image texture of *pixels* (the
    texture also called *name*)."""
    tex = Texture(pixels, wrap="repeat", name=name)
    image = ImageTexture(tex, interpolation=interpolation, colorspace=colorspace, source=source)
    return Material(name=name, image=image, shading=shading)


def _sun(power: float, color, turn_z: float, tilt_x: float, height: float) -> Light:
    """A SUN light turned *turn_z* degrees about z after tilting *tilt_x* about x, at *height*."""
    return Light(type="SUN", power=power, color=np.array(color),
                 matrix_world=_matrix(_rot_z(turn_z) @ _rot_x(tilt_x), (0, 0, height)))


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
    mat = _image_material("checker", checker_texture(2, 8), "Closest", "Non-Color", "EMISSION", "builtin:checker")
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
    mat = _image_material("wood", wood_texture(512), "Linear", "sRGB", "DIFFUSE", "builtin:wood")
    sun = _sun(4.0, [1.0, 0.97, 0.92], -35.0, 40.0, 10)
    cam = Camera(matrix_world=_matrix(_rot_z(-14.0) @ _rot_x(74.0), (-1.6, -3.5, 3.0)), type="PERSP", lens=30.0,
                 clip_start=0.1, clip_end=200.0, resolution_x=int(w), resolution_y=int(h))
    return Scene(camera=cam, meshes=[mesh], materials=[mat], lights=[sun],
                 world_color=np.array([0.05, 0.05, 0.06]), name="wood-cylinder")


def _smoothstep(edge0: float, edge1: float, x) -> np.ndarray:
    """Hermite step: 0 below *edge0*, 1 above *edge1* (either order), smooth between."""
    t = np.clip((np.asarray(x, dtype=np.float64) - edge0) / (edge1 - edge0), 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)


def _noise_weights(size: int, cells: int) -> np.ndarray:
    """(size, cells) interpolation matrix of :func:`_periodic_noise` along one axis:
    row i holds the smoothstep weights of texel i on its two (wrapped) lattice points."""
    t = np.arange(size) / size * cells
    i = np.floor(t).astype(np.int64)
    s = t - i
    s = s * s * (3.0 - 2.0 * s)
    w = np.zeros((size, cells))
    rows = np.arange(size)
    np.add.at(w, (rows, i % cells), 1.0 - s)
    np.add.at(w, (rows, (i + 1) % cells), s)
    return w


def _fbm(rng, size: int, base: int, octaves: int, gain: float = 0.5) -> np.ndarray:
    """Fractal sum of :func:`_periodic_noise` octaves with ``base * 2**o`` square cells
    (capped at *size*) and amplitudes ``gain**o``, normalised to [0, 1]; periodic.

    Value noise is separable (``W_y @ lattice @ W_x.T``), so all octaves come from one
    pair of matrix products over block-diagonal lattices: the same values as summing
    ``_periodic_noise`` calls that draw their lattices in the same order, much faster.
    """
    cells = [min(base * 2 ** o, size) for o in range(octaves)]
    amps = np.array([gain ** o for o in range(octaves)])
    amps = amps / amps.sum()
    w = np.concatenate([_noise_weights(size, c) for c in cells], axis=1)
    block = np.zeros((w.shape[1], w.shape[1]))
    k = 0
    for c, a in zip(cells, amps):
        block[k:k + c, k:k + c] = rng.random((c, c)) * a
        k += c
    return w @ block @ w.T


def _standardise(x: np.ndarray) -> np.ndarray:
    """Zero mean, unit standard deviation."""
    return (x - x.mean()) / x.std()


def _periodic_cells(rng, size: int, n: int, warp=None):
    """Periodic cellular (Worley) noise on a ``size`` x ``size`` grid: one random
    feature point in each of ``n`` x ``n`` cells, coordinates optionally displaced by
    ``warp = (dv, du)`` (arrays in texture units, periodic themselves).

    Returns ``(f1, f2, cell)``: distances to the nearest and second-nearest feature
    point in cell units (float64) and the flat index of the nearest point's cell
    (int). Float32 inside for speed (the result is a texture pattern, not geometry).
    """
    jit = rng.random((2, n * n)).astype(np.float32)
    t = ((np.arange(size) + 0.5) / size * n).astype(np.float32)
    y = np.broadcast_to(t[:, None], (size, size))
    x = np.broadcast_to(t[None, :], (size, size))
    if warp is not None:
        y = y + (warp[0] * n).astype(np.float32)
        x = x + (warp[1] * n).astype(np.float32)
    cy, cx = np.floor(y), np.floor(x)
    fy, fx = y - cy, x - cx
    cy, cx = cy.astype(np.int64), cx.astype(np.int64)
    f1 = np.full((size, size), np.inf, dtype=np.float32)
    f2 = f1.copy()
    cell = np.zeros((size, size), dtype=np.int64)
    for dy in (-1, 0, 1):
        row = ((cy + dy) % n) * n
        for dx in (-1, 0, 1):
            k = row + (cx + dx) % n
            d = (np.float32(dy) + jit[0].take(k) - fy) ** 2 + (np.float32(dx) + jit[1].take(k) - fx) ** 2
            cell = np.where(d < f1, k, cell)
            f2 = np.minimum(f2, np.maximum(f1, d))
            f1 = np.minimum(f1, d)
    return np.sqrt(f1).astype(np.float64), np.sqrt(f2).astype(np.float64), cell


def _periodic_disks(rng, size: int, n: int, coverage: float, shift: float = 0.0):
    """At most one disk per cell of an ``n`` x ``n`` grid (shifted by *shift* cells),
    random radius 0.18..0.45 cells, kept with probability *coverage*, never crossing
    its cell. Returns ``(inside, rho, cell)``: the mask, distance to the disk centre
    over its radius, and the flat cell index, each (size, size); periodic."""
    r = 0.18 + 0.27 * rng.random(n * n)
    cy = r + (1.0 - 2.0 * r) * rng.random(n * n)
    cx = r + (1.0 - 2.0 * r) * rng.random(n * n)
    keep = rng.random(n * n) < coverage
    t = (np.arange(size) + 0.5) / size * n + shift
    ti = np.floor(t).astype(np.int64)
    k = (ti[:, None] % n) * n + (ti[None, :] % n)
    frac = t - ti
    rho = np.hypot(frac[:, None] - cy[k], frac[None, :] - cx[k]) / r[k]
    return (rho < 1.0) & keep[k], rho, k


def ground_texture(size: int = 1024, seed: int = 11) -> np.ndarray:
    """Procedural natural ground, linear RGB float64 (size, size, 3), periodic in u and v.

    Large fractal-noise patches of three materials: bare soil (two browns mottled by
    fractal noise, strewn with pebbles: shaded disks of grey-brown stone on two
    offset grids), cracked rock (grey, warped strata bands, dark cracks along the
    edges of warped Voronoi cells, per-slab tone) and grass (green to dry yellow,
    blade-scale noise of two texels). Every texel carries +-20 % white-noise grain,
    so the texture has energy up to the Nyquist frequency (point sampling a minified
    copy aliases strongly). Built in sRGB and decoded to linear. Deterministic for a
    given *seed*; *size* should be a multiple of 8 (texel scales: pebbles about
    ``size / 50``, rock slabs ``size / 10``, patches ``size / 3``).
    """
    if int(size) != size or size < 16:
        raise ValueError(f"ground_texture size must be an integer >= 16, got {size!r}")
    size = int(size)
    rng = np.random.default_rng(seed)
    u = (np.arange(size) + 0.5) / size
    rock = _smoothstep(0.25, 0.55, _standardise(_fbm(rng, size, 3, 5)))
    grass = _smoothstep(-0.15, 0.35, _standardise(_fbm(rng, size, 4, 5))) * (1.0 - rock)
    soil = 1.0 - rock - grass
    detail = _fbm(rng, size, 16, 4)
    fine = _fbm(rng, size, 64, 3)
    grain = 0.8 + 0.4 * rng.random((size, size))
    # The colour is a weighted sum of basis colours (sRGB): one scalar weight field per
    # basis colour (material share x mix fraction x brightness). The layers draw from
    # *rng* in this order (soil, rock, grass), which fixes the texture for a seed.
    layers = _soil_layers(rng, size, soil * grain, detail)
    layers += _rock_layers(rng, size, rock * grain, (u, detail, fine))
    layers += _grass_layers(rng, size, grass * grain, (detail, fine))
    col = np.empty((size, size, 3))
    for c in range(3):
        col[..., c] = sum(w * b[c] for b, w in layers)
    return srgb_to_linear(np.clip(col, 0.0, 1.0))


def _soil_layers(rng, size: int, ground, detail):
    """Soil of :func:`ground_texture` as (sRGB colour, weight field) pairs: two browns,
    covered by pebbles (shaded stone disks) on two offset grids."""
    bare, stones = ground, []
    for n, cover, shift in ((max(size // 26, 2), 0.45, 0.0), (max(size // 15, 2), 0.4, 0.37)):
        inside, rho, k = _periodic_disks(rng, size, n, cover, shift)
        tone, hue = rng.random(n * n), rng.random(n * n)
        m = inside * _smoothstep(1.0, 0.8, rho)
        shade = (0.35 + 0.45 * tone[k]) * (0.5 + 0.6 * np.sqrt(np.clip(1.0 - rho * rho, 0.0, 1.0)))
        stones = [(w * (1.0 - m), h) for w, h in stones] + [(ground * m * shade, hue[k])]
        bare = bare * (1.0 - m)
    dark = _smoothstep(0.25, 0.75, detail)
    return [((0.47, 0.37, 0.27), bare * (1.0 - dark)), ((0.32, 0.24, 0.17), bare * dark),
            ((0.62, 0.59, 0.54), sum(w * (1.0 - h) for w, h in stones)),
            ((0.56, 0.46, 0.37), sum(w * h for w, h in stones))]


def _rock_layers(rng, size: int, rock, fields):
    """Rock of :func:`ground_texture`: warped strata, slabs with their own tone, dark
    cracks between them, lichen; *fields* = (texel centres u, detail, fine noise)."""
    u, detail, fine = fields
    warp = (_fbm(rng, size, 4, 3) - 0.5) * 0.2, (_fbm(rng, size, 4, 3) - 0.5) * 0.2
    vv, uu = u[:, None] + warp[0], u[None, :] + warp[1]
    strata = 0.5 + 0.25 * np.sin(2 * np.pi * (2 * uu + 23 * vv)) * (0.4 + 1.2 * detail) \
        + 0.25 * np.sin(2 * np.pi * (3 * uu + 71 * vv)) * (1.4 - 1.2 * fine)
    f1, f2, slab = _periodic_cells(rng, size, 10, warp=warp)
    crack = 1.0 - _smoothstep(0.0, 0.05, f2 - f1)
    slab_tone = 0.8 + 0.35 * rng.random(100)
    stone = rock * (0.6 + 0.3 * strata + 0.3 * fine) * slab_tone[slab] * (1.0 - 0.8 * crack)
    lichen = _smoothstep(0.62, 0.7, fine) * 0.6
    return [((0.55, 0.53, 0.49), stone * (1.0 - lichen)), ((0.60, 0.58, 0.32), stone * lichen)]


def _grass_layers(rng, size: int, grass, fields):
    """Grass of :func:`ground_texture`: green to dry, blade-scale noise (two texels);
    *fields* = (detail, fine noise)."""
    detail, fine = fields
    blades = _periodic_noise(rng, size, (size // 2, size // 2))
    dry = _smoothstep(0.2, 0.8, detail)
    turf = grass * (0.45 + 0.9 * blades * (0.7 + 0.6 * fine))
    return [((0.25, 0.35, 0.11), turf * (1.0 - dry)), ((0.48, 0.45, 0.24), turf * dry)]


def _terrain_height(x, y, depth: float, seed: int = 5):
    """Height (m) of the rock-terrain heightfield at world (x, y) and its gradient.

    A seeded sum of five plane waves (wavelengths 46..210 m, amplitude 7 % of the
    wavelength, random directions and phases) under an envelope that grows from 0.06
    at y = 0 to 1 at y = *depth* (gentle ground in front of the camera, hills behind),
    plus a rise of 0.07 m per metre toward the horizon. *x*, *y* are arrays in metres;
    returns ``(h, dh/dx, dh/dy)`` (metres, dimensionless slopes) shaped like *x*.
    """
    rng = np.random.default_rng(seed)
    lam = np.array([210.0, 140.0, 95.0, 65.0, 46.0])
    amp = 0.07 * lam
    theta = rng.uniform(0.0, np.pi, lam.size)
    phase = rng.uniform(0.0, 2 * np.pi, lam.size)
    kx, ky = 2 * np.pi * np.cos(theta) / lam, 2 * np.pi * np.sin(theta) / lam
    arg = x[..., None] * kx + y[..., None] * ky + phase
    s, c = (amp * np.sin(arg)).sum(-1), amp * np.cos(arg)
    sx, sy = (c * kx).sum(-1), (c * ky).sum(-1)
    p = 1.3
    t = np.clip(y / depth, 0.0, 1.0)
    env = 0.06 + 0.94 * t ** p
    denv = 0.94 * p * t ** (p - 1) / depth
    rise = 0.07
    return env * s + rise * y, env * sx, denv * s + env * sy + rise


def rock_terrain(resolution: Optional[Tuple[int, int]] = None) -> Scene:
    """Rolling hills of procedural ground seen from 2.4 m above it, lit by a sun.

    World units are metres, Z up; the ground spans y = 0..420 m in front of the camera
    (at y = -1 m, yawed 6 degrees left, pitched 9 degrees down, 35 mm lens) on a
    trapezoid grid that widens with y to fill the view. UVs are a planar projection
    from above, 8 m per texture period, turned 25 degrees about Z. *resolution* is
    ``(width, height)`` in pixels, default (512, 384); at (512, 512) sky covers the
    top fifth of the frame.
    """
    w, h = resolution or (512, 384)
    depth, period, nx, ny = 420.0, 8.0, 96, 96
    # a trapezoid grid following the view: rows denser near the camera, each row wide
    # enough to fill the view at its distance
    s = np.linspace(0.0, 1.0, ny + 1) ** 1.5
    ys = depth * s
    a = np.linspace(-1.0, 1.0, nx + 1)
    gy = np.repeat(ys[:, None], nx + 1, axis=1)
    gx = a[None, :] * (12.0 + 0.8 * ys[:, None])
    z, zx, zy = _terrain_height(gx, gy, depth)
    pos = np.stack([gx.ravel(), gy.ravel(), z.ravel()], axis=1)
    tris = _grid(nx, ny)
    # planar projection from above, turned by 25 degrees so the repeats do not line up
    # with the view
    turn = _rot_z(25.0)[:2, :2]
    uv = np.stack([gx.ravel(), gy.ravel()], axis=1) @ turn.T / period
    normal = np.stack([-zx.ravel(), -zy.ravel(), np.ones(z.size)], axis=1)
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    mesh = Mesh("rock_terrain", pos, tris, uv[tris], normals=normal[tris])
    mat = _image_material("ground", ground_texture(1024), "Closest", "sRGB", "DIFFUSE", "builtin:rock-terrain")
    # sun 38 degrees high from the left, behind the camera
    sun = _sun(5.0, [1.0, 0.96, 0.88], -65.0, 52.0, 50)
    eye_y = -1.0
    eye_z = float(_terrain_height(np.array([0.0]), np.array([0.0]), depth)[0][0]) + 2.4
    cam = Camera(matrix_world=_matrix(_rot_z(6.0) @ _rot_x(81.0), (0.0, eye_y, eye_z)), type="PERSP", lens=35.0,
                 clip_start=0.1, clip_end=1000.0, resolution_x=int(w), resolution_y=int(h))
    return Scene(camera=cam, meshes=[mesh], materials=[mat], lights=[sun],
                 world_color=np.array([0.36, 0.50, 0.75]), name="rock-terrain")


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
    if name == "rock-terrain":
        return rock_terrain(resolution)
    if name in KNOTS:
        return knot_scene(name, *KNOTS[name], ground_texture(512), resolution)
    raise ValueError(f"unknown built-in scene {name!r}; expected one of {', '.join(NAMES)}")
