"""Area lights (Blender's square, rectangle, disk and ellipse), as Cycles emits them.

Emission: a one-sided Lambertian emitter along the light's local -Z axis, of radiance
``L = color x power / (pi A)`` (W m^-2 sr^-1; ``power`` in watts is the flux it emits,
``A`` its area: ``size`` along the local X axis, ``size_y`` along Y (square and disk:
``size`` both ways), times the object's scale). Spread 180 degrees (Blender's default;
a narrower spread is named as not simulated by the exporter). Measured against Cycles
(pip bpy 4.5, 512 spp, a 0.2 m square and disk 2 m above a white Diffuse plane):
``power / (L A)`` = 3.155 and 3.152 against pi = 3.1416 (0.4 % above: the finite
light's own cosine falloff and the sampling noise).

What :mod:`parasat.lighting` computes from it, noise-free:

* Diffuse: the exact irradiance ``E = L x`` :func:`projected_solid_angle`, the
  Lambert/Arvo closed form of the light's polygon clipped to the surface's horizon.
  Disks and ellipses are polygons of :data:`DISK_SIDES` sides of the same area (the
  irradiance of the polygon differs from the disk's by less than 1e-4 relative).
* Glossy (Principled): the lobe integrated over the light by a midpoint rule on
  equal-area cells (:func:`emitter_cells`), :func:`glossy_cells_per_side` per side,
  finer for sharper lobes and larger lights.
* Shadows: where the plan finds the meshes can shadow themselves, rays to the
  (:data:`SHADOW_CELLS` + 1)^2 points of a lattice over the light (its corners and edges
  included) tell whether a point sees all of it, none of it, or part of it (the
  penumbra); the lattice is traced coarse first (see :func:`parasat.lighting.area_visibility`).
  In the penumbra the visible share is resolved from rays to k x k equal-area cells
  (:func:`penumbra_cells`: 8 at the default accuracy knob, 16 or 32 for a finer one), one
  multi-jittered point in each (:func:`multi_jitter`), each weighted by the irradiance it
  gives: a straight shadow edge moves the share in steps of 1/k^2 of the light. Each glossy
  cell takes the visibility of the penumbra cell it lies in. Measured (torus knot under a
  1.5 m square light, 128 x 96, against every lattice and penumbra ray traced at k = 32 for
  every pixel and edge fragment): RMSE 4.4e-4 (largest 1.5e-2) at the default knob, 1.6e-4
  (6.3e-3) at 0.015, of a 0.87 peak.

Units: world units (metres), world space; ``matrix_world`` is the light object's 4 x 4
world matrix (columns: the scaled local axes and the location).
"""
from __future__ import annotations

from typing import Tuple

import numpy as np

from .settings import DEFAULT_TOLERANCE

#: Blender's area light shapes.
SHAPES = ("SQUARE", "RECTANGLE", "DISK", "ELLIPSE")
#: Sides of the area-preserving polygon standing for a disk or an ellipse.
DISK_SIDES = 64
#: Intervals per side of the lattice of points (corners and edges of the light included)
#: whose visibility tells whether a point is in the light, in the shadow or in between.
SHADOW_CELLS = 4
#: Cells per side over which the visible share of a point in the penumbra is resolved at
#: the default accuracy knob (:func:`penumbra_cells`).
PENUMBRA_CELLS = 8
#: The finest penumbra resolution :func:`penumbra_cells` gives.
MAX_PENUMBRA_CELLS = 32
#: Largest number of glossy cells per side (a multiple of :data:`SHADOW_CELLS`).
MAX_GLOSSY_CELLS = 32


def penumbra_cells(tolerance) -> int:
    """Penumbra cells per side for the accuracy knob *tolerance*: :data:`PENUMBRA_CELLS`
    at the default knob (:data:`parasat.settings.DEFAULT_TOLERANCE`) and above; the
    penumbra error falls as 1/k^2, so each quartering of the knob doubles k, up to
    :data:`MAX_PENUMBRA_CELLS` (also for None, the knob's "as exact as it goes")."""
    if tolerance is None:
        return MAX_PENUMBRA_CELLS
    k = PENUMBRA_CELLS
    while k < MAX_PENUMBRA_CELLS and (PENUMBRA_CELLS / k) ** 2 * DEFAULT_TOLERANCE > tolerance * (1 + 1e-9):
        k *= 2
    return k


