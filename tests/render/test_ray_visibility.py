"""Cycles' ray visibility of lights and the world (camera, diffuse, glossy, cast shadow)."""
import dataclasses

import numpy as np
import pytest

from parasat.render import render
from parasat.scene import Camera, Light, Material, Mesh, Scene


def _scene(shading, lights, world=(0.0, 0.0, 0.0), **flags):
    m = np.eye(4)
    m[:3, 3] = (0.0, 0.0, 3.0)
    cam = Camera(type="ORTHO", ortho_scale=3.0, resolution_x=16, resolution_y=12, matrix_world=m)
    pos = np.array([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]], dtype=np.float64)
    plane = Mesh("plane", pos, np.array([[0, 1, 2], [0, 2, 3]]), np.zeros((2, 3, 2)))
    mat = Material(name="m", shading=shading, base_color=(0.7, 0.6, 0.5, 1.0), roughness=0.3)
    return Scene(camera=cam, meshes=[plane], materials=[mat], lights=lights, world_color=np.asarray(world),
                 name="flags", **flags)


def _sun(**flags):
    m = np.eye(4)
    m[:3, :3] = np.array([[1.0, 0, 0], [0, np.cos(0.4), -np.sin(0.4)], [0, np.sin(0.4), np.cos(0.4)]])
    return Light(type="SUN", power=3.0, matrix_world=m, **flags)


def _area(**flags):
    m = np.eye(4)
    m[:3, 3] = (0.2, 0.3, 1.0)
    return Light(type="AREA", power=40.0, matrix_world=m, size=0.5, **flags)


def _img(scene):
    return render(scene, "msat", processes=1, edges=False).image.astype(np.float64)


@pytest.mark.parametrize("make", (_sun, _area))
def test_a_light_invisible_to_diffuse_rays_leaves_a_diffuse_surface_dark(make):
    assert _img(_scene("DIFFUSE", [make()]))[6, 8, :3].max() > 0.05
    assert _img(_scene("DIFFUSE", [make(diffuse=False)]))[6, 8, :3].max() == 0.0


@pytest.mark.parametrize("make", (_sun, _area))
def test_diffuse_and_glossy_visibility_split_the_principled_shading(make):
    both = _img(_scene("PRINCIPLED", [make()]))[..., :3]
    diffuse = _img(_scene("PRINCIPLED", [make(glossy=False)]))[..., :3]
    glossy = _img(_scene("PRINCIPLED", [make(diffuse=False)]))[..., :3]
    assert diffuse.max() > 0 and glossy.max() > 0
    np.testing.assert_allclose(diffuse + glossy, both, rtol=1e-5, atol=1e-6)


def test_the_world_lights_only_the_reflections_it_is_visible_to():
    world = (0.3, 0.3, 0.3)
    both = _img(_scene("PRINCIPLED", [], world=world))[6, 8, :3]
    no_diffuse = _img(_scene("PRINCIPLED", [], world=world, world_diffuse=False))[6, 8, :3]
    no_glossy = _img(_scene("PRINCIPLED", [], world=world, world_glossy=False))[6, 8, :3]
    np.testing.assert_allclose(no_diffuse + no_glossy, both, rtol=1e-5)
    camera_only = _scene("DIFFUSE", [_sun()], world=world, world_diffuse=False, world_glossy=False)
    lit_by_sun = _img(_scene("DIFFUSE", [_sun()]))
    img = _img(camera_only)
    np.testing.assert_allclose(img[6, 8, :3], lit_by_sun[6, 8, :3], rtol=1e-6)  # no world light on the plane
    np.testing.assert_allclose(img[0, 0, :3], world)  # ... but the camera sees the world


def test_a_world_hidden_from_the_camera_is_black_behind_the_surfaces():
    scene = _scene("EMISSION", [], world=(0.2, 0.4, 0.6), world_camera=False)
    img = _img(scene)
    np.testing.assert_allclose(img[0, 0], [0.0, 0.0, 0.0, 1.0])
    assert img[6, 8, :3].max() > 0.4  # the emitting plane


def test_a_light_that_casts_no_shadow_lights_through_an_occluder():
    pos = np.array([[-0.3, -0.3, 0.5], [0.3, -0.3, 0.5], [0.3, 0.3, 0.5], [-0.3, 0.3, 0.5]], dtype=np.float64)
    blocker = Mesh("blocker", pos, np.array([[0, 2, 1], [0, 3, 2]]), np.zeros((2, 3, 2)))
    for make in (_sun, _area):
        plain = _img(_scene("DIFFUSE", [make()]))
        with_blocker = _scene("DIFFUSE", [make()])
        shadowed = dataclasses.replace(with_blocker, meshes=with_blocker.meshes + [blocker])
        free = dataclasses.replace(shadowed, lights=[make(cast_shadow=False)])
        # the blocker changes at most its own 4 x 4 pixels; its shadow beside it more, when cast
        changed_shadowed = (np.abs(_img(shadowed) - plain).max(axis=2) > 1e-4).sum()
        changed_free = (np.abs(_img(free) - plain).max(axis=2) > 1e-4).sum()
        assert changed_free <= 16 and changed_shadowed > changed_free, (make, changed_shadowed, changed_free)


def test_flags_must_be_booleans():
    with pytest.raises(ValueError, match="cast_shadow must be True or False"):
        Light(type="SUN", cast_shadow="no")
    with pytest.raises(ValueError, match="world_diffuse must be True or False"):
        _scene("DIFFUSE", [], world_diffuse=0.5)
