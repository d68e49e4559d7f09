"""An object's own Ray Visibility (Object Properties > Visibility > Ray Visibility) against
Cycles (pip bpy, in-process), whole frames.

A ground plane (Diffuse BSDF, a grey 16 x 16 8-bit texture, the active object) and a cube standing above it,
rendered by the add-on's extraction (:func:`addon.extract.build_scene`, Occluders:
Render) and the core with the defaults; the whole-image RMSE (edges included) against a
1024-sample Cycles reference must be at or below a 16-sample Cycles render's. Cycles
runs with the box filter of width 1 px, no bounces (direct light only, what parasat
simulates), transparent film, 64 x 48 px. Each scene's renders are made once, in a module
fixture (figures printed with ``pytest -s``).

* Camera off, a sun: the camera sees the ground through the cube, the cube's shadow shows.
* Shadow off, a sun: the cube shows, it casts no shadow.
* Diffuse off, a uniform world and no light: the cube shows, the ground under and around
  it is not darkened by it (Cycles traces a uniform world's light on diffuse surfaces
  with diffuse rays, measured: the ground under a diffuse-invisible cube at 1.000 of the
  open ground, under a visible one at 0.145).
* Glossy off, a Principled ground under a uniform world: parasat shows no reflections of
  objects and occludes the specular world term with the diffuse flag (the plan says so);
  the whole image stays below Cycles at 16 spp.
"""
import math

import numpy as np
import pytest

import bpy
from addon_helpers import make_camera, make_image, make_plane, random_texture, render_cycles_exr, \
    setup_cycles_box_filter
from test_fidelity_cycles import parasat_render

SIZE = (64, 48)


def _diffuse(name, image=None, colour=(0.8, 0.8, 0.8, 1.0)):
    mat = bpy.data.materials.new(name)
    mat.use_nodes = True
    nt = mat.node_tree
    nt.nodes.remove(nt.nodes["Principled BSDF"])
    bsdf = nt.nodes.new("ShaderNodeBsdfDiffuse")
    bsdf.inputs["Color"].default_value = colour
    nt.links.new(bsdf.outputs["BSDF"], nt.nodes["Material Output"].inputs["Surface"])
    if image is not None:
        tex = nt.nodes.new("ShaderNodeTexImage")
        tex.image = image
        tex.interpolation = "Closest"
        nt.links.new(tex.outputs["Color"], bsdf.inputs["Color"])
    return mat


def _principled_ground(ground):
    """Re-wire the ground's texture into a Principled BSDF (roughness 0.3): a specular world term."""
    nt = ground.active_material.node_tree
    bsdf = nt.nodes.new("ShaderNodeBsdfPrincipled")
    bsdf.inputs["Roughness"].default_value = 0.3
    tex = [n for n in nt.nodes if n.type == "TEX_IMAGE"][0]
    nt.links.new(tex.outputs["Color"], bsdf.inputs["Base Color"])
    nt.links.new(bsdf.outputs["BSDF"], nt.nodes["Material Output"].inputs["Surface"])


def _scene(light, principled=False, **cube_flags):
    """The ground (active; a Principled BSDF when *principled*) and the cube with
    *cube_flags* (``visible_camera`` ...); a sun (*light* "sun") or a uniform grey world
    alone (*light* "world")."""
    bpy.ops.wm.read_homefile(use_factory_startup=True, use_empty=True)
    scene = bpy.context.scene
    scene.render.resolution_x, scene.render.resolution_y = SIZE
    scene.render.resolution_percentage = 100
    ground = make_plane("ground", size=4.0, uv_scale=2.0)
    texels = random_texture(16, 16, seed=3, levels=255)
    texels[..., 1] = texels[..., 2] = texels[..., 0]  # grey: the cube's colour tells it apart
    ground.data.materials.append(_diffuse("ground", make_image("photo", texels)))
    bpy.ops.mesh.primitive_cube_add(size=0.8, location=(0.2, 0.3, 0.75), rotation=(0, 0, math.radians(25)))
    cube = bpy.context.active_object
    cube.name = "cube"
    cube.data.materials.append(_diffuse("cube", colour=(0.9, 0.35, 0.2, 1.0)))
    for flag, value in cube_flags.items():
        setattr(cube, flag, value)
    if principled:
        _principled_ground(ground)
    world = bpy.data.worlds.new("world")
    world.use_nodes = True
    grey = 0.0 if light == "sun" else 0.6
    world.node_tree.nodes["Background"].inputs["Color"].default_value = (grey, grey, grey, 1.0)
    scene.world = world
    if light == "sun":
        sun = bpy.data.objects.new("sun", bpy.data.lights.new("sun", "SUN"))
        sun.data.energy, sun.data.angle = 3.0, 0.0
        sun.rotation_euler = (math.radians(35), 0, math.radians(-40))
        scene.collection.objects.link(sun)
    make_camera(location=(0.0, -4.4, 3.2), rotation=(math.radians(52), 0, 0), lens=32)
    bpy.context.view_layer.objects.active = ground
    ground.select_set(True)
    scene.parasat.occluders = "render"
    setup_cycles_box_filter(scene)