def light_axes(matrix_world, shape: str, size: float, size_y: float):
    """Centre (3,), the half-extent vectors along the light's width and height (3,) each
    (world units, scale included) and the unit emission direction (3,) (local -Z)."""
    m = np.asarray(matrix_world, dtype=np.float64)
    height = size if shape in ("SQUARE", "DISK") else size_y
    ex = 0.5 * size * m[:3, 0]
    ey = 0.5 * height * m[:3, 1]
    z = m[:3, 2]
    return m[:3, 3].copy(), ex, ey, -z / np.linalg.norm(z)


def emitter_area(matrix_world, shape: str, size: float, size_y: float) -> float:
    """The light's area (square world units), scale included."""
    _, ex, ey, _ = light_axes(matrix_world, shape, size, size_y)
    full = 4.0 * float(np.linalg.norm(np.cross(ex, ey)))
    return full * np.pi / 4.0 if shape in ("DISK", "ELLIPSE") else full


def radiance(light) -> np.ndarray:
    """The light's emitted radiance (3,) (W m^-2 sr^-1): ``color x power / (pi A)``."""
    area = emitter_area(light.matrix_world, light.shape, light.size, light.size_y)
    return np.asarray(light.color, dtype=np.float64) * float(light.power) / (np.pi * max(area, 1e-300))


def emitter_outline(matrix_world, shape: str, size: float, size_y: float) -> np.ndarray:
    """The light's outline, (V, 3) world points: the rectangle's 4 corners, or a disk's or
    ellipse's inscribed :data:`DISK_SIDES`-gon enlarged to the same area."""
    c, ex, ey, _ = light_axes(matrix_world, shape, size, size_y)
    if shape in ("SQUARE", "RECTANGLE"):
        s = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]], dtype=np.float64)
    else:
        k = DISK_SIDES
        phi = 2.0 * np.pi * np.arange(k) / k
        grow = np.sqrt((2.0 * np.pi / k) / np.sin(2.0 * np.pi / k))  # polygon area = disk area
        s = grow * np.stack([np.cos(phi), np.sin(phi)], axis=1)
    return c[None, :] + s[:, :1] * ex[None, :] + s[:, 1:] * ey[None, :]


def multi_jitter(k: int) -> Tuple[np.ndarray, np.ndarray]:
    """Offsets (k^2,) x and y in [0, 1) of one point in each cell of a k x k grid (row-major),
    multi-jittered (Chiu, Shirley and Wang 1994) with fixed permutations: the k^2 points
    have k^2 distinct x and k^2 distinct y sub-columns, so a shadow edge parallel to the
    light's sides flips one point at a time (steps of 1/k^2 of the light), not a whole row
    of cells (1/k) as the cell centres do."""
    rng = np.random.default_rng(20261222 + k)
    r, c = np.divmod(np.arange(k * k), k)
    sub_x = np.stack([rng.permutation(k) for _ in range(k)], axis=1)  # column c: a permutation over rows
    sub_y = np.stack([rng.permutation(k) for _ in range(k)], axis=0)  # row r: a permutation over columns
    return (c + (sub_x[r, c] + 0.5) / k) / k, (r + (sub_y[r, c] + 0.5) / k) / k


