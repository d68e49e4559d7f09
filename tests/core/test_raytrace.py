"""Exact ray-triangle visibility (parasat.raytrace): BVH against brute force, edges,
skip/t ranges, and the convexity decision."""
import numpy as np
import pytest

from parasat import raytrace as rt


def _soup(n, seed, size=0.3):
    rng = np.random.default_rng(seed)
    tri = rng.random((n, 3, 3)) * 4
    c = tri.mean(1, keepdims=True)
    return c + (tri - c) * size


@pytest.mark.parametrize("seed,leaf", [(1, 4), (2, 1), (3, 16)])
def test_bvh_matches_brute_force(seed, leaf):
    tri = _soup(250, seed)
    bvh = rt.build_bvh(tri, leaf_size=leaf)
    rng = np.random.default_rng(seed + 10)
    o = rng.random((1500, 3)) * 4
    d = rng.normal(size=(1500, 3))
    d[:300] = 0.0
    d[:100, 0] = 1.0  # axis-aligned rays (zero direction components)
    d[100:200, 2] = -1.0
    d[200:300, 1] = 1.0
    tmax = rng.random(1500) * 3
    tmax[::3] = np.inf
    skip = rng.integers(-1, 250, 1500)
    got = rt.occluded(bvh, o, d, tmax, t_min=1e-9, skip=skip)
    ref = rt.occluded_brute(tri, o, d, tmax, t_min=1e-9, skip=skip)
    np.testing.assert_array_equal(got, ref)
    assert 0.05 < got.mean() < 0.95  # the case is not trivial


def test_a_triangle_mask_makes_the_others_transparent():
    """Only masked-in triangles occlude (an object's ray visibility off): the BVH agrees
    with brute force, and with a BVH built from the masked-in triangles alone."""
    tri = _soup(250, 7)
    rng = np.random.default_rng(17)
    mask = rng.random(250) < 0.4
    o = rng.random((1500, 3)) * 4
    d = rng.normal(size=(1500, 3))
    got = rt.occluded(rt.build_bvh(tri), o, d, np.inf, t_min=1e-9, mask=mask)
    np.testing.assert_array_equal(got, rt.occluded_brute(tri, o, d, np.inf, t_min=1e-9, mask=mask))
    np.testing.assert_array_equal(got, rt.occluded(rt.build_bvh(tri[mask]), o, d, np.inf, t_min=1e-9))
    everything = rt.occluded(rt.build_bvh(tri), o, d, np.inf, t_min=1e-9)
    assert got.sum() < 0.8 * everything.sum() and got.any()  # the mask changed something
    assert not rt.occluded(rt.build_bvh(tri), o, d, np.inf, mask=np.zeros(250, dtype=bool)).any()
    with pytest.raises(ValueError, match="mask has 3 entries, the BVH 250 triangles"):
        rt.occluded(rt.build_bvh(tri), o, d, np.inf, mask=np.ones(3, dtype=bool))


def test_rays_through_a_shared_edge_and_vertex_are_blocked():
    # a unit square of two triangles; rays straight down through its diagonal and corner
    quad = np.array([[[0, 0, 0], [1, 0, 0], [1, 1, 0]], [[0, 0, 0], [1, 1, 0], [0, 1, 0]]], dtype=float)
    bvh = rt.build_bvh(quad)
    o = np.array([[0.5, 0.5, 1.0], [0.25, 0.25, 1.0], [1.0, 1.0, 1.0], [1.5, 0.5, 1.0]])
    d = np.tile([0.0, 0.0, -1.0], (4, 1))
    np.testing.assert_array_equal(rt.occluded(bvh, o, d, np.inf), [True, True, True, False])
    # the hit must lie strictly inside (t_min, t_max)
    np.testing.assert_array_equal(rt.occluded(bvh, o, d, 1.0), [False] * 4)
    np.testing.assert_array_equal(rt.occluded(bvh, o, d, 1.0 + 1e-9), [True, True, True, False])
    # the own triangle is skipped
    assert not rt.occluded(bvh, np.array([[0.7, 0.2, 0.0]]), np.array([[0.0, 0.0, 1.0]]), np.inf, skip=[0])[0]


def _uv_sphere(seg=16, rings=8):
    th = np.linspace(0, np.pi, rings + 1)[1:-1]
    ph = np.linspace(0, 2 * np.pi, seg, endpoint=False)
    v = [[0, 0, 1]] + [[np.sin(t) * np.cos(p), np.sin(t) * np.sin(p), np.cos(t)] for t in th for p in ph] + [[0, 0, -1]]
    tris = []
    for j in range(seg):
        tris.append([0, 1 + j, 1 + (j + 1) % seg])
    for r in range(rings - 2):
        for j in range(seg):
            a, b = 1 + r * seg + j, 1 + r * seg + (j + 1) % seg
            tris += [[a, a + seg, b + seg], [a, b + seg, b]]
    last = len(v) - 1
    for j in range(seg):
        a, b = 1 + (rings - 2) * seg + j, 1 + (rings - 2) * seg + (j + 1) % seg
        tris.append([a, last, b])
    return np.array(v, float), np.array(tris)


def test_convexity_sphere_plane_and_dented_sphere():
    v, t = _uv_sphere()
    c = rt.convexity(v, t)
    assert c.convex and c.closed and not c.flat
    centroids = v[t].mean(axis=1)
    assert np.all((c.outward * centroids).sum(axis=1) > 0)  # outward normals point away from the centre
    plane = rt.convexity(np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], float), np.array([[0, 1, 2], [0, 2, 3]]))
    assert plane.convex and plane.flat and not plane.closed
    dented = v.copy()
    dented[5] *= 0.9  # one vertex pushed in by 10 %
    d = rt.convexity(dented, t)
    assert not d.convex and "not convex" in d.reason
    # a dent far below the tolerance still counts as convex
    tiny = v.copy()
    tiny[5] *= 1 - 1e-9
    assert rt.convexity(tiny, t).convex
    # two separate spheres: each convex, together not
    two = rt.convexity(np.concatenate([v, v + [3, 0, 0]]), np.concatenate([t, t + len(v)]))
    assert not two.convex


def test_convex_sphere_cannot_shadow_itself_from_outside():
    """On a convex mesh, rays leaving a triangle on its outward side never hit (the
    premise of the plan's 'convex: no shadow rays'); inward rays of a closed one do."""
    v, t = _uv_sphere()
    c = rt.convexity(v, t)
    bvh = rt.build_bvh(v[t])
    rng = np.random.default_rng(0)
    k = rng.integers(0, len(t), 2000)
    b = rng.dirichlet([1, 1, 1], 2000)
    p = (v[t[k]] * b[:, :, None]).sum(axis=1)
    d = rng.normal(size=(2000, 3))
    out = (d * c.outward[k]).sum(axis=1) > 0
    hit = rt.occluded(bvh, p, d, np.inf, t_min=1e-9, skip=k)
    assert not hit[out].any() and hit[~out].all()
