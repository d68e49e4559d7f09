"""Area lights (parasat.area_lights): the exact diffuse irradiance, the glossy quadrature,
the soft shadows, Blender's power convention."""
import os
import sys

import numpy as np
import pytest

from parasat import area_lights as al
from parasat import lighting
from parasat.render import render
from parasat.scene import Camera, Light, Material, Mesh, Scene

sys.path.insert(0, os.path.join(os.path.dirname(os.path.dirname(__file__)), "bench"))
from bench_area_shadows import trace_every_lattice_ray, trace_every_penumbra_cell  # noqa: E402

SHAPES = ("SQUARE", "RECTANGLE", "DISK", "ELLIPSE")


def _light_matrix(rng=None, location=(0.3, 0.1, 1.5)):
    m = np.eye(4)
    if rng is not None:
        q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
        q[:, 0] *= np.sign(np.linalg.det(q))
        m[:3, :3] = q * np.array([1.3, 0.8, 1.0])[None, :]  # scaled axes: the size scales with the object
    m[:3, 3] = location
    return m


def _brute_projected(p, n, m, shape, size, size_y, k=500):
    """The cosine-weighted solid angle by a fine midpoint rule over the light's area."""
    c, a = al.emitter_cells(m, shape, size, size_y, k)
    _, _, _, e = al.light_axes(m, shape, size, size_y)
    d = c - p
    r = np.linalg.norm(d, axis=1)
    w = d / r[:, None]
    return float((np.maximum(w @ n, 0.0) * np.maximum(-(w @ e), 0.0) / r ** 2 * a).sum())


@pytest.mark.parametrize("shape", SHAPES)
def test_projected_solid_angle_is_lamberts_closed_form_with_the_horizon(shape):
    rng = np.random.default_rng(7)
    m = _light_matrix(rng)
    c, _, _, e = al.light_axes(m, shape, 1.0, 0.6)
    outline = al.emitter_outline(m, shape, 1.0, 0.6)
    got, want = [], []
    for _ in range(10):  # points in front of the light, random normals (many lights cut by the horizon)
        p = c + e * rng.uniform(0.3, 2.0) + rng.normal(size=3) * 0.7
        n = rng.normal(size=3)
        n /= np.linalg.norm(n)
        got.append(al.projected_solid_angle(p[None], n[None], outline, e)[0])
        want.append(_brute_projected(p, n, m, shape, 1.0, 0.6))
    np.testing.assert_allclose(got, want, rtol=2e-4, atol=1e-6)
    behind = c - e * 0.5
    assert al.projected_solid_angle(behind[None], -e[None], outline, e)[0] == 0.0  # one-sided emitter


@pytest.mark.parametrize("shape", SHAPES)
def test_cells_have_equal_areas_summing_to_the_light(shape):
    m = _light_matrix(np.random.default_rng(3))
    centres, areas = al.emitter_cells(m, shape, 1.0, 0.6, 8)
    assert centres.shape == (64, 3)
    np.testing.assert_allclose(areas.sum(), al.emitter_area(m, shape, 1.0, 0.6), rtol=1e-12)
    # the disk's polygon keeps the disk's area
    outline = al.emitter_outline(m, shape, 1.0, 0.6)
    cross = np.cross(outline - outline[0], np.roll(outline, -1, axis=0) - outline[0]).sum(axis=0)
    np.testing.assert_allclose(0.5 * np.linalg.norm(cross), al.emitter_area(m, shape, 1.0, 0.6), rtol=1e-12)


def test_radiance_is_power_over_pi_area():
    light = Light(type="AREA", color=(1.0, 0.5, 0.25), power=100.0, shape="RECTANGLE", size=2.0, size_y=0.5)
    np.testing.assert_allclose(al.radiance(light), np.array([1.0, 0.5, 0.25]) * 100.0 / (np.pi * 1.0))


def _plane_scene(shading, lights, meshes=None, res=(32, 24)):
    cam = Camera(type="ORTHO", ortho_scale=2.0, resolution_x=res[0], resolution_y=res[1],
                 matrix_world=_light_matrix(location=(0.0, 0.0, 3.0)))
    pos = np.array([[-2, -2, 0], [2, -2, 0], [2, 2, 0], [-2, 2, 0]], dtype=np.float64)
    plane = Mesh("plane", pos, np.array([[0, 1, 2], [0, 2, 3]]), np.zeros((2, 3, 2)))
    mat = Material(name="w", shading=shading, base_color=(0.8, 0.8, 0.8, 1.0), roughness=0.4)
    return Scene(camera=cam, meshes=[plane] + (meshes or []), materials=[mat], lights=lights,
                 world_color=np.zeros(3), name="area")


