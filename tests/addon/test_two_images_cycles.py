"""Colours combining two Image Texture nodes (issue 23) against Cycles 4.5 (pip bpy).

* Per formula, edge-free: two 16 x 16 float images on the orthographic view where every pixel
  is one Closest texel of each, so any combination (Multiply, Overlay, a factor from the
  second image, a Combine Color of their channels, Vector Math, Math) is exact per pixel and
  parasat must equal Cycles to float32 rounding.
* Whole frames, edges included: the perspective 64 x 48 plane of test_nodes_cycles with two
  8-bit photos, one of them under its own Mapping. A Mix with a constant factor is affine in
  the two colours, so parasat filters each photo over its own footprint and mixes the
  averages (exact); a Multiply is not, and is combined on 4 x 4 parts of each footprint. Both
  must be at or below Cycles at 16 spp against Cycles at 1024 spp.
"""
import math

import numpy as np
import pytest

from addon_helpers import make_image, random_texture, render_cycles_exr
from test_fidelity_cycles import edge_free_view, parasat_render
from test_nodes_cycles import chain_material


def _second_image(nt, image, interpolation="Closest", mapping=None):
    """A second Image Texture node of *image*, optionally behind a POINT Mapping (location, rotation z, scale)."""
    tex = nt.nodes.new("ShaderNodeTexImage")
    tex.image = image
    tex.interpolation = interpolation
    if mapping is not None:
        location, angle, scale = mapping
        uv = nt.nodes.new("ShaderNodeTexCoord")
        node = nt.nodes.new("ShaderNodeMapping")
        node.vector_type = "POINT"
        node.inputs["Location"].default_value = location
        node.inputs["Rotation"].default_value = (0.0, 0.0, angle)
        node.inputs["Scale"].default_value = scale
        nt.links.new(uv.outputs["UV"], node.inputs["Vector"])
        nt.links.new(node.outputs["Vector"], tex.inputs["Vector"])
    return tex


def _mix(nt, blend, factor, a, b, legacy=False):
    if legacy:
        mix = nt.nodes.new("ShaderNodeMixRGB")
        mix.blend_type = blend
        mix.inputs["Fac"].default_value = factor
        nt.links.new(a, mix.inputs["Color1"])
        nt.links.new(b, mix.inputs["Color2"])
        return mix.outputs["Color"], mix.inputs["Fac"]
    mix = nt.nodes.new("ShaderNodeMix")
    mix.data_type = "RGBA"
    mix.blend_type = blend
    sockets = {s.identifier: s for s in mix.inputs}
    sockets["Factor_Float"].default_value = factor
    nt.links.new(a, sockets["A_Color"])
    nt.links.new(b, sockets["B_Color"])
    return mix.outputs[2], sockets["Factor_Float"]


