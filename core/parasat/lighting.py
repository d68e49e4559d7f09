"""Direct lighting of DIFFUSE and PRINCIPLED surfaces: lights, world light, shadows.

What is computed at a shaded pixel (world space, Blender's power units):

* Lights (:func:`light_arrivals`): for each light the unit direction to it and the
  irradiance ``E_perp`` on a plane perpendicular to that direction: SUN ``power``
  (W/m^2); POINT and SPOT ``power / (4 pi r^2)`` (radiant intensity power / (4 pi)
  W/sr), SPOT times Blender's cone falloff
  ``smoothstep((cos a - cos(size/2)) / ((1 - cos(size/2)) blend))``. Reflected radiance
  is ``sum_lights BSDF cos(n, l) E_perp V`` with V the light's visibility.
* World light: a uniform world colour W (radiance) lights every surface point from
  the directions the mesh does not block: DIFFUSE ``albedo x W x V_d``; PRINCIPLED
  adds the specular integral of a uniform environment (closed form,
  :func:`parasat.brdf.principled_world`). An environment map (``Scene.environment``)
  replaces W by its irradiance / pi at the shading normal (diffuse, times the same V_d)
  and by its GGX pre-convolution at the mirror direction (glossy), see
  :mod:`parasat.environment`.
* Emission: PRINCIPLED adds ``emission_color x emission_strength``.

Shadows and world occlusion (decided by the plan, :func:`parasat.shadows.decide_shadows`;
the render's :func:`make_occlusion` prepares the rays):

* ``flat``: all vertices of all meshes lie in one plane: nothing can shadow anything,
  no ray is traced, world visibility 1.
* ``convex``: every vertex of every mesh is on the inner side of every triangle's
  plane (:func:`parasat.shadows.convexity`), so a ray leaving a triangle on its
  outward side never meets the mesh: lights with ``n_out . l > 0`` are visible
  without a ray. Rays into the inner side: blocked when the mesh is closed and the
  triangle flat-shaded (they must cross its boundary); traced otherwise. World visibility of a closed convex
  mesh is exact in closed form: the directions above both the shading normal's and
  the outward normal's horizon, ``V_d = (1 + n . n_out) / 2``; of an open one, sampled
  as in ``traced``.
* ``traced``: shadow rays from every lit pixel to every light (exact ray-triangle
  tests, :mod:`parasat.raytrace`; the ray skips the triangle it starts on and ignores
  hits closer than :data:`T_MIN_REL` x the scene size).
* Smooth-shaded triangles: near the shadow terminator a ray starts where Cycles starts
  it, lifted by the "shadow terminator geometry offset" (:func:`terminator_offset`,
  cutoff ``Mesh.terminator_offset``, Blender's default 0.1), so low-poly smooth meshes
  get Cycles' soft terminator instead of a faceted shadow. World visibility is
  cosine-weighted visibility sampled with :data:`WORLD_RAYS` rays per vertex and side
  (fixed spherical-Fibonacci directions), interpolated over each triangle
  barycentrically; the specular world term uses the same visibility (an
  approximation the plan names). Where the seen triangles have more vertices than the
  pixels they cover, the render samples it on a screen lattice of the seen surface
  instead (:mod:`parasat.world_nodes`, :attr:`SurfacePoints.world_nodes`).
* A mesh's own ray visibility (:class:`parasat.scene.Mesh`): light shadow rays ignore the
  triangles of meshes with ``visible_shadow`` off (:attr:`Occlusion.shadow_mask`), world
  visibility rays those with ``visible_diffuse`` off (:attr:`Occlusion.world_mask`), as
  Cycles traces a uniform world's diffuse light with diffuse rays; with any such flag off
  the plan traces instead of using the convex closed forms.
"""
from __future__ import annotations

import hashlib
import math
import time
from dataclasses import dataclass, field
from typing import List, Optional

import numpy as np

from . import area_lights as al
from . import brdf
from . import raytrace as rt
from .parameters import ROUGHNESS_LEVELS, SPECULAR_LEVELS, mixed_terms
from .shadows import WORLD_RAYS, ShadowDecision, decide_shadows, joined_meshes

#: Shadow-ray self-intersection guard, relative to the scene's bounding-box diagonal.
T_MIN_REL = 1e-7
#: Blender's default Object > Shading > Shadow Terminator > Geometry Offset.
TERMINATOR_OFFSET = 0.1
#: Shadow-edge pixels are re-sampled with this many rays squared (a regular grid).
SHADOW_EDGE_SAMPLES = 4
#: World-visibility lattice spacing over each triangle, relative to the scene diagonal,
#: and the finest subdivision of a triangle's edge.
WORLD_SPACING = 1.0 / 48.0
WORLD_MAX_LEVEL = 12


def _smoothstep(x):
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


@dataclass
class LightArrival:
    """One light seen from n points: ``direction`` (n, 3) unit, towards the light;
    ``distance`` (n,) (inf for a sun); ``irradiance`` (n, 3) W/m^2 perpendicular to
    the direction (before the cosine and visibility)."""

    direction: np.ndarray
    distance: np.ndarray
    irradiance: np.ndarray
    centre_points: Optional[np.ndarray] = None
    #: The light's Cycles ray visibility: it casts shadows, lights diffuse / glossy reflection.
    cast_shadow: bool = True
    diffuse: bool = True
    glossy: bool = True


def light_arrivals(scene, points_world) -> List[LightArrival]:
    """Per SUN, POINT and SPOT light of *scene*, direction, distance and perpendicular
    irradiance at *points_world* ((n, 3), world units). See the module docstring for the
    units; AREA lights: :func:`area_arrivals`."""
    n = points_world.shape[0]
    out = []
    for light in scene.lights:
        m = light.matrix_world
        flags = {"cast_shadow": light.cast_shadow, "diffuse": light.diffuse, "glossy": light.glossy}
        if light.type == "AREA" or not (light.diffuse or light.glossy):
            continue  # an extended emitter (area_arrivals), or one that lights nothing
        if light.type == "SUN":
            to_l = m[:3, 2] / np.linalg.norm(m[:3, 2])
            out.append(LightArrival(np.broadcast_to(to_l, (n, 3)), np.full(n, np.inf),
                                    np.broadcast_to(light.power * light.color, (n, 3)), points_world, **flags))
            continue
        d = m[:3, 3][None, :] - points_world
        r2 = np.maximum((d * d).sum(axis=1), 1e-24)
        r = np.sqrt(r2)
        dn = d / r[:, None]
        val = light.power / (4.0 * np.pi * r2)
        if light.type == "SPOT":
            axis = -m[:3, 2] / np.linalg.norm(m[:3, 2])
            cos_a = -(dn @ axis)
            cos_half = np.cos(light.spot_size / 2.0)
            smooth = (1.0 - cos_half) * light.spot_blend
            fall = _smoothstep((cos_a - cos_half) / smooth) if smooth > 0 else (cos_a > cos_half).astype(float)
            val = val * np.where(cos_a > cos_half, fall, 0.0)
        out.append(LightArrival(dn, r, val[:, None] * light.color[None, :], points_world, **flags))
    return out


def environment_arrivals(scene, points_world) -> List[LightArrival]:
    """The key lights of the scene's environment map (its sun,
    :meth:`parasat.environment.EnvironmentMap.key_lights`) as distant lights at
    *points_world* ((n, 3)): diffuse light only, shadowed by rays (the glossy light of the
    whole map comes from its pre-convolution); none without a map or with the world
    invisible to diffuse rays."""
    env = getattr(scene, "environment", None)
    if env is None or not scene.world_diffuse:
        return []
    n = points_world.shape[0]
    directions, irradiance = env.key_lights()
    return [LightArrival(np.broadcast_to(d, (n, 3)), np.full(n, np.inf), np.broadcast_to(e * env.strength, (n, 3)),
                         points_world, cast_shadow=True, diffuse=True, glossy=False)
            for d, e in zip(directions, irradiance)]


@dataclass
class AreaArrival:
    """One AREA light seen from n points (see :mod:`parasat.area_lights`).

    Attributes
    ----------
    radiance : (3,) emitted radiance (W m^-2 sr^-1).
    projected : (n,) the light's exact cosine-weighted solid angle at each point (sr).
    light : the scene's Light; points : (n, 3) world points.
    """

    radiance: np.ndarray
    projected: np.ndarray
    light: object
    points: np.ndarray


