"""Known-answer tests of the rasteriser: coverage, UVs, Jacobians, clipping, degenerate input."""
import numpy as np
import pytest

from parasat import raster, samples
from parasat.geometry import prepare_geometry
from parasat.raster import Tile, make_tiles, rasterize_tile
from parasat.samples import surface_samples

from render_helpers import (Camera, Material, Mesh, Scene, look_at, plane_uv, quad_mesh, ray_plane_uv,
                            slanted_plane_scene, textured)


def full_tile(geom):
    return Tile(0, 0, geom.width, 0, geom.height)


def covered(geom, jacobian="analytic", **kw):
    tri, depth = rasterize_tile(geom, full_tile(geom), np.arange(geom.triangle_count))
    jj, ii = np.nonzero(tri >= 0)
    smp = surface_samples(geom, tri[jj, ii], ii + 0.5, jj + 0.5, jacobian=jacobian, **kw)
    return tri, depth, ii, jj, smp


def head_on_ortho(res=(16, 8), uv_scale=(1.0, 1.0)):
    # plane [0, 4] x [0, 2] at z = 0, ortho camera above its centre, ortho_scale 4: 4 px per unit
    cam = Camera(type="ORTHO", ortho_scale=4.0, resolution_x=res[0], resolution_y=res[1], clip_start=0.1,
                 clip_end=100.0, matrix_world=np.array([[1, 0, 0, 2], [0, 1, 0, 1], [0, 0, 1, 5], [0, 0, 0, 1.]]))
    corners = np.array([[0, 0, 0], [4, 0, 0], [4, 2, 0], [0, 2, 0]], dtype=float)
    uv = corners[:, :2] / np.array([4.0, 2.0]) * np.array(uv_scale)
    return Scene(camera=cam, meshes=[quad_mesh(corners, uv)], materials=[Material()])


def test_ortho_head_on_maps_pixels_to_texels_exactly():
    scene = head_on_ortho()
    geom = prepare_geometry(scene)
    tri, depth, ii, jj, smp = covered(geom)
    assert ii.size == 16 * 8  # every pixel, no cracks along the diagonal
    np.testing.assert_allclose(smp.uv[:, 0], (ii + 0.5) / 16, atol=1e-12)
    np.testing.assert_allclose(smp.uv[:, 1], (jj + 0.5) / 8, atol=1e-12)
    np.testing.assert_allclose(depth, 5.0)
    assert geom.jac_const is not None  # orthographic: one Jacobian per triangle
    np.testing.assert_allclose(smp.jacobian, np.broadcast_to([[1 / 16, 0], [0, 1 / 8]], smp.jacobian.shape),
                               atol=1e-12)
    assert not smp.clamped.any()


def test_perspective_uv_matches_ray_plane_intersection():
    scene, plane = slanted_plane_scene(res=(64, 48))
    geom = prepare_geometry(scene)
    tri, depth, ii, jj, smp = covered(geom)
    assert ii.size > 1000
    uv_ref, t = ray_plane_uv(scene, ii + 0.5, jj + 0.5, plane)
    np.testing.assert_allclose(smp.uv, uv_ref, rtol=0, atol=1e-9)
    np.testing.assert_allclose(depth[jj, ii], t, rtol=1e-10)
    # the camera-space position lies on the ray at that depth
    np.testing.assert_allclose(-smp.position_camera[:, 2], t, rtol=1e-10)


def test_analytic_jacobian_is_limit_of_central_differences():
    scene, plane = slanted_plane_scene(res=(64, 48))
    geom = prepare_geometry(scene)
    _, _, ii, jj, exact = covered(geom, max_footprint=1e9)
    errs = []
    for d in (0.5, 0.05, 0.005):
        _, _, _, _, cen = covered(geom, jacobian="central", central_step=d, max_footprint=1e9)
        errs.append(np.max(np.abs(cen.jacobian - exact.jacobian) / (np.abs(exact.jacobian).max(axis=(1, 2))[:, None, None])))
    # second order: the error falls ~100x per 10x smaller step (allow rounding at the smallest step)
    assert errs[0] > 1e-6
    assert errs[1] < errs[0] / 50
    assert errs[2] < max(errs[1] / 50, 1e-9)
    # and the analytic Jacobian is the derivative of the true ray-plane UV
    h = 1e-4
    x, y = ii + 0.5, jj + 0.5
    du_dx = (ray_plane_uv(scene, x + h, y, plane)[0] - ray_plane_uv(scene, x - h, y, plane)[0]) / (2 * h)
    du_dy = (ray_plane_uv(scene, x, y + h, plane)[0] - ray_plane_uv(scene, x, y - h, plane)[0]) / (2 * h)
    ref = np.stack([du_dx, du_dy], axis=2)
    np.testing.assert_allclose(exact.jacobian, ref, rtol=1e-5, atol=1e-9)