def _combination(kind, second, mapping=None, interpolation="Closest"):
    """A chain builder: the first image and the image *second()* makes combined by *kind*."""
    def build(nt, colour, tex):
        other = _second_image(nt, second(), interpolation, mapping).outputs["Color"]
        if kind in ("MIX", "MULTIPLY", "OVERLAY", "SCREEN", "DIFFERENCE", "LINEAR_LIGHT"):
            return _mix(nt, kind, 0.4 if kind == "MIX" else 0.8, colour, other)[0]
        if kind == "legacy-multiply":
            return _mix(nt, "MULTIPLY", 0.9, colour, other, legacy=True)[0]
        if kind == "factor":  # the second image's luminance is the factor between the first and a tint
            out, fac = _mix(nt, "MIX", 0.5, colour, colour)
            mix = out.node
            sockets = {s.identifier: s for s in mix.inputs}
            nt.links.remove(sockets["B_Color"].links[0])
            sockets["B_Color"].default_value = (0.9, 0.3, 0.1, 1.0)
            nt.links.new(other, fac)
            return out
        if kind == "gamma-after":  # a non-linear node after an affine Mix
            out, _ = _mix(nt, "ADD", 0.5, colour, other)
            gamma = nt.nodes.new("ShaderNodeGamma")
            gamma.inputs["Gamma"].default_value = 1.8
            nt.links.new(out, gamma.inputs["Color"])
            return gamma.outputs["Color"]
        if kind == "combine":  # R of the first, G of the second, B their product (Math)
            sep1, sep2 = nt.nodes.new("ShaderNodeSeparateColor"), nt.nodes.new("ShaderNodeSeparateColor")
            nt.links.new(colour, sep1.inputs[0])
            nt.links.new(other, sep2.inputs[0])
            comb = nt.nodes.new("ShaderNodeCombineColor")
            math_node = nt.nodes.new("ShaderNodeMath")
            math_node.operation = "MULTIPLY"
            nt.links.new(sep1.outputs[2], math_node.inputs[0])
            nt.links.new(sep2.outputs[2], math_node.inputs[1])
            nt.links.new(sep1.outputs[0], comb.inputs[0])
            nt.links.new(sep2.outputs[1], comb.inputs[1])
            nt.links.new(math_node.outputs[0], comb.inputs[2])
            return comb.outputs[0]
        vmath = nt.nodes.new("ShaderNodeVectorMath")  # "vector-subtract"
        vmath.operation = "SUBTRACT"
        nt.links.new(colour, vmath.inputs[0])
        nt.links.new(other, vmath.inputs[1])
        return vmath.outputs["Vector"]

    return build


def _no_node_warnings(ex):
    bad = [w for w in ex.warnings if "does not evaluate" in w or "not simulate" in w or "combining" in w
           or "UV map" in w]
    assert not bad, bad


KINDS = ["MIX", "MULTIPLY", "OVERLAY", "SCREEN", "DIFFERENCE", "LINEAR_LIGHT", "legacy-multiply", "factor",
         "gamma-after", "combine", "vector-subtract"]


@pytest.mark.parametrize("kind", KINDS)
def test_two_images_combined_per_texel_match_cycles(addon_module, tmp_path, kind):
    import bpy

    if kind == "legacy-multiply" and bpy.app.version >= (5, 0):
        pytest.skip("Blender 5.0 has no MixRGB node")
    rng = np.random.default_rng(11)
    first = np.ones((16, 16, 4), dtype=np.float32)
    first[..., :3] = rng.uniform(-0.2, 1.3, (16, 16, 3))
    second = np.ones((16, 16, 4), dtype=np.float32)
    second[..., :3] = rng.uniform(0.0, 1.0, (16, 16, 3))
    edge_free_view(first, lambda px: chain_material(
        make_image("first", px, float_buffer=True, colorspace="Non-Color"),
        _combination(kind, lambda: make_image("second", second, float_buffer=True, colorspace="Non-Color"))))
    ours, ex = parasat_render()
    _no_node_warnings(ex)
    assert ex.scene.materials[0].image.combination is not None
    cycles = render_cycles_exr(tmp_path / "c.exr", 4)
    inner = cycles[..., 3] > 0.999
    err = float(np.abs(ours[..., :3] - cycles[..., :3])[inner].max())
    print(f"two images, {kind}: max |parasat - Cycles| = {err:.2e}")
    assert err < 2e-5


def _two_photos(kind, interpolation="Closest"):
    """The perspective 64 x 48 plane with photo 1 and photo 2 (the second under a Mapping) combined by *kind*."""
    import bpy
    from addon_helpers import make_camera, make_plane, setup_cycles_box_filter

    bpy.ops.wm.read_homefile(use_factory_startup=True, use_empty=True)
    scene = bpy.context.scene
    scene.render.resolution_x, scene.render.resolution_y = 64, 48
    scene.render.resolution_percentage = 100
    plane = make_plane(size=2.0, uv_scale=1.0)
    photo1 = make_image("photo1", random_texture(64, 64, seed=5, levels=255))
    photo2 = make_image("photo2", random_texture(48, 48, seed=9, levels=255))
    mapping = ((0.13, -0.21, 0.0), math.radians(23.0), (1.6, 1.3, 1.0))
    plane.data.materials.append(chain_material(photo1, _combination(kind, lambda: photo2, mapping, interpolation),
                                               interpolation=interpolation))
    make_camera(location=(0.3, -2.6, 1.4), rotation=(math.radians(62.0), 0.0, math.radians(6.0)), lens=30.0)
    bpy.context.view_layer.objects.active = plane
    setup_cycles_box_filter(scene)


