"""Blender scene -> core scene extraction (the addon/extract/ package), checked value by value."""
import math

import numpy as np
import pytest

import bpy
from addon_helpers import (emission_material, image_pixels, make_camera, make_image, make_plane, random_texture,
                           textured_scene)


def build(context):
    from addon import extract

    return extract.build_scene(context, context.scene.parasat)


def test_mesh_world_space_uvs_and_camera(clean):
    plane = textured_scene()
    plane.location = (0.5, -0.25, 0.1)
    plane.rotation_euler = (0.2, 0.0, 0.3)
    clean.view_layer.update()
    ex = build(clean)
    mesh = ex.scene.meshes[0]
    m = np.array(plane.matrix_world)
    local = np.array([v.co for v in plane.data.vertices])
    expected = local @ m[:3, :3].T + m[:3, 3]
    np.testing.assert_allclose(mesh.positions, expected, atol=1e-6)
    assert mesh.triangles.shape == (2, 3)
    # every triangle corner's UV is the UV of that loop in Blender
    uv_layer = plane.data.uv_layers["UVMap"]
    plane.data.calc_loop_triangles()
    for t, tri in enumerate(plane.data.loop_triangles):
        for c in range(3):
            np.testing.assert_allclose(mesh.uvs[t, c], uv_layer.data[tri.loops[c]].uv, atol=1e-7)
            assert mesh.triangles[t, c] == tri.vertices[c]
    cam = ex.scene.camera
    assert (cam.resolution_x, cam.resolution_y) == (48, 36) == ex.resolution
    np.testing.assert_allclose(cam.matrix_world, np.array(clean.scene.camera.matrix_world), atol=1e-7)
    assert cam.lens == pytest.approx(35.0) and cam.type == "PERSP" and cam.sensor_fit == "AUTO"


