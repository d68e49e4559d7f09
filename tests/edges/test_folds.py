"""Fold edges: interior edges where the map from pixels to UV bends (parasat.features).

A surface that is continuous in position and UV but faceted (a slope meeting level
ground, a terrain's triangles) foreshortens the texture differently on the two sides
of an edge. One footprint taken from the triangle at the pixel centre misplaces the
texture on the other side; the renderer resolves such pixels exactly when the jump
exceeds ``FOLD_SCALE * tolerance``.
"""
import numpy as np
import pytest

from edge_scenes import camera, textured
from parasat import features as F
from parasat.plan import make_plan
from parasat.render import render
from parasat.render_setup import prepare_render
from parasat.scene import Material, Mesh, Scene


def _bent_strip(slope=1.2, fold_y=0.0):
    """Level ground (y <= fold_y) meeting a slope rising by *slope* per unit of y, two
    quads (four triangles) welded along the fold; UVs a planar projection from above,
    so position and UV are continuous across the fold."""
    ys = np.array([-1.5, fold_y, 1.5])
    xs = np.array([-1.2, 1.2])
    pos = np.array([[x, y, max(0.0, y - fold_y) * slope] for y in ys for x in xs])
    tris = np.array([[0, 1, 3], [0, 3, 2], [2, 3, 5], [2, 5, 4]])
    uv = pos[:, :2] * 1.7
    return Mesh("bent", pos, tris, uv[tris])


def _scene(mesh, material=None, resolution=(40, 30), eye=(0.2, -3.0, 0.9)):
    cam = camera(resolution, eye=eye, target=(0.0, 0.2, 0.2), lens=35.0)
    return Scene(camera=cam, meshes=[mesh], materials=[material or textured("tex", 5)], lights=[],
                 world_color=np.array([0.2, 0.3, 0.4]), name="bent")


def _numeric_jacobian(cam, tri_world, uv_tri, pixel, h=1e-4):
    """UV Jacobian (2 x 2, UV per pixel) of the plane of *tri_world* at *pixel*, by
    central differences of ray-plane intersections (independent of parasat.geometry)."""
    from parasat import camera as camlib

    w2c = camlib.world_to_camera(cam)
    sx, ox, sy, oy = camlib.camera_to_pixel_affine(cam)
    pc = tri_world @ w2c[:3, :3].T + w2c[:3, 3]
    n = np.cross(pc[1] - pc[0], pc[2] - pc[0])

    def uv_at(x, y):
        r = np.array([(x - ox) / sx, (y - oy) / sy, -1.0])
        p = r * (n @ pc[0]) / (n @ r)
        # barycentric coordinates of p in the triangle
        m = np.stack([pc[1] - pc[0], pc[2] - pc[0]], axis=1)
        b = np.linalg.lstsq(m, p - pc[0], rcond=None)[0]
        return uv_tri[0] + b[0] * (uv_tri[1] - uv_tri[0]) + b[1] * (uv_tri[2] - uv_tri[0])

    x, y = pixel
    return np.stack([(uv_at(x + h, y) - uv_at(x - h, y)) / (2 * h), (uv_at(x, y + h) - uv_at(x, y - h)) / (2 * h)],
                    axis=1)


def test_jacobian_jump_matches_finite_differences_of_the_two_planes():
    mesh = _bent_strip()
    cam = _scene(mesh).camera
    # triangles 1 (level, corners 0 3 2) and 2 (slope, corners 2 3 5) share the edge 2-3
    t1, t2 = np.array([1]), np.array([2])
    ca, cb = np.array([2]), np.array([1])  # in triangle 1: corner 2 is vertex 2, corner 1 is vertex 3
    got = F.jacobian_jumps(mesh, cam, t1, t2, ca, cb)[0]
    pw = mesh.positions[mesh.triangles]
    mid = 0.5 * (mesh.positions[2] + mesh.positions[3])
    from parasat import camera as camlib

    w2c = camlib.world_to_camera(cam)
    sx, ox, sy, oy = camlib.camera_to_pixel_affine(cam)
    mc = w2c[:3, :3] @ mid + w2c[:3, 3]
    pixel = (sx * mc[0] / -mc[2] + ox, sy * mc[1] / -mc[2] + oy)
    j1 = _numeric_jacobian(cam, pw[1], mesh.uvs[1], pixel)
    j2 = _numeric_jacobian(cam, pw[2], mesh.uvs[2], pixel)
    want = np.linalg.norm(j2 - j1) / max(np.linalg.norm(j1), np.linalg.norm(j2))
    assert want > 0.3  # the test scene does bend the map
    assert got == pytest.approx(want, rel=1e-5)
    # the jump is rank one: both planes agree along the edge
    assert np.linalg.matrix_rank(j2 - j1, tol=1e-6 * np.linalg.norm(j1)) == 1


