"""The render plan decides the stages before pixel work; the renderer follows it and
records what ran. Also shading, alpha, world colour, progress and cancelling."""
import json

import numpy as np
import pytest

from parasat.errors import SceneError
from parasat.plan import NOT_SIMULATED, make_plan
from parasat.render import RenderCancelled, render
from parasat.shading import irradiance

from render_helpers import (Camera, Light, Material, Mesh, Scene, first_available, look_at, need, quad_mesh,
                            slanted_plane_scene, textured)


def head_on(res=(16, 16), material=None, cam_type="PERSP", distance=4.0, size=1.0, lights=(), world=(0.1, 0.2, 0.3),
            **scene_kw):
    """A square [-size, size]^2 at z = 0 seen head-on from +z; UV [0, 1]^2."""
    corners = np.array([[-size, -size, 0], [size, -size, 0], [size, size, 0], [-size, size, 0]], dtype=float)
    uv = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], dtype=float)
    m = np.eye(4)
    m[2, 3] = distance
    cam = Camera(matrix_world=m, type=cam_type, lens=50.0, ortho_scale=2 * size * 1.5, resolution_x=res[0],
                 resolution_y=res[1], clip_start=0.1, clip_end=100.0)
    return Scene(camera=cam, meshes=[quad_mesh(corners, uv)], materials=[material or Material()],
                 lights=list(lights), world_color=np.array(world), **scene_kw)


def sat_method():
    """An installed filter that builds a table (msat or sat)."""
    method = first_available("msat", "sat")
    from parasat.filters import tables_needed
    assert tables_needed(method)
    return method


def test_no_table_built_when_every_pixel_is_magnified():
    method = sat_method()
    need("bilinear")
    tex = np.random.default_rng(0).random((8, 8))
    # an 8x8 texture across ~100 pixels: every footprint is far below a texel
    linear = head_on(res=(64, 64), material=textured(tex, interpolation="Linear"), distance=2.5)
    res = render(linear, method)
    assert res.stats["pixels_covered"] > 1000
    assert res.stats["pixels_magnified"] == res.stats["pixels_covered"]
    assert res.stats["pixels_bilinear"] == res.stats["pixels_covered"]
    assert res.stats["pixels_filtered"] == 0
    assert res.stats["tables_built"] == []
    assert linear.materials[0].image.texture.tables_built == []
    assert res.plan.tables and all(t["when"] == "if any footprint is minified" for t in res.plan.tables)
    # the same texture with Closest keeps the filter for magnified pixels: the table is built
    closest = head_on(res=(64, 64), material=textured(tex, interpolation="Closest"), distance=2.5)
    res = render(closest, method)
    assert res.stats["pixels_filtered"] == res.stats["pixels_covered"]
    assert res.stats["tables_built"] and all(t.startswith("m_tex:") for t in res.stats["tables_built"])
    # box filter below a texel: still the exact area average, close to the texel value
    assert res.plan.materials[0]["magnification"] == "filter"


def test_unlit_scene_runs_no_lighting_and_lit_scene_is_lambert():
    need("point")
    white = Material(base_color=[1, 1, 1, 1], shading="DIFFUSE")
    unlit = head_on(material=Material(base_color=[0.3, 0.6, 0.9, 1], shading="EMISSION", emission_strength=2.0))
    res = render(unlit, "point")
    assert "lighting" not in res.plan.stages and "lighting" not in res.stats["stages_run"]
    assert "filter" not in res.stats["stages_run"] and "constant" in res.stats["stages_run"]
    assert res.stats["pixels_lit"] == 0
    np.testing.assert_allclose(res.image[8, 8, :3], [0.6, 1.2, 1.8], rtol=1e-6)  # colour x strength
    # a sun straight above a white diffuse square: pixel = power / pi (black world)
    sun = Light(type="SUN", power=3.0, matrix_world=np.eye(4))
    lit = head_on(material=white, lights=[sun], world=(0, 0, 0))
    res = render(lit, "point")
    assert "lighting" in res.plan.stages and "lighting" in res.stats["stages_run"]
    assert res.stats["pixels_lit"] == res.stats["pixels_covered"] > 0
    np.testing.assert_allclose(res.image[8, 8, :3], 3.0 / np.pi, rtol=1e-6)
    # the world lights it too: a plane sees the whole world above it, + albedo x world
    res = render(head_on(material=white, lights=[sun]), "point")
    np.testing.assert_allclose(res.image[8, 8, :3], 3.0 / np.pi + np.array([0.1, 0.2, 0.3]), rtol=1e-6)
    assert res.plan.shadows["mode"] == "flat" and res.stats["shadow_rays"] == res.stats["world_rays"] == 0
    # a point light 2 m above the centre: E = P cos / (4 pi r^2)
    m = np.eye(4)
    m[2, 3] = 2.0
    lit = head_on(material=white, lights=[Light(type="POINT", power=100.0, matrix_world=m)])
    res = render(lit, "point")
    pts = np.array([[0.0, 0.0, 0.0], [0.5, 0.0, 0.0]])
    e = irradiance(lit, pts, np.array([[0, 0, 1.0], [0, 0, 1.0]]))
    np.testing.assert_allclose(e[0], 100.0 / (4 * np.pi * 4.0))
    np.testing.assert_allclose(e[1], 100.0 * (2 / np.sqrt(4.25)) / (4 * np.pi * 4.25))
    # DIFFUSE without lights and a black world: black, with a plan warning and no lighting pass
    dark = head_on(material=white, world=(0, 0, 0))
    res = render(dark, "point")
    assert "lighting" not in res.stats["stages_run"]
    assert any("no lights" in w for w in res.plan.warnings)
    assert np.all(res.image[8, 8, :3] == 0)