def emitter_cells(matrix_world, shape: str, size: float, size_y: float, k: int,
                  jittered: bool = False) -> Tuple[np.ndarray, np.ndarray]:
    """k x k cells of equal area covering the light: one point of each (k^2, 3) and their
    areas (k^2,).

    Rectangles: a regular grid, row-major from the (-x, -y) corner. Disks and ellipses:
    the grid mapped by Shirley and Chiu's concentric map (equal areas). Cell
    ``(r, c)`` (row r, column c) lies in shadow cell ``(r * s // k, c * s // k)`` of an
    s x s grid when s divides k. The point is the cell's centre, or with *jittered* its
    :func:`multi_jitter` point (inside the same cell).
    """
    c, ex, ey, _ = light_axes(matrix_world, shape, size, size_y)
    if jittered:
        sx, sy = (2.0 * a - 1.0 for a in multi_jitter(k))
    else:
        g = (np.arange(k) + 0.5) / k * 2.0 - 1.0
        sx, sy = np.meshgrid(g, g, indexing="xy")
        sx, sy = sx.ravel(), sy.ravel()
    if shape in ("DISK", "ELLIPSE"):
        sx, sy = _concentric(sx, sy)
    centres = c[None, :] + sx[:, None] * ex[None, :] + sy[:, None] * ey[None, :]
    area = emitter_area(matrix_world, shape, size, size_y)
    return centres, np.full(k * k, area / (k * k))


def emitter_lattice(matrix_world, shape: str, size: float, size_y: float, k: int) -> np.ndarray:
    """(k + 1)^2 points (world) of a lattice over the light, its corners and edges
    included (a disk's lattice by the concentric map: its rim on the circle)."""
    c, ex, ey, _ = light_axes(matrix_world, shape, size, size_y)
    g = np.linspace(-1.0, 1.0, k + 1)
    sx, sy = (a.ravel() for a in np.meshgrid(g, g, indexing="xy"))
    if shape in ("DISK", "ELLIPSE"):
        sx, sy = _concentric(sx, sy)
    return c[None, :] + sx[:, None] * ex[None, :] + sy[:, None] * ey[None, :]


def cell_of(k: int, fine: int) -> np.ndarray:
    """For the k x k cells of :func:`emitter_cells`, the index of the cell of the fine x
    fine grid that holds each one's centre (row-major, both)."""
    r, c = np.divmod(np.arange(k * k), k)
    return (np.floor((r + 0.5) * fine / k).astype(np.int64) * fine
            + np.floor((c + 0.5) * fine / k).astype(np.int64))


def _concentric(a, b):
    """Shirley-Chiu concentric map of the square [-1, 1]^2 onto the unit disk (area-preserving)."""
    first = np.abs(a) > np.abs(b)
    safe_a = np.where(a == 0, 1.0, a)
    safe_b = np.where(b == 0, 1.0, b)
    r = np.where(first, a, b)
    phi = np.where(first, (np.pi / 4.0) * (b / safe_a), np.pi / 2.0 - (np.pi / 4.0) * (a / safe_b))
    r = np.where((a == 0) & (b == 0), 0.0, r)
    return r * np.cos(phi), r * np.sin(phi)


def projected_solid_angle(points, normals, outline, emission) -> np.ndarray:
    """The cosine-weighted solid angle (n,) (sr) of the light's outline seen from each point:
    the integral of ``max(n . w, 0)`` over the directions w towards the light, exact
    (Lambert's formula on the outline clipped to each point's horizon).

    Parameters
    ----------
    points : (n, 3) world points; normals : (n, 3) unit normals.
    outline : (V, 3) the light's outline (:func:`emitter_outline`), a planar convex polygon.
    emission : (3,) unit emission direction; points behind the light see nothing.

    Returns
    -------
    ndarray (n,), in [0, pi].

    Points that see the whole outline above their horizon (the common case) take Lambert's
    sum over its edges directly; only those whose horizon cuts it are clipped
    (:func:`_clip_to_horizon`).
    """
    p = np.asarray(points, dtype=np.float64)
    n = np.asarray(normals, dtype=np.float64)
    rel = [outline[None, :, a] - p[:, a:a + 1] for a in range(3)]  # (n, V) per axis
    front = (rel[0][:, 0] * emission[0] + rel[1][:, 0] * emission[1] + rel[2][:, 0] * emission[2]) < 0.0
    above = rel[0] * n[:, :1] + rel[1] * n[:, 1:2] + rel[2] * n[:, 2:] >= 0.0  # (n, V) above the horizon
    whole = above.all(axis=1)
    total = np.zeros(p.shape[0])
    rows = np.nonzero(front & whole)[0]
    if rows.size:
        total[rows] = _lambert_sum([r[rows] for r in rel], n[rows], None)
    rows = np.nonzero(front & ~whole & above.any(axis=1))[0]
    if rows.size:
        clipped, count = _clip_to_horizon(np.stack([r[rows] for r in rel], axis=2), n[rows])
        total[rows] = np.where(count >= 3, _lambert_sum([clipped[:, :, a] for a in range(3)], n[rows], count), 0.0)
    return 0.5 * np.abs(total)