def test_a_flat_continuously_mapped_surface_has_no_fold_and_a_bent_one_does():
    flat = _bent_strip(slope=0.0)
    bent = _bent_strip(slope=1.2)
    for cam in (_scene(flat).camera, camera((40, 30), ortho=True)):
        _, _, kind = F.mesh_feature_edges(flat, cam, lit=False, fold_jump=1e-9)
        assert F.FOLD not in kind.tolist()
    _, _, kind = F.mesh_feature_edges(bent, _scene(bent).camera, lit=False, fold_jump=0.1)
    assert kind.tolist().count(F.FOLD) == 1  # the fold line; the quads' diagonals are flat
    _, _, kind = F.mesh_feature_edges(bent, _scene(bent).camera, lit=False, fold_jump=None)
    assert F.FOLD not in kind.tolist()
    # untextured materials show no texture map to bend
    _, _, kind = F.mesh_feature_edges(bent, _scene(bent).camera, lit=False, fold_jump=0.1, fold_materials=[])
    assert F.FOLD not in kind.tolist()


def test_the_plan_marks_folds_from_the_tolerance_on_textured_surfaces_only():
    sc = _scene(_bent_strip())
    plan = make_plan(sc, "msat")
    assert _fold_pixels(sc, plan) > 0
    assert "fold" in str(plan)
    # tolerance None: no tolerance-driven refinement (no split, no folds)
    none = make_plan(sc, "msat", tolerance=None)
    assert _fold_pixels(sc, none) == 0 and "folds" not in str(none)
    flat = Scene(camera=sc.camera, meshes=sc.meshes, materials=[Material(name="grey", shading="EMISSION")],
                 lights=[], world_color=sc.world_color, name="flat")
    assert _fold_pixels(flat, make_plan(flat, "msat")) == 0


def _fold_pixels(scene, plan) -> int:
    """Candidate edge pixels marked as folds by the render's setup stage."""
    edges = prepare_render(scene, plan).edges
    return 0 if edges is None else edges.candidates.get("fold", 0)


def _truth(scene, k):
    """Box-filtered truth: the exact filter at k x k centre samples per pixel (the same
    camera at k times the resolution), neither edges nor split."""
    fine = Scene(camera=_scaled(scene.camera, k), meshes=scene.meshes, materials=scene.materials, lights=[],
                 world_color=scene.world_color, name="fine")
    img = render(fine, "exact", tolerance=None, edges=False, split=False).image.astype(np.float64)
    h, w = scene.camera.resolution_y, scene.camera.resolution_x
    return img.reshape(h, k, w, k, 4).mean(axis=(1, 3))


def _scaled(cam, k):
    import copy

    c = copy.deepcopy(cam)
    c.resolution_x, c.resolution_y = cam.resolution_x * k, cam.resolution_y * k
    return c


def test_fold_pixels_render_like_the_supersampled_truth(monkeypatch):
    sc = _scene(_bent_strip())
    truth = _truth(sc, 16)
    res = render(sc, "msat")
    assert res.stats["edge_pixels_by_reason"]["fold"] > 0
    monkeypatch.setattr("parasat.plan.FOLD_SCALE", np.inf)  # the same render without folds (the plan decides)
    plain = render(sc, "msat")
    assert plain.stats["edge_pixels_by_reason"]["fold"] == 0
    fold_px = (res.image[..., 0] != plain.image[..., 0])
    assert fold_px.sum() >= 10

    def rmse(img):
        return float(np.sqrt(((img[fold_px] - truth[fold_px]) ** 2).mean()))

    # measured on the 30 pixels the folds change: 4.2e-4 with folds, 4.5e-3 without
    # (k = 16 truth; the k = 8 truth is 1.1e-4 from it there)
    assert rmse(res.image) < 0.2 * rmse(plain.image)
    assert rmse(res.image) < 1e-3