@pytest.mark.parametrize("kind", ["MIX", "MULTIPLY"])
def test_two_photos_whole_image_at_or_below_cycles_16_spp(addon_module, tmp_path, kind):
    from test_nodes_cycles import whole_image_errors

    _two_photos(kind)
    ours, ex = parasat_render()
    _no_node_warnings(ex)
    comb = ex.scene.materials[0].image.combination
    assert comb is not None and comb.exact == (kind == "MIX")
    assert comb.layers[0].uv_transform is not None  # the second photo's own Mapping
    ours_err, cycles_err, _ = whole_image_errors(tmp_path, ours)
    print(f"two photos, {kind}: whole-image RMSE against Cycles 1024 spp: parasat {ours_err:.4f}, "
          f"Cycles 16 spp {cycles_err:.4f}")
    assert ours_err <= cycles_err


def _emission_of_two_images(tiles):
    """A sunlit Principled plane: Base Color a photo, Emission Color the Multiply of two 8-bit
    images (the second under a Mapping of scale *tiles*), Emission Strength 1.2."""
    from addon_helpers import make_image, random_texture
    from test_nodes_cycles import _photo_plane, _sun_and_camera

    scene, plane, mat, nt, out, colour = _photo_plane("glow", 16)
    glow = nt.nodes.new("ShaderNodeTexImage")
    glow.image = make_image("glow", random_texture(8, 8, seed=12, levels=255))
    glow.interpolation = "Closest"
    dirt = _second_image(nt, make_image("dirt", random_texture(8, 8, seed=13, levels=255)),
                         mapping=((0.1, 0.05, 0.0), math.radians(15.0), (tiles, tiles, 1.0)))
    product, _ = _mix(nt, "MULTIPLY", 1.0, glow.outputs["Color"], dirt.outputs["Color"])
    bsdf = nt.nodes.new("ShaderNodeBsdfPrincipled")
    bsdf.inputs["Roughness"].default_value = 0.6
    nt.links.new(colour.outputs["Color"], bsdf.inputs["Base Color"])
    nt.links.new(product, bsdf.inputs["Emission Color"])
    bsdf.inputs["Emission Strength"].default_value = 1.2
    nt.links.new(bsdf.outputs[0], out.inputs["Surface"])
    plane.data.materials.append(mat)
    _sun_and_camera(scene, plane, (-40.0, 0.0, 20.0))


@pytest.mark.parametrize("tiles", [1.3, 5.0], ids=["magnified", "minified"])
def test_emission_colour_of_two_images_whole_image_at_or_below_cycles_16_spp(addon_module, tmp_path, tiles):
    from parasat.render import render
    from test_nodes_cycles import whole_image_errors

    _emission_of_two_images(tiles)
    ours, ex = parasat_render()
    _no_node_warnings(ex)
    assert not [w for w in ex.warnings if "Emission" in w], ex.warnings
    material = ex.scene.materials[0]
    emission = material.parameter_images["emission"]
    assert emission.combination is not None and not emission.combination.exact
    ours_err, cycles_err, rmse = whole_image_errors(tmp_path, ours)
    emission.combination = None  # the first image alone: visibly wrong
    without = rmse(render(ex.scene, "msat").image.astype(np.float64))
    print(f"emission = Multiply of two images ({tiles} tiles): whole-image RMSE against Cycles 1024 spp: "
          f"parasat {ours_err:.4f}, Cycles 16 spp {cycles_err:.4f}, the first image alone {without:.4f}")
    assert ours_err <= cycles_err < without