def test_quad_corners_are_true_preimage_of_pixel_corners():
    scene, plane = slanted_plane_scene(res=(32, 24))
    geom = prepare_geometry(scene)
    _, _, ii, jj, smp = covered(geom, jacobian="quad", max_footprint=1e9)
    for k, (ox, oy) in enumerate(((-0.5, -0.5), (0.5, -0.5), (0.5, 0.5), (-0.5, 0.5))):
        ref, _ = ray_plane_uv(scene, ii + 0.5 + ox, jj + 0.5 + oy, plane)
        np.testing.assert_allclose(smp.corners[:, k], ref, atol=1e-9)
    # a projective quad is not a parallelogram: opposite edges differ in perspective
    e0 = smp.corners[:, 1] - smp.corners[:, 0]
    e2 = smp.corners[:, 2] - smp.corners[:, 3]
    assert np.abs(e0 - e2).max() > 1e-6


def test_near_plane_clipping_matches_ray_intersection():
    # the plane passes under and behind the camera: triangles cross the near plane
    origin = np.array([-20.0, -20.0, 0.0])
    eu, ev = np.array([4.0, 0.0, 0.0]), np.array([0.0, 4.0, 0.0])
    corners = np.array([[-20, -20, 0], [20, -20, 0], [20, 20, 0], [-20, 20, 0]], dtype=float)
    cam = Camera(matrix_world=look_at((0, 0, 1.0), (0, 5, -0.5)), lens=18.0, resolution_x=40, resolution_y=30,
                 clip_start=1.5, clip_end=100.0)
    scene = Scene(camera=cam, meshes=[quad_mesh(corners, plane_uv(corners, origin, eu, ev))],
                  materials=[Material()])
    geom = prepare_geometry(scene)
    assert geom.counts.clipped_near >= 1
    tri, depth, ii, jj, smp = covered(geom, max_footprint=1e9)
    # reference: a pixel is covered iff its ray hits the plane at depth in [clip_start, clip_end]
    ys, xs = np.mgrid[0:30, 0:40] + 0.5
    uv_ref, t = ray_plane_uv(scene, xs.ravel(), ys.ravel(), (origin, eu, ev))
    inside = np.all((uv_ref >= 0) & (uv_ref <= 10), axis=1)  # the quad spans UV [0, 10]^2
    hit = (t >= 1.5 + 1e-9) & (t <= 100.0) & inside
    cov = (tri >= 0).ravel()
    assert hit.sum() > 100 and (~hit).sum() > 100  # both cases present
    # pixels within 1e-6 of the near plane may go either way
    border = (np.abs(t - 1.5) < 1e-6) | np.any(np.abs(uv_ref - np.clip(uv_ref, 0, 10)) + np.minimum(
        np.abs(uv_ref), np.abs(uv_ref - 10)) < 1e-9, axis=1)
    assert np.array_equal(cov[~border], hit[~border])
    np.testing.assert_allclose(smp.uv, uv_ref.reshape(30, 40, 2)[jj, ii], atol=1e-9)
    assert np.all(depth[jj, ii] >= 1.5 * (1 - 1e-9))


def test_behind_camera_and_beyond_clip_end_are_dropped():
    cam = Camera(matrix_world=np.eye(4), resolution_x=20, resolution_y=20, clip_start=0.1, clip_end=50.0)
    behind = Mesh("behind", [[-1, -1, 2], [1, -1, 2], [0, 1, 2]], [[0, 1, 2]], np.zeros((1, 3, 2)))
    far = Mesh("far", [[-100, -100, -60], [100, -100, -60], [0, 100, -60]], [[0, 1, 2]], np.zeros((1, 3, 2)))
    scene = Scene(camera=cam, meshes=[behind, far], materials=[Material()])
    geom = prepare_geometry(scene)
    assert geom.counts.dropped_behind == 1
    assert geom.counts.dropped_far == 1
    assert geom.triangle_count == 0
    # a triangle straddling clip_end: only the part nearer than clip_end is covered
    slab = quad_mesh([[-200, -3, -10], [200, -3, -10], [200, 30, -90], [-200, 30, -90]], np.zeros((4, 2)))
    scene = Scene(camera=cam, meshes=[slab], materials=[Material()])
    geom = prepare_geometry(scene)
    tri, depth, *_ = covered(geom)
    assert (tri >= 0).any() and (tri < 0).any()
    assert np.all(depth[tri >= 0] <= 50.0)


