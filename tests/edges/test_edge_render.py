"""Edge coverage and perspective subdivision, end to end through render() and the plan."""
import copy
import os
import sys

import numpy as np
import pytest

from parasat import render as R
from parasat.plan import make_plan
from parasat.render_setup import prepare_render
from parasat.scene import Camera, ImageTexture, Material, Mesh, Scene
from parasat.scenes import checker_texture
from parasat.texture import Texture

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
sys.path.insert(0, os.path.join(os.path.dirname(HERE), "bench"))
import edge_scenes as E  # noqa: E402


def checker_material():
    tex = Texture(checker_texture(2, 4), wrap="repeat", name="checker")
    return Material(name="checker", image=ImageTexture(tex, interpolation="Closest"), shading="EMISSION")


def plane_mesh(m=0, seed=0, size=1.0, uv_per_unit=1.5):
    """The square [-size, size]^2 at z = 0: two triangles (m = 0) or an m x m jittered
    grid of 2 m^2 triangles, unwelded (own vertices per triangle), shuffled, corners rotated."""
    if m == 0:
        pos = np.array([[-size, -size, 0], [size, -size, 0], [size, size, 0], [-size, size, 0]], dtype=float)
        tris = np.array([[0, 1, 2], [0, 2, 3]])
    else:
        rng = np.random.default_rng(seed)
        g = np.linspace(-size, size, m + 1)
        vx, vy = np.meshgrid(g, g)
        inner = (np.abs(vx) < size) & (np.abs(vy) < size)
        step = 2 * size / m
        vx = vx + inner * rng.uniform(-0.2, 0.2, vx.shape) * step
        vy = vy + inner * rng.uniform(-0.2, 0.2, vy.shape) * step
        pos = np.stack([vx.ravel(), vy.ravel(), np.zeros(vx.size)], axis=1)
        idx = np.arange((m + 1) ** 2).reshape(m + 1, m + 1)
        a, b, c, d = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel(), idx[1:, 1:].ravel(), idx[1:, :-1].ravel()
        tris = np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])
        tris = tris[rng.permutation(tris.shape[0])]
        roll = rng.integers(0, 3, tris.shape[0])
        tris = np.stack([tris[np.arange(tris.shape[0]), (roll + k) % 3] for k in range(3)], axis=1)
    corner = pos[tris]  # unwelded
    uv = corner[:, :, :2] * uv_per_unit + 0.37
    return Mesh(f"plane{m}", corner.reshape(-1, 3), np.arange(corner.shape[0] * 3).reshape(-1, 3), uv)


def perspective_plane_scene(mesh, resolution=(64, 48)):
    cam = E.camera(resolution, eye=(0.4, -2.4, 1.5), target=(0.0, 0.2, 0.0), lens=30.0)
    return Scene(camera=cam, meshes=[mesh], materials=[checker_material()], world_color=np.array([0.2, 0.3, 0.4]))


def test_shuffled_triangles_render_like_the_two_triangle_plane():
    two = R.render(perspective_plane_scene(plane_mesh(0)), "msat")
    many = R.render(perspective_plane_scene(plane_mesh(40, seed=2)), "msat")
    assert many.plan.triangles["input"] == 3200
    diff = np.abs(many.image.astype(np.float64) - two.image.astype(np.float64))
    assert diff.mean() <= 1e-4, diff.mean()
    # the silhouette was resolved exactly in both, internal edges never were
    assert two.stats["edge_pixels"] == many.stats["edge_pixels"] > 0
    # without exact edges the shuffled plane's silhouette pixels are wrong, so the test can fail
    old = R.render(perspective_plane_scene(plane_mesh(0)), "msat", edges=False)
    assert np.abs(old.image.astype(np.float64) - two.image).mean() > 1e-3


def _ortho_scene(meshes, materials, resolution=(16, 12), scale=4.0, world=(0.0, 0.0, 0.0)):
    cam = Camera(matrix_world=np.array([[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 5.0], [0, 0, 0, 1]], dtype=float),
                 type="ORTHO", ortho_scale=scale, clip_start=0.1, clip_end=100.0, resolution_x=resolution[0],
                 resolution_y=resolution[1])
    return Scene(camera=cam, meshes=meshes, materials=materials, world_color=np.asarray(world, dtype=float))


def _flat(name, colour):
    return Material(name=name, base_color=np.array(list(colour) + [1.0]), shading="EMISSION")


def _rect(x0, x1, y0, y1, z=0.0, material=0):
    pos = np.array([[x0, y0, z], [x1, y0, z], [x1, y1, z], [x0, y1, z]], dtype=float)
    tris = np.array([[0, 1, 2], [0, 2, 3]])
    return pos, tris, np.zeros((2, 3, 2)), np.full(2, material)