def _roughness_of_two_images(kind):
    """The sunlit PBR plane of test_nodes_cycles with its Roughness from two Non-Color 8 x 8 maps (the
    second under a Mapping, 3 x 3 tiles): a Math Multiply of their R and G channels (values 0.6 .. 1
    each: roughness 0.36 .. 1, not affine) or a float Mix (factor 0.3) of the two (affine)."""
    from addon_helpers import make_image, random_texture
    from test_nodes_cycles import _photo_plane, _sun_and_camera

    scene, plane, mat, nt, out, colour = _photo_plane("pbr2", 16)
    maps = []
    for seed in (9, 10):
        px = random_texture(8, 8, seed=seed, levels=255)
        px[..., :3] = 0.6 + 0.4 * px[..., :3]
        maps.append(make_image(f"rough{seed}", px, colorspace="Non-Color"))
    first = nt.nodes.new("ShaderNodeTexImage")
    first.image, first.interpolation = maps[0], "Closest"
    second = _second_image(nt, maps[1], mapping=((0.05, 0.1, 0.0), math.radians(10.0), (3.0, 3.0, 1.0)))
    sep1, sep2 = nt.nodes.new("ShaderNodeSeparateColor"), nt.nodes.new("ShaderNodeSeparateColor")
    nt.links.new(first.outputs["Color"], sep1.inputs[0])
    nt.links.new(second.outputs["Color"], sep2.inputs[0])
    if kind == "multiply":
        node = nt.nodes.new("ShaderNodeMath")
        node.operation = "MULTIPLY"
        nt.links.new(sep1.outputs[0], node.inputs[0])
        nt.links.new(sep2.outputs[1], node.inputs[1])
        result = node.outputs[0]
    else:
        node = nt.nodes.new("ShaderNodeMix")
        node.data_type = "FLOAT"
        sockets = {s.identifier: s for s in node.inputs}
        sockets["Factor_Float"].default_value = 0.3
        nt.links.new(sep1.outputs[0], sockets["A_Float"])
        nt.links.new(sep2.outputs[1], sockets["B_Float"])
        result = node.outputs[0]
    bsdf = nt.nodes.new("ShaderNodeBsdfPrincipled")
    nt.links.new(colour.outputs["Color"], bsdf.inputs["Base Color"])
    nt.links.new(result, bsdf.inputs["Roughness"])
    nt.links.new(bsdf.outputs[0], out.inputs["Surface"])
    plane.data.materials.append(mat)
    _sun_and_camera(scene, plane, (-55.0, 0.0, 10.0))  # towards the camera: highlights


@pytest.mark.parametrize("kind", ["multiply", "mix"])
def test_roughness_of_two_images_whole_image_at_or_below_cycles_16_spp(addon_module, tmp_path, kind):
    from parasat.render import render
    from test_nodes_cycles import whole_image_errors

    _roughness_of_two_images(kind)
    ours, ex = parasat_render()
    _no_node_warnings(ex)
    assert not [w for w in ex.warnings if "Roughness" in w], ex.warnings
    roughness = ex.scene.materials[0].parameter_images["roughness"]
    assert roughness.combination is not None and roughness.combination.exact == (kind == "mix")
    ours_err, cycles_err, rmse = whole_image_errors(tmp_path, ours)
    roughness.combination = None  # the first map alone
    without = rmse(render(ex.scene, "msat").image.astype(np.float64))
    print(f"roughness = {kind} of two images: whole-image RMSE against Cycles 1024 spp: parasat {ours_err:.4f}, "
          f"Cycles 16 spp {cycles_err:.4f}, the first map alone {without:.4f}")
    assert ours_err <= cycles_err < without
