"""A mesh's own Cycles ray visibility (``Mesh.visible_camera``, ``visible_shadow``,
``visible_diffuse``, ``visible_glossy``), rendered by the core without Blender.

A 2 x 2 ground plane seen from straight above (orthographic, 24 x 24 px, 1/8 unit a
pixel) and a 0.6 x 0.6 square blocker 0.5 above its centre (pixels 9.6 to 14.4; the ground 4 to 20). The
expected values are the closed forms of the unoccluded and the fully occluded plane:
a sun straight down gives ``albedo x power / pi`` in the open and 0 in the shadow; a
uniform world W gives ``albedo x W`` unoccluded.
"""
import dataclasses
import json

import numpy as np
import pytest

from parasat.plan import make_plan
from parasat.render import render
from parasat.scene import MESH_FLAGS, Camera, Light, Material, Mesh, Scene, load_scene

ALBEDO = 0.6
SUN = 2.0
WORLD = 0.5
UNDER = (slice(10, 14), slice(10, 14))  # pixels wholly under the blocker
OPEN = (slice(5, 8), slice(5, 8))  # ground pixels far from it (and from its shadow)
GROUND = (slice(4, 20), slice(4, 20))  # the ground's pixels


def _square(name, half, z):
    pos = np.array([[-half, -half, z], [half, -half, z], [half, half, z], [-half, half, z]], dtype=np.float64)
    return Mesh(name, pos, np.array([[0, 1, 2], [0, 2, 3]]), np.zeros((2, 3, 2)))


def _scene(lights=(), world=0.0, blocker_material=0, **blocker_flags):
    m = np.eye(4)
    m[:3, 3] = (0.0, 0.0, 3.0)
    cam = Camera(type="ORTHO", ortho_scale=3.0, resolution_x=24, resolution_y=24, matrix_world=m)
    ground = _square("ground", 1.0, 0.0)
    blocker = dataclasses.replace(_square("blocker", 0.3, 0.5), **blocker_flags)
    blocker.material_index = np.full(2, blocker_material)
    mats = [Material(name="ground", shading="DIFFUSE", base_color=(ALBEDO, ALBEDO, ALBEDO, 1.0)),
            Material(name="red", shading="EMISSION", base_color=(1.0, 0.0, 0.0, 1.0))]
    return Scene(camera=cam, meshes=[ground, blocker], materials=mats, lights=list(lights),
                 world_color=np.full(3, world), name="visibility")


def _sun():
    return Light(type="SUN", power=SUN)  # identity matrix: shining straight down


def _img(scene):
    return render(scene, "msat", processes=1).image.astype(np.float64)


def test_a_mesh_hidden_from_the_camera_is_not_seen_but_casts_its_shadow():
    seen = _img(_scene([_sun()], blocker_material=1))
    np.testing.assert_allclose(seen[UNDER][..., :3], np.broadcast_to([1.0, 0.0, 0.0], (4, 4, 3)), atol=1e-7)  # the red blocker
    hidden = _img(_scene([_sun()], blocker_material=1, visible_camera=False))
    np.testing.assert_allclose(hidden[UNDER][..., :3], 0.0, atol=1e-12)  # the ground in its shadow
    np.testing.assert_allclose(hidden[OPEN][..., :3], ALBEDO * SUN / np.pi, rtol=1e-6)
    assert np.all(hidden[..., 0] <= hidden[..., 1] + 1e-7)  # grey: no red anywhere, edges included


def test_a_mesh_without_shadow_visibility_is_seen_but_casts_no_shadow():
    shadowed = _img(_scene([_sun()], blocker_material=1, visible_camera=False))
    free = _img(_scene([_sun()], blocker_material=1, visible_camera=False, visible_shadow=False))
    assert shadowed[UNDER][..., 0].max() < 1e-12
    np.testing.assert_allclose(free[GROUND][..., :3], ALBEDO * SUN / np.pi, rtol=1e-6)  # the whole ground, lit
    seen = _img(_scene([_sun()], blocker_material=1, visible_shadow=False))
    np.testing.assert_allclose(seen[UNDER][..., :3], np.broadcast_to([1.0, 0.0, 0.0], (4, 4, 3)), atol=1e-7)


def test_a_mesh_without_diffuse_visibility_does_not_occlude_the_world():
    occluded = _img(_scene(world=WORLD, visible_camera=False))
    open_ = _img(_scene(world=WORLD, visible_camera=False, visible_diffuse=False))
    assert occluded[UNDER][..., 0].max() < 0.8 * ALBEDO * WORLD  # the blocker takes a good part of the sky
    np.testing.assert_allclose(open_[GROUND][..., :3], ALBEDO * WORLD, rtol=1e-6)
    # the diffuse flag leaves the light's shadow alone; the shadow flag leaves the world's occlusion alone
    sun_shadow = _img(_scene([_sun()], visible_camera=False, visible_diffuse=False))
    assert sun_shadow[UNDER][..., 0].max() < 1e-12
    world_only = _img(_scene(world=WORLD, visible_camera=False, visible_shadow=False))
    np.testing.assert_allclose(world_only, occluded, atol=1e-12)


def test_glossy_visibility_off_changes_nothing():
    base = _img(_scene([_sun()], world=WORLD, blocker_material=1))
    glossy_off = _img(_scene([_sun()], world=WORLD, blocker_material=1, visible_glossy=False))
    np.testing.assert_allclose(glossy_off, base, atol=1e-12)