CASES = {
    "camera off, sun": ("sun", {"visible_camera": False}),
    "shadow off, sun": ("sun", {"visible_shadow": False}),
    "diffuse off, world only": ("world", {"visible_diffuse": False}),
    "glossy off, Principled ground, world only": ("world", {"visible_glossy": False, "principled": True}),
    "all on, world only": ("world", {}),
}


@pytest.fixture(scope="module")
def renders(addon_module, tmp_path_factory):
    """Per case: parasat's image and extraction, the 1024- and 16-sample Cycles renders."""
    out = {}
    for label, (light, flags) in CASES.items():
        _scene(light, **flags)
        ours, ex = parasat_render()
        folder = tmp_path_factory.mktemp("visibility")
        reference = render_cycles_exr(folder / "ref.exr", 1024)
        cycles16 = render_cycles_exr(folder / "c16.exr", 16, seed=3)
        out[label] = {"ours": ours, "extraction": ex, "reference": reference, "cycles16": cycles16}
    return out


def _rmse(a, b):
    return float(np.sqrt(np.mean((a - b) ** 2)))


@pytest.mark.parametrize("label", [k for k in CASES if k != "all on, world only"])
def test_whole_image_at_or_below_cycles_16_spp(renders, label):
    r = renders[label]
    ours, cycles = _rmse(r["ours"], r["reference"]), _rmse(r["cycles16"], r["reference"])
    print(f"\n{label}: whole-image RMSE against Cycles 1024 spp: parasat {ours:.4f}, Cycles 16 spp {cycles:.4f}")
    assert not [w for w in r["extraction"].warnings if "not supported" in w or "not simulated" in w]
    assert ours <= cycles


def test_the_flags_are_read_into_the_core_scene(renders):
    flags = {label: renders[label]["extraction"].scene.meshes[1] for label in CASES}
    assert [m.name for m in flags.values()] == ["cube"] * len(CASES)
    assert (flags["camera off, sun"].visible_camera, flags["camera off, sun"].visible_shadow) == (False, True)
    assert (flags["shadow off, sun"].visible_camera, flags["shadow off, sun"].visible_shadow) == (True, False)
    assert (flags["diffuse off, world only"].visible_diffuse, flags["diffuse off, world only"].visible_glossy) == \
        (False, True)
    glossy = flags["glossy off, Principled ground, world only"]
    assert (glossy.visible_glossy, glossy.visible_diffuse) == (False, True)
    ground = renders["camera off, sun"]["extraction"].scene.meshes[0]
    assert all(getattr(ground, f) for f in ("visible_camera", "visible_shadow", "visible_diffuse", "visible_glossy"))


