"""Texture-space node chains (Mapping, per-texel colour nodes) against Cycles 4.5 (pip bpy).

* Every Mix blend mode and the Invert, Gamma, Bright/Contrast, Hue/Saturation/Value, RGB to
  BW and Color Ramp (four interpolations) nodes on an image, in the edge-free orthographic view (each pixel is one Closest
  texel, so a few Cycles samples are the converged value): parasat's per-texel chain
  equals Cycles' to float32 rounding.
* The issue's two setups (UV -> Mapping -> Image -> Emission; Image -> Mix Multiply by
  a tint, factor 0.6 -> Base Color / Emission), as whole perspective frames, edges
  included: parasat's RMSE against a 1024-sample Cycles reference is at or below a
  16-sample Cycles render's (figures printed with ``pytest -s``).
"""
import math

import numpy as np
import pytest

import bpy
from addon_helpers import (make_camera, make_image, make_plane, node_material, random_texture, render_cycles_exr,
                           setup_cycles_box_filter)
from test_fidelity_cycles import edge_free_view, parasat_render

BLENDS = ("MIX", "DARKEN", "MULTIPLY", "BURN", "LIGHTEN", "SCREEN", "DODGE", "ADD", "OVERLAY", "SOFT_LIGHT",
          "LINEAR_LIGHT", "DIFFERENCE", "EXCLUSION", "SUBTRACT", "DIVIDE", "HUE", "SATURATION", "COLOR", "VALUE")


def chain_material(image, build_chain, interpolation="Closest"):
    """Image Texture -> (nodes from *build_chain*) -> Emission; ``build_chain(nt, colour_socket)``
    returns the socket that feeds the Emission colour."""
    mat, nt, out = node_material("chain")
    tex = nt.nodes.new("ShaderNodeTexImage")
    tex.image = image
    tex.interpolation = interpolation
    em = nt.nodes.new("ShaderNodeEmission")
    nt.links.new(build_chain(nt, tex.outputs["Color"], tex), em.inputs["Color"])
    nt.links.new(em.outputs["Emission"], out.inputs["Surface"])
    return mat


def mix_node(nt, blend, colour, image_on_a=True, factor=0.7, clamp=False):
    mix = nt.nodes.new("ShaderNodeMix")
    mix.data_type = "RGBA"
    mix.blend_type = blend
    mix.clamp_result = clamp
    sockets = {s.identifier: s for s in mix.inputs}
    sockets["Factor_Float"].default_value = factor
    const = sockets["B_Color"] if image_on_a else sockets["A_Color"]
    const.default_value = colour
    return mix, sockets["A_Color"] if image_on_a else sockets["B_Color"], mix.outputs[2]


def _node_chain(kind):
    def build(nt, colour, tex):
        if kind.startswith("mix-"):
            _, blend, side = kind.split("-")
            node, into, result = mix_node(nt, blend, (0.2, 0.55, 0.9, 1.0), image_on_a=side == "a")
            nt.links.new(colour, into)
            return result
        if kind.startswith("ramp-"):
            ramp = nt.nodes.new("ShaderNodeValToRGB")
            cr = ramp.color_ramp
            cr.interpolation = kind.split("-")[1].upper()
            cr.elements[0].position, cr.elements[0].color = 0.1, (0.9, 0.2, 0.1, 1.0)
            cr.elements[1].position, cr.elements[1].color = 0.8, (0.1, 0.3, 1.0, 1.0)
            mid = cr.elements.new(0.45)
            mid.color = (0.2, 1.0, 0.3, 1.0)
            nt.links.new(colour, ramp.inputs["Fac"])
            return ramp.outputs["Color"]
        if kind == "bw":
            bw = nt.nodes.new("ShaderNodeRGBToBW")
            nt.links.new(colour, bw.inputs[0])
            return bw.outputs[0]
        node = nt.nodes.new({"invert": "ShaderNodeInvert", "gamma": "ShaderNodeGamma",
                             "bright": "ShaderNodeBrightContrast", "hsv": "ShaderNodeHueSaturation"}[kind])
        if kind == "invert":
            node.inputs["Fac"].default_value = 0.8
        elif kind == "gamma":
            node.inputs["Gamma"].default_value = 2.2
        elif kind == "bright":
            node.inputs["Bright"].default_value, node.inputs["Contrast"].default_value = 0.1, 0.4
        else:
            for name, value in (("Hue", 0.3), ("Saturation", 1.4), ("Value", 0.8), ("Fac", 0.9)):
                node.inputs[name].default_value = value
        nt.links.new(colour, node.inputs["Color"])
        return node.outputs[0]

    return build