@dataclass
class AreaShadow:
    """How much of an area light n points see.

    Attributes
    ----------
    share : (n,) the visible share of the light's irradiance at each point.
    penumbra : (m,) int, the points that see part of the light.
    cells : (m, k^2) the visibility of each of the k x k penumbra cells from those points.
    """

    share: np.ndarray
    penumbra: np.ndarray
    cells: np.ndarray

    def expanded(self, inverse) -> "AreaShadow":
        """The shadow of points that take the visibility of these ones: point i that of
        point ``inverse[i]`` ((N,) int indices into these n points)."""
        where = np.full(self.share.shape[0], -1, dtype=np.int64)
        where[self.penumbra] = np.arange(self.penumbra.size)
        row = where[inverse]
        penumbra = np.nonzero(row >= 0)[0]
        return AreaShadow(self.share[inverse], penumbra, self.cells[row[penumbra]])

    def glossy_visibility(self, k: int) -> np.ndarray:
        """The visibility (n, k^2) of the k x k glossy cells: the share (0 or 1) outside
        the penumbra, the visibility of the penumbra cell holding each cell inside it."""
        out = np.repeat(self.share[:, None], k * k, axis=1)
        if self.penumbra.size:
            out[self.penumbra] = self.cells[:, al.cell_of(k, math.isqrt(self.cells.shape[1]))]
        return out


def _emitter_arrivals(light, points, centres, areas, radiance) -> List[LightArrival]:
    """Points *centres* (areas *areas*; None: 1) of an area light as point-like arrivals."""
    _, _, _, emission = al.light_axes(light.matrix_world, light.shape, light.size, light.size_y)
    out = []
    for k, c in enumerate(centres):
        d = c[None, :] - points
        r2 = np.maximum((d * d).sum(axis=1), 1e-24)
        r = np.sqrt(r2)
        dn = d / r[:, None]
        a = 1.0 if areas is None else areas[k]
        cos_l = np.maximum(-(dn @ emission), 0.0)
        out.append(LightArrival(dn, r, (a * cos_l / r2)[:, None] * radiance[None, :], points))
    return out


def _cell_arrivals(light, points, k: int, radiance, jittered: bool = False) -> List[LightArrival]:
    """The k x k cells of an area light as point-like arrivals at *points* (from each cell's
    centre, or its multi-jittered point: :func:`parasat.area_lights.emitter_cells`)."""
    centres, areas = al.emitter_cells(light.matrix_world, light.shape, light.size, light.size_y, k, jittered)
    return _emitter_arrivals(light, points, centres, areas, radiance)


def area_arrivals(scene, points_world, normals) -> List[AreaArrival]:
    """Per AREA light of *scene*: its exact projected solid angle at each point of
    *points_world* ((n, 3)) with unit *normals* ((n, 3))."""
    out = []
    for light in scene.lights:
        if light.type != "AREA" or not (light.diffuse or light.glossy):
            continue
        outline = al.emitter_outline(light.matrix_world, light.shape, light.size, light.size_y)
        _, _, _, emission = al.light_axes(light.matrix_world, light.shape, light.size, light.size_y)
        out.append(AreaArrival(al.radiance(light), al.projected_solid_angle(points_world, normals, outline, emission),
                               light, points_world))
    return out


def visible_share(cells: List[LightArrival], cell_visibility, normals) -> np.ndarray:
    """The visible share (n,) of an area light from its *cells*' visibilities, each cell
    weighted by the irradiance it gives on the *normals* (1 where no cell is above the
    horizon)."""
    num = np.zeros(normals.shape[0])
    den = np.zeros(normals.shape[0])
    for arr, v in zip(cells, cell_visibility):
        w = arr.irradiance.sum(axis=1) * np.maximum((normals * arr.direction).sum(axis=1), 0.0)
        num += w * v
        den += w
    return np.where(den > 0, num / np.where(den > 0, den, 1.0), 1.0)


def area_visibility(occlusion, area: AreaArrival, gid, ng_view, n_shading, shadow_groups=None,
                    pixel_ij=None, penumbra_cells: int = al.PENUMBRA_CELLS) -> AreaShadow:
    """Shadows of an area light (see :mod:`parasat.area_lights`): the lattice rays
    (:func:`_lattice_seen`) find the points in the penumbra, whose visible share comes from
    the penumbra cells (traced only near lattice cells whose corner rays disagree:
    :func:`_penumbra_cells`). *shadow_groups*: None, or (n,) int labels: the points of one
    label take the visibility of its first point (:attr:`SurfacePoints.shadow_groups`);
    *pixel_ij*: None, or the (n, 2) pixel of each point (whole pixels), for
    :func:`_lattice_seen`; *penumbra_cells*: k, the penumbra's k x k cells
    (:func:`parasat.area_lights.penumbra_cells`)."""
    if shadow_groups is not None and area.points.shape[0]:
        _, first, inverse = np.unique(shadow_groups, return_index=True, return_inverse=True)
        if first.size < area.points.shape[0]:
            shadow = area_visibility(occlusion, _subset_area(area, first), gid[first], ng_view[first], n_shading[first],
                                     penumbra_cells=penumbra_cells)
            return shadow.expanded(inverse.reshape(-1))
    n = area.points.shape[0]
    k2 = penumbra_cells ** 2
    if occlusion is None or occlusion.mode == "flat" or n == 0 or not area.light.cast_shadow:
        return AreaShadow(np.ones(n), np.zeros(0, dtype=np.int64), np.zeros((0, k2)))
    if pixel_ij is not None and n >= 16 and penumbra_cells == al.PENUMBRA_CELLS:
        return _area_visibility_in_blocks(occlusion, area, gid, ng_view, n_shading, pixel_ij, penumbra_cells)
    return _traced_area_visibility(occlusion, area, gid, ng_view, n_shading, pixel_ij, penumbra_cells)


def _traced_area_visibility(occlusion, area: AreaArrival, gid, ng_view, n_shading, pixel_ij,
                            penumbra_cells: int) -> AreaShadow:
    """:func:`area_visibility` of every point by its own rays."""
    k2 = penumbra_cells ** 2
    light = area.light
    lattice = al.emitter_lattice(light.matrix_world, light.shape, light.size, light.size_y, al.SHADOW_CELLS)
    seen = _lattice_seen(occlusion, area, lattice, gid, ng_view, n_shading, pixel_ij)
    part = seen.mean(axis=1)
    penumbra = np.nonzero((part > 0.0) & (part < 1.0))[0]
    share = np.where(part > 0.0, 1.0, 0.0)
    cells = np.zeros((penumbra.size, k2))
    if penumbra.size:
        pts, ns = area.points[penumbra], n_shading[penumbra]
        fine = _cell_arrivals(light, pts, penumbra_cells, area.radiance, jittered=True)
        above = ((lattice[None, :, :] - pts[:, None, :]) * ns[:, None, :]).sum(axis=2) > 0
        cells = _penumbra_cells(occlusion, fine, seen[penumbra] > 0, above,
                                (pts, gid[penumbra], ng_view[penumbra], ns))
        share[penumbra] = visible_share(fine, list(cells.T), ns)
    return AreaShadow(share, penumbra, cells)


#: Whole pixels' area-light visibility from anchors (:func:`_area_visibility_in_blocks`): the
#: largest distance of a pixel's point from an anchor's tangent plane relative to their
#: distance, the smallest cosine of their normals, and the largest spread of the anchors'
#: visible shares that is interpolated.
BLOCK_PLANE_SLOPE = 0.05
BLOCK_COSINE = 0.95
BLOCK_SHARE_SPREAD = 0.25