def _mesh(name, *rects):
    pos = np.concatenate([r[0] for r in rects])
    tris = np.concatenate([r[1] + 4 * k for k, r in enumerate(rects)])
    return Mesh(name, pos, tris, np.concatenate([r[2] for r in rects]), material_index=np.concatenate(
        [r[3] for r in rects]))


def _coverage_of_rect(x0, x1, y0, y1, res=(16, 12), scale=4.0):
    """Exact per-pixel coverage of a world rectangle under _ortho_scene's camera."""
    px = res[0] / scale  # pixels per world unit; the view is centred on the origin
    X0, X1 = x0 * px + res[0] / 2, x1 * px + res[0] / 2
    Y0, Y1 = y0 * px + res[1] / 2, y1 * px + res[1] / 2
    i = np.arange(res[0])
    j = np.arange(res[1])
    cx = np.clip(np.minimum(i + 1, X1) - np.maximum(i, X0), 0, 1)
    cy = np.clip(np.minimum(j + 1, Y1) - np.maximum(j, Y0), 0, 1)
    return cy[:, None] * cx[None, :]


def test_silhouette_coverage_is_exact_in_an_orthographic_view():
    rect = (-1.13, 0.71, -0.52, 0.93)
    sc = _ortho_scene([_mesh("r", _rect(*rect))], [_flat("a", (1.0, 0.5, 0.25))], world=(0.0, 0.2, 0.4))
    res = R.render(sc, "msat")
    cov = _coverage_of_rect(*rect)
    want = cov[..., None] * np.array([1.0, 0.5, 0.25]) + (1 - cov[..., None]) * np.array([0.0, 0.2, 0.4])
    assert np.abs(res.image[..., :3] - want).max() < 1e-6
    assert res.stats["edge_pixels_by_reason"]["silhouette"] == int(((cov > 0) & (cov < 1)).sum())
    assert res.stats["pixels_split"] == 0  # orthographic: never split


def test_mesh_in_front_of_itself_and_material_border_are_resolved_by_depth_and_area():
    back = _rect(-1.9, 1.9, -1.4, 1.4, z=0.0, material=0)
    front = _rect(-0.61, 0.37, -0.33, 0.88, z=0.5, material=1)
    sc = _ortho_scene([_mesh("m", back, front)], [_flat("a", (1.0, 0.0, 0.0)), _flat("b", (0.0, 1.0, 0.0))])
    res = R.render(sc, "msat")
    c_front = _coverage_of_rect(-0.61, 0.37, -0.33, 0.88)
    c_back = _coverage_of_rect(-1.9, 1.9, -1.4, 1.4) - c_front
    assert np.abs(res.image[..., 0] - c_back).max() < 1e-6
    assert np.abs(res.image[..., 1] - c_front).max() < 1e-6
    # the front quad's outline is a boundary of the mesh, in front of the mesh: occlusion
    assert res.stats["edge_pixels_by_reason"]["occlusion"] > 0
    # the same with the front quad below the back one: hidden, and its edge pixels are
    # skipped, except where the back quad's own diagonal also crosses the pixel (no
    # single triangle covers it: resolved exactly, at a cost)
    hidden = _rect(-0.61, 0.37, -0.33, 0.88, z=-0.5, material=1)
    res2 = R.render(_ortho_scene([_mesh("m", back, hidden)], sc.materials), "msat")
    assert np.abs(res2.image[..., 1]).max() < 1e-6
    assert res2.stats["edge_pixels_by_reason"]["occlusion"] <= 4 < res.stats["edge_pixels_by_reason"]["occlusion"]


def test_material_border_inside_one_surface():
    left = _rect(-2.5, 0.27, -1.6, 1.6, material=0)
    right = _rect(0.27, 2.5, -1.6, 1.6, material=1)
    sc = _ortho_scene([_mesh("m", left, right)], [_flat("a", (1.0, 0.0, 0.0)), _flat("b", (0.0, 1.0, 0.0))])
    res = R.render(sc, "msat")
    c_left = _coverage_of_rect(-2.5, 0.27, -1.6, 1.6)
    assert np.abs(res.image[..., 0] - c_left).max() < 1e-6
    assert res.stats["edge_pixels_by_reason"]["material"] == 12  # one column, the full image height
    # two quads, welded on the shared edge, same material: no feature there
    same = _ortho_scene([_mesh("m", left, _rect(0.27, 2.5, -1.6, 1.6, material=0))], sc.materials)
    plan = make_plan(same, "msat")
    assert prepare_render(same, plan).edges is None


