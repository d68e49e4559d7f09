"""Occluders through the add-on against Cycles (pip bpy 4.5, in-process).

A textured emission plane (the active object) with a constant-colour cube between it and
the camera. ``occluders`` is set in the panel's settings and the operator renders
(``exact`` filter); Cycles renders the same file with the box-filter settings of the
bench: as it is (``render``), with the cube's Object > Visibility > Holdout on
(``holdout``) and with the cube disabled for rendering (``none``). Compared at interior
pixels (the 3 x 3 neighbourhood fully covered, or fully a hole, in Cycles' alpha):
parasat resolves one coverage sample per pixel, so edge pixels are left out.
Measured at 256 samples, 48 x 36: mean |RGBA error| over those pixels 2.0e-3 (none),
1.9e-3 (holdout), 2.7e-3 (render: the cube-against-plane edge pixels are fully covered,
so they count there); Cycles' noise on the minified texture dominates. The plane seen
through the cube (``none`` against Cycles ``render``) is off by 0.3 at the cube's pixels.
"""
import numpy as np
import pytest

import bpy
from addon_helpers import emission_material, image_pixels, interior, make_camera, make_image, make_plane, \
    random_texture, render_cycles_exr

SAMPLES = 256
RESOLUTION = (48, 36)
CUBE_COLOR = (0.9, 0.6, 0.1, 1.0)
MEAN_TOLERANCE = 6e-3


def build():
    scene = bpy.context.scene
    scene.render.resolution_x, scene.render.resolution_y = RESOLUTION
    scene.render.resolution_percentage = 100
    img = make_image("tex", random_texture(16, 16, seed=5, levels=255))
    plane = make_plane(size=6.0, uv_scale=6.0)
    plane.data.materials.append(emission_material("plane_mat", img))
    bpy.ops.mesh.primitive_cube_add(size=0.5, location=(0.1, 0.4, 0.3))
    cube = bpy.context.active_object
    cube.name = "Cube"
    cube.data.materials.append(emission_material("cube_mat", color=CUBE_COLOR))
    make_camera()
    bpy.context.view_layer.objects.active = plane
    scene.render.film_transparent = True
    return plane, cube


def cycles(path, cube, mode):
    scene = bpy.context.scene
    cube.is_holdout = mode == "holdout"
    cube.hide_render = mode == "none"
    px = render_cycles_exr(path, SAMPLES)
    cube.is_holdout = False
    cube.hide_render = False
    return px


@pytest.fixture(scope="module")
def renders(addon_module, tmp_path_factory):
    bpy.ops.wm.read_homefile(use_factory_startup=True, use_empty=True)
    plane, cube = build()
    tmp = tmp_path_factory.mktemp("occluders")
    ref = {mode: cycles(tmp / f"{mode}.exr", cube, mode) for mode in ("none", "holdout", "render")}
    ours, plans = {}, {}
    settings = bpy.context.scene.parasat
    settings.method = "exact"
    for mode in ("none", "holdout", "render"):
        settings.occluders = mode
        bpy.context.view_layer.objects.active = plane
        assert bpy.ops.parasat.render() == {"FINISHED"}
        ours[mode] = image_pixels(bpy.data.images[settings.last_image]).astype(np.float64)
        plans[mode] = settings.last_plan
    bpy.ops.wm.read_homefile(use_factory_startup=True, use_empty=True)
    return ref, ours, plans


def test_occluders_agree_with_cycles_at_interior_pixels(renders):
    ref, ours, _ = renders
    for mode in ("none", "holdout", "render"):
        a = ref[mode][..., 3]
        inner = interior(a >= 1.0 - 1e-7) | interior(a <= 1e-7)
        err = np.abs(ours[mode] - ref[mode])[inner]
        print(f"\n{mode}: mean |error| {err.mean():.2e}, max {err.max():.2e} over {inner.sum()} pixels")
        assert inner.sum() > 400 and err.mean() < MEAN_TOLERANCE


def test_holdout_leaves_a_hole_where_the_cube_is_and_none_ignores_it(renders):
    ref, ours, plans = renders
    hole = interior(ref["holdout"][..., 3] <= 1e-7) & interior(ref["none"][..., 3] >= 1.0 - 1e-7)
    assert hole.sum() > 12
    assert np.all(ours["holdout"][hole] == 0.0)  # RGBA 0, as Cycles' holdout
    np.testing.assert_allclose(ours["render"][hole][:, :3], np.broadcast_to(CUBE_COLOR[:3], (hole.sum(), 3)),
                               atol=1e-6)
    # `none` shows the plane behind the cube: far from Cycles' render of the cube (the test can fail)
    assert np.abs(ours["none"][hole] - ref["render"][hole]).mean() > 0.1
    assert np.all(ours["none"][hole][:, 3] == 1.0)
    # `none` renders no mesh of the cube; its plan names it only in the warning about what is left out
    assert "mesh 'Cube'" not in plans["none"] and "not rendered (Occluders: None): 'Cube'" in plans["none"]
    assert "holdout (hides what is behind it" in plans["holdout"] and "'Cube'" in plans["holdout"]
    assert "'Cube'" in plans["render"] and "holdout (hides" not in plans["render"]


def test_unknown_occluder_mode_is_an_error(addon_module):
    from addon import extract

    bpy.ops.wm.read_homefile(use_factory_startup=True, use_empty=True)
    plane, cube = build()
    with pytest.raises(extract.ExtractionError, match="occluders must be one of"):
        extract.occluder_meshes(bpy.context, plane, bpy.context.evaluated_depsgraph_get(), "hide", [], [])
    bpy.ops.wm.read_homefile(use_factory_startup=True, use_empty=True)


def test_occluders_none_names_the_objects_in_view_it_leaves_out(addon_module):
    from addon import extract

    bpy.ops.wm.read_homefile(use_factory_startup=True, use_empty=True)
    plane, cube = build()
    bpy.ops.mesh.primitive_cube_add(size=0.5, location=(0.0, -30.0, 1.0))  # behind the camera
    bpy.context.active_object.name = "Behind"
    bpy.context.view_layer.objects.active = plane
    settings = bpy.context.scene.parasat
    settings.occluders = "none"
    ex = extract.build_scene(bpy.context, settings)
    named = [w for w in ex.warnings if "not rendered (Occluders: None)" in w]
    assert len(named) == 1 and "'Cube' (up to " in named[0] and "Behind" not in named[0], ex.warnings
    assert "Occluders to Render" in named[0]
    pixels = int(named[0].split("'Cube' (up to ")[1].split(" px")[0].replace(",", ""))
    assert 0 < pixels < RESOLUTION[0] * RESOLUTION[1]
    settings.occluders = "render"
    assert not [w for w in extract.build_scene(bpy.context, settings).warnings if "Occluders: None" in w]
    cube.hide_render = True  # disabled for rendering: not a missing object
    settings.occluders = "none"
    assert not [w for w in extract.build_scene(bpy.context, settings).warnings if "Occluders: None" in w]
