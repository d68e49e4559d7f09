"""PRINCIPLED shading, world light and shadows end to end through render(): the plan's
decision (flat / convex / traced), the shading formula on a head-on plane, shadows
against a brute-force ray test, shadow-edge anti-aliasing, scene files."""
import numpy as np
import pytest

from parasat import brdf, lighting
from parasat import raytrace as rt
from parasat.render import render
from parasat.scene import Scene

from render_helpers import Camera, Light, Material, Mesh, look_at, need, quad_mesh


def _camera(res=(32, 32), eye=(0.0, -3.0, 3.0), target=(0.0, 0.0, 0.0)):
    return Camera(matrix_world=look_at(np.array(eye, float), np.array(target, float)), lens=35.0,
                  resolution_x=res[0], resolution_y=res[1], clip_start=0.05, clip_end=100.0)


def _sun(elevation_deg=90.0, azimuth_deg=0.0, power=3.0):
    e, a = np.radians(elevation_deg), np.radians(azimuth_deg)
    z = np.array([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)])  # towards the sun
    x = np.cross([0.0, 0.0, 1.0], z) if abs(z[2]) < 0.999 else np.array([1.0, 0.0, 0.0])
    x /= np.linalg.norm(x)
    m = np.eye(4)
    m[:3, 0], m[:3, 1], m[:3, 2] = x, np.cross(z, x), z
    return Light(type="SUN", power=power, matrix_world=m)


def _box(center, size):
    """A closed axis-aligned box (12 triangles, outward winding)."""
    c, h = np.asarray(center, float), np.asarray(size, float) / 2
    v = np.array([[x, y, z] for z in (-1, 1) for y in (-1, 1) for x in (-1, 1)], float) * h + c
    f = [(0, 2, 3, 1), (4, 5, 7, 6), (0, 1, 5, 4), (2, 6, 7, 3), (0, 4, 6, 2), (1, 3, 7, 5)]
    tris = np.array([t for a, b, cc, d in f for t in ((a, b, cc), (a, cc, d))])
    return v, tris


def _mesh(v, tris, name="m"):
    return Mesh(name, v, tris, np.zeros((len(tris), 3, 2)))


def test_principled_plane_matches_the_brdf_formula():
    """Head-on plane, sun from above, black world: every pixel is principled_light of its
    own view direction; the world adds principled_world x W."""
    need("point")
    corners = np.array([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]], float)
    mesh = quad_mesh(corners, np.array([[0, 0], [1, 0], [1, 1], [0, 1]], float))
    mat = Material(base_color=[0.6, 0.3, 0.2, 1], shading="PRINCIPLED", roughness=0.35, metallic=0.2,
                   emission_color=[0.1, 0.0, 0.0], emission_strength=0.5)
    cam = Camera(matrix_world=np.array([[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 3.0], [0, 0, 0, 1.]]), lens=35.0,
                 resolution_x=16, resolution_y=16, clip_start=0.1, clip_end=100.0)
    sun = _sun(90.0)
    for world in (np.zeros(3), np.array([0.2, 0.3, 0.4])):
        scene = Scene(camera=cam, meshes=[mesh], materials=[mat], lights=[sun], world_color=world)
        res = render(scene, "point")
        assert res.plan.shadows["mode"] == "flat" and res.stats["shadow_rays"] == 0
        j, i = 5, 11
        from parasat import raster, samples
        geom = res.plan.geometry
        tri_map, _ = raster.rasterize_tile(geom, raster.Tile(0, 0, 16, 0, 16), np.arange(geom.triangle_count))
        pc, _ = samples.shading_points(geom, tri_map[j, i:i + 1], np.array([i + 0.5]), np.array([j + 0.5]))
        p = pc @ cam.matrix_world[:3, :3].T + cam.matrix_world[:3, 3]
        wi = (cam.matrix_world[:3, 3] - p) / np.linalg.norm(cam.matrix_world[:3, 3] - p)
        n = np.array([[0.0, 0.0, 1.0]])
        params = brdf.PrincipledParams(metallic=0.2, roughness=0.35)
        setup = brdf.principled_setup(params, np.array([[0.6, 0.3, 0.2]]), (wi * n).sum(axis=1))
        expected = brdf.principled_light(setup, n, wi, np.array([[0.0, 0.0, 1.0]])) * 3.0
        expected += brdf.principled_world(setup) * world + np.array([0.05, 0.0, 0.0])
        np.testing.assert_allclose(res.image[j, i, :3], expected[0], rtol=1e-5)