CHAINS = [f"mix-{b}-a" for b in BLENDS] + ["mix-MULTIPLY-b", "mix-DIVIDE-b", "mix-HUE-b", "invert", "gamma",
                                              "bright", "hsv", "bw", "ramp-linear", "ramp-constant", "ramp-ease",
                                              "ramp-b_spline"]


@pytest.mark.parametrize("kind", CHAINS)
def test_per_texel_chain_matches_cycles(addon_module, tmp_path, kind):
    texels = random_texture(4, 4, seed=11, levels=255)
    texels[0, 0, :3] = 0.0  # black and white texels: the blend modes' special cases
    texels[1, 1, :3] = 1.0
    texels[2, 2, :3] = (0.5, 0.5, 0.5)
    edge_free_view(texels, lambda px: chain_material(make_image("t", px, colorspace="Non-Color"), _node_chain(kind)))
    ours, ex = parasat_render()
    assert not [w for w in ex.warnings if "does not evaluate" in w or "not simulate" in w], ex.warnings
    cycles = render_cycles_exr(tmp_path / "c.exr", 4)
    inner = cycles[..., 3] > 0.999
    err = np.abs(ours[..., :3] - cycles[..., :3])[inner].max()
    print(f"{kind}: max |parasat - Cycles| = {err:.2e}")
    assert err < 1e-5


def whole_image_errors(tmp_path, ours):
    """RMSE of *ours* and of a 16-sample Cycles render against a 1024-sample Cycles reference of
    the current scene (whole image, edges included), and the RMSE function itself."""
    reference = render_cycles_exr(tmp_path / "ref.exr", 1024)
    cycles16 = render_cycles_exr(tmp_path / "c16.exr", 16, seed=3)

    def rmse(a):
        return float(np.sqrt(np.mean((a - reference) ** 2)))

    return rmse(ours), rmse(cycles16), rmse


def _perspective_scene(setup):
    bpy.ops.wm.read_homefile(use_factory_startup=True, use_empty=True)
    scene = bpy.context.scene
    scene.render.resolution_x, scene.render.resolution_y = 64, 48
    scene.render.resolution_percentage = 100
    plane = make_plane(size=2.0, uv_scale=1.0)
    img = make_image("photo", random_texture(64, 64, seed=5, levels=255))  # 8-bit sRGB

    def build(nt, colour, tex):
        if setup == "mapping":
            uv = nt.nodes.new("ShaderNodeTexCoord")
            mapping = nt.nodes.new("ShaderNodeMapping")
            mapping.vector_type = "POINT"
            mapping.inputs["Location"].default_value = (0.13, -0.21, 0.0)
            mapping.inputs["Rotation"].default_value = (0.0, 0.0, math.radians(23.0))
            mapping.inputs["Scale"].default_value = (2.5, 1.7, 1.0)
            nt.links.new(uv.outputs["UV"], mapping.inputs["Vector"])
            nt.links.new(mapping.outputs["Vector"], tex.inputs["Vector"])
            return colour
        _, into, result = mix_node(nt, "MULTIPLY", (1.0, 0.45, 0.2, 1.0), factor=0.6)
        nt.links.new(colour, into)
        return result

    plane.data.materials.append(chain_material(img, build))
    make_camera(location=(0.3, -2.6, 1.4), rotation=(math.radians(62.0), 0.0, math.radians(6.0)), lens=30.0)
    bpy.context.view_layer.objects.active = plane
    setup_cycles_box_filter(scene)  # transparent film, as both renders see it