def _pixel_point(scene, i, j):
    cam = scene.camera
    px = cam.ortho_scale / max(cam.resolution_x, cam.resolution_y)
    return np.array([(i + 0.5 - cam.resolution_x / 2) * px, (j + 0.5 - cam.resolution_y / 2) * px, 0.0])


@pytest.mark.parametrize("shape", ("SQUARE", "DISK"))
def test_a_diffuse_plane_shows_the_exact_irradiance(shape):
    lm = _light_matrix(location=(0.3, 0.1, 1.5))
    light = Light(type="AREA", power=100.0, matrix_world=lm, shape=shape, size=1.0)
    scene = _plane_scene("DIFFUSE", [light])
    res = render(scene, "msat", processes=1, edges=False)
    assert res.plan.shadows["mode"] == "flat" and res.stats["shadow_rays"] == 0
    outline = al.emitter_outline(lm, shape, 1.0, 1.0)
    for i, j in ((16, 12), (2, 3), (30, 20)):
        p = _pixel_point(scene, i, j)
        om = al.projected_solid_angle(p[None], np.array([[0.0, 0.0, 1.0]]), outline, np.array([0.0, 0.0, -1.0]))
        np.testing.assert_allclose(res.image[j, i, :3], 0.8 / np.pi * al.radiance(light) * om[0], rtol=1e-6)


def test_glossy_quadrature_converges_to_the_fine_integral(monkeypatch):
    lm = _light_matrix(location=(0.2, 0.0, 1.2))
    light = Light(type="AREA", power=60.0, matrix_world=lm, shape="SQUARE", size=0.8)
    scene = _plane_scene("PRINCIPLED", [light])
    default = render(scene, "msat", processes=1, edges=False).image
    monkeypatch.setattr(al, "glossy_cells_per_side", lambda extent, distance, alpha: 96)
    fine = render(scene, "msat", processes=1, edges=False).image
    rel = np.abs(default[..., :3] - fine[..., :3]).max() / fine[..., :3].max()
    assert rel < 2e-3, rel


def test_an_occluder_casts_a_soft_shadow_with_an_umbra_and_a_penumbra():
    lm = _light_matrix(location=(0.0, 0.0, 2.0))
    light = Light(type="AREA", power=200.0, matrix_world=lm, shape="SQUARE", size=0.6)
    pos = np.array([[-0.3, -0.3, 1.0], [0.3, -0.3, 1.0], [0.3, 0.3, 1.0], [-0.3, 0.3, 1.0]], dtype=np.float64)
    blocker = Mesh("blocker", pos, np.array([[0, 2, 1], [0, 3, 2]]), np.zeros((2, 3, 2)))
    scene = _plane_scene("DIFFUSE", [light], meshes=[blocker], res=(64, 48))
    res = render(scene, "msat", processes=1, edges=False)
    assert res.plan.shadows["mode"] != "flat" and res.stats["shadow_rays"] > 0  # two parallel planes: "convex"
    row = res.image[24, :, 0]
    open_scene = _plane_scene("DIFFUSE", [light], res=(64, 48))
    bright = render(open_scene, "msat", processes=1, edges=False).image[24, :, 0]
    share = row / bright
    x = (np.arange(64) + 0.5 - 32) * (2.0 / 64)
    # the blocker (as wide as the light, at half its height) hides all of the light right
    # under it (the umbra, which the camera does not see) and part of it out to |x| = 0.9
    # m: the penumbra, brightening outwards, then none
    pen = np.nonzero((x > 0.36) & (x < 0.84))[0]
    assert np.all((share[pen] > 0.0) & (share[pen] < 1.0))
    assert np.all(np.diff(share[pen]) > 0)
    assert np.all(share[np.abs(x) > 0.92] > 0.999)
    # symmetric, within the penumbra cells' resolution (8 x 8 multi-jittered points: steps of 1/64)
    np.testing.assert_allclose(share[pen], share[63 - pen], atol=1.5 / al.PENUMBRA_CELLS ** 2)