def test_spot_cone_limits_light():
    m = np.eye(4)
    m[2, 3] = 2.0
    spot = Light(type="SPOT", power=100.0, matrix_world=m, spot_size=np.radians(60), spot_blend=0.0)
    scene = head_on(material=Material(shading="DIFFUSE"), lights=[spot])
    n = np.array([[0, 0, 1.0]] * 2)
    e = irradiance(scene, np.array([[0.5, 0, 0], [1.5, 0, 0]]), n)  # 14 deg and 37 deg off axis
    assert e[0, 0] > 0 and e[1, 0] == 0


def test_orthographic_camera_linearises_once_per_triangle():
    need("point")
    tex = np.random.default_rng(1).random((32, 32))
    scene = head_on(res=(24, 24), material=textured(tex), cam_type="ORTHO")
    plan = make_plan(scene, "point")
    assert plan.per_pixel_linearisation is False
    res = render(scene, "point", plan=plan)
    assert res.stats["jacobian_evaluations"] == "per-triangle"
    assert res.stats["per_pixel_linearisation"] is False
    persp = render(head_on(res=(24, 24), material=textured(tex)), "point")
    assert persp.stats["jacobian_evaluations"] == "per-pixel" and persp.stats["per_pixel_linearisation"]


def test_alpha_stage_only_when_needed_and_world_only_where_uncovered():
    need("point")
    opaque = head_on(res=(32, 32), size=0.5)
    res = render(opaque, "point")
    assert "alpha" not in res.plan.stages and res.stats["pixels_alpha"] == 0
    covered = res.stats["pixels_covered"]
    assert 0 < covered < 32 * 32
    # the world colour exactly where nothing is covered, and nowhere else
    is_world = np.all(np.isclose(res.image[:, :, :3], [0.1, 0.2, 0.3]), axis=2)
    assert is_world.sum() == 32 * 32 - covered == res.stats["pixels_world"]
    assert np.all(res.image[:, :, 3] == 1.0)
    half = head_on(res=(32, 32), size=0.5, material=Material(base_color=[1, 1, 1, 1], alpha=0.25))
    res = render(half, "point")
    assert "alpha" in res.plan.stages and "alpha" in res.stats["stages_run"]
    np.testing.assert_allclose(res.image[16, 16, :3], 0.25 + 0.75 * np.array([0.1, 0.2, 0.3]), rtol=1e-6)
    # transparent film: premultiplied colour, alpha = coverage x alpha, uncovered (0, 0, 0, 0)
    clear = head_on(res=(32, 32), size=0.5, material=Material(base_color=[1, 0.5, 1, 1], alpha=0.25),
                    film_transparent=True)
    res = render(clear, "point")
    np.testing.assert_allclose(res.image[16, 16], [0.25, 0.125, 0.25, 0.25], rtol=1e-6)
    np.testing.assert_array_equal(res.image[0, 0], 0.0)
    # texture alpha turns the alpha stage on
    rgba = np.ones((4, 4, 4))
    rgba[:, :, 3] = 0.5
    plan = make_plan(head_on(material=textured(rgba)), "point")
    assert plan.alpha and "alpha" in plan.stages