def test_degenerate_triangles_give_defined_results():
    cam = Camera(type="ORTHO", ortho_scale=4.0, resolution_x=16, resolution_y=16, clip_start=0.1, clip_end=100,
                 matrix_world=np.array([[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 5], [0, 0, 0, 1.]]))
    pos = np.array([[-2, -2, 0], [2, -2, 0], [2, 2, 0], [-1, -1, 0], [0, 0, 0], [1, 1, 0], [0, 0, 0]], dtype=float)
    tris = np.array([[0, 1, 2], [3, 4, 5], [4, 4, 4]])  # good, collinear, a point
    uvs = np.array([np.full((3, 2), 0.3), np.zeros((3, 2)), np.zeros((3, 2))])  # first: UV-degenerate
    scene = Scene(camera=cam, meshes=[Mesh("d", pos, tris, uvs)], materials=[Material()])
    geom = prepare_geometry(scene)
    assert geom.counts.dropped_degenerate == 2
    tri, depth, ii, jj, smp = covered(geom, jacobian="quad")
    assert ii.size > 50
    for arr in (smp.uv, smp.jacobian, smp.corners, smp.position_camera):
        assert np.all(np.isfinite(arr))
    np.testing.assert_allclose(smp.uv, 0.3)
    np.testing.assert_allclose(smp.jacobian, 0.0)
    # edge-on to the camera: zero screen area, dropped
    edge = Mesh("edge", [[0, -1, -1], [0, 1, -1], [0, 0, 1]], [[0, 1, 2]], np.random.default_rng(0).random((1, 3, 2)))
    geom = prepare_geometry(Scene(camera=cam, meshes=[edge], materials=[Material()]))
    assert geom.triangle_count == 0


def test_z_buffer_keeps_the_nearest_surface():
    cam = Camera(matrix_world=np.eye(4), resolution_x=24, resolution_y=24, lens=20.0)
    far = quad_mesh([[-5, -5, -10], [5, -5, -10], [5, 5, -10], [-5, 5, -10]], np.zeros((4, 2)), "far", 0)
    near = quad_mesh([[-1, -1, -4], [1, -1, -4], [1, 1, -4], [-1, 1, -4]], np.ones((4, 2)), "near", 1)
    scene = Scene(camera=cam, meshes=[far, near], materials=[Material(name="a"), Material(name="b")])
    geom = prepare_geometry(scene)
    tri, depth, ii, jj, smp = covered(geom)
    mats = geom.material[tri[jj, ii]]
    assert set(np.unique(mats)) == {0, 1}
    np.testing.assert_allclose(depth[jj, ii][mats == 1], 4.0)
    np.testing.assert_allclose(depth[jj, ii][mats == 0], 10.0)
    # centre pixels see the near square
    assert geom.material[tri[12, 12]] == 1


def test_jacobian_clamp_counts_horizon_pixels():
    scene, plane = slanted_plane_scene(res=(64, 48))
    scene.meshes[0] = quad_mesh([[-400, -1, 0], [400, -1, 0], [400, 4000, 0], [-400, 4000, 0]],
                                np.array([[-200, 0], [200, 0], [200, 2000], [-200, 2000.]]))
    scene.camera.clip_end = 1e5
    geom = prepare_geometry(scene)
    _, _, _, _, smp = covered(geom, max_footprint=0.5)
    assert smp.clamped.any() and not smp.clamped.all()
    assert np.abs(smp.jacobian).max() <= 0.5
    j, c = samples.clamp_jacobian(np.array([[[np.nan, np.inf], [-np.inf, 0.1]],
                                           [[0.5, 8.0], [0.25, -4.0]],
                                           [[0.5, 1.0], [0.25, -2.0]]]), 2.0)
    np.testing.assert_array_equal(j[0], [[2.0, 2.0], [-2.0, 0.1]])
    np.testing.assert_array_equal(j[1], [[0.5, 2.0], [0.25, -1.0]])  # column scaled, direction kept
    np.testing.assert_array_equal(j[2], [[0.5, 1.0], [0.25, -2.0]])
    assert c.tolist() == [True, True, False]
    # no pixels: empty results, no error (the edge pass can ask for none)
    j0, c0 = samples.clamp_jacobian(np.zeros((0, 2, 2)), 2.0)
    assert j0.shape == (0, 2, 2) and c0.shape == (0,)