def test_plan_decides_flat_convex_and_traced():
    sun = _sun(60.0, 30.0)
    v, t = _box((0, 0, 0.5), (1, 1, 1))
    box = Scene(camera=_camera(), meshes=[_mesh(v, t)], materials=[Material(shading="DIFFUSE")], lights=[sun],
                world_color=np.array([0.2] * 3))
    res = render(box, "point")
    assert res.plan.shadows["mode"] == "convex" and res.plan.shadows["closed"]
    assert res.stats["shadow_rays"] == 0 and res.stats["world_rays"] == 0  # flat-shaded convex: no ray at all
    assert "convex" in str(res.plan) and "shadows" in res.plan.to_dict()
    # a box on a ground plane: can shadow
    gv = np.array([[-3, -3, 0], [3, -3, 0], [3, 3, 0], [-3, 3, 0]], float)
    both = np.concatenate([gv, v])
    tris = np.concatenate([[[0, 1, 2], [0, 2, 3]], t + 4])
    scene = Scene(camera=_camera(), meshes=[_mesh(both, tris)], materials=[Material(shading="DIFFUSE")],
                  lights=[sun], world_color=np.array([0.2] * 3))
    res = render(scene, "point")
    assert res.plan.shadows["mode"] == "traced" and res.stats["shadow_rays"] > 0 and res.stats["world_rays"] > 0
    assert any("world occlusion" in s for s in res.plan.not_simulated)
    # two separate meshes count together: box + ground as two meshes is still traced
    two = Scene(camera=_camera(), meshes=[_mesh(gv, np.array([[0, 1, 2], [0, 2, 3]]), "g"), _mesh(v, t)],
                materials=[Material(shading="DIFFUSE")], lights=[sun])
    assert render(two, "point").plan.shadows["mode"] == "traced"


def test_shadow_of_a_box_on_the_ground_matches_brute_force_rays():
    """Ground pixels are lit exactly where a brute-force ray test to the sun sees no triangle
    (away from shadow edges, which are anti-aliased)."""
    need("point")
    sun = _sun(40.0, 20.0, power=np.pi)
    v, t = _box((0, 0, 0.5), (1, 1, 1))
    gv = np.array([[-3, -3, 0], [3, -3, 0], [3, 3, 0], [-3, 3, 0]], float)
    both = np.concatenate([gv, v])
    tris = np.concatenate([[[0, 1, 2], [0, 2, 3]], t + 4])
    scene = Scene(camera=_camera(res=(48, 48), eye=(0.5, -5.0, 5.0)), meshes=[_mesh(both, tris)],
                  materials=[Material(base_color=[1, 1, 1, 1], shading="DIFFUSE")], lights=[sun])
    res = render(scene, "point")
    from parasat import raster, samples
    geom = res.plan.geometry
    tri_map, _ = raster.rasterize_tile(geom, raster.Tile(0, 0, 48, 0, 48), np.arange(geom.triangle_count))
    jj, ii = np.nonzero(tri_map >= 0)
    ground = geom.source[tri_map[jj, ii]] < 2
    grid = np.full((48, 48), -1)
    grid[jj[~ground], ii[~ground]] = 2  # box pixels: ground pixels next to them are geometry edges
    jj, ii = jj[ground], ii[ground]
    pc, _ = samples.shading_points(geom, tri_map[jj, ii], ii + 0.5, jj + 0.5)
    c2w = scene.camera.matrix_world
    p = pc @ c2w[:3, :3].T + c2w[:3, 3]
    to_sun = sun.matrix_world[:3, 2]
    blocked = rt.occluded_brute(both[tris], p, np.broadcast_to(to_sun, p.shape), np.inf, t_min=1e-9)
    img = res.image[jj, ii, 0]
    lit_value = np.sin(np.radians(40.0))  # albedo 1, E = pi sin(elevation) -> pi sin / pi
    assert blocked.sum() > 40 and (~blocked).sum() > 100
    # interior of shadow and light (not on an edge): exact
    grid[jj, ii] = blocked
    edge = np.zeros(jj.size, bool)
    for dy, dx in ((0, 1), (0, -1), (1, 0), (-1, 0), (1, 1), (1, -1), (-1, 1), (-1, -1)):
        nb = np.pad(grid, 1, constant_values=-1)[jj + 1 + dy, ii + 1 + dx]  # beyond the frame: unknown
        edge |= nb != grid[jj, ii]  # a shadow edge, the box, or the ground's outline (exact partial coverage)
    np.testing.assert_allclose(img[blocked & ~edge], 0.0, atol=1e-7)
    np.testing.assert_allclose(img[~blocked & ~edge], lit_value, rtol=1e-6)
    # edge pixels get a fraction (4 x 4 rays): between the two values, some strictly
    assert np.all((img[edge] >= -1e-7) & (img[edge] <= lit_value + 1e-6))
    assert np.any((img[edge] > 0.01) & (img[edge] < lit_value - 0.01))