@pytest.mark.parametrize("setup", ["mapping", "tint"])
def test_node_setup_whole_image_at_or_below_cycles_16_spp(addon_module, tmp_path, setup):
    _perspective_scene(setup)
    ours, ex = parasat_render()
    assert not [w for w in ex.warnings if "does not evaluate" in w], ex.warnings
    image = ex.scene.materials[0].image
    assert (image.uv_transform is not None) == (setup == "mapping")
    assert bool(image.color_ops) == (setup == "tint")
    ours_err, cycles_err, _ = whole_image_errors(tmp_path, ours)
    print(f"{setup}: whole-image RMSE against Cycles 1024 spp: parasat {ours_err:.4f}, Cycles 16 spp {cycles_err:.4f}")
    assert ours_err <= cycles_err


def test_a_mix_of_two_images_on_different_uv_maps_is_reported_not_guessed(addon_module):
    # a Mix of two images is read (tests/addon/test_two_images_cycles.py) when both read the
    # material's UV map; parasat's triangles carry one UV map per material
    def build(nt, colour, tex):
        other = nt.nodes.new("ShaderNodeTexImage")
        other.image = tex.image
        uv = nt.nodes.new("ShaderNodeUVMap")
        uv.uv_map = "second"
        nt.links.new(uv.outputs["UV"], other.inputs["Vector"])
        mix, into, result = mix_node(nt, "MULTIPLY", (1, 1, 1, 1))
        nt.links.new(colour, into)
        nt.links.new(other.outputs["Color"], {s.identifier: s for s in mix.inputs}["B_Color"])
        return result

    plane = edge_free_view(random_texture(4, 4, seed=1), lambda px: chain_material(make_image("t", px), build))
    plane.data.uv_layers.new(name="second")
    _, ex = parasat_render()
    assert ex.scene.materials[0].image is None
    assert any("combines images on different UV maps" in w and "'second'" in w for w in ex.warnings), ex.warnings


def _vertex_colour_scene(shader, domain):
    bpy.ops.wm.read_homefile(use_factory_startup=True, use_empty=True)
    scene = bpy.context.scene
    scene.render.resolution_x, scene.render.resolution_y = 64, 48
    scene.render.resolution_percentage = 100
    bpy.ops.mesh.primitive_grid_add(x_subdivisions=6, y_subdivisions=5, size=2.0)
    grid = bpy.context.active_object
    me = grid.data
    layer = me.color_attributes.new("paint", "FLOAT_COLOR", domain)
    n = len(layer.data)
    colours = np.random.default_rng(2).random((n, 4)).astype(np.float32)
    colours[:, 3] = 1.0
    layer.data.foreach_set("color", colours.ravel())
    mat, nt, out = node_material("painted")
    attr = nt.nodes.new("ShaderNodeVertexColor")
    attr.layer_name = "paint"
    if shader == "emission":
        em = nt.nodes.new("ShaderNodeEmission")
        nt.links.new(attr.outputs["Color"], em.inputs["Color"])
        nt.links.new(em.outputs[0], out.inputs["Surface"])
    else:
        bsdf = nt.nodes.new("ShaderNodeBsdfPrincipled")
        nt.links.new(attr.outputs["Color"], bsdf.inputs["Base Color"])
        nt.links.new(bsdf.outputs[0], out.inputs["Surface"])
        sun = bpy.data.objects.new("Sun", bpy.data.lights.new("Sun", "SUN"))
        sun.data.energy = 3.0
        sun.rotation_euler = (math.radians(30.0), math.radians(20.0), 0.0)
        scene.collection.objects.link(sun)
    me.materials.append(mat)
    make_camera(location=(0.3, -2.6, 1.4), rotation=(math.radians(62.0), 0.0, math.radians(6.0)), lens=30.0)
    bpy.context.view_layer.objects.active = grid
    setup_cycles_box_filter(scene)


@pytest.mark.parametrize("shader,domain", [("emission", "CORNER"), ("principled", "POINT")])
def test_colour_attribute_whole_image_at_or_below_cycles_16_spp(addon_module, tmp_path, shader, domain):
    _vertex_colour_scene(shader, domain)
    ours, ex = parasat_render()
    assert not [w for w in ex.warnings if "does not evaluate" in w or "not simulate" in w or "base colour" in w], \
        ex.warnings
    assert ex.scene.materials[0].color_attribute and ex.scene.meshes[0].colors is not None
    ours_err, cycles_err, _ = whole_image_errors(tmp_path, ours)
    print(f"colour attribute ({shader}, {domain}): whole-image RMSE against Cycles 1024 spp: parasat "
          f"{ours_err:.4f}, Cycles 16 spp {cycles_err:.4f}")
    assert ours_err <= cycles_err


