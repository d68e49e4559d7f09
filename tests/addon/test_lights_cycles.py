"""Area lights and ray visibility against Cycles 4.5 (pip bpy, in-process), whole frames.

Each scene is extracted by the add-on (:func:`addon.extract.build_scene`) and rendered by
the core with the defaults; its whole-image RMSE (edges included) against a 1024-sample
Cycles reference must be at or below a 16-sample Cycles render's (figures printed with
``pytest -s``). Cycles runs with the box filter, no bounces (direct light only: what
parasat simulates), transparent film.

* A Principled sphere (photo on Base Color, Shade Smooth) under a 1 m square and a 1 m
  disk area light, dark world: the light's exact diffuse irradiance and the glossy lobe
  integrated over it.
* A cube standing on a ground plane (one mesh, so it shadows itself) under a square and a
  disk area light: the soft shadow, penumbra included.
* The world's Ray Visibility off for diffuse and glossy (camera only), a sun: the world
  shows behind the mesh but lights nothing; a light's Cast Shadow off.
"""
import math

import numpy as np
import pytest

import bpy
import mathutils
from addon_helpers import add_sphere_or_block, make_camera, make_image, random_texture, setup_cycles_box_filter
from test_fidelity_cycles import parasat_render
from test_nodes_cycles import whole_image_errors


def _textured_principled(ob, roughness=0.45):
    mat = bpy.data.materials.new("principled")
    mat.use_nodes = True
    tex = mat.node_tree.nodes.new("ShaderNodeTexImage")
    tex.image = make_image("photo", random_texture(16, 32, seed=5, levels=255))
    tex.interpolation = "Closest"
    bsdf = mat.node_tree.nodes["Principled BSDF"]
    mat.node_tree.links.new(tex.outputs["Color"], bsdf.inputs["Base Color"])
    bsdf.inputs["Roughness"].default_value = roughness
    ob.data.materials.append(mat)


def _aimed(obj, location, target=(0.0, 0.0, 0.0)):
    """Place *obj* at *location* with its local -Z towards *target*."""
    obj.location = location
    obj.rotation_mode = "QUATERNION"
    obj.rotation_quaternion = (mathutils.Vector(location) - mathutils.Vector(target)).to_track_quat("Z", "Y")


def _area_light(shape, power=250.0, size=1.0, location=(1.6, -1.8, 2.4), target=(0.0, 0.0, 0.0)):
    data = bpy.data.lights.new("area", "AREA")
    data.shape, data.size, data.size_y, data.energy = shape, size, 0.6 * size, power
    obj = bpy.data.objects.new("area", data)
    bpy.context.scene.collection.objects.link(obj)
    _aimed(obj, location, target)
    return obj


def _world(grey):
    w = bpy.data.worlds.new("world")
    w.use_nodes = True
    w.node_tree.nodes["Background"].inputs["Color"].default_value = (grey, grey, grey, 1.0)
    bpy.context.scene.world = w
    return w


def _scene(kind):
    bpy.ops.wm.read_homefile(use_factory_startup=True, use_empty=True)
    scene = bpy.context.scene
    scene.render.resolution_x, scene.render.resolution_y = 64, 48
    scene.render.resolution_percentage = 100
    ob = add_sphere_or_block(kind)
    _textured_principled(ob)
    make_camera(location=(0.0, -4.2, 1.6), rotation=(math.radians(72), 0, 0), lens=45)
    bpy.context.view_layer.objects.active = ob
    ob.select_set(True)
    setup_cycles_box_filter(scene)
    return ob


def _check(tmp_path, label, expect_mode=None):
    ours, ex = parasat_render()
    assert not [w for w in ex.warnings if "not supported" in w or "not simulated" in w], ex.warnings
    ours_err, cycles_err, _ = whole_image_errors(tmp_path, ours)
    print(f"\n{label}: whole-image RMSE against Cycles 1024 spp: parasat {ours_err:.4f}, Cycles 16 spp {cycles_err:.4f}")
    assert ours_err <= cycles_err
    return ex


@pytest.mark.parametrize("shape", ["SQUARE", "DISK", "RECTANGLE"])
def test_area_light_on_a_principled_sphere_at_or_below_cycles_16_spp(addon_module, tmp_path, shape):
    _scene("sphere")
    _area_light(shape)
    _world(0.0)
    ex = _check(tmp_path, f"area {shape.lower()}, sphere")
    light = ex.scene.lights[0]
    assert light.type == "AREA" and light.shape == shape


@pytest.mark.parametrize("shape", ["SQUARE", "DISK"])
def test_area_light_soft_shadow_at_or_below_cycles_16_spp(addon_module, tmp_path, shape):
    _scene("block")
    _area_light(shape, power=300.0, size=1.2, location=(1.2, -1.0, 2.6))
    _world(0.0)
    _check(tmp_path, f"area {shape.lower()}, cube on ground (soft shadow)")


def test_world_visible_to_the_camera_only_lights_nothing(addon_module, tmp_path):
    _scene("sphere")
    sun = bpy.data.objects.new("sun", bpy.data.lights.new("sun", "SUN"))
    sun.data.energy = 3.0
    sun.rotation_euler = (math.radians(50), 0, math.radians(30))
    bpy.context.scene.collection.objects.link(sun)
    w = _world(0.4)
    w.cycles_visibility.diffuse = False
    w.cycles_visibility.glossy = False
    ex = _check(tmp_path, "world camera-only, sun")
    assert not ex.scene.world_diffuse and not ex.scene.world_glossy and ex.scene.world_camera


def test_a_light_without_cast_shadow_lights_through_the_cube(addon_module, tmp_path):
    _scene("block")
    light = _area_light("SQUARE", power=300.0, size=1.2, location=(1.2, -1.0, 2.6))
    light.data.use_shadow = False
    if hasattr(light.data, "cycles") and hasattr(light.data.cycles, "cast_shadow"):
        light.data.cycles.cast_shadow = False
    _world(0.0)
    ex = _check(tmp_path, "area square without Cast Shadow")
    assert ex.scene.lights[0].cast_shadow is False


def test_an_area_light_spread_below_180_degrees_is_reported(addon_module):
    _scene("sphere")
    light = _area_light("SQUARE")
    light.data.spread = math.radians(60)
    _, ex = parasat_render()
    assert any("spread of 60 degrees is not simulated" in w for w in ex.warnings), ex.warnings