def test_world_light_on_a_closed_convex_mesh_is_the_closed_form_and_a_crease_is_darker():
    need("point")
    v, t = _box((0, 0, 0.5), (1, 1, 1))
    box = Scene(camera=_camera(), meshes=[_mesh(v, t)], materials=[Material(base_color=[1, 1, 1, 1],
                                                                            shading="DIFFUSE")],
                world_color=np.array([0.5, 0.5, 0.5]))
    res = render(box, "point")
    cov = res.image[..., 3] > 0
    # flat faces of a closed convex mesh: visibility (1 + n.n_out)/2 = 1, pixel = albedo x W
    np.testing.assert_allclose(res.image[cov][:, :3], 0.5, rtol=1e-9)
    # on a ground plane, the ground next to the box sees less sky than far from it
    gv = np.array([[-3, -3, 0], [3, -3, 0], [3, 3, 0], [-3, 3, 0]], float)
    both = np.concatenate([gv, v])
    tris = np.concatenate([[[0, 1, 2], [0, 2, 3]], t + 4])
    occ = lighting.make_occlusion(Scene(camera=_camera(), meshes=[_mesh(both, tris)], materials=[Material()]))
    pts = np.array([[0.55, 0.0, 0.0], [2.5, 2.5, 0.0]])
    gid = np.array([0, 0])
    up = np.array([[0.0, 0.0, 1.0]] * 2)
    vis = occ.world_visibility(pts, gid, up, up)
    assert 0.0 < vis[0] < vis[1] <= 1.0


def test_terminator_offset_lifts_points_of_a_curved_triangle():
    """On a triangle of a sphere the offset point lies on the outer side, below every
    vertex's tangent plane (the bound of the lifted surface), and is zero at the vertices."""
    a = np.array([[1.0, 0, 0], [0, 1.0, 0], [0, 0, 1.0]])
    tri = a[None]
    normals = a[None]  # unit sphere: normals = positions
    b = np.array([[1 / 3, 1 / 3, 1 / 3], [1.0, 0, 0], [0.5, 0.5, 0]])
    p = b @ a
    ng = np.repeat(np.array([[1.0, 1.0, 1.0]]) / np.sqrt(3), 3, 0)
    off = lighting.terminator_offset(np.repeat(tri, 3, 0), np.repeat(normals, 3, 0), p, ng)
    q = p + off
    assert np.allclose(off[1], 0.0)
    assert np.all((q[[0, 2]] * ng[[0, 2]]).sum(1) > (p[[0, 2]] * ng[[0, 2]]).sum(1))  # lifted outwards
    for vi in range(3):
        assert np.all((q - a[vi]) @ a[vi] <= 1e-9)


def test_principled_material_saves_and_old_files_load_defaults(tmp_path):
    import json

    m = Material(name="p", shading="PRINCIPLED", metallic=0.3, roughness=0.2, ior=1.33, specular_ior_level=0.8,
                 specular_tint=[1, 0.5, 0.2], emission_color=[0.1, 0.2, 0.3], emission_strength=4.0,
                 glossy_multiscatter=False)
    v, t = _box((0, 0, 0), (1, 1, 1))
    mesh = _mesh(v, t)
    mesh.terminator_offset = 0.25
    scene = Scene(camera=_camera(), meshes=[mesh], materials=[m])
    path = tmp_path / "s.npz"
    scene.save(path)
    back = Scene.load(path).materials[0]
    for name in ("metallic", "roughness", "ior", "specular_ior_level", "emission_strength", "glossy_multiscatter"):
        assert getattr(back, name) == pytest.approx(getattr(m, name))
    np.testing.assert_array_equal(back.specular_tint, m.specular_tint)
    np.testing.assert_array_equal(back.emission_color, m.emission_color)
    assert Scene.load(path).meshes[0].terminator_offset == 0.25
    # a file written before these fields existed: header without them, no tint/emission arrays
    with np.load(path) as data:
        arrays = {k: data[k] for k in data.files if not k.endswith(("_specular_tint", "_emission_color"))}
    header = json.loads(bytes(arrays["header"]).decode())
    for key in ("metallic", "roughness", "ior", "specular_ior_level", "glossy_multiscatter"):
        header["materials"][0].pop(key)
    header["materials"][0]["shading"] = "DIFFUSE"
    header["meshes"][0].pop("terminator_offset")
    arrays["header"] = np.frombuffer(json.dumps(header).encode(), dtype=np.uint8)
    old = tmp_path / "old.npz"
    np.savez(old, **arrays)
    loaded = Scene.load(old)
    lm = loaded.materials[0]
    assert (lm.metallic, lm.roughness, lm.ior, lm.specular_ior_level) == (0.0, 0.5, 1.5, 0.5)
    np.testing.assert_array_equal(lm.specular_tint, 1.0)
    np.testing.assert_array_equal(lm.emission_color, 0.0)
    assert loaded.meshes[0].terminator_offset == 0.1