def test_lights_behind_the_surface_or_facing_away_give_nothing():
    lm = _light_matrix(location=(0.0, 0.0, 1.0))
    lm[:3, 2] *= -1  # emitting upwards, away from the plane
    lm[:3, 0] *= -1
    light = Light(type="AREA", power=100.0, matrix_world=lm, shape="SQUARE", size=1.0)
    res = render(_plane_scene("DIFFUSE", [light]), "msat", processes=1, edges=False)
    assert np.abs(res.image[..., :3]).max() == 0.0


def test_area_arrivals_list_only_area_lights():
    lm = _light_matrix(location=(0.0, 0.0, 1.0))
    scene = _plane_scene("DIFFUSE", [Light(type="SUN"), Light(type="AREA", matrix_world=lm)])
    pts = np.array([[0.0, 0.0, 0.0]])
    assert len(lighting.light_arrivals(scene, pts)) == 1
    areas = lighting.area_arrivals(scene, pts, np.array([[0.0, 0.0, 1.0]]))
    assert len(areas) == 1 and areas[0].projected.shape == (1,) and areas[0].projected[0] > 0


def test_area_lights_and_visibility_flags_survive_the_scene_file(tmp_path):
    import json

    lm = _light_matrix(location=(0.3, 0.1, 1.5))
    lights = [Light(type="AREA", power=80.0, matrix_world=lm, shape="ELLIPSE", size=1.2, size_y=0.4, glossy=False),
              Light(type="SUN", cast_shadow=False)]
    scene = _plane_scene("PRINCIPLED", lights)
    scene.world_diffuse = False
    path = tmp_path / "area.npz"
    scene.save(path)
    header = json.loads(bytes(np.load(path)["header"]).decode())
    assert header["version"] == 4  # older parasat refuses it instead of ignoring the lights' fields
    loaded = Scene.load(path)
    a, s = loaded.lights
    assert (a.type, a.shape, a.size, a.size_y, a.glossy, a.diffuse) == ("AREA", "ELLIPSE", 1.2, 0.4, False, True)
    assert s.cast_shadow is False and loaded.world_diffuse is False and loaded.world_camera is True
    np.testing.assert_array_equal(render(loaded, "msat", processes=1).image, render(scene, "msat", processes=1).image)


def test_a_scene_file_with_a_bad_light_shape_or_flag_is_refused(tmp_path):
    import json
    import zipfile

    scene = _plane_scene("DIFFUSE", [Light(type="AREA", matrix_world=_light_matrix())])
    path = tmp_path / "a.npz"
    scene.save(path)
    data = dict(np.load(path))
    header = json.loads(bytes(data["header"]).decode())
    header["lights"][0]["shape"] = "STAR"
    header["lights"][0]["cast_shadow"] = "false"
    data["header"] = np.frombuffer(json.dumps(header).encode(), dtype=np.uint8)
    np.savez(tmp_path / "bad.npz", **data)
    assert zipfile.is_zipfile(tmp_path / "bad.npz")
    with pytest.raises(ValueError, match="light 0 shape|light 0 cast_shadow"):
        Scene.load(tmp_path / "bad.npz")


def _torus_knot_under_a_square_light(res):
    from parasat.scenes import builtin
    base = builtin("torus-knot", res)
    sun = next(li for li in base.lights if li.type == "SUN")
    m = np.array(sun.matrix_world, dtype=np.float64)
    m[:3, :3] /= np.linalg.norm(m[:3, :3], axis=0)[None, :]
    m[:3, 3] = m[:3, 2] / np.linalg.norm(m[:3, 2]) * 4.0
    light = Light(type="AREA", power=2000.0, matrix_world=m, shape="SQUARE", size=1.5)
    return Scene(camera=base.camera, meshes=base.meshes, materials=base.materials, lights=[light],
                 world_color=np.zeros(3), name="knot-area")