def test_a_missing_colour_attribute_is_a_clear_error(addon_module):
    _vertex_colour_scene("emission", "CORNER")
    me = bpy.context.view_layer.objects.active.data
    me.color_attributes.remove(me.color_attributes["paint"])
    from addon import extract

    with pytest.raises(extract.ExtractionError, match="colour attribute 'paint'"):
        extract.build_scene(bpy.context, bpy.context.scene.parasat)


def _photo_plane(material_name, photo_size):
    """An empty 64 x 48 scene with a plane (UV 0..1) and a material whose first node is a Closest
    Image Texture of a random 8-bit photo: ``(scene, plane, material, node tree, output, photo node)``."""
    bpy.ops.wm.read_homefile(use_factory_startup=True, use_empty=True)
    scene = bpy.context.scene
    scene.render.resolution_x, scene.render.resolution_y = 64, 48
    scene.render.resolution_percentage = 100
    plane = make_plane(size=2.0, uv_scale=1.0)
    mat, nt, out = node_material(material_name)
    colour = nt.nodes.new("ShaderNodeTexImage")
    colour.image = make_image("photo", random_texture(photo_size, photo_size, seed=5, levels=255))
    colour.interpolation = "Closest"
    return scene, plane, mat, nt, out, colour


def _sun_and_camera(scene, active, sun_rotation_deg):
    """A sun (3 W/m^2, XYZ Euler *sun_rotation_deg*), the tests' perspective camera, *active* as the
    active object and Cycles' box-filter settings (transparent film, as both renders see it)."""
    sun = bpy.data.objects.new("Sun", bpy.data.lights.new("Sun", "SUN"))
    sun.data.energy = 3.0
    sun.rotation_euler = tuple(math.radians(a) for a in sun_rotation_deg)
    scene.collection.objects.link(sun)
    make_camera(location=(0.3, -2.6, 1.4), rotation=(math.radians(62.0), 0.0, math.radians(6.0)), lens=30.0)
    bpy.context.view_layer.objects.active = active
    setup_cycles_box_filter(scene)


def _pbr_scene(packed):
    """A sunlit Principled plane: Base Color from a photo, Roughness (and, *packed*, Metallic) from a
    second Non-Color image (packed: an ORM-style map through Separate Color, G roughness, B metallic)."""
    scene, plane, mat, nt, out, colour = _photo_plane("pbr", 16)
    maps = random_texture(8, 8, seed=9, levels=255)
    # roughness 0.4 .. 0.95 (0.65 .. 0.95 in the packed map's G, with metallic 0 .. 1 in B): highlights
    # wider than a pixel, where one shading point per pixel matches Cycles' pixel average. A sharp sun
    # highlight does not, maps or not: constant roughness 0.2 gives 0.021 against Cycles' 0.014 at 16
    # spp, and the packed map with metal texels at roughness 0.55 .. 0.95 0.020 against 0.012.
    maps[..., :3] = 0.4 + 0.55 * maps[..., :3]
    if packed:
        maps[..., 1] = 0.65 + 0.3 * random_texture(8, 8, seed=10, levels=255)[..., 1]
    data = nt.nodes.new("ShaderNodeTexImage")
    data.image = make_image("orm", maps, colorspace="Non-Color")
    data.interpolation = "Closest"
    bsdf = nt.nodes.new("ShaderNodeBsdfPrincipled")
    nt.links.new(colour.outputs["Color"], bsdf.inputs["Base Color"])
    if packed:
        sep = nt.nodes.new("ShaderNodeSeparateColor")
        nt.links.new(data.outputs["Color"], sep.inputs[0])
        nt.links.new(sep.outputs["Green"], bsdf.inputs["Roughness"])
        nt.links.new(sep.outputs["Blue"], bsdf.inputs["Metallic"])
    else:
        nt.links.new(data.outputs["Color"], bsdf.inputs["Roughness"])
    nt.links.new(bsdf.outputs[0], out.inputs["Surface"])
    plane.data.materials.append(mat)
    _sun_and_camera(scene, plane, (-55.0, 0.0, 10.0))  # towards the camera: highlights