def test_invisible_and_untextured_materials_need_no_tables():
    method = sat_method()
    tex = np.random.default_rng(2).random((16, 16))
    scene = head_on(material=Material(name="plain"))
    hidden = quad_mesh([[-1, -1, 50], [1, -1, 50], [1, 1, 50], [-1, 1, 50]], np.zeros((4, 2)), "hidden", 1)
    scene.meshes.append(hidden)  # behind the camera
    scene.materials.append(textured(tex, name="unseen"))
    plan = make_plan(scene, method)
    assert plan.tables == []
    assert [m["name"] for m in plan.materials] == ["plain"]
    assert "filter" not in plan.stages
    res = render(scene, method, plan=plan)
    assert res.stats["tables_built"] == [] and scene.materials[1].image.texture.tables_built == []
    assert res.stats["pixels_filtered"] == 0


def test_plan_is_readable_and_serialisable():
    need("point")
    scene, _ = slanted_plane_scene()
    plan = make_plan(scene, "point", tile_size=16)
    text = str(plan)
    for word in ("Render plan", "triangles", "not simulated", "stages", "point"):
        assert word in text
    d = plan.to_dict()
    json.dumps(d)
    assert d["stages"] == plan.stages and d["resolution"] == [48, 36]
    assert d["not_simulated"] == list(NOT_SIMULATED) and len(NOT_SIMULATED) >= 5
    assert "geometry" not in d
    assert "point/analytic" in plan.summary()


def test_bad_scenes_and_options_raise_clear_errors():
    need("point")
    scene, _ = slanted_plane_scene()
    with pytest.raises(ValueError, match="unknown filter method"):
        make_plan(scene, "nope")
    with pytest.raises(ValueError, match="jacobian"):
        make_plan(scene, "point", jacobian="forward")
    with pytest.raises(ValueError, match="subdivisions.*only"):
        make_plan(scene, "point", subdivisions=(2, 4))
    with pytest.raises(ValueError, match="central_step"):
        make_plan(scene, "point", central_step=0)
    scene.camera.clip_end = 0.01
    with pytest.raises(SceneError, match="clip_end"):
        render(scene, "point")
    scene, _ = slanted_plane_scene()
    scene.meshes[0].material_index[:] = 3
    with pytest.raises(SceneError, match="material index"):
        render(scene, "point")
    scene, _ = slanted_plane_scene()
    scene.meshes[0].positions[0, 0] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        render(scene, "point")


def test_progress_and_cancel():
    need("point")
    scene, _ = slanted_plane_scene(res=(40, 30))
    seen = []
    res = render(scene, "point", tile_size=10, progress=seen.append)
    assert len(seen) == res.stats["tiles"] == 12
    assert seen == sorted(seen) and seen[-1] == 1.0
    calls = []

    def cancel():
        calls.append(1)
        return len(calls) > 3

    # one process: should_cancel is then called once per tile (the forked parent also polls it
    # while it waits, as often as the machine's load makes it wait)
    with pytest.raises(RenderCancelled, match="3 of 12"):
        render(scene, "point", tile_size=10, should_cancel=cancel, processes=1)


def test_tile_size_and_chunking_do_not_change_the_image():
    method = first_available("msat", "sat", "point")
    scene, _ = slanted_plane_scene(res=(40, 30))
    a = render(scene, method, tile_size=64).image
    b = render(scene, method, tile_size=7, chunk_elements=50).image
    np.testing.assert_array_equal(a, b)
    assert a.dtype == np.float32 and a.shape == (30, 40, 4)
    assert np.all(np.isfinite(a))


def test_jacobian_modes_agree_where_linearisation_is_good():
    need("exact")
    scene, _ = slanted_plane_scene(res=(40, 30), tex=np.random.default_rng(3).random((64, 64)))
    par = render(scene, "exact").image
    quad = render(scene, "exact", jacobian="quad").image
    cen = render(scene, "exact", jacobian="central", central_step=0.5).image
    cov = par[:, :, 0] != np.float32(0.2)
    # the linearisation error is small but not zero
    d_quad = np.abs(par - quad)[cov].max()
    assert 0 < d_quad < 0.05
    assert np.abs(par - cen)[cov].max() < 0.05