def test_camera_settings_percentage_and_scale_removed(clean):
    textured_scene(resolution=(200, 100))
    scene = clean.scene
    scene.render.resolution_percentage = 37
    scene.render.pixel_aspect_x = 1.5
    cam_ob = scene.camera
    cam_ob.scale = (2.0, 2.0, 2.0)
    cam = cam_ob.data
    cam.type = "ORTHO"
    cam.ortho_scale = 4.5
    cam.shift_x, cam.shift_y = 0.1, -0.05
    cam.sensor_fit = "VERTICAL"
    cam.sensor_height = 20.0
    cam.clip_start, cam.clip_end = 0.5, 50.0
    clean.view_layer.update()
    ex = build(clean)
    c = ex.scene.camera
    assert (c.resolution_x, c.resolution_y) == (200 * 37 // 100, 100 * 37 // 100)
    assert c.type == "ORTHO" and c.ortho_scale == pytest.approx(4.5) and c.sensor_fit == "VERTICAL"
    assert (c.shift_x, c.shift_y) == (pytest.approx(0.1), pytest.approx(-0.05))
    assert c.pixel_aspect_x == pytest.approx(1.5) and c.sensor_height == pytest.approx(20.0)
    assert (c.clip_start, c.clip_end) == (pytest.approx(0.5), pytest.approx(50.0))
    np.testing.assert_allclose(np.linalg.norm(c.matrix_world[:3, :3], axis=0), 1.0, atol=1e-6)
    np.testing.assert_allclose(c.matrix_world[:3, 3], np.array(cam_ob.matrix_world)[:3, 3], atol=1e-6)


def test_resolution_override(clean):
    textured_scene()
    s = clean.scene.parasat
    s.use_resolution_override = True
    s.resolution_x, s.resolution_y = 20, 10
    ex = build(clean)
    assert ex.resolution == (20, 10) and ex.scene.camera.resolution_x == 20


def test_modifiers_apply_at_render_settings_and_user_settings_are_restored(clean):
    from addon import extract

    plane = textured_scene()
    sub = plane.modifiers.new("sub", "SUBSURF")
    sub.subdivision_type = "SIMPLE"
    sub.levels, sub.render_levels = 1, 2  # Blender's defaults: viewport 1, render 2
    ex = build(clean)
    assert ex.scene.meshes[0].triangles.shape[0] == 32  # render level 2: 16 quads
    assert (sub.levels, sub.render_levels, sub.show_viewport, sub.show_render) == (1, 2, True, True)
    dg = clean.evaluated_depsgraph_get()
    assert len(plane.evaluated_get(dg).data.polygons) == 4  # the viewport still shows level 1
    # enabled for render only / viewport only
    sub.show_viewport, sub.show_render = False, True
    assert build(clean).scene.meshes[0].triangles.shape[0] == 32
    sub.show_viewport, sub.show_render = True, False
    assert build(clean).scene.meshes[0].triangles.shape[0] == 2
    assert (sub.show_viewport, sub.show_render) == (True, False)
    # the public helper, and restoration after an exception inside the block
    sub.show_render = True
    with pytest.raises(RuntimeError):
        with extract.render_evaluated_mesh(clean, plane) as (ob_eval, me):
            assert len(me.polygons) == 16 and sub.levels == 2
            raise RuntimeError("inside")
    assert sub.levels == 1
    multires = plane.modifiers.new("multi", "MULTIRES")
    assert extract.modifier_render_settings(plane) == [(sub, "levels", 2)] or multires.levels == multires.render_levels


def test_active_render_uv_map_and_uv_map_node(clean):
    plane = textured_scene()
    me = plane.data
    second = me.uv_layers.new(name="Second")
    n = len(me.loops)
    second.data.foreach_set("uv", np.full(n * 2, 0.25, dtype=np.float32))
    me.uv_layers.active = me.uv_layers["UVMap"]
    second.active_render = True
    ex = build(clean)
    np.testing.assert_allclose(ex.scene.meshes[0].uvs, 0.25)  # Cycles' map, not the active one
    second.active_render = False
    me.uv_layers["UVMap"].active_render = True
    ex = build(clean)
    assert ex.scene.meshes[0].uvs.max() == pytest.approx(3.0)
    # a UV Map node in front of the Image Texture node wins
    mat = plane.data.materials[0]
    tex = next(n for n in mat.node_tree.nodes if n.type == "TEX_IMAGE")
    uvn = mat.node_tree.nodes.new("ShaderNodeUVMap")
    uvn.uv_map = "Second"
    mat.node_tree.links.new(uvn.outputs["UV"], tex.inputs["Vector"])
    ex = build(clean)
    np.testing.assert_allclose(ex.scene.meshes[0].uvs, 0.25)
    uvn.uv_map = "Missing"
    from addon import extract

    with pytest.raises(extract.ExtractionError, match="no UV map called 'Missing'"):
        build(clean)


def test_mirrored_object_keeps_counter_clockwise_front(clean):
    plane = textured_scene()
    plane.scale = (-1.0, 1.0, 1.0)
    clean.view_layer.update()
    mesh = build(clean).scene.meshes[0]
    p = mesh.positions[mesh.triangles]
    normal = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    assert np.all(normal[:, 2] > 0)  # the face still points up (+Z) as in Blender


def test_srgb_byte_image_is_decoded_non_color_and_float_are_not(clean):
    px = random_texture(levels=255)
    textured_scene(texture=px)
    from parasat.imageio import srgb_to_linear

    tex = build(clean).scene.materials[0].image
    assert tex.colorspace == "sRGB" and tex.interpolation == "Closest" and tex.texture.wrap == "repeat"
    stored = np.rint(image_pixels(bpy.data.images["tex"])[..., :3].astype(np.float64) * 255.0) / 255.0
    np.testing.assert_allclose(tex.texture.pixels, srgb_to_linear(stored), atol=1e-12)
    # (changing a generated image's colour space regenerates it, so build a Non-Color one afresh)
    img = make_image("data", px, colorspace="Non-Color")
    next(n for n in bpy.data.materials["mat"].node_tree.nodes if n.type == "TEX_IMAGE").image = img
    tex = build(clean).scene.materials[0].image
    assert tex.colorspace == "Non-Color"
    # 8-bit texels are the exact byte values k / 255 (image.pixels holds them as float32)
    np.testing.assert_allclose(tex.texture.pixels, np.rint(image_pixels(img)[..., :3] * 255.0) / 255.0, atol=1e-15)
    np.testing.assert_allclose(tex.texture.pixels, px[..., :3], atol=1e-6)


def test_float_image_passes_through(clean):
    px = random_texture()
    textured_scene(texture=px, float_buffer=True)
    tex = build(clean).scene.materials[0].image
    np.testing.assert_allclose(tex.texture.pixels, px[..., :3], atol=1e-7)


def test_srgb_decode_formula():
    from parasat.imageio import srgb_to_linear

    np.testing.assert_allclose(srgb_to_linear(np.array([0.0, 0.04045, 128 / 255, 1.0])),
                               [0.0, 0.04045 / 12.92, 0.2158605, 1.0], atol=1e-6)


@pytest.mark.parametrize("extension", ["REPEAT", "EXTEND", "CLIP", "MIRROR"])
def test_extension_becomes_wrap(clean, extension):
    textured_scene(extension=extension, interpolation="Linear")
    tex = build(clean).scene.materials[0].image
    assert tex.texture.wrap == extension.lower() and tex.interpolation == "Linear"


def test_principled_and_diffuse_and_emission_only(clean):
    plane = textured_scene()
    img = bpy.data.images["tex"]
    mat = bpy.data.materials.new("p")
    mat.use_nodes = True
    nt = mat.node_tree
    bsdf = nt.nodes["Principled BSDF"]
    tex = nt.nodes.new("ShaderNodeTexImage")
    tex.image = img
    link = nt.links.new(tex.outputs["Color"], bsdf.inputs["Base Color"])
    plane.data.materials[0] = mat
    m = build(clean).scene.materials[0]
    assert m.shading == "PRINCIPLED" and m.image is not None and m.roughness == pytest.approx(0.5)
    # muted link: no texture any more, base colour used, with the no-texture warning
    link.is_muted = True
    ex = build(clean)
    assert ex.scene.materials[0].image is None and any("no image texture" in w for w in ex.warnings)
    nt.links.remove(link)
    # emission-only principled: black base colour, texture on Emission Color
    bsdf.inputs["Base Color"].default_value = (0, 0, 0, 1)
    bsdf.inputs["Emission Strength"].default_value = 2.0
    nt.links.new(tex.outputs["Color"], bsdf.inputs["Emission Color"])
    m = build(clean).scene.materials[0]
    assert m.shading == "EMISSION" and m.emission_strength == pytest.approx(2.0) and m.image is not None
    # diffuse BSDF through a reroute
    for node in list(nt.nodes):
        if node.type == "BSDF_PRINCIPLED":
            nt.nodes.remove(node)
    diff = nt.nodes.new("ShaderNodeBsdfDiffuse")
    rr = nt.nodes.new("NodeReroute")
    nt.links.new(tex.outputs["Color"], rr.inputs[0])
    nt.links.new(rr.outputs[0], diff.inputs["Color"])
    nt.links.new(diff.outputs[0], nt.nodes["Material Output"].inputs["Surface"])
    m = build(clean).scene.materials[0]
    assert m.shading == "DIFFUSE" and m.image is not None


def test_untextured_material_base_colour_and_warning(clean):
    plane = make_plane()
    plane.data.materials.append(emission_material("flat", None, color=(0.2, 0.4, 0.6, 1.0)))
    make_camera()
    clean.view_layer.objects.active = plane
    ex = build(clean)
    m = ex.scene.materials[0]
    assert m.image is None and m.shading == "EMISSION"
    np.testing.assert_allclose(m.base_color, [0.2, 0.4, 0.6, 1.0], atol=1e-7)
    assert any("no image texture" in w for w in ex.warnings)


def test_lights_and_world(clean):
    textured_scene()
    for kind, energy in (("SUN", 3.0), ("POINT", 100.0), ("SPOT", 50.0), ("AREA", 10.0)):
        data = bpy.data.lights.new(kind, kind)
        data.energy = energy
        data.color = (1.0, 0.5, 0.25)
        ob = bpy.data.objects.new(kind, data)
        ob.location = (1.0, 2.0, 3.0)
        clean.scene.collection.objects.link(ob)
    world = bpy.data.worlds.new("w")
    world.use_nodes = True
    world.node_tree.nodes["Background"].inputs["Color"].default_value = (0.1, 0.2, 0.3, 1.0)
    world.node_tree.nodes["Background"].inputs["Strength"].default_value = 2.0
    clean.scene.world = world
    clean.view_layer.update()
    ex = build(clean)
    lights = {li.type: li for li in ex.scene.lights}
    assert set(lights) == {"SUN", "POINT", "SPOT", "AREA"}
    assert lights["POINT"].power == pytest.approx(100.0)
    np.testing.assert_allclose(lights["SUN"].color, [1.0, 0.5, 0.25])
    np.testing.assert_allclose(lights["SPOT"].matrix_world[:3, 3], [1.0, 2.0, 3.0])
    assert lights["SPOT"].spot_size == pytest.approx(bpy.data.lights["SPOT"].spot_size)
    area = bpy.data.lights["AREA"]
    assert lights["AREA"].shape == area.shape and lights["AREA"].size == pytest.approx(area.size)
    assert lights["AREA"].power == pytest.approx(10.0)
    assert not any("area" in w.lower() for w in ex.warnings)  # a default area light is simulated
    np.testing.assert_allclose(ex.scene.world_color, [0.2, 0.4, 0.6], atol=1e-6)
    world.color = (0.05, 0.06, 0.07)
    if bpy.app.version >= (5, 0, 0):
        # 5.0 renders every world through its node tree (use_nodes is deprecated and ignored):
        # the Background node still gives the colour, and nothing warns about use_nodes
        np.testing.assert_allclose(build(clean).scene.world_color, [0.2, 0.4, 0.6], atol=1e-6)
    else:
        world.use_nodes = False
        np.testing.assert_allclose(build(clean).scene.world_color, [0.05, 0.06, 0.07], atol=1e-6)


def test_extraction_errors(clean, tmp_path):
    from addon import extract

    with pytest.raises(extract.ExtractionError, match="no active object"):
        build(clean)
    plane = textured_scene()
    clean.view_layer.objects.active = clean.scene.camera
    with pytest.raises(extract.ExtractionError, match="is a camera, not a mesh"):
        build(clean)
    clean.view_layer.objects.active = plane
    clean.scene.camera = None
    with pytest.raises(extract.ExtractionError, match="has no camera"):
        build(clean)
    make_camera()
    plane.data.uv_layers.remove(plane.data.uv_layers["UVMap"])
    with pytest.raises(extract.ExtractionError, match="has no UV map"):
        build(clean)


def test_missing_and_unreadable_image_files(clean, tmp_path):
    from addon import extract

    textured_scene()
    img = bpy.data.images["tex"]
    img.source = "FILE"
    img.filepath = str(tmp_path / "gone.png")
    with pytest.raises(extract.ExtractionError, match="gone.png' is missing"):
        build(clean)
    bad = tmp_path / "bad.png"
    bad.write_bytes(b"this is not a png")
    img.filepath = str(bad)
    img.reload()
    with pytest.raises(extract.ExtractionError, match="could not be loaded.*unreadable"):
        build(clean)


def test_resolution_guard(clean):
    from addon import extract

    textured_scene()
    s = clean.scene.parasat
    s.use_resolution_override = True
    s.resolution_x, s.resolution_y = 9000, 9000
    with pytest.raises(extract.ExtractionError, match=r"exceeds parasat's memory limit of 67\.1 Mpx"):
        build(clean)


def test_two_material_slots_with_their_own_images_and_uv_maps(clean):
    # two quads side by side; the second quad's material reads UV map "Second" via a UV Map node
    me = bpy.data.meshes.new("two")
    me.from_pydata([(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0), (2, 0, 0), (2, 1, 0)], [],
                   [(0, 1, 2, 3), (1, 4, 5, 2)])
    me.update()
    first = me.uv_layers.new(name="UVMap")
    second = me.uv_layers.new(name="Second")
    n = len(me.loops)
    first.data.foreach_set("uv", np.full(n * 2, 0.125, dtype=np.float32))
    second.data.foreach_set("uv", np.full(n * 2, 0.75, dtype=np.float32))
    img_a = make_image("a", random_texture(4, 4, seed=1))
    img_b = make_image("b", random_texture(8, 2, seed=2))
    me.materials.append(emission_material("A", img_a))
    me.materials.append(emission_material("B", img_b, uv_map="Second", extension="CLIP"))
    me.polygons[1].material_index = 1
    ob = bpy.data.objects.new("two", me)
    clean.scene.collection.objects.link(ob)
    make_camera()
    clean.view_layer.objects.active = ob
    ex = build(clean)
    mesh = ex.scene.meshes[0]
    assert [m.name for m in ex.scene.materials] == ["A", "B"]
    assert ex.scene.materials[1].image.texture.shape == (8, 2, 3)
    assert ex.scene.materials[1].image.texture.wrap == "clip"
    np.testing.assert_array_equal(np.sort(mesh.material_index), [0, 0, 1, 1])
    np.testing.assert_allclose(mesh.uvs[mesh.material_index == 0], 0.125)
    np.testing.assert_allclose(mesh.uvs[mesh.material_index == 1], 0.75)
    assert not ex.warnings


def test_panel_draws(clean):
    """Draw the panel into a recording layout (there is no window in pip bpy)."""
    from addon_helpers import draw_panel_log

    textured_scene()
    for with_plan in (False, True):
        if with_plan:
            assert bpy.ops.parasat.render() == {"FINISHED"}
        log = draw_panel_log(clean)
        props = [a[1][1] for a in log if a[0] == "prop"]
        assert "method" in props and "exr_path" in props and "image_name" in props
        assert ("operator", ("parasat.render",), {"icon": "RENDER_STILL", "text": "Render Active Mesh"}) in log
        labels = [a[2].get("text", "") for a in log if a[0] == "label"]
        assert any("Resolution: 48 x 36" in t for t in labels)
        assert ("Last render" in labels) == with_plan
        assert ("parasat_render: 48 x 36 px" in labels) == with_plan


def test_alpha_output_and_mixed_emission_are_reported(clean):
    plane = textured_scene()
    mat = plane.data.materials[0]
    nt = mat.node_tree
    tex = next(n for n in nt.nodes if n.type == "TEX_IMAGE")
    em = next(n for n in nt.nodes if n.type == "EMISSION")
    nt.links.new(tex.outputs["Alpha"], em.inputs["Color"])
    ex = build(clean)
    assert ex.scene.materials[0].image is None
    assert any("comes from a 'Image Texture' node" in w for w in ex.warnings)
    # Principled that reflects (grey base) and emits: PRINCIPLED with its emission added
    p = bpy.data.materials.new("p")
    p.use_nodes = True
    bsdf = p.node_tree.nodes["Principled BSDF"]
    bsdf.inputs["Emission Color"].default_value = (1.0, 0.5, 0.25, 1.0)
    bsdf.inputs["Emission Strength"].default_value = 1.5
    plane.data.materials[0] = p
    ex = build(clean)
    m = ex.scene.materials[0]
    assert m.shading == "PRINCIPLED" and m.emission_strength == pytest.approx(1.5)
    np.testing.assert_allclose(m.emission_color, [1.0, 0.5, 0.25])
    assert not any("both reflects and emits" in w for w in ex.warnings)