def test_tiles_cover_the_image_and_binning_is_complete():
    tiles = make_tiles(50, 30, 16)
    assert sum((t.x1 - t.x0) * (t.y1 - t.y0) for t in tiles) == 50 * 30
    assert len(tiles) == 4 * 2
    scene, _ = slanted_plane_scene(res=(50, 30))
    geom = prepare_geometry(scene)
    bins = raster.bin_triangles(geom, 16)
    whole, _ = rasterize_tile(geom, Tile(0, 0, 50, 0, 30), np.arange(geom.triangle_count))
    for t, ids in zip(tiles, bins):
        part, _ = rasterize_tile(geom, t, ids, chunk_elements=7)
        np.testing.assert_array_equal(part, whole[t.y0:t.y1, t.x0:t.x1])
    with pytest.raises(ValueError):
        make_tiles(10, 10, 0)


def dense_reference(geom):
    """Brute force: every triangle against every pixel centre, nearest wins (lowest index on ties)."""
    ys, xs = np.mgrid[0:geom.height, 0:geom.width] + 0.5
    x, y = xs.ravel(), ys.ravel()
    b = geom.bary[:, :, 0, None] * x + geom.bary[:, :, 1, None] * y + geom.bary[:, :, 2, None]
    inside = (b >= -raster.EDGE_EPS).all(axis=1)
    den = geom.coef[:, 0, 0, None] * x + geom.coef[:, 0, 1, None] * y + geom.coef[:, 0, 2, None]
    num = geom.coef[:, 5, 0, None] * x + geom.coef[:, 5, 1, None] * y + geom.coef[:, 5, 2, None]
    inside &= den > 0
    with np.errstate(divide="ignore", invalid="ignore"):
        depth = np.where(inside, -num / np.where(inside, den, 1.0), np.inf)
    inside &= (depth >= geom.clip_start * (1 - 1e-9)) & (depth <= geom.clip_end)
    depth = np.where(inside, depth, np.inf)
    k = np.argmin(depth, axis=0)
    best = np.where(np.isfinite(depth.min(axis=0)), k, -1)
    return best.reshape(geom.height, geom.width)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_scanline_rasteriser_equals_brute_force_on_triangle_soup(seed):
    rng = np.random.default_rng(seed)
    n = 60
    centre = rng.uniform([-3, -3, -12], [3, 3, -2], size=(n, 1, 3))
    pos = (centre + rng.normal(size=(n, 3, 3)) * rng.uniform(0.05, 2.0, size=(n, 1, 1))).reshape(-1, 3)
    pos[:9] = pos[:9] * [1, 1, 0] + [0, 0, -5]  # some exactly coplanar triangles: equal depths, ties
    mesh = Mesh("soup", pos, np.arange(3 * n).reshape(n, 3), rng.random((n, 3, 2)))
    cam = Camera(matrix_world=np.eye(4), lens=20.0, resolution_x=53, resolution_y=37, clip_start=0.5,
                 clip_end=11.0)
    geom = prepare_geometry(Scene(camera=cam, meshes=[mesh], materials=[Material()]))
    ref = dense_reference(geom)
    assert (ref >= 0).sum() > 300
    for ts, chunk in ((64, raster.DEFAULT_CHUNK_ELEMENTS), (9, 13)):
        got = np.full_like(ref, -1)
        for t, ids in zip(make_tiles(53, 37, ts), raster.bin_triangles(geom, ts)):
            got[t.y0:t.y1, t.x0:t.x1] = rasterize_tile(geom, t, ids, chunk_elements=chunk)[0]
        np.testing.assert_array_equal(got, ref)


def test_whole_meshes_outside_the_frustum_are_skipped():
    cam = Camera(matrix_world=np.eye(4), resolution_x=20, resolution_y=20, clip_start=0.1, clip_end=50.0)
    def square(z, dx=0.0, name="m"):
        return quad_mesh([[dx - 1, -1, z], [dx + 1, -1, z], [dx + 1, 1, z], [dx - 1, 1, z]], np.zeros((4, 2)), name)
    meshes = [square(3.0, name="behind"), square(-80.0, name="far"), square(-5.0, dx=40.0, name="right"),
              square(-5.0, name="visible")]
    geom = prepare_geometry(Scene(camera=cam, meshes=meshes, materials=[Material()]))
    per = {m.mesh: m for m in geom.counts.per_mesh}
    assert per["behind"].culled == "behind the camera"
    assert per["far"].culled == "beyond clip_end"
    assert per["right"].culled == "outside the frame"
    assert not per["visible"].culled and per["visible"].in_frame == 2
    assert geom.counts.meshes_culled == 3
    assert (geom.counts.dropped_behind, geom.counts.dropped_far, geom.counts.dropped_outside) == (2, 2, 2)
    assert set(geom.mesh.tolist()) == {3}