def test_the_effects_show_where_cycles_shows_them(renders):
    """Not only the error totals: the cube is missing from the camera-off image, its shadow
    from the shadow-off one, and it darkens the world-lit ground only when diffuse is on."""
    cam_off, shadow_off = renders["camera off, sun"], renders["shadow off, sun"]
    red = lambda img: (img[..., 0] > 1.6 * img[..., 2]) & (img[..., 3] > 0.99)  # noqa: E731 (the cube's colour)
    assert red(cam_off["reference"]).sum() == 0 and red(cam_off["ours"]).sum() == 0
    assert red(shadow_off["ours"]).sum() > 50
    # the camera-off cube's shadow: where the reference with shadows is much darker than without
    shadow = (cam_off["reference"][..., 1] < 0.3 * shadow_off["reference"][..., 1]) & ~red(shadow_off["reference"])
    assert shadow.sum() > 20
    assert cam_off["ours"][..., 1][shadow].mean() < 0.3 * shadow_off["ours"][..., 1][shadow].mean()
    lit_off, lit_on = renders["diffuse off, world only"], renders["all on, world only"]
    near = (lit_on["reference"][..., 1] < 0.7 * lit_off["reference"][..., 1]) & ~red(lit_on["reference"])
    assert near.sum() > 20  # Cycles: the diffuse-visible cube darkens the ground around it
    ratio = lit_off["ours"][..., 1][near].mean() / lit_off["reference"][..., 1][near].mean()
    assert abs(ratio - 1.0) < 0.03


def test_the_plan_names_the_flags_off(renders):
    from parasat.plan import make_plan

    plan = make_plan(renders["camera off, sun"]["extraction"].scene)
    assert "ray visibility camera off: not seen by the camera" in str(plan)
    assert plan.meshes[1]["ray_visibility_off"] == ["camera"]
    glossy = make_plan(renders["glossy off, Principled ground, world only"]["extraction"].scene)
    assert "ray visibility glossy off: nothing changes" in str(glossy)
    assert any("'cube': Ray Visibility Glossy off but Diffuse on" in w for w in glossy.warnings), glossy.warnings


def test_the_active_mesh_hidden_from_the_camera_is_reported(addon_module):
    """Cycles shows nothing of it: the operator renders the rest and says why the mesh is missing."""
    _scene("sun")
    bpy.context.view_layer.objects.active.visible_camera = False
    assert bpy.ops.parasat.render() == {"FINISHED"}
    warnings = bpy.context.scene.parasat.last_warnings
    assert "the main mesh 'ground' is hidden from the camera" in warnings and "Cycles does not show it" in warnings


def test_occluders_none_names_a_camera_invisible_object_that_casts_shadows(addon_module):
    from addon import extract

    _scene("sun", visible_camera=False)
    bpy.context.scene.parasat.occluders = "none"
    ex = extract.build_scene(bpy.context, bpy.context.scene.parasat)
    assert len(ex.scene.meshes) == 1
    hidden = [w for w in ex.warnings if "hidden from the camera but casting shadows" in w]
    assert len(hidden) == 1 and "'cube'" in hidden[0] and "Occluders to Render" in hidden[0]
    assert not [w for w in ex.warnings if "in view are not rendered" in w]  # it covers no pixel
    bpy.data.objects["cube"].visible_shadow = bpy.data.objects["cube"].visible_diffuse = False
    assert not [w for w in extract.build_scene(bpy.context, bpy.context.scene.parasat).warnings
                if "cube" in w]  # it does nothing at all


def test_the_active_object_disabled_in_renders_is_warned_about(addon_module):
    from addon import extract

    _scene("sun")
    assert not [w for w in extract.build_scene(bpy.context, bpy.context.scene.parasat).warnings
                if "disabled in renders" in w]
    bpy.data.objects["ground"].hide_render = True
    warnings = extract.build_scene(bpy.context, bpy.context.scene.parasat).warnings
    assert any("'ground' is disabled in renders" in w and "Cycles renders nothing of it" in w for w in warnings)
    bpy.data.objects["ground"].hide_render = False
    bpy.context.scene.collection.children.link(bpy.data.collections.new("hidden"))
    bpy.data.collections["hidden"].objects.link(bpy.data.objects["ground"])
    bpy.data.collections["hidden"].hide_render = True
    bpy.context.scene.collection.objects.unlink(bpy.data.objects["ground"])
    assert extract.disabled_in_renders(bpy.data.objects["ground"])
    assert extract.ray_visibility(bpy.data.objects["cube"]) == dict.fromkeys(
        ("visible_camera", "visible_shadow", "visible_diffuse", "visible_glossy"), True)