def _float_nodes_into_roughness():
    """Insert Math (multiply 0.9), Map Range (0.1 .. 0.9 -> 0.35 .. 1, clamped) and Clamp between the
    image and the Roughness of the PBR scene."""
    nt = bpy.data.materials["pbr"].node_tree
    bsdf = next(n for n in nt.nodes if n.type == "BSDF_PRINCIPLED")
    source = bsdf.inputs["Roughness"].links[0].from_socket
    math_node = nt.nodes.new("ShaderNodeMath")
    math_node.operation = "MULTIPLY"
    math_node.inputs[1].default_value = 0.9
    remap = nt.nodes.new("ShaderNodeMapRange")
    for name, value in (("From Min", 0.1), ("From Max", 0.9), ("To Min", 0.35), ("To Max", 1.0)):
        remap.inputs[name].default_value = value
    remap.clamp = True
    clamp = nt.nodes.new("ShaderNodeClamp")
    clamp.inputs["Min"].default_value, clamp.inputs["Max"].default_value = 0.4, 0.97
    nt.links.new(source, math_node.inputs[0])
    nt.links.new(math_node.outputs[0], remap.inputs["Value"])
    nt.links.new(remap.outputs["Result"], clamp.inputs["Value"])
    nt.links.new(clamp.outputs["Result"], bsdf.inputs["Roughness"])


@pytest.mark.parametrize("packed,float_nodes", [(False, False), (True, False), (False, True)],
                         ids=["roughness-map", "packed-roughness-metallic", "roughness-through-float-nodes"])
def test_parameter_maps_whole_image_at_or_below_cycles_16_spp(addon_module, tmp_path, packed, float_nodes):
    _pbr_scene(packed)
    if float_nodes:
        _float_nodes_into_roughness()
    ours, ex = parasat_render()
    assert not [w for w in ex.warnings if "Roughness" in w or "Metallic" in w or "does not evaluate" in w], ex.warnings
    maps = ex.scene.materials[0].parameter_images
    assert sorted(maps) == (["metallic", "roughness"] if packed else ["roughness"])
    if float_nodes:
        assert [op.kind for op in maps["roughness"].color_ops] == ["RGB_TO_BW", "MATH", "MAP_RANGE", "CLAMP"]
    ours_err, cycles_err, _ = whole_image_errors(tmp_path, ours)
    print(f"{'packed' if packed else 'roughness'} maps: whole-image RMSE against Cycles 1024 spp: parasat "
          f"{ours_err:.4f}, Cycles 16 spp {cycles_err:.4f}")
    # metal texels: parasat's metal lobe has a residual against Cycles that constant metals show too
    # (this scene, metallic 1: roughness 0.8 0.0108 against Cycles' 0.0103 at 16 spp, 0.95 0.0086 against
    # 0.0068); the packed map is held to Cycles 16 spp plus that residual's bound
    assert ours_err <= cycles_err + (METAL_RESIDUAL if packed else 0.0)


#: Bound on parasat's metal-lobe residual above Cycles at 16 spp in the PBR scene (measured up to 0.0018).
METAL_RESIDUAL = 0.005


def _normal_map_texels(size=32):
    """A tangent-space normal map of bumps (linear colours (n + 1) / 2 of unit normals)."""
    u, v = np.meshgrid((np.arange(size) + 0.5) / size, (np.arange(size) + 0.5) / size)
    du = 0.6 * np.cos(2 * np.pi * 2 * u) * np.sin(2 * np.pi * v)
    dv = 0.6 * np.sin(2 * np.pi * 2 * u) * np.cos(2 * np.pi * v)
    n = np.stack([-du, -dv, np.ones_like(du)], axis=-1)
    n /= np.linalg.norm(n, axis=-1, keepdims=True)
    texels = np.ones((size, size, 4), dtype=np.float32)
    texels[..., :3] = (n + 1.0) / 2.0
    return texels