def _lambert_sum(verts, normals, count) -> np.ndarray:
    """Lambert's sum ``sum_i theta_i n . (a_i x b_i) / |a_i x b_i|`` (n,) over the edges
    (a_i, b_i) of the polygons *verts* (their x, y and z, (n, W) each: vertices relative to
    each point; the first *count* (n,) of each, closed back to the first; None: all W),
    a_i and b_i unit and theta_i the angle between them: twice the signed projected solid
    angle."""
    m, w = verts[0].shape
    length = np.maximum(np.sqrt(verts[0] * verts[0] + verts[1] * verts[1] + verts[2] * verts[2]), 1e-300)
    a = [x / length for x in verts]
    i = np.arange(w)[None, :]
    if count is None:
        b = [np.roll(u, -1, axis=1) for u in a]
        live = True
    else:
        nxt = np.where(i + 1 < count[:, None], i + 1, 0)
        b = [np.take_along_axis(u, nxt, axis=1) for u in a]
        live = i < count[:, None]
    cross = (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])
    ln = np.sqrt(cross[0] * cross[0] + cross[1] * cross[1] + cross[2] * cross[2])
    theta = np.arctan2(ln, a[0] * b[0] + a[1] * b[1] + a[2] * b[2])
    along = cross[0] * normals[:, :1] + cross[1] * normals[:, 1:2] + cross[2] * normals[:, 2:]
    term = theta * along / np.where(ln > 0, ln, 1.0)
    return np.where(live, term, 0.0).sum(axis=1)


def _clip_to_horizon(rel, normals):
    """The polygons *rel* (n, V, 3) (vertices relative to each point) clipped to the half
    space ``normal . x >= 0``: vertices (n, V + 1, 3) (padded) and their counts (n,)."""
    n, v, _ = rel.shape
    out = np.zeros((n, v + 1, 3))
    count = np.zeros(n, dtype=np.int64)
    h = (rel * normals[:, None, :]).sum(axis=2)  # (n, V) heights above the horizon
    rows = np.arange(n)
    for i in range(v):
        j = (i + 1) % v
        hi, hj = h[:, i], h[:, j]
        keep = hi >= 0.0
        out[rows[keep], count[keep]] = rel[keep, i]
        count += keep
        cross = (hi >= 0.0) != (hj >= 0.0)
        if cross.any():
            t = hi[cross] / (hi[cross] - hj[cross])
            point = rel[cross, i] + t[:, None] * (rel[cross, j] - rel[cross, i])
            out[rows[cross], count[cross]] = point
            count += cross
    return out, count


def glossy_cells_per_side(light_extent: float, distance: float, alpha: float) -> int:
    """Glossy cells per side for a light of extent *light_extent* (its larger side, world
    units) at *distance* from the shaded points (the nearest), for a GGX lobe of width
    *alpha* (roughness squared): each cell spans at most alpha / 2 radians, a multiple of
    :data:`SHADOW_CELLS`, at most :data:`MAX_GLOSSY_CELLS`."""
    span = light_extent / max(distance, 1e-12)
    want = int(np.ceil(span / max(0.5 * alpha, 1e-6)))
    s = SHADOW_CELLS
    return int(min(MAX_GLOSSY_CELLS, max(s, -(-want // s) * s)))
