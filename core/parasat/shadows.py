"""The shadow decision: whether the scene's surfaces can shadow each other, decided
exactly and without a ray, and how light and world visibility will be computed.

* :func:`convexity`: every vertex on the inner side of every triangle's plane within a
  tolerance of :data:`CONVEX_RTOL` x the bounding-box diagonal means no triangle can
  shadow another (a convex shape); all vertices in one plane means nothing can cast a
  shadow.
* :func:`decide_shadows`: the render plan's shadow mode ("flat", "convex", "traced")
  with the sentences the plan prints. The rays themselves (:mod:`parasat.lighting`,
  :mod:`parasat.raytrace`) are traced by the render, only in the "convex" (inner side)
  and "traced" modes.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Optional, Tuple

import numpy as np

#: Relative tolerance (of the bounding-box diagonal) of the convexity test.
CONVEX_RTOL = 1e-6
#: The exact convexity test is skipped above this many (triangle, vertex) pairs
#: (the mesh is then treated as possibly self-shadowing: correct, only slower).
CONVEX_MAX_PAIRS = 400_000_000
#: Rays per lattice point of the sampled world visibility (:mod:`parasat.lighting`).
WORLD_RAYS = 32


@dataclass
class Convexity:
    """Result of :func:`convexity`.

    Attributes
    ----------
    convex : bool, every vertex on the inner side of every triangle plane (within tol).
    flat : bool, all vertices in one plane (then nothing can shadow anything).
    closed : bool, every edge shared by exactly two triangles (by vertex index).
    outward : (T, 3) or None, unit outward normals of a convex, non-flat set.
    reason : str, a sentence for the plan.
    """

    convex: bool
    flat: bool
    closed: bool
    outward: object
    reason: str


def _closed(triangles) -> bool:
    """Every edge (by vertex index) of *triangles* (T, 3) is shared by exactly two of them."""
    e = np.concatenate([triangles[:, [0, 1]], triangles[:, [1, 2]], triangles[:, [2, 0]]])
    e = np.sort(e, axis=1)
    key = np.sort(e[:, 0] * (int(e.max(initial=0)) + 1) + e[:, 1])  # one int64 per undirected edge
    if not key.size:
        return False
    starts = np.flatnonzero(np.concatenate([[True], key[1:] != key[:-1], [True]]))
    return bool(np.all(np.diff(starts) == 2))


def convexity(positions, triangles, *, rtol: float = CONVEX_RTOL, max_pairs: int = CONVEX_MAX_PAIRS) -> Convexity:
    """Decide whether the triangles (indices into *positions*, (V, 3) float64) bound a
    convex set, so that no triangle can shadow another.

    Exact test: for every non-degenerate triangle plane, all vertices lie on one side
    within ``rtol`` x the bounding-box diagonal. The outward normal of each triangle is
    the side without vertices. Above ``max_pairs`` (triangles x vertices) the test is
    not run and the mesh counts as non-convex (shadows are traced: correct, slower).
    """
    pos = np.asarray(positions, dtype=np.float64).reshape(-1, 3)
    tris = np.asarray(triangles, dtype=np.int64).reshape(-1, 3)
    used = np.unique(tris)
    pts = pos[used]
    closed = _closed(tris) if tris.size else False
    if tris.shape[0] == 0:
        return Convexity(True, True, False, None, "no triangles")
    diag = float(np.linalg.norm(pts.max(axis=0) - pts.min(axis=0)))
    tol = rtol * max(diag, 1e-300)
    p = pos[tris]
    nrm = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    ln = np.linalg.norm(nrm, axis=1)
    good = ln > 1e-300
    nrm = np.where(good[:, None], nrm / np.where(good, ln, 1.0)[:, None], 0.0)
    d = (nrm * p[:, 0]).sum(axis=1)
    if tris.shape[0] * pts.shape[0] > max_pairs:
        return Convexity(False, False, closed, None,
                         f"convexity not tested ({tris.shape[0]} triangles x {pts.shape[0]} vertices is above "
                         f"{max_pairs:.0e} pairs): treated as able to shadow itself")
    side = np.zeros(tris.shape[0])
    flat = True
    step = max(1, int(2_000_000 // max(pts.shape[0], 1)))
    for a in range(0, tris.shape[0], step):
        dist = nrm[a:a + step] @ pts.T - d[a:a + step, None]
        hi, lo = dist.max(axis=1), dist.min(axis=1)
        above, below = hi > tol, lo < -tol
        bad = above & below & good[a:a + step]
        if bad.any():
            k = a + int(np.argmax(bad))
            return Convexity(False, False, closed, None,
                             f"not convex: triangle {k} has vertices {hi[k - a]:.3g} in front of and "
                             f"{-lo[k - a]:.3g} behind its plane")
        flat = flat and not (above | below)[good[a:a + step]].any()
        side[a:a + step] = np.where(above, -1.0, 1.0)  # vertices in front: outward is -n
    if flat:
        return Convexity(True, True, closed, None, "all vertices lie in one plane: nothing can cast a shadow")
    outward = nrm * side[:, None]
    return Convexity(True, False, closed, outward,
                     f"convex ({'closed' if closed else 'open'}): every vertex is on the inner side of every "
                     f"triangle plane within {tol:.2g}")


@dataclass(frozen=True)
class ShadowDecision:
    """How a render computes shadows and world occlusion (no ray traced to decide it).

    Attributes
    ----------
    mode : {"off", "flat", "convex", "traced"}
        "off": nothing is lit; "flat": all meshes lie in one plane, nothing can cast a
        shadow; "convex": the joined meshes bound a convex set (only a triangle's inner
        side can be shadowed); "traced": shadow rays and sampled world visibility.
    closed : bool or None, every edge of the joined meshes is shared by two triangles.
    reason : str, the sentence of the decision.
    lights, world : str, how light and world visibility are computed, for the plan.
    not_simulated : tuple of str, what these rules leave out (for the plan's list).
    shape : Convexity or None, the test's result (its outward normals serve the render).
    """

    mode: str
    closed: Optional[bool]
    reason: str
    lights: str
    world: str
    not_simulated: Tuple[str, ...] = ()
    shape: Optional[Convexity] = field(default=None, repr=False, compare=False)

    def summary(self) -> dict:
        """The plan's ``shadows`` entry: mode, reason, closed, lights, world."""
        return {"mode": self.mode, "reason": self.reason, "closed": self.closed, "lights": self.lights,
                "world": self.world}


#: The decision when nothing is lit.
NOT_LIT = ShadowDecision("off", None, "no lit surface", "off", "off")

_SAMPLED_WORLD = f"sampled on a lattice per triangle ({WORLD_RAYS} rays a point), interpolated"


def joined_meshes(scene):
    """All meshes of *scene* as one indexed set: positions (V, 3), triangles (T, 3) into
    them, and the first triangle of each mesh (M,) (mesh order)."""
    pos, idx, offsets, base, count = [], [], [], 0, 0
    for mesh in scene.meshes:
        offsets.append(count)
        pos.append(mesh.positions)
        idx.append(mesh.triangles + base)
        base += mesh.positions.shape[0]
        count += mesh.triangles.shape[0]
    positions = np.concatenate(pos) if pos else np.zeros((0, 3))
    indices = np.concatenate(idx) if idx else np.zeros((0, 3), dtype=np.int64)
    return positions, indices, np.array(offsets, dtype=np.int64)


def occluding_flags_off(scene) -> list:
    """Sentences naming the meshes of *scene* that block no light shadow ray
    (``Mesh.visible_shadow`` off) or no world light (``Mesh.visible_diffuse`` off), e.g.
    ``"'Cube' casts no shadow (Ray Visibility > Shadow off)"``; empty when none."""
    out = []
    for mesh in scene.meshes:
        off = [what for flag, what in (("visible_shadow", "casts no shadow (Ray Visibility > Shadow off)"),
                                       ("visible_diffuse", "does not occlude world light (Ray Visibility > "
                                                           "Diffuse off)")) if not getattr(mesh, flag, True)]
        if off:
            out.append(f"{mesh.name!r} " + " and ".join(off))
    return out


def _visibility_lines(shape: Convexity, mode: str):
    """(lights, world) sentences for a lit scene of this shape."""
    if mode == "flat":
        return ("every light reaches every point facing it (a plane cannot shadow itself)",
                "unoccluded (visibility 1)")
    if mode == "convex":
        lights = ("visible on the outward side of each triangle without a ray; " +
                  ("blocked on the inner side (closed mesh), except on smooth triangles: traced from Cycles' "
                   "terminator offset point" if shape.closed else "exact shadow rays on the inner side (open mesh)"))
        world = ("closed form (1 + n.n_out)/2 of the directions above both horizons" if shape.closed
                 else _SAMPLED_WORLD)
        return lights, world
    return "exact shadow rays (BVH, ray-triangle) from every lit pixel to every light", _SAMPLED_WORLD


def decide_shadows(scene, world_lit: bool) -> ShadowDecision:
    """The shadow mode of a lit *scene* (all meshes joined) from :func:`convexity`.

    Parameters
    ----------
    scene : parasat.scene.Scene, with at least one lit surface in view.
    world_lit : bool, the world colour is not black (world light is computed).

    Returns
    -------
    ShadowDecision
    """
    positions, indices, _ = joined_meshes(scene)
    shape = convexity(positions, indices)
    mode = "flat" if shape.flat else ("convex" if shape.convex else "traced")
    transparent = occluding_flags_off(scene)
    if mode == "convex" and transparent:  # the closed forms assume every triangle blocks light
        shape = Convexity(shape.convex, shape.flat, shape.closed, shape.outward,
                          f"{shape.reason}; traced because {'; '.join(transparent)}")
        mode = "traced"
    lights, world = _visibility_lines(shape, mode)
    extra = []
    if not world_lit:
        world = "off"
    elif mode == "traced" or (mode == "convex" and not shape.closed):
        extra.append(f"exact world occlusion: visibility is sampled with {WORLD_RAYS} rays at lattice points of "
                     f"each triangle and interpolated; the specular world term uses the diffuse visibility")
    if mode == "convex" and shape.closed and world_lit:
        extra.append("world light occluded below the triangle's own plane in the specular term (exact for "
                     "diffuse; negligible unless facets are coarse)")
    if not scene.lights:
        lights = "off (no lights)"
    return ShadowDecision(mode, shape.closed, shape.reason, lights, world, tuple(extra), shape)