def _normal_map_scene(shader, strength):
    scene, plane, mat, nt, out, colour = _photo_plane("bumpy", 8)
    ntex = nt.nodes.new("ShaderNodeTexImage")
    ntex.image = make_image("normals", _normal_map_texels(), float_buffer=True, colorspace="Non-Color")
    ntex.interpolation = "Linear"
    nmap = nt.nodes.new("ShaderNodeNormalMap")
    nmap.inputs["Strength"].default_value = strength
    nt.links.new(ntex.outputs["Color"], nmap.inputs["Color"])
    bsdf = nt.nodes.new("ShaderNodeBsdfPrincipled" if shader == "principled" else "ShaderNodeBsdfDiffuse")
    if shader == "principled":
        bsdf.inputs["Roughness"].default_value = 0.7
    else:
        bsdf.inputs["Roughness"].default_value = 0.0
    nt.links.new(colour.outputs["Color"], bsdf.inputs[0])
    nt.links.new(nmap.outputs["Normal"], bsdf.inputs["Normal"])
    nt.links.new(bsdf.outputs[0], out.inputs["Surface"])
    plane.data.materials.append(mat)
    _sun_and_camera(scene, plane, (70.0, 0.0, 30.0))  # low sun: the bumps show


def _tile_the_normal_map(tiles):
    """A Mapping (scale *tiles*) before the normal map's image: minified bumps, its own UV transform."""
    nt = bpy.data.materials["bumpy"].node_tree
    tex = next(n for n in nt.nodes if n.type == "TEX_IMAGE" and n.image.name == "normals")
    coord, mapping = nt.nodes.new("ShaderNodeTexCoord"), nt.nodes.new("ShaderNodeMapping")
    mapping.inputs["Scale"].default_value = (tiles, tiles, 1.0)
    nt.links.new(coord.outputs["UV"], mapping.inputs["Vector"])
    nt.links.new(mapping.outputs["Vector"], tex.inputs["Vector"])


@pytest.mark.parametrize("shader,strength,tiles", [("diffuse", 1.0, None), ("principled", 0.7, None),
                                                   ("principled", 1.0, 12)],
                         ids=["diffuse", "principled", "principled-minified"])
def test_normal_map_whole_image_at_or_below_cycles_16_spp(addon_module, tmp_path, shader, strength, tiles):
    _normal_map_scene(shader, strength)
    if tiles:  # 12 x 12 periods of bumps: minified, the footprint's mean normal (no LEAN widening)
        _tile_the_normal_map(tiles)
    ours, ex = parasat_render()
    assert not [w for w in ex.warnings if "Normal" in w or "does not evaluate" in w], ex.warnings
    material = ex.scene.materials[0]
    assert material.normal_map is not None and material.normal_strength == pytest.approx(strength)
    assert ex.scene.meshes[0].tangents is not None
    ours_err, cycles_err, rmse = whole_image_errors(tmp_path, ours)
    from parasat.render import render

    material.normal_map = None  # the same render without the bumps: visibly wrong
    flat_err = rmse(render(ex.scene, "msat").image.astype(np.float64))
    print(f"normal map ({shader}, strength {strength}): whole-image RMSE against Cycles 1024 spp: parasat "
          f"{ours_err:.4f}, Cycles 16 spp {cycles_err:.4f}, parasat without the map {flat_err:.4f}")
    assert ours_err <= cycles_err < flat_err


def test_a_normal_map_on_n_gons_is_reported_and_the_render_goes_on(addon_module):
    _normal_map_scene("diffuse", 1.0)
    bpy.ops.mesh.primitive_circle_add(vertices=8, fill_type="NGON", radius=0.8)
    circle = bpy.context.active_object
    circle.data.uv_layers.new(name="UVMap")
    circle.data.materials.append(bpy.data.materials["bumpy"])
    bpy.context.view_layer.objects.active = circle
    ours, ex = parasat_render()
    assert any("tangents its normal map needs" in w and "Triangulate" in w for w in ex.warnings), ex.warnings
    assert ex.scene.materials[0].normal_map is None and np.isfinite(ours).all()