@pytest.mark.parametrize("which", ["blocker", "torus-knot"])
def test_shadow_rays_traced_coarse_first_give_the_shares_of_tracing_every_ray(monkeypatch, which):
    """The lattice traced coarse first (3 x 3, the rest only where those disagree) and the
    penumbra cells traced only in lattice cells whose corners disagree give the image of
    tracing every lattice ray and every penumbra cell, to within a small part of the light."""
    if which == "blocker":
        lm = _light_matrix(location=(0.0, 0.0, 2.0))
        light = Light(type="AREA", power=200.0, matrix_world=lm, shape="DISK", size=0.6)
        pos = np.array([[-0.3, -0.3, 1.0], [0.3, -0.2, 1.1], [0.1, 0.3, 0.9]], dtype=np.float64)
        blocker = Mesh("blocker", pos, np.array([[0, 1, 2]]), np.zeros((1, 3, 2)))
        scene = _plane_scene("DIFFUSE", [light], meshes=[blocker], res=(48, 36))
    else:
        scene = _torus_knot_under_a_square_light((64, 48))
    fast = render(scene, "msat", processes=1)
    monkeypatch.setattr(lighting, "_lattice_seen", trace_every_lattice_ray)
    monkeypatch.setattr(lighting, "_penumbra_cells", trace_every_penumbra_cell)
    full = render(scene, "msat", processes=1)
    assert fast.stats["shadow_rays"] < full.stats["shadow_rays"]
    top = full.image[..., :3].max()
    diff = np.abs(fast.image[..., :3] - full.image[..., :3])
    assert diff.max() < 5e-3 * top, diff.max() / top
    assert np.sqrt((diff ** 2).mean()) < 2e-4 * top


def test_edge_fragments_of_one_surface_share_their_area_light_visibility(monkeypatch):
    """Edge fragments of one pixel on one surface take one visibility (fewer rays); the
    image stays within a small part of shading each fragment on its own."""
    from parasat import shading
    scene = _torus_knot_under_a_square_light((64, 48))
    grouped = render(scene, "msat", processes=1)
    monkeypatch.setattr(shading, "_fragment_shadow_groups", lambda *args: None)
    alone = render(scene, "msat", processes=1)
    assert grouped.stats["shadow_rays"] < 0.8 * alone.stats["shadow_rays"]
    top = alone.image[..., :3].max()
    diff = np.abs(grouped.image[..., :3] - alone.image[..., :3])
    assert np.sqrt((diff ** 2).mean()) < 1e-3 * top
    assert diff.max() < 3e-2 * top


def test_a_shadow_expanded_to_grouped_points_keeps_each_penumbra_row():
    shadow = lighting.AreaShadow(np.array([1.0, 0.25, 0.0]), np.array([1]), np.array([[0.0, 1.0, 1.0, 0.0]]))
    out = shadow.expanded(np.array([2, 1, 1, 0]))
    np.testing.assert_array_equal(out.share, [0.0, 0.25, 0.25, 1.0])
    np.testing.assert_array_equal(out.penumbra, [1, 2])
    np.testing.assert_array_equal(out.cells, [[0.0, 1.0, 1.0, 0.0]] * 2)


def test_the_accuracy_knob_sets_the_penumbra_cells():
    assert [al.penumbra_cells(t) for t in (1.0, 0.06, 0.05, 0.015, 0.01, 1e-6, None)] == [8, 8, 16, 16, 32, 32, 32]


def test_a_finer_knob_resolves_the_penumbra_closer_to_the_finest():
    lm = _light_matrix(location=(0.0, 0.0, 2.0))
    light = Light(type="AREA", power=200.0, matrix_world=lm, shape="SQUARE", size=0.6)
    pos = np.array([[-0.3, -0.3, 1.0], [0.3, -0.2, 1.1], [0.1, 0.3, 0.9]], dtype=np.float64)
    blocker = Mesh("blocker", pos, np.array([[0, 1, 2]]), np.zeros((1, 3, 2)))
    scene = _plane_scene("DIFFUSE", [light], meshes=[blocker], res=(48, 36))
    finest = render(scene, "msat", processes=1, tolerance=None)
    default = render(scene, "msat", processes=1)
    finer = render(scene, "msat", processes=1, tolerance=0.015)
    assert default.stats["shadow_rays"] < finer.stats["shadow_rays"] < finest.stats["shadow_rays"]
    err = [np.sqrt(((r.image[..., :3] - finest.image[..., :3]) ** 2).mean()) for r in (default, finer)]
    assert err[1] < err[0] and err[0] < 3e-3 * finest.image[..., :3].max(), err