def _area_visibility_in_blocks(occlusion, area, gid, ng_view, n_shading, pixel_ij, penumbra_cells):
    """:func:`area_visibility` of whole pixels at the default accuracy knob, anchors first.

    The pixels of even column and row (the anchors) are traced. Another pixel, whose
    nearest anchors (the two or four corners of its 2 x 2 block) are all present and on
    its surface (it lies within :data:`BLOCK_PLANE_SLOPE` of each one's tangent plane,
    normals within :data:`BLOCK_COSINE`) and whose visible shares are all equal, or all
    strictly inside the penumbra and within :data:`BLOCK_SHARE_SPREAD` of each other, takes
    their mean share and mean cell visibilities (the bilinear interpolation at its
    position; not across the penumbra's borders, where the share has a kink); the rest
    are traced. A shadow or a penumbra detail narrower than two
    pixels that no anchor of a block sees is missed (an area light's shadow is that
    narrow only where the occluder nearly touches the surface).
    """
    ij = np.asarray(pixel_ij, dtype=np.int64)
    k2 = penumbra_cells ** 2
    anchor = np.nonzero((ij[:, 0] % 2 == 0) & (ij[:, 1] % 2 == 0))[0]
    rest = np.nonzero((ij[:, 0] % 2 == 1) | (ij[:, 1] % 2 == 1))[0]
    first = _traced_area_visibility(occlusion, _subset_area(area, anchor), gid[anchor], ng_view[anchor],
                                    n_shading[anchor], ij[anchor] // 2, penumbra_cells)
    anchor_cells = np.repeat(first.share[:, None], k2, axis=1)
    anchor_cells[first.penumbra] = first.cells
    lo = ij.min(axis=0)
    lo -= lo % 2  # an anchor column and row: block offsets are then the pixels' parities
    slot = np.full(tuple((ij - lo).max(axis=0) // 2 + 2), -1, dtype=np.int64)
    slot[tuple(((ij[anchor] - lo) // 2).T)] = np.arange(anchor.size)
    base, step = (ij[rest] - lo) // 2, (ij[rest] - lo) % 2
    p, ng = area.points[rest], ng_view[rest]
    ok = np.ones(rest.size, dtype=bool)
    corners = []
    for dx, dy in ((0, 0), (1, 0), (0, 1), (1, 1)):
        a = slot[base[:, 0] + dx * step[:, 0], base[:, 1] + dy * step[:, 1]]
        ok &= a >= 0
        a = np.maximum(a, 0)
        off = p - area.points[anchor[a]]
        na = ng_view[anchor[a]]
        ok &= np.abs((off * na).sum(axis=1)) <= BLOCK_PLANE_SLOPE * np.sqrt((off * off).sum(axis=1))
        ok &= (ng * na).sum(axis=1) >= BLOCK_COSINE
        corners.append(a)
    corners = np.stack(corners, axis=1)  # (r, 4); repeats where the pixel shares a row or column with anchors
    shares = first.share[corners]
    lo_share, hi_share = shares.min(axis=1), shares.max(axis=1)
    uniform = lo_share == hi_share  # all see the whole light, or none of it, or the same share
    inside = (lo_share > 0.0) & (hi_share < 1.0) & (hi_share - lo_share <= BLOCK_SHARE_SPREAD)  # within the penumbra
    ok &= uniform | inside
    todo = rest[~ok]
    second = _traced_area_visibility(occlusion, _subset_area(area, todo), gid[todo], ng_view[todo],
                                     n_shading[todo], ij[todo], penumbra_cells)
    share = np.empty(area.points.shape[0])
    share[anchor], share[todo] = first.share, second.share
    share[rest[ok]] = shares[ok].mean(axis=1)
    mixed = ok & (lo_share < 1.0) & (hi_share > 0.0)
    cells = anchor_cells[corners[mixed]].mean(axis=1)
    penumbra = np.concatenate([anchor[first.penumbra], todo[second.penumbra], rest[mixed]])
    return AreaShadow(share, penumbra, np.concatenate([first.cells, second.cells, cells]))


def _subset_area(area: AreaArrival, rows) -> AreaArrival:
    """*area* seen from its points *rows* only."""
    return AreaArrival(area.radiance, area.projected[rows], area.light, area.points[rows])


def _lattice_seen(occlusion, area: AreaArrival, lattice, gid, ng_view, n_shading, pixel_ij=None) -> np.ndarray:
    """Visibility (n, (SHADOW_CELLS + 1)^2) of the *lattice* points of *area*'s light from
    its points, coarse first: the 3 x 3 sub-lattice (corners, edge midpoints, centre:
    every second lattice point) is traced from every point; the other lattice rays only
    from the points whose coarse rays disagree and, given their pixels *pixel_ij* ((n, 2)),
    from those with a 4-neighbour pixel whose coarse rays give another verdict (all seen,
    none seen, or some). Elsewhere every lattice ray takes the coarse rays' value (see
    :mod:`parasat.area_lights` for what this can miss)."""
    s = al.SHADOW_CELLS
    r, c = np.divmod(np.arange((s + 1) ** 2), s + 1)
    coarse = np.nonzero((r % 2 == 0) & (c % 2 == 0))[0]
    fine = np.nonzero((r % 2 == 1) | (c % 2 == 1))[0]
    points = area.points
    first = _points_see(occlusion, lattice[coarse], points, gid, ng_view, n_shading)
    part = first.mean(axis=1)
    seen = np.empty((points.shape[0], (s + 1) ** 2))
    seen[:, coarse] = first
    seen[:, fine] = part[:, None]
    verdict = np.where(part <= 0.0, 0, np.where(part >= 1.0, 1, 2))
    open_ = verdict == 2
    if pixel_ij is not None and points.shape[0] > 1:
        open_ |= _edge_pixels(pixel_ij, verdict)
    open_ = np.nonzero(open_)[0]
    if open_.size:
        seen[np.ix_(open_, fine)] = _points_see(occlusion, lattice[fine], points[open_], gid[open_], ng_view[open_],
                                                n_shading[open_])
    return seen


def _points_see(occlusion, targets, points, gid, ng_view, n_shading) -> np.ndarray:
    """Whether each of n surface *points* (on triangles *gid*, with their normals) sees each
    of the K world points *targets* ((K, 3)): (n, K) float 0 / 1, all n K shadow rays traced
    in one :meth:`Occlusion.light_visible` call (fewer, larger ray batches than one call per
    target: the BVH traversal's cost per batch is paid once)."""
    n, k = points.shape[0], targets.shape[0]
    d = targets[None, :, :] - points[:, None, :]  # (n, K, 3), row-major: ray i * K + j
    r = np.sqrt(np.maximum((d * d).sum(axis=2), 1e-24))
    direction = (d / r[:, :, None]).reshape(-1, 3)
    rows = np.repeat(np.arange(n), k)
    seen = occlusion.light_visible(points[rows], gid[rows], direction, r.reshape(-1), ng_view[rows], n_shading[rows])
    return seen.reshape(n, k).astype(np.float64)


def _penumbra_cells(occlusion, fine: List[LightArrival], seen, above, surface) -> np.ndarray:
    """The visibility (m, k^2) of the k x k penumbra cells *fine* from m points.

    *seen*, *above*: (m, (SHADOW_CELLS + 1)^2) bool, whether each lattice ray is
    unblocked and whether it is above the point's shading horizon; *surface*: the points'
    ``(points, gid, ng_view, n_shading)``. A lattice cell (between four lattice points)
    whose corner rays above the horizon agree passes their visibility to the penumbra
    cells inside it; only the penumbra cells of the other lattice cells and of their
    4-neighbours are traced (a straight shadow edge crossing a cell separates two of its
    corners; one that pokes into a cell between two corners crosses a neighbour). Cells
    below the horizon are 0, as their rays are never cast.
    """
    s, k = al.SHADOW_CELLS, math.isqrt(len(fine))
    m = seen.shape[0]
    corner = (np.arange(s)[:, None] * (s + 1) + np.arange(s)[None, :]).ravel()  # (s^2,) lower-left corners
    quad = corner[:, None] + np.array([0, 1, s + 1, s + 2])[None, :]  # (s^2, 4) a lattice cell's corners
    vis4, up4 = seen[:, quad], above[:, quad]  # (m, s^2, 4)
    lit = (vis4 & up4).any(axis=2)
    mixed = lit & (~vis4 & up4).any(axis=2)
    grid = mixed.reshape(m, s, s)
    near = grid.copy()  # and their 4-neighbours: a shadow edge that pokes into a cell between its corners
    near[:, 1:] |= grid[:, :-1]
    near[:, :-1] |= grid[:, 1:]
    near[:, :, 1:] |= grid[:, :, :-1]
    near[:, :, :-1] |= grid[:, :, 1:]
    mixed = near.reshape(m, s * s) & (up4.any(axis=2))
    r, c = np.divmod(np.arange(k * k), k)
    owner = (r * s // k) * s + c * s // k  # the lattice cell holding each penumbra cell
    points, gid, ng_view, n_shading = surface
    up = np.stack([(n_shading * f.direction).sum(axis=1) > 0 for f in fine], axis=1)  # (m, k^2)
    out = np.where(up & lit[:, owner], 1.0, 0.0)
    rows, cols = np.nonzero(up & mixed[:, owner])
    if rows.size:
        direction = np.stack([f.direction for f in fine], axis=1)[rows, cols]
        distance = np.stack([f.distance for f in fine], axis=1)[rows, cols]
        out[rows, cols] = occlusion.light_visible(points[rows], gid[rows], direction, distance, ng_view[rows],
                                                  n_shading[rows])
    return out


def _glossy_cells(area: AreaArrival, rows, alpha: float):
    """The glossy cells of *area* for points *rows* and a lobe of width *alpha*: their
    centres (K, 3), their areas (K,) and their number per side (K = its square)."""
    light, pts = area.light, area.points[rows]
    c, ex, ey, _ = al.light_axes(light.matrix_world, light.shape, light.size, light.size_y)
    extent = 2.0 * max(np.linalg.norm(ex), np.linalg.norm(ey))
    nearest = float(np.sqrt(((pts - c[None, :]) ** 2).sum(axis=1)).min(initial=np.inf))
    k = al.glossy_cells_per_side(extent, nearest, alpha)
    centres, areas = al.emitter_cells(light.matrix_world, light.shape, light.size, light.size_y, k)
    return centres, areas, k


def _fibonacci_cosine_directions(k: int) -> np.ndarray:
    """k fixed directions on the +z hemisphere, distributed by cos(theta)/pi
    (spherical Fibonacci on the unit disk, lifted)."""
    i = np.arange(k) + 0.5
    r = np.sqrt(i / k)
    phi = i * np.pi * (3.0 - np.sqrt(5.0))
    return np.stack([r * np.cos(phi), r * np.sin(phi), np.sqrt(np.maximum(1.0 - r * r, 0.0))], axis=1)


def _frame(n):
    """Orthonormal tangents (t, b) for unit normals n (n, 3)."""
    a = np.where(np.abs(n[:, :1]) < 0.9, np.array([[1.0, 0.0, 0.0]]), np.array([[0.0, 1.0, 0.0]]))
    t = np.cross(n, a)
    t /= np.linalg.norm(t, axis=1)[:, None]
    return t, np.cross(n, t)


@dataclass
class Occlusion:
    """How shadows and world occlusion are computed for a scene (see module docstring).

    Attributes
    ----------
    mode : {"flat", "convex", "traced"}
    closed : bool, every edge of the (joined) meshes is shared by two triangles.
    reason : str, for the plan.
    triangles : (T, 3, 3) world triangles of all meshes (joined, mesh order).
    offsets : (M,) first global triangle id of each mesh.
    outward : (T, 3) or None, outward unit normals (convex, non-flat).
    t_min : float, ray self-intersection guard (world units).
    """

    mode: str
    closed: bool
    reason: str
    triangles: np.ndarray = field(repr=False)
    positions: np.ndarray = field(repr=False)
    indices: np.ndarray = field(repr=False)
    offsets: np.ndarray = field(repr=False)
    outward: Optional[np.ndarray] = field(default=None, repr=False)
    t_min: float = 0.0
    #: (T, 3, 3) unit corner normals (world) and (T,) terminator offset cutoff per
    #: triangle; cutoff 0 for flat-shaded triangles (no offset).
    corner_normals: Optional[np.ndarray] = field(default=None, repr=False)
    terminator_cutoff: Optional[np.ndarray] = field(default=None, repr=False)
    #: (T,) bool per triangle or None (all): the triangles light shadow rays can hit
    #: (``Mesh.visible_shadow``) and those that occlude world light (``Mesh.visible_diffuse``).
    shadow_mask: Optional[np.ndarray] = field(default=None, repr=False)
    world_mask: Optional[np.ndarray] = field(default=None, repr=False)
    _bvh: object = field(default=None, repr=False)
    _world_vis: dict = field(default_factory=dict, repr=False)
    stats: dict = field(default_factory=lambda: {"shadow_rays": 0, "world_rays": 0, "bvh_seconds": 0.0})

    @property
    def bvh(self):
        """The BVH of all triangles, built on first use."""
        if self._bvh is None:
            t0 = time.perf_counter()
            self._bvh = rt.build_bvh(self.triangles)
            self.stats["bvh_seconds"] += time.perf_counter() - t0
        return self._bvh

    @property
    def built_bvh(self):
        """The BVH if it has been built, else None (nothing is built)."""
        return self._bvh

    def adopt_bvh(self, bvh) -> None:
        """Keep *bvh* (one built from these triangles, e.g. by a forked worker) unless
        one is built already."""
        if self._bvh is None:
            self._bvh = bvh

    # ------------------------------------------------------------------ lights
    def light_visible(self, points, gid, direction, distance, ng_view, n_shading):
        """Visibility (n,) bool of one light from surface points on global triangles *gid*.

        Rays start at the point, or, on smooth-shaded triangles near the shadow
        terminator, at Cycles' "shadow terminator geometry offset" point
        (:func:`terminator_offset`); they skip the own triangle unless offset with the
        light below the triangle's plane (then the triangle may block it, as in Cycles).
        """
        n = points.shape[0]
        if self.mode == "flat" or n == 0:
            return np.ones(n, dtype=bool)
        need = (n_shading * direction).sum(axis=1) > 0  # the BSDFs are zero elsewhere
        vis = np.zeros(n, dtype=bool)
        ngl = (ng_view * direction).sum(axis=1)
        cutoff = self.terminator_cutoff[gid]
        if self.mode == "convex":
            out = (self.outward[gid] * direction).sum(axis=1) > 0
            vis[out] = True  # the open outer half-space of a convex mesh's face holds no triangle
            rest = need & ~out
            if self.closed:
                rest &= cutoff > 0  # without an offset the ray must cross the closed boundary
            if not rest.any():
                return vis
            need = rest
        idx = np.nonzero(need)[0]
        if idx.size:
            o = points[idx].copy()
            skip = gid[idx].copy()
            nl = (n_shading[idx] * direction[idx]).sum(axis=1)
            cut = cutoff[idx]
            with np.errstate(divide="ignore", invalid="ignore"):
                amount = np.where(nl < cut, np.clip(2.0 - (ngl[idx] + nl) / cut, 0.0, 1.0),
                                  np.clip(1.0 - ngl[idx] / cut, 0.0, 1.0))
            amount = np.where(cut > 0, amount, 0.0)
            moved = np.nonzero(amount > 0)[0]
            if moved.size:
                g = gid[idx[moved]]
                off = terminator_offset(self.triangles[g], self.corner_normals[g], o[moved], ng_view[idx[moved]])
                o[moved] += off * amount[moved, None]
                skip[moved] = np.where(ngl[idx[moved]] > 0, g, -1)
            dist = distance[idx]
            t_max = np.where(np.isfinite(dist), dist * (1.0 - 1e-9), np.inf)
            hit = rt.occluded(self.bvh, o, direction[idx], t_max, t_min=self.t_min, skip=skip,
                              mask=self.shadow_mask)
            self.stats["shadow_rays"] += int(idx.size)
            vis[idx] = ~hit
        return vis

    # ------------------------------------------------------------------ world
    def world_visibility(self, points, gid, ng_view, n_shading, weight=None, tag=None):
        """Cosine-weighted visible fraction of the world (n,) at surface points.

        *weight*: optional callable ``(m, 3) world directions -> (m,)`` non-negative weights
        of the sampled rays (an environment map's blurred luminance: the visible share of
        its light instead of its solid angle), cached under *tag* (a hashable naming the
        weights); None: every ray counts alike. The closed forms of convex meshes ignore it.
        """
        n = points.shape[0]
        if self.mode == "flat" or n == 0:
            return np.ones(n)
        todo = np.ones(n, dtype=bool)
        out = np.empty(n)
        if self.mode == "convex":
            nout = self.outward[gid]
            inside = (nout * ng_view).sum(axis=1) < 0  # the inner side is seen
            v = 0.5 * (1.0 + np.clip((n_shading * nout).sum(axis=1), -1.0, 1.0))
            if self.closed:
                return np.where(inside, 0.0, v)
            out[~inside] = v[~inside]  # outer side of an open convex mesh: the closed form too
            todo = inside
            if not todo.any():
                return out
        # sampled at the vertices (small triangles) or on a lattice over each triangle and side
        idx = np.nonzero(todo)[0]
        g = gid[idx]
        tri = self.triangles[g]
        geo = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        front = (geo * ng_view[idx]).sum(axis=1) >= 0
        bary = _barycentric(tri, points[idx])
        levels = self.lattice_level(g)
        for side, sel in ((1, front), (-1, ~front)):
            small = sel & (levels == 1)
            if small.any():
                corners = self.indices[g[small]]
                vis = self._vertex_world_visibility(np.unique(corners), side, weight, tag)
                out[idx[small]] = (vis(corners) * bary[small]).sum(axis=1)
            big = sel & (levels > 1)
            if big.any():
                out[idx[big]] = self._lattice_visibility(g[big], bary[big], side, weight, tag)
        return out

    def sampled_visibility(self, points, normals, *, skip=None, weight=None) -> np.ndarray:
        """Cosine-weighted visible fraction (m,) of the world at *points* (m, 3) about unit
        *normals* (m, 3): :data:`WORLD_RAYS` fixed spherical-Fibonacci directions per point
        (rays from the point itself; *skip*: (m,) triangle ids each point's rays ignore, or
        None), each ray weighted by *weight* (:meth:`world_visibility`); counts the rays in
        ``stats["world_rays"]``."""
        dirs_local = _fibonacci_cosine_directions(WORLD_RAYS)
        t, b = _frame(normals)
        d = (dirs_local[None, :, 0:1] * t[:, None, :] + dirs_local[None, :, 1:2] * b[:, None, :]
             + dirs_local[None, :, 2:3] * normals[:, None, :]).reshape(-1, 3)
        origin = np.repeat(points, WORLD_RAYS, axis=0)
        skip = None if skip is None else np.repeat(skip, WORLD_RAYS)
        hit = rt.occluded(self.bvh, origin, d, np.inf, t_min=self.t_min, skip=skip, mask=self.world_mask)
        self.stats["world_rays"] += int(d.shape[0])
        return _visible_share(hit.reshape(-1, WORLD_RAYS), d, weight)

    def lattice_level(self, gid):
        """Subdivision level L of the world-visibility lattice of triangles *gid*: the
        longest edge over L is at most :data:`WORLD_SPACING` x the scene diagonal
        (L <= :data:`WORLD_MAX_LEVEL`)."""
        tri = self.triangles[gid]
        edge = np.max(np.linalg.norm(tri - np.roll(tri, 1, axis=1), axis=2), axis=1)
        spacing = WORLD_SPACING * self.t_min / T_MIN_REL
        return np.clip(np.ceil(edge / spacing), 1, WORLD_MAX_LEVEL).astype(np.int64)

    def _vertex_world_visibility(self, verts, side, weight=None, tag=None):
        """A lookup of per-vertex world visibility for *side* (+1 along the area-weighted
        vertex normal, -1 against it), computing the vertices not yet cached (rays weighted
        by *weight*, cached under *tag*: :meth:`world_visibility`)."""
        key = side if weight is None else (side, tag)
        cache = self._world_vis.setdefault(key, {"ids": np.zeros(0, dtype=np.int64), "vis": np.zeros(0)})
        known = np.isin(verts, cache["ids"])
        todo = verts[~known]
        if todo.size:
            nv = self._vertex_normals()[todo] * side
            vis = self.sampled_visibility(self.positions[todo] + nv * (10.0 * self.t_min), nv, weight=weight)
            cache["ids"] = np.concatenate([cache["ids"], todo])
            cache["vis"] = np.concatenate([cache["vis"], vis])
        order = np.argsort(cache["ids"])
        ids_sorted, vis_sorted = cache["ids"][order], cache["vis"][order]
        return lambda corners: vis_sorted[np.searchsorted(ids_sorted, corners)]

    def world_cache_marks(self) -> dict:
        """Where the world-visibility cache stands now, for :meth:`world_cache_since`
        (a worker of :mod:`parasat.forked` sends back what its tiles added)."""
        marks = {}
        for key, val in self._world_vis.items():
            if isinstance(val, dict) and "ids" in val:
                marks[key] = int(val["ids"].size)
            elif isinstance(val, dict):
                marks[key] = set(val)
            else:
                marks[key] = True
        return marks

    def world_cache_since(self, marks: dict) -> dict:
        """The cache entries added since *marks* (:meth:`world_cache_marks`), and
        advance *marks* past them: ``{key: (ids, vis)}`` for the per-vertex caches,
        ``{key: {triangle: grid}}`` for the lattices, ``{key: value}`` otherwise."""
        out = {}
        for key, val in self._world_vis.items():
            if isinstance(val, dict) and "ids" in val:
                start = marks.get(key, 0)
                if val["ids"].size > start:
                    out[key] = (val["ids"][start:].copy(), val["vis"][start:].copy())
                    marks[key] = int(val["ids"].size)
            elif isinstance(val, dict):
                seen = marks.setdefault(key, set())
                new = {g: grid for g, grid in val.items() if g not in seen}
                if new:
                    out[key] = new
                    seen.update(new)
            elif key not in marks:
                out[key] = val
                marks[key] = True
        return out

    def merge_world_cache(self, entries: dict) -> None:
        """Add *entries* (:meth:`world_cache_since` of a copy of this object) to the
        cache, keeping what is already known (the values are deterministic per vertex
        and lattice point, so either copy is the same)."""
        for key, val in entries.items():
            if isinstance(val, tuple):
                cache = self._world_vis.setdefault(key, {"ids": np.zeros(0, dtype=np.int64), "vis": np.zeros(0)})
                ids, vis = val
                keep = ~np.isin(ids, cache["ids"])
                cache["ids"] = np.concatenate([cache["ids"], ids[keep]])
                cache["vis"] = np.concatenate([cache["vis"], vis[keep]])
            elif isinstance(val, dict):
                lattice = self._world_vis.setdefault(key, {})
                for g, grid in val.items():
                    lattice.setdefault(g, grid)
            else:
                self._world_vis.setdefault(key, val)

    def _vertex_normals(self):
        if "normals" not in self._world_vis:
            tri = self.triangles
            face = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])  # area-weighted
            vn = np.zeros_like(self.positions)
            for c in range(3):
                np.add.at(vn, self.indices[:, c], face)
            ln = np.linalg.norm(vn, axis=1)
            self._world_vis["normals"] = vn / np.where(ln > 0, ln, 1.0)[:, None]
        return self._world_vis["normals"]

    def _lattice_visibility(self, gid, bary, side, weight=None, tag=None):
        """World visibility at barycentrics *bary* of triangles *gid* seen from *side*
        (rays weighted by *weight*, cached under *tag*: :meth:`world_visibility`)."""
        cache = self._world_vis.setdefault(("lattice", side) if weight is None else ("lattice", side, tag), {})
        levels = self.lattice_level(gid)
        out = np.empty(gid.size)
        for level in np.unique(levels):
            sel = np.nonzero(levels == level)[0]
            g_all = gid[sel]
            todo = np.unique(g_all[[g not in cache for g in g_all.tolist()]])
            if todo.size:
                self._sample_lattice(todo, int(level), side, cache, weight)
            grid = np.stack([cache[g] for g in g_all.tolist()])  # (m, L+1, L+1)
            x, y = bary[sel, 1] * level, bary[sel, 2] * level
            i = np.clip(np.floor(x).astype(np.int64), 0, level - 1)
            j = np.clip(np.floor(y).astype(np.int64), 0, level - 1)
            over = i + j > level - 1
            i = np.where(over, level - 1 - j, i)
            fx, fy = x - i, y - j
            k = np.arange(sel.size)
            v00, v10, v01 = grid[k, i, j], grid[k, i + 1, j], grid[k, i, j + 1]
            v11 = grid[k, np.minimum(i + 1, level), np.minimum(j + 1, level)]
            upper = (fx + fy > 1.0) & (i + j + 2 <= level)
            lower_val = v00 * (1.0 - fx - fy) + v10 * fx + v01 * fy
            upper_val = v11 * (fx + fy - 1.0) + v10 * (1.0 - fy) + v01 * (1.0 - fx)
            out[sel] = np.clip(np.where(upper, upper_val, lower_val), 0.0, 1.0)
        return out

    def _sample_lattice(self, gids, level, side, cache, weight=None):
        """Sample the cosine-weighted world visibility at the lattice points (a, b),
        a + b <= level, of each triangle in *gids* (normals: interpolated corner normals)."""
        a, b = np.meshgrid(np.arange(level + 1), np.arange(level + 1), indexing="ij")
        valid = (a + b) <= level
        a, b = a[valid], b[valid]
        w = np.stack([1.0 - (a + b) / level, a / level, b / level], axis=1)  # (P, 3)
        tri = self.triangles[gids]  # (m, 3, 3)
        pts = np.einsum("pk,mkc->mpc", w, tri).reshape(-1, 3)
        nrm = np.einsum("pk,mkc->mpc", w, self.corner_normals[gids]).reshape(-1, 3)
        geo = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        geo = np.repeat(geo, w.shape[0], axis=0)
        # the side's normal: the interpolated normal turned to the side's geometric normal
        nrm = nrm * np.where((nrm * geo).sum(axis=1) * side >= 0, 1.0, -1.0)[:, None]
        ln = np.linalg.norm(nrm, axis=1)
        nrm = np.where(ln[:, None] > 1e-12, nrm / np.where(ln > 1e-12, ln, 1.0)[:, None],
                       side * geo / np.linalg.norm(geo, axis=1)[:, None])
        vis = self.sampled_visibility(pts, nrm, skip=np.repeat(gids, w.shape[0]), weight=weight)
        vis = vis.reshape(gids.size, w.shape[0])
        for k, g in enumerate(gids.tolist()):
            grid = np.zeros((level + 1, level + 1))
            grid[a, b] = vis[k]
            cache[g] = grid


def _visible_share(hit, directions, weight) -> np.ndarray:
    """Per row of *hit* ((m, k) bool, k rays), the share of rays that miss, each ray weighted
    by ``weight(directions)`` (*directions* (m k, 3)); unweighted where all weights are 0
    or *weight* is None."""
    miss = 1.0 - hit
    if weight is None:
        return miss.mean(axis=1)
    w = np.maximum(np.asarray(weight(directions), dtype=np.float64), 0.0).reshape(hit.shape)
    total = w.sum(axis=1)
    return np.where(total > 0, (w * miss).sum(axis=1) / np.where(total > 0, total, 1.0), miss.mean(axis=1))


def terminator_offset(tri, corner_normals, points, ng):
    """Cycles' shadow-terminator geometry offset (Hanika 2021, "Hacking the shadow
    terminator"), re-derived: the shadow ray of a smooth-shaded triangle starts on a
    curved surface lifted along the interpolated normal, bounded by each vertex's
    tangent plane.

    Parameters
    ----------
    tri : (m, 3, 3) vertices; corner_normals : (m, 3, 3) unit normals at them.
    points : (m, 3) points on the triangles; ng : (m, 3) geometric normals facing the viewer.

    Returns
    -------
    (m, 3) offset vectors ``n h`` (n the unnormalised interpolated normal) to add, times
    the offset amount, to the points.
    """
    b = _barycentric(tri, points)
    v0, v1, v2 = tri[:, 0], tri[:, 1], tri[:, 2]
    n0, n1, n2 = corner_normals[:, 0], corner_normals[:, 1], corner_normals[:, 2]
    p = (b[:, :, None] * tri).sum(axis=1)
    n = (b[:, :, None] * corner_normals).sum(axis=1)

    def dot(x, y):
        return (x * y).sum(axis=1)

    u, v = b[:, 0], b[:, 1]
    a_ = dot(n2 - n0, v0 - v2)
    b_ = dot(n2 - n1, v1 - v2)
    c_ = dot(n1 - n0, v1 - v0)
    h = a_ * u * (u - 1.0) + (a_ + b_ + c_) * u * v + b_ * v * (v - 1.0)  # parabolic surface
    same = dot(n, ng) > 0
    # linear envelope of the vertex tangent planes, above (normals with Ng) or below the triangle
    s = np.where(same, 1.0, -1.0)
    env = []
    for vi, ni, va, vb in ((v0, n0, v1, v2), (v1, n1, v0, v2), (v2, n2, v0, v1)):
        reach = np.maximum(np.maximum(s * dot(va - vi, ni), s * dot(vb - vi, ni)), 0.0)
        env.append(np.maximum(s * dot(vi - p, ni) + reach, 0.0))
    env = np.minimum(np.minimum(env[0], env[1]), env[2])
    h = np.where(same, np.maximum(env, 0.5 * h), np.minimum(-env, 0.5 * h))
    return n * h[:, None]


def _barycentric(tri, p):
    """Barycentric coordinates (n, 3) of points p on triangles tri (n, 3, 3)."""
    e1, e2 = tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
    q = p - tri[:, 0]
    d11, d12, d22 = (e1 * e1).sum(1), (e1 * e2).sum(1), (e2 * e2).sum(1)
    q1, q2 = (q * e1).sum(1), (q * e2).sum(1)
    den = d11 * d22 - d12 * d12
    den = np.where(np.abs(den) > 1e-300, den, 1.0)
    b1 = (d22 * q1 - d12 * q2) / den
    b2 = (d11 * q2 - d12 * q1) / den
    return np.clip(np.stack([1.0 - b1 - b2, b1, b2], axis=1), 0.0, 1.0)


#: Recently made :class:`Occlusion` objects by geometry digest (their BVH and per-vertex
#: world visibility are reused by later renders of the same geometry).
_CACHE: "dict[str, Occlusion]" = {}
_CACHE_SIZE = 4


def _geometry_digest(scene) -> str:
    h = hashlib.blake2b(digest_size=16)
    for mesh in scene.meshes:
        h.update(repr(float(mesh.terminator_offset)).encode())
        h.update(repr([getattr(mesh, flag, True) for flag in ("visible_shadow", "visible_diffuse")]).encode())
        for arr in (mesh.positions, mesh.triangles, mesh.normals):
            if arr is None:
                h.update(b"none")
                continue
            a = np.ascontiguousarray(arr)
            h.update(str((a.dtype.str, a.shape)).encode())
            h.update(a.tobytes())
    return h.hexdigest()


def make_occlusion(scene, decision: Optional[ShadowDecision] = None) -> Occlusion:
    """What shadow rays and world visibility need of *scene*'s meshes (all joined), in
    the shadow mode of *decision* (:func:`parasat.shadows.decide_shadows`; None: decided
    here). The BVH is built on first use.

    The result is cached by a digest of the meshes' positions and triangles, so
    re-rendering the same geometry reuses its BVH and world visibility.
    """
    key = _geometry_digest(scene)
    if key in _CACHE:
        return _CACHE[key]
    if decision is None or decision.shape is None:
        decision = decide_shadows(scene, world_lit=True)
    occ = _make_occlusion(scene, decision)
    if len(_CACHE) >= _CACHE_SIZE:
        _CACHE.pop(next(iter(_CACHE)))
    _CACHE[key] = occ
    return occ


def _corner_normals(mesh):
    """Unit corner normals (T, 3, 3) of *mesh* (its flat normals where it has none) and
    the terminator-offset cutoff (T,) (0 on flat-shaded triangles: no offset)."""
    t = mesh.triangles.shape[0]
    p = mesh.positions[mesh.triangles]
    flat = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    flat /= np.where(np.linalg.norm(flat, axis=1) > 0, np.linalg.norm(flat, axis=1), 1.0)[:, None]
    if mesh.normals is None:
        return np.repeat(flat[:, None], 3, axis=1), np.zeros(t)
    cn = mesh.normals / np.maximum(np.linalg.norm(mesh.normals, axis=2, keepdims=True), 1e-300)
    smooth = np.abs(np.abs((cn * flat[:, None]).sum(axis=2)) - 1.0).max(axis=1) > 1e-6
    return cn, np.where(smooth, float(mesh.terminator_offset), 0.0)


def _make_occlusion(scene, decision: ShadowDecision) -> Occlusion:
    positions, indices, offsets = joined_meshes(scene)
    triangles = positions[indices] if indices.size else np.zeros((0, 3, 3))
    diag = float(np.linalg.norm(positions.max(axis=0) - positions.min(axis=0))) if positions.size else 1.0
    parts = [_corner_normals(mesh) for mesh in scene.meshes]
    shape = decision.shape
    return Occlusion(mode=decision.mode, closed=shape.closed, reason=shape.reason, triangles=triangles,
                     positions=positions, indices=indices, offsets=offsets, outward=shape.outward,
                     t_min=T_MIN_REL * max(diag, 1e-300),
                     corner_normals=np.concatenate([c for c, _ in parts]) if parts else np.zeros((0, 3, 3)),
                     terminator_cutoff=np.concatenate([k for _, k in parts]) if parts else np.zeros(0),
                     shadow_mask=_triangle_flags(scene, "visible_shadow"),
                     world_mask=_triangle_flags(scene, "visible_diffuse"))


def _triangle_flags(scene, flag: str) -> Optional[np.ndarray]:
    """Per joined triangle (mesh order) the mesh's ray-visibility *flag*
    (``Mesh.visible_shadow`` or ``visible_diffuse``); None when every mesh has it on."""
    flags = [bool(getattr(mesh, flag, True)) for mesh in scene.meshes]
    if all(flags):
        return None
    return np.repeat(flags, [mesh.triangles.shape[0] for mesh in scene.meshes]).astype(bool)


def _edge_pixels(pixel_ij, visible):
    """Points whose 4-neighbour pixel (among the given points) has another value of
    *visible* ((n,) bool, or small non-negative int labels)."""
    ij = np.asarray(pixel_ij, dtype=np.int64)
    i0, j0 = ij.min(axis=0)
    w, h = ij.max(axis=0) - ij.min(axis=0) + 3
    grid = np.full((h, w), -1, dtype=np.int8)
    x, y = ij[:, 0] - i0 + 1, ij[:, 1] - j0 + 1
    grid[y, x] = visible.astype(np.int8)
    edge = np.zeros(ij.shape[0], dtype=bool)
    for dx, dy in ((1, 0), (-1, 0), (0, 1), (0, -1)):
        nb = grid[y + dy, x + dx]
        edge |= (nb >= 0) & (nb != grid[y, x])
    return edge


def light_visibility(occlusion, arrivals, points, gid, ng_view, n_shading, pixel_ij=None, subpixel_points=None):
    """Per light, the visible fraction (n,) of each pixel's surface.

    One shadow ray per pixel centre; where *pixel_ij* ((n, 2) pixel columns and rows)
    and *subpixel_points* (callable ``(idx, dx, dy) -> (m, 3)`` world points at pixel
    offsets dx, dy) are given, pixels on a shadow edge (a 4-neighbour with the other
    visibility) are re-sampled with :data:`SHADOW_EDGE_SAMPLES`^2 rays spread over the
    pixel, as Cycles' box pixel filter averages the edge.
    """
    n = points.shape[0]
    out = []
    for arr in arrivals:
        if occlusion is None or not arr.cast_shadow:
            out.append(np.ones(n))
            continue
        v = occlusion.light_visible(points, gid, arr.direction, arr.distance, ng_view, n_shading)
        frac = v.astype(np.float64)
        if pixel_ij is not None and subpixel_points is not None and occlusion.mode != "flat" and n > 1:
            edge = np.nonzero(_edge_pixels(pixel_ij, v))[0]
            if edge.size:
                k = SHADOW_EDGE_SAMPLES
                offs = (np.arange(k) + 0.5) / k - 0.5
                # all k x k sub-pixel rays of the edge pixels in one traversal (row-major
                # sample order: sample s of edge pixel e is row s * m + e)
                m = edge.size
                p = np.concatenate([subpixel_points(edge, dx, dy) for dy in offs for dx in offs])
                rows = np.tile(edge, k * k)
                sub = arrivals_at(arr, p, rows)
                hits = occlusion.light_visible(p, gid[rows], sub[0], sub[1], ng_view[rows], n_shading[rows])
                frac[edge] = hits.reshape(k * k, m).sum(axis=0) / (k * k)
        out.append(frac)
    return out


def arrivals_at(arr, points, idx):
    """Direction and distance of the light of *arr* from *points* (rows *idx* of *arr*):
    a sun keeps its direction; a point or spot light is re-aimed (its position is
    recovered from the centre sample)."""
    if not np.all(np.isfinite(arr.distance[idx])):
        return arr.direction[idx], arr.distance[idx]
    light_pos = arr.centre_points[idx] + arr.direction[idx] * arr.distance[idx][:, None]
    d = light_pos - points
    r = np.linalg.norm(d, axis=1)
    return d / np.maximum(r, 1e-300)[:, None], r


@dataclass(frozen=True)
class SurfacePoints:
    """The view-facing surface points that :func:`shade` lights.

    Attributes
    ----------
    points : (n, 3) world positions.
    gid : (n,) global triangle id (mesh order), or None without occlusion.
    n_shading : (n, 3) unit shading normals facing the viewer.
    ng_view : (n, 3) unit geometric normals facing the viewer.
    wi : (n, 3) unit directions to the viewer.
    pixel_ij : optional (n, 2) int pixel of each point, for anti-aliasing of
        shadow edges (see :func:`light_visibility`).
    subpixel_points : optional callable ``(idx, dx, dy) -> (m, 3)`` world points at
        pixel offsets, for the same anti-aliasing.
    reflections : optional (n, m, 3) unit mirror directions at m points over each pixel:
        an environment map's glossy light is averaged over them (None: the centre's).
    shadow_groups : optional (n,) int labels: points of one label (pieces of one surface
        within a pixel, e.g. edge fragments) take the area-light visibility of the first
        of them, as a whole pixel takes its centre's (None: each point its own).
    penumbra_cells : int, area lights' penumbra cells per side
        (:func:`parasat.area_lights.penumbra_cells` of the accuracy knob).
    screen_xy : optional (n, 2) screen positions (pixel units) of the points, for
        *world_nodes*.
    world_nodes : optional :class:`parasat.world_nodes.WorldNodes`: traced world visibility
        is interpolated from its screen lattice (a dense mesh) instead of per vertex.
    """

    points: np.ndarray
    gid: Optional[np.ndarray]
    n_shading: np.ndarray
    ng_view: np.ndarray
    wi: np.ndarray
    pixel_ij: Optional[np.ndarray] = None
    subpixel_points: Optional[object] = None
    reflections: Optional[np.ndarray] = None
    shadow_groups: Optional[np.ndarray] = None
    penumbra_cells: int = al.PENUMBRA_CELLS
    screen_xy: Optional[np.ndarray] = None
    world_nodes: Optional[object] = None


def shade(scene, occlusion: Optional[Occlusion], materials, colour, surface: SurfacePoints,
          *, world_light: bool = True, parameters: Optional[dict] = None) -> np.ndarray:
    """Outgoing radiance (n, 3) of DIFFUSE and PRINCIPLED surface points.

    Parameters
    ----------
    scene : Scene
    occlusion : Occlusion or None (None: no shadows, world visibility 1).
    materials : (n,) material index per point (each DIFFUSE or PRINCIPLED).
    colour : (n, 3) surface (base) colour, linear.
    surface : SurfacePoints, the points, their normals, view directions and the
        optional shadow-edge anti-aliasing inputs.
    world_light : bool, light from the world colour.
    parameters : dict name -> (n,) or None
        Per-point PRINCIPLED ``roughness`` / ``metallic`` from parameter images
        (:func:`parasat.parameters.parameter_values`; NaN: the material's constant).
        Metallic mixes the shading at 0 and 1 (exact: the BSDF is affine in it);
        roughness mixes the two neighbouring levels of
        :data:`parasat.parameters.ROUGHNESS_LEVELS`.
    """
    points, gid, n_shading, ng_view, wi = (surface.points, surface.gid, surface.n_shading, surface.ng_view,
                                           surface.wi)
    pixel_ij, subpixel_points = surface.pixel_ij, surface.subpixel_points
    n = points.shape[0]
    out = np.zeros((n, 3))
    if n == 0:
        return out
    arrivals = light_arrivals(scene, points) + (environment_arrivals(scene, points) if world_light else [])
    vis = light_visibility(occlusion, arrivals, points, gid, ng_view, n_shading, pixel_ij, subpixel_points)
    areas = area_arrivals(scene, points, n_shading)
    area_shadows = [area_visibility(occlusion, a, gid, ng_view, n_shading, surface.shadow_groups, pixel_ij,
                                    surface.penumbra_cells) for a in areas]
    env = getattr(scene, "environment", None)
    world = np.asarray(scene.world_color, dtype=np.float64) if env is None else env.mean_radiance()
    use_world = world_light and bool(np.any(world > 0)) and (scene.world_diffuse or scene.world_glossy)
    wvis = None
    if use_world:
        weight, tag = (None, None) if env is None else (env.sky_weight, ("environment", env.digest,
                                                                          env.rotation.tobytes()))
        wvis = _world_visibility(occlusion, surface, weight, tag)
    lit = _Lit(arrivals, vis, areas, area_shadows, world if use_world else None, wvis, scene.world_diffuse,
               scene.world_glossy, env if use_world else None)
    for mi in np.unique(materials):
        sel = np.nonzero(materials == mi)[0]
        mat = scene.materials[int(mi)]
        if mat.shading == "DIFFUSE":
            out[sel] = _diffuse_radiance(lit, colour[sel], n_shading, sel)
        else:
            out[sel] = _principled_radiance(lit, mat, colour[sel], surface, sel, occlusion, parameters)
    return out


def _world_visibility(occlusion: Optional[Occlusion], surface: SurfacePoints, weight, tag) -> np.ndarray:
    """World visibility (n,) at *surface*'s points: 1 without occlusion, from the screen
    lattice of ``surface.world_nodes`` where the occlusion is traced and one is given,
    else :meth:`Occlusion.world_visibility`."""
    if occlusion is None:
        return np.ones(surface.points.shape[0])
    if surface.world_nodes is not None and occlusion.mode == "traced":
        return surface.world_nodes.visibility(occlusion, surface, weight, tag)
    return occlusion.world_visibility(surface.points, surface.gid, surface.ng_view, surface.n_shading, weight, tag)


@dataclass(frozen=True)
class _Lit:
    """What lights the points in :func:`shade`: the point-like lights' arrivals and their
    visibilities, the area lights and their shadows, the world colour (None: no world
    light) and its visibility, and the environment map when the world is one (then
    ``world`` is its mean radiance and the map gives the directional light)."""

    arrivals: list
    vis: list
    areas: list
    area_shadows: list
    world: Optional[np.ndarray]
    wvis: Optional[np.ndarray]
    world_diffuse: bool = True
    world_glossy: bool = True
    env: Optional[object] = None


def _diffuse_radiance(lit: _Lit, base, n_shading, sel) -> np.ndarray:
    """Lambert: albedo / pi x (irradiance from the lights x visibility) + albedo x world x
    its visibility; an area light's irradiance is exact, times its visible share."""
    acc = np.zeros((sel.size, 3))
    for arr, v in zip(lit.arrivals, lit.vis):
        if arr.diffuse:
            cos = np.maximum((n_shading[sel] * arr.direction[sel]).sum(axis=1), 0.0) * v[sel]
            acc += arr.irradiance[sel] * cos[:, None]
    for area, shadow in zip(lit.areas, lit.area_shadows):
        if area.light.diffuse:
            acc += area.radiance[None, :] * (area.projected[sel] * shadow.share[sel])[:, None]
    res = base / np.pi * acc
    if lit.world is not None and lit.world_diffuse:
        world = lit.world[None, :] if lit.env is None else lit.env.diffuse(n_shading[sel])
        res += base * world * lit.wvis[sel, None]
    return res


def _principled_radiance(lit: _Lit, mat, base, surface: SurfacePoints, sel, occlusion, parameters) -> np.ndarray:
    """The Principled BSDF from the lights (area lights: exact diffuse, glossy over their
    cells), the world and the material's emission, at the points *sel*."""
    n_shading, ng_view, wi = surface.n_shading, surface.ng_view, surface.wi
    res = np.zeros((sel.size, 3))
    for roughness, metallic, level, idx, weight in _principled_terms(mat, parameters, sel):
        params = brdf.PrincipledParams(metallic=metallic, roughness=roughness, ior=mat.ior,
                                       specular_ior_level=level,
                                       specular_tint=tuple(np.asarray(mat.specular_tint, dtype=float)),
                                       multiscatter=bool(mat.glossy_multiscatter))
        at = sel[idx]
        mu = (n_shading[at] * wi[at]).sum(axis=1)
        setup = brdf.principled_setup(params, base[idx], mu)
        part = np.zeros((idx.size, 3))
        for arr, v in zip(lit.arrivals, lit.vis):
            f = brdf.principled_light(setup, n_shading[at], wi[at], arr.direction[at], ng=ng_view[at],
                                      diffuse=arr.diffuse, glossy=arr.glossy)
            part += f * arr.irradiance[at] * v[at, None]
        for area, shadow in zip(lit.areas, lit.area_shadows):
            if area.light.diffuse:
                part += setup.diffuse / np.pi * area.radiance[None, :] * (area.projected[at] * shadow.share[at])[:, None]
            if area.light.glossy and (setup.metallic > 0.0 or setup.has_specular):
                part += _area_glossy(setup, area, shadow, surface, at, max(roughness, 1e-3) ** 2)
        if lit.world is not None:
            glossy_vis = None if (occlusion is None or occlusion.mode != "traced") else lit.wvis[at]
            if lit.env is None:
                part += brdf.principled_world(setup, lit.wvis[at], glossy_vis, diffuse=lit.world_diffuse,
                                              glossy=lit.world_glossy) * lit.world[None, :]
            else:
                part += _environment_principled(lit, setup, surface, at, glossy_vis, roughness)
        res[idx] += part if weight is None else weight[:, None] * part
    res += np.asarray(mat.emission_color, dtype=float)[None, :] * float(mat.emission_strength)
    return res


def _environment_principled(lit: _Lit, setup, surface: SurfacePoints, at, glossy_vis, roughness) -> np.ndarray:
    """The Principled BSDF lit by the environment map at points *at*: the diffuse closure
    x the map's irradiance / pi at the shading normal x the world visibility, plus the glossy
    albedo x the map pre-convolved with the GGX lobe of *roughness* at the mirror direction
    (split sum, :mod:`parasat.environment`)."""
    n, wi = surface.n_shading[at], surface.wi[at]
    out = np.zeros((at.size, 3))
    if lit.world_diffuse:
        out += brdf.principled_world(setup, lit.wvis[at], None, diffuse=True, glossy=False) * lit.env.diffuse(n)
    if lit.world_glossy and (setup.metallic > 0.0 or setup.has_specular):
        albedo = brdf.principled_world(setup, None, glossy_vis, diffuse=False, glossy=True)
        if surface.reflections is not None:  # averaged over the pixel
            refl = surface.reflections[at]
            m = refl.shape[1]
            seen = lit.env.glossy(refl.reshape(-1, 3), roughness).reshape(at.size, m, 3).mean(axis=1)
        else:
            refl = 2.0 * (n * wi).sum(axis=1)[:, None] * n - wi
            seen = lit.env.glossy(refl / np.maximum(np.linalg.norm(refl, axis=1), 1e-300)[:, None], roughness)
        out += albedo * seen
    return out


def _area_glossy(setup, area: AreaArrival, shadow: AreaShadow, surface: SurfacePoints, at,
                 alpha: float) -> np.ndarray:
    """The glossy lobes integrated over an area light's cells (midpoint rule), each cell
    with the visibility of the penumbra cell it lies in: the radiance (len(at), 3).

    The Fresnel factors are affine in the colour parameters (``spec_f0 + (1 - spec_f0) s``,
    ``f0 + (1 - f0) m^5 - b c m^6``), so the cells' sum is taken once per point for each of
    the scalar moments of :func:`_glossy_moments` and coloured afterwards; points that see
    none of the light (or face away from the viewer) reflect none of it and are skipped."""
    centres, areas, k = _glossy_cells(area, at, alpha)
    vis = shadow.glossy_visibility(k)[at]
    ns, wi, ng = surface.n_shading[at], surface.wi[at], surface.ng_view[at]
    cos_ni = _dot_rows(ns, wi)
    todo = np.nonzero(vis.any(axis=1) & (cos_ni > 0.0))[0]
    moments = np.zeros((at.size, 4))
    _, _, _, emission = al.light_axes(area.light.matrix_world, area.light.shape, area.light.size, area.light.size_y)
    per_chunk = max(1, GLOSSY_ROWS // max(len(centres), 1))
    for c0 in range(0, todo.size, per_chunk):
        rows = todo[c0:c0 + per_chunk]
        frame = (surface.points[at[rows]], ns[rows], wi[rows], ng[rows])
        moments[rows] = _glossy_moments(setup, frame, (centres, areas, emission), vis[rows])
    s0, s1, s5, s6 = (moments[:, i:i + 1] for i in range(4))
    out = np.zeros((at.size, 3))
    if setup.has_specular and setup.metallic < 1.0:
        f0 = setup.spec_f0[None, :]
        out += (1.0 - setup.metallic) * setup.spec_gain * (f0 * s0 + (1.0 - f0) * s1)
    if setup.metallic > 0.0:
        out += setup.metallic * setup.metal_gain * (setup.metal_f0 * s0 + (1.0 - setup.metal_f0) * s5
                                                    - setup.metal_b * s6)
    return out * area.radiance[None, :]


#: Rows (points x cells) evaluated at once in :func:`_area_glossy`.
GLOSSY_ROWS = 131072


def _dot_rows(a, b) -> np.ndarray:
    """Row-wise dot products (n,) of (n, 3) arrays."""
    return a[:, 0] * b[:, 0] + a[:, 1] * b[:, 1] + a[:, 2] * b[:, 2]


def _glossy_moments(setup, frame, cells, vis) -> np.ndarray:
    """Per point, the sums (n, 4) over an area light's cells of ``G``, ``s G``, ``m^5 G`` and
    ``c m^6 G``, where ``G = D G2 / (4 cos_ni) x cos_no x (cell area x cos at the light /
    r^2) x visibility`` (the GGX lobe with F = 1 times the cell's irradiance per unit
    radiance, as :func:`parasat.brdf.principled_light` evaluates it), c the clipped
    ``cos(h, wi)``, ``m = 1 - c`` and s the dielectric Fresnel remap
    ``clip((F(c, eta) - F0) / (1 - F0), 0, 1)``.

    *frame*: the points' ``(points, shading normals, view directions, geometric normals)``
    ((n, 3) each); *cells*: ``(centres (K, 3), areas (K,), emission direction (3,))``;
    *vis*: (n, K) the cells' visibility."""
    p, ns, wi, ng = frame
    centres, areas, emission = cells
    d = [centres[None, :, a] - p[:, a:a + 1] for a in range(3)]  # (n, K) per axis
    r2 = np.maximum(d[0] * d[0] + d[1] * d[1] + d[2] * d[2], 1e-24)
    r = np.sqrt(r2)
    wo = [x / r for x in d]
    cos_l = np.maximum(-(wo[0] * emission[0] + wo[1] * emission[1] + wo[2] * emission[2]), 0.0)
    weight = areas[None, :] * cos_l / r2 * vis
    cos_no = wo[0] * ns[:, :1] + wo[1] * ns[:, 1:2] + wo[2] * ns[:, 2:]
    h = [wo[a] + wi[:, a:a + 1] for a in range(3)]
    hl = np.sqrt(h[0] * h[0] + h[1] * h[1] + h[2] * h[2])
    hl = np.where(hl > 0, hl, 1.0)
    cos_nh = (h[0] * ns[:, :1] + h[1] * ns[:, 1:2] + h[2] * ns[:, 2:]) / hl
    cos_hi = np.clip((h[0] * wi[:, :1] + h[1] * wi[:, 1:2] + h[2] * wi[:, 2:]) / hl, 0.0, 1.0)
    cos_ni = _dot_rows(ns, wi)[:, None]
    lobe = brdf.ggx_reflection(setup.alpha, cos_ni, cos_no, cos_nh)
    lobe = np.where(wo[0] * ng[:, :1] + wo[1] * ng[:, 1:2] + wo[2] * ng[:, 2:] > 0, lobe * weight, 0.0)
    out = np.zeros((p.shape[0], 4))
    out[:, 0] = lobe.sum(axis=1)
    if setup.has_specular and setup.metallic < 1.0:
        s = np.clip((brdf.fresnel_dielectric(cos_hi, setup.eta) - setup.f0_real) / (1.0 - setup.f0_real), 0.0, 1.0)
        out[:, 1] = (s * lobe).sum(axis=1)
    if setup.metallic > 0.0:
        m = 1.0 - cos_hi
        m5 = m ** 5
        out[:, 2] = (m5 * lobe).sum(axis=1)
        out[:, 3] = (cos_hi * m5 * m * lobe).sum(axis=1)
    return out


def _principled_terms(mat, parameters, sel):
    """``[(roughness, metallic, specular IOR level, local indices, weights or None), ...]`` whose
    weighted shadings add up to each point's: one term with the material's constants, or the
    mixes of :func:`parasat.parameters.mixed_terms` for points whose parameters come from images."""
    if not parameters or not ({"roughness", "metallic", "specular_ior_level"} & set(parameters)):
        return [(mat.roughness, mat.metallic, mat.specular_ior_level, np.arange(sel.size), None)]
    s = next(iter(parameters.values())).shape[1]

    def column(name, constant):
        values = parameters.get(name)
        if values is None:
            return np.full((sel.size, s), constant)
        return np.where(np.isnan(values[sel]), constant, values[sel])

    columns = [(column("roughness", mat.roughness), ROUGHNESS_LEVELS), (column("metallic", mat.metallic), 1),
               (column("specular_ior_level", mat.specular_ior_level), SPECULAR_LEVELS)]
    return [(*values, idx, w) for values, idx, w in mixed_terms(columns)]