def test_holdout_mesh_hides_what_is_behind_it_and_leaves_a_hole():
    # main's holdout (Blender's object holdout): where the holdout mesh is nearest the
    # pixel is RGBA 0, also with an opaque film; an edge pixel is covered by it in part
    back = _mesh("back", _rect(-1.9, 1.9, -1.4, 1.4, z=0.0))
    front = _mesh("front", _rect(-0.61, 0.37, -0.33, 0.88, z=0.5))
    front.holdout = True
    sc = _ortho_scene([back, front], [_flat("a", (1.0, 0.0, 0.0))], world=(0.0, 0.0, 1.0))
    res = R.render(sc, "msat")
    c_front = _coverage_of_rect(-0.61, 0.37, -0.33, 0.88)
    edge = (c_front > 0) & (c_front < 1)
    want_red = _coverage_of_rect(-1.9, 1.9, -1.4, 1.4) - c_front
    assert np.abs(res.image[..., 0][edge] - want_red[edge]).max() < 1e-6
    assert np.abs(res.image[..., 2][edge]).max() < 1e-6
    assert np.abs(res.image[..., 3][edge] - (1.0 - c_front[edge])).max() < 1e-6


def test_full_frame_orthographic_plane_runs_neither_edges_nor_splitting():
    sc = _ortho_scene([plane_mesh(0, size=5.0)], [checker_material()])
    plan = make_plan(sc, "msat")
    assert prepare_render(sc, plan).edges is None
    assert "never" in plan.coverage["split"]
    res = R.render(sc, "msat", plan=plan)
    assert res.stats["pixels_split"] == 0 and "edge_pixels" not in res.stats
    assert "edges" not in res.stats["stages_run"]


def test_perspective_full_frame_plane_builds_no_edge_list_but_splits_far_pixels():
    cam = E.camera((48, 36), eye=(0.0, -3.0, 0.6), target=(0.0, 5.0, 0.0), lens=50.0)
    sc = Scene(camera=cam, meshes=[plane_mesh(0, size=400.0)], materials=[checker_material()],
               world_color=np.zeros(3))
    sc.camera.matrix_world = E.look_at((0.0, -3.0, 0.6), (0.0, 5.0, -3.0))  # no horizon in view
    plan = make_plan(sc, "msat")
    assert prepare_render(sc, plan).edges is None
    res = R.render(sc, "msat", plan=plan)
    assert res.stats["pixels_split"] > 0 and res.stats["subpixels"] > 4 * 0 + res.stats["pixels_split"]
    assert R.render(sc, "msat", tolerance=None).stats["pixels_split"] == 0
    assert R.render(sc, "msat", split=False).stats["pixels_split"] == 0


def test_split_and_edges_bring_the_horizon_to_the_screen_space_truth():
    from screen_truth import crop_camera, screen_truth
    from parasat.scenes import checker_plane

    sc = checker_plane((512, 384))
    x0, y0, w, h = 240, 236, 16, 24  # the horizon (row 259) crosses this crop
    truth = screen_truth(sc, x0, y0, w, h, k=16)
    crop = copy.copy(sc)
    crop.camera = crop_camera(sc.camera, x0, y0, w, h, 1)
    new = R.render(crop, "msat")
    old = R.render(crop, "msat", tolerance=None, edges=False, split=False)
    rms = lambda img: float(np.sqrt(((img[..., :3] - truth[..., :3]) ** 2).mean()))  # noqa: E731
    assert new.stats["edge_pixels"] > 0 and new.stats["pixels_split"] > 0
    # the worst region of the frame (the rows under the horizon): 3.4e-3 against 2.5e-2 before
    assert rms(new.image) < 4e-3 and rms(old.image) > 5 * rms(new.image), (rms(new.image), rms(old.image))


def test_cli_plan_says_which_pixels_get_edge_coverage_and_whether_pixels_split(capsys):
    from parasat import cli

    assert cli.main(["render", "--scene", "checker-plane", "--res", "64", "48", "--plan"]) == 0
    out = capsys.readouterr().out
    assert "edges        pixels crossed by feature edges (silhouettes," in out
    assert "split        pixels where the bound exceeds the tolerance" in out
    assert "msat" in out and "split        pixels where" in out
    assert cli.main(["render", "--scene", "checker-plane", "--res", "64", "48", "--plan", "--no-edges",
                     "--no-split"]) == 0
    out = capsys.readouterr().out
    assert "edges        off" in out and "split        off" in out
    assert cli.main(["render", "--scene", "checker-plane", "--res", "64", "48", "--plan", "--tolerance", "3"]) == 2