def test_render_refuses_a_plan_made_with_other_settings():
    need("point", "bilinear")
    scene, _ = slanted_plane_scene()
    plan = make_plan(scene, "point")
    with pytest.raises(ValueError, match="method"):
        render(scene, "bilinear", plan=plan)
    with pytest.raises(ValueError, match="jacobian"):
        render(scene, "point", jacobian="quad", plan=plan)


def test_integer_textures_are_normalised():
    method = first_available("msat", "sat", "point")
    rng = np.random.default_rng(5)
    tex16 = (rng.random((16, 16, 3)) * 65535).astype(np.uint16)
    a, _ = slanted_plane_scene(tex=tex16)
    b, _ = slanted_plane_scene(tex=tex16 / 65535.0)
    ia, ib = render(a, method).image, render(b, method).image
    np.testing.assert_allclose(ia, ib, atol=1e-6)
    assert ia.max() <= 1.0


@pytest.mark.parametrize("method", ["point", "sat", "msat", "exact", "bilinear"])
def test_ortho_head_on_render_reproduces_the_texture(method):
    """One texel per pixel, footprint = texel: every box filter returns the texel, row 0 at the bottom."""
    need(method)
    rng = np.random.default_rng(4)
    tex = rng.random((12, 20, 3))
    # square image of the 20 x 12 plane: ortho_scale = 20 world units across 20 pixels
    cam = Camera(type="ORTHO", ortho_scale=20.0, resolution_x=20, resolution_y=12, clip_start=0.1, clip_end=100,
                 matrix_world=np.array([[1, 0, 0, 10], [0, 1, 0, 6], [0, 0, 1, 5], [0, 0, 0, 1.]]))
    corners = np.array([[0, 0, 0], [20, 0, 0], [20, 12, 0], [0, 12, 0]], dtype=float)
    uv = corners[:, :2] / np.array([20.0, 12.0])
    scene = Scene(camera=cam, meshes=[quad_mesh(corners, uv)], materials=[textured(tex, wrap="extend")])
    img = render(scene, method).image
    np.testing.assert_allclose(img[:, :, :3], tex, atol=1e-6)
    assert np.all(img[:, :, 3] == 1)


def test_smooth_normals_are_interpolated_for_lighting():
    need("point")
    sun = Light(type="SUN", power=np.pi, matrix_world=np.eye(4))  # straight down, E = pi cos
    flat = head_on(res=(32, 32), size=1.0, material=Material(base_color=[1, 1, 1, 1], shading="DIFFUSE"),
                   lights=[sun], world=(0, 0, 0))
    res = render(flat, "point")
    covered = res.image[:, :, 3] > 0
    np.testing.assert_allclose(res.image[16, 16, 0], 1.0, rtol=1e-6)
    # per-corner normals tilted +-x: the normal along x goes from (-s, 0, c) to (s, 0, c)
    a = np.radians(40)
    corner_n = np.array([[-np.sin(a), 0, np.cos(a)], [np.sin(a), 0, np.cos(a)], [np.sin(a), 0, np.cos(a)],
                         [-np.sin(a), 0, np.cos(a)]])
    mesh = flat.meshes[0]
    smooth = head_on(res=(32, 32), size=1.0, material=Material(base_color=[1, 1, 1, 1], shading="DIFFUSE"),
                     lights=[sun], world=(0, 0, 0))
    smooth.meshes[0] = Mesh("s", mesh.positions, mesh.triangles, mesh.uvs, normals=corner_n[mesh.triangles])
    img = render(smooth, "point").image[:, :, 0]
    row = img[16]
    # brightest in the middle (normal straight up), darker towards both sides, symmetric
    assert row[15] > row[3] and row[16] > row[28]
    from parasat import geometry, raster, samples
    geom = geometry.prepare_geometry(smooth)
    x = np.array([8.5, 16.5, 24.5])
    tri_map, _ = raster.rasterize_tile(geom, raster.Tile(0, 0, 32, 0, 32), np.arange(geom.triangle_count))
    _, nrm = samples.shading_points(geom, tri_map[16, x.astype(int)], x, np.full(3, 16.5))
    np.testing.assert_allclose(np.linalg.norm(nrm, axis=1), 1.0)
    np.testing.assert_allclose(img[16, x.astype(int)], nrm[:, 2], rtol=1e-5)  # E/pi = cos = n_z
    assert nrm[0, 0] < 0 < nrm[2, 0]
    assert covered.sum() > 0