def test_the_plan_names_the_flags_that_are_off_and_their_rules():
    plan = make_plan(_scene([_sun()], blocker_material=1, visible_camera=False, visible_shadow=False))
    blocker = plan.meshes[1]
    assert blocker["ray_visibility_off"] == ["camera", "shadow"] and blocker["culled"].startswith("hidden from")
    text = str(plan)
    assert "ray visibility camera off: not seen by the camera" in text
    assert "ray visibility shadow off: blocks no light's shadow rays" in text
    assert "2 hidden from the camera" in text
    assert "ray_visibility_off" not in plan.meshes[0]


def test_the_main_mesh_hidden_from_the_camera_is_named_and_not_drawn():
    scene = _scene([_sun()], world=WORLD, blocker_material=1)
    scene.meshes[0].visible_camera = False
    plan = make_plan(scene)
    assert any("the main mesh 'ground' is hidden from the camera" in w and "Cycles does not show it" in w
               for w in plan.warnings), plan.warnings
    img = _img(scene)
    np.testing.assert_allclose(img[OPEN], np.broadcast_to([WORLD, WORLD, WORLD, 1.0], (3, 3, 4)), rtol=1e-6)  # the world where the ground was
    np.testing.assert_allclose(img[UNDER][..., :3], np.broadcast_to([1.0, 0.0, 0.0], (4, 4, 3)), atol=1e-7)


def test_a_convex_mesh_with_a_flag_off_is_traced_not_closed_form():
    cube = _cube()
    scene = dataclasses.replace(_scene([_sun()], world=WORLD), meshes=[cube], materials=_scene().materials[:1])
    assert make_plan(scene).shadows["mode"] == "convex"
    off = dataclasses.replace(scene, meshes=[dataclasses.replace(cube, visible_diffuse=False)])
    shadows = make_plan(off).shadows
    assert shadows["mode"] == "traced" and "does not occlude world light" in shadows["reason"]
    # the cube's top seen from above: the closed form and the traced rays agree there (nothing above it)
    np.testing.assert_allclose(_img(off)[UNDER], _img(scene)[UNDER], atol=1e-9)


def _cube():
    v = np.array([[x, y, z] for x in (-0.4, 0.4) for y in (-0.4, 0.4) for z in (0.1, 0.9)], dtype=np.float64)
    quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    tris = np.array([t for a, b, c, d in quads for t in ((a, b, c), (a, c, d))])
    return Mesh("cube", v, tris, np.zeros((12, 3, 2)))


def test_the_flags_survive_the_scene_file_and_need_format_6(tmp_path):
    scene = _scene([_sun()], visible_camera=False, visible_diffuse=False)
    scene.save(tmp_path / "s.npz")
    with np.load(tmp_path / "s.npz") as data:
        header = json.loads(bytes(data["header"]))
    assert header["version"] == 6  # older parasat refuses it instead of showing the hidden mesh
    assert header["meshes"][1] == {**header["meshes"][1], "visible_camera": False, "visible_diffuse": False}
    assert not any(flag in header["meshes"][0] for flag in MESH_FLAGS)  # all on: not written
    back = load_scene(tmp_path / "s.npz")
    assert [(m.visible_camera, m.visible_shadow, m.visible_diffuse, m.visible_glossy) for m in back.meshes] == \
        [(True, True, True, True), (False, True, False, True)]
    np.testing.assert_allclose(_img(back), _img(scene), atol=1e-12)
    _scene([_sun()]).save(tmp_path / "plain.npz")
    with np.load(tmp_path / "plain.npz") as data:
        assert json.loads(bytes(data["header"]))["version"] == 1


@pytest.mark.parametrize("value", ["false", 0, None])
def test_a_flag_that_is_not_a_boolean_is_refused(value):
    with pytest.raises(ValueError, match="visible_shadow must be True or False"):
        Mesh("m", np.zeros((3, 3)), np.array([[0, 1, 2]]), np.zeros((1, 3, 2)), visible_shadow=value)


def test_the_departures_from_cycles_are_warned_about():
    from parasat.environment import EnvironmentMap
    from parasat.plan import ray_visibility_warnings

    scene = _scene(world=WORLD, visible_glossy=False)
    assert ray_visibility_warnings(scene, True, ["DIFFUSE"]) == []  # no specular world term: nothing differs
    glossy = ray_visibility_warnings(scene, True, ["PRINCIPLED"])
    assert len(glossy) == 1 and "mesh 'blocker'" in glossy[0] and "Cycles uses the glossy one" in glossy[0]
    assert ray_visibility_warnings(scene, False, ["PRINCIPLED"]) == []  # nothing lit
    hdri = _scene(world=WORLD, visible_shadow=False)
    assert ray_visibility_warnings(hdri, True, ["DIFFUSE"]) == []  # a uniform world: diffuse rays alone
    hdri.environment = EnvironmentMap(np.full((8, 16, 3), WORLD))
    mixed = ray_visibility_warnings(hdri, True, ["DIFFUSE"])
    assert len(mixed) == 1 and "multiple importance sampling" in mixed[0]
    both = _scene(world=WORLD, visible_shadow=False, visible_diffuse=False, visible_glossy=False)
    both.environment = hdri.environment
    assert ray_visibility_warnings(both, True, ["PRINCIPLED"]) == []  # flags alike: Cycles agrees