def test_bad_principled_parameters_are_refused():
    with pytest.raises(ValueError, match="roughness"):
        Material(shading="PRINCIPLED", roughness=1.5)
    with pytest.raises(ValueError, match="ior"):
        Material(shading="PRINCIPLED", ior=0.0)


def test_point_light_shadow_stops_at_the_light():
    """A point light between a ground plane and a quad above it: the quad (above the light)
    casts no shadow on the ground; a quad below the light does, and only where the ray to
    the light crosses it."""
    need("point")
    gv = np.array([[-2, -2, 0], [2, -2, 0], [2, 2, 0], [-2, 2, 0]], float)
    m = np.eye(4)
    m[2, 3] = 1.0
    lamp = Light(type="POINT", power=100.0, matrix_world=m)
    cam = Camera(matrix_world=np.array([[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 6.0], [0, 0, 0, 1.]]), lens=35.0,
                 resolution_x=32, resolution_y=32, clip_start=0.1, clip_end=100.0)
    for z, shadowed in ((1.5, False), (0.5, True)):
        qv = np.array([[-0.25, -0.25, z], [0.25, -0.25, z], [0.25, 0.25, z], [-0.25, 0.25, z]], float)
        pos = np.concatenate([gv, qv])
        tris = np.array([[0, 1, 2], [0, 2, 3], [4, 5, 6], [4, 6, 7]])
        scene = Scene(camera=cam, meshes=[_mesh(pos, tris)], materials=[Material(shading="DIFFUSE")],
                      lights=[lamp])
        occ = lighting.make_occlusion(scene)
        # two parallel quads pass the convexity test (open): rays into the inner side are traced
        assert occ.mode == "convex" and not occ.closed
        p = np.array([[0.0, 0.0, 0.0], [1.5, 1.5, 0.0]])
        arr = lighting.light_arrivals(scene, p)[0]
        up = np.array([[0.0, 0.0, 1.0]] * 2)
        vis = occ.light_visible(p, np.array([0, 0]), arr.direction, arr.distance, up, up)
        np.testing.assert_array_equal(vis, [not shadowed, True])


def test_world_cache_entries_move_between_copies_of_an_occlusion():
    # parasat.forked: a worker (a copy) sends back what it added; merging keeps one entry
    # per vertex and the values the worker traced
    import copy

    from parasat.scenes import builtin

    occ = lighting.make_occlusion(builtin("wood-cylinder", (32, 24)))
    parent = copy.deepcopy(occ)
    parent._world_vis = {}
    rays = parent.stats["world_rays"]
    worker = copy.deepcopy(parent)
    marks = worker.world_cache_marks()
    vis = worker._vertex_world_visibility(np.arange(6), 1)(np.arange(6))
    new = worker.world_cache_since(marks)
    assert set(new) == {1, "normals"} and sorted(new[1][0].tolist()) == list(range(6))
    assert worker.world_cache_since(marks) == {}  # the marks moved past what was sent
    parent.merge_world_cache(new)
    parent.merge_world_cache(new)  # twice: no duplicates
    assert parent._world_vis[1]["ids"].size == 6
    np.testing.assert_array_equal(parent._vertex_world_visibility(np.arange(6), 1)(np.arange(6)), vis)
    assert parent.stats["world_rays"] == rays  # nothing traced again
