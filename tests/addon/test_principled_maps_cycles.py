"""Principled inputs from image maps added for issue 23, against Cycles 4.5 (pip bpy): the
Emission Color from an image (with its own Mapping and colour nodes) and the Bump node's
height into the Normal. Whole 64 x 48 perspective frames, edges included: parasat's RMSE
against a 1024-sample Cycles reference is at or below a 16-sample Cycles render's (figures
printed with ``pytest -s``).
"""
import numpy as np
import pytest

import bpy
from addon_helpers import make_image, random_texture, render_cycles_exr
from test_fidelity_cycles import parasat_render
from test_nodes_cycles import _photo_plane, _sun_and_camera, mix_node, whole_image_errors


def _emission_scene(strength, tiles):
    """A sunlit Principled plane: Base Color from a photo, Emission Color from a second 8-bit image
    (its own Mapping, scale *tiles*) through a Mix Multiply tint, Emission Strength *strength*."""
    scene, plane, mat, nt, out, colour = _photo_plane("glow", 16)
    glow = nt.nodes.new("ShaderNodeTexImage")
    glow.image = make_image("glow", random_texture(8, 8, seed=12, levels=255))
    glow.interpolation = "Closest"
    coord, mapping = nt.nodes.new("ShaderNodeTexCoord"), nt.nodes.new("ShaderNodeMapping")
    mapping.inputs["Scale"].default_value = (tiles, tiles, 1.0)
    nt.links.new(coord.outputs["UV"], mapping.inputs["Vector"])
    nt.links.new(mapping.outputs["Vector"], glow.inputs["Vector"])
    _, into, tinted = mix_node(nt, "MULTIPLY", (1.0, 0.6, 0.3, 1.0), factor=0.8)
    nt.links.new(glow.outputs["Color"], into)
    bsdf = nt.nodes.new("ShaderNodeBsdfPrincipled")
    bsdf.inputs["Roughness"].default_value = 0.6
    nt.links.new(colour.outputs["Color"], bsdf.inputs["Base Color"])
    nt.links.new(tinted, bsdf.inputs["Emission Color"])
    bsdf.inputs["Emission Strength"].default_value = strength
    nt.links.new(bsdf.outputs[0], out.inputs["Surface"])
    plane.data.materials.append(mat)
    _sun_and_camera(scene, plane, (-40.0, 0.0, 20.0))


@pytest.mark.parametrize("strength,tiles", [(1.5, 1.0), (0.7, 6.0)], ids=["magnified", "minified"])
def test_emission_color_map_whole_image_at_or_below_cycles_16_spp(addon_module, tmp_path, strength, tiles):
    _emission_scene(strength, tiles)
    ours, ex = parasat_render()
    assert not [w for w in ex.warnings if "Emission" in w or "does not evaluate" in w], ex.warnings
    material = ex.scene.materials[0]
    assert sorted(material.parameter_images) == ["emission"] and material.shading == "PRINCIPLED"
    assert [op.kind for op in material.parameter_images["emission"].color_ops] == ["MIX"]
    ours_err, cycles_err, rmse = whole_image_errors(tmp_path, ours)
    from parasat.render import render

    material.parameter_images = {}  # the constant emission colour instead: visibly wrong
    without = rmse(render(ex.scene, "msat").image.astype(np.float64))
    print(f"emission map ({'x'.join([str(tiles)] * 2)} tiles, strength {strength}): whole-image RMSE against "
          f"Cycles 1024 spp: parasat {ours_err:.4f}, Cycles 16 spp {cycles_err:.4f}, parasat without the map "
          f"{without:.4f}")
    assert ours_err <= cycles_err < without


def _height_texels(size=32):
    """A smooth Non-Color height field of bumps in [0, 1] (float RGBA, grey)."""
    u, v = np.meshgrid((np.arange(size) + 0.5) / size, (np.arange(size) + 0.5) / size)
    h = 0.5 + 0.5 * np.sin(2 * np.pi * 2 * u) * np.sin(2 * np.pi * v)
    texels = np.ones((size, size, 4), dtype=np.float32)
    texels[..., :3] = h[..., None]
    return texels


def _bump_scene(shader, strength, distance, invert, tiles=None, normal_map=False):
    """A plane under a low sun: Base Color from a photo, its Normal from a Bump node whose Height is
    a Linear Non-Color height image (with a Mapping of *tiles* repeats when given; with a tangent-space
    Normal Map into the Bump's Normal when *normal_map*)."""
    scene, plane, mat, nt, out, colour = _photo_plane("bumped", 8)
    htex = nt.nodes.new("ShaderNodeTexImage")
    htex.image = make_image("height", _height_texels(), float_buffer=True, colorspace="Non-Color")
    htex.interpolation = "Linear"
    if tiles:
        coord, mapping = nt.nodes.new("ShaderNodeTexCoord"), nt.nodes.new("ShaderNodeMapping")
        mapping.inputs["Scale"].default_value = (tiles, tiles, 1.0)
        nt.links.new(coord.outputs["UV"], mapping.inputs["Vector"])
        nt.links.new(mapping.outputs["Vector"], htex.inputs["Vector"])
    bump = nt.nodes.new("ShaderNodeBump")
    bump.inputs["Strength"].default_value = strength
    bump.inputs["Distance"].default_value = distance
    bump.invert = invert
    nt.links.new(htex.outputs["Color"], bump.inputs["Height"])
    if normal_map:
        from test_nodes_cycles import _normal_map_texels

        ntex = nt.nodes.new("ShaderNodeTexImage")
        ntex.image = make_image("normals", _normal_map_texels(16), float_buffer=True, colorspace="Non-Color")
        nmap = nt.nodes.new("ShaderNodeNormalMap")
        nmap.inputs["Strength"].default_value = 0.6
        nt.links.new(ntex.outputs["Color"], nmap.inputs["Color"])
        nt.links.new(nmap.outputs["Normal"], bump.inputs["Normal"])
    bsdf = nt.nodes.new("ShaderNodeBsdfPrincipled" if shader == "principled" else "ShaderNodeBsdfDiffuse")
    bsdf.inputs["Roughness"].default_value = 0.7 if shader == "principled" else 0.0
    nt.links.new(colour.outputs["Color"], bsdf.inputs[0])
    nt.links.new(bump.outputs["Normal"], bsdf.inputs["Normal"])
    nt.links.new(bsdf.outputs[0], out.inputs["Surface"])
    plane.data.materials.append(mat)
    _sun_and_camera(scene, plane, (70.0, 0.0, 30.0))  # low sun: the bumps show


@pytest.mark.parametrize("shader,strength,distance,invert,tiles,normal_map",
                         [("diffuse", 1.0, 0.1, False, None, False), ("principled", 0.8, 0.1, True, None, False),
                          ("diffuse", 1.0, 0.02, False, 8, False), ("diffuse", 1.0, 0.1, False, None, True)],
                         ids=["diffuse", "principled-inverted", "diffuse-minified", "diffuse-over-a-normal-map"])
def test_bump_whole_image_at_or_below_cycles_16_spp(addon_module, tmp_path, shader, strength, distance, invert,
                                                    tiles, normal_map):
    _bump_scene(shader, strength, distance, invert, tiles, normal_map)
    ours, ex = parasat_render()
    assert not [w for w in ex.warnings if "Normal" in w or "Bump" in w or "does not evaluate" in w], ex.warnings
    material = ex.scene.materials[0]
    assert material.bump_map is not None and material.bump_strength == pytest.approx(strength)
    assert material.bump_distance == pytest.approx(-distance if invert else distance)
    assert (material.normal_map is not None) == normal_map
    ours_err, cycles_err, rmse = whole_image_errors(tmp_path, ours)
    from parasat.render import render

    material.bump_map = None  # the same render without the bump: visibly wrong
    flat_err = rmse(render(ex.scene, "msat").image.astype(np.float64))
    print(f"bump ({shader}, strength {strength}, distance {distance}{', inverted' if invert else ''}"
          f"{f', {tiles}x{tiles} tiles' if tiles else ''}{', over a normal map' if normal_map else ''}): "
          f"whole-image RMSE against Cycles 1024 spp: parasat {ours_err:.4f}, Cycles 16 spp {cycles_err:.4f}, "
          f"parasat without the bump {flat_err:.4f}")
    assert ours_err <= cycles_err < flat_err


def _opacity_material(colour_image, opacity_image, wiring, size):
    """Emission (Mix Shader with a Transparent BSDF, Fac from another image's channel) or Principled
    (Alpha from another image's luminance through a Math node) cut-outs, Closest images."""
    from addon_helpers import node_material

    mat, nt, out = node_material("cutout")
    tex, otex = nt.nodes.new("ShaderNodeTexImage"), nt.nodes.new("ShaderNodeTexImage")
    tex.image, otex.image = colour_image, opacity_image
    tex.interpolation = otex.interpolation = "Closest"
    if wiring == "mix-channel":
        em, clear, mix = (nt.nodes.new(t) for t in ("ShaderNodeEmission", "ShaderNodeBsdfTransparent",
                                                    "ShaderNodeMixShader"))
        sep = nt.nodes.new("ShaderNodeSeparateColor")
        nt.links.new(otex.outputs["Color"], sep.inputs[0])
        nt.links.new(sep.outputs["Green"], mix.inputs["Fac"])
        nt.links.new(tex.outputs["Color"], em.inputs["Color"])
        nt.links.new(clear.outputs[0], mix.inputs[1])
        nt.links.new(em.outputs[0], mix.inputs[2])
        nt.links.new(mix.outputs[0], out.inputs["Surface"])
    else:
        bsdf = nt.nodes.new("ShaderNodeBsdfPrincipled")
        bsdf.inputs["Base Color"].default_value = (0.0, 0.0, 0.0, 1.0)
        bsdf.inputs["Emission Strength"].default_value = 1.0
        nt.links.new(tex.outputs["Color"], bsdf.inputs["Emission Color"])
        power = nt.nodes.new("ShaderNodeMath")
        power.operation = "POWER"
        power.inputs[1].default_value = 0.5
        nt.links.new(otex.outputs["Color"], power.inputs[0])
        nt.links.new(power.outputs[0], bsdf.inputs["Alpha"])
        nt.links.new(bsdf.outputs[0], out.inputs["Surface"])
    return mat


@pytest.mark.parametrize("wiring,size", [("mix-channel", 4), ("principled-luminance", 4), ("mix-channel", 64)],
                         ids=["mix-fac-channel", "principled-alpha-luminance", "mix-fac-channel-minified"])
def test_opacity_from_another_image_matches_cycles(addon_module, tmp_path, wiring, size):
    from test_fidelity_cycles import edge_free_view, error

    opacity_texels = random_texture(size, size, seed=8, levels=255)
    opacity_texels[::2, ::2, :3] = 0.0  # fully clear texels too

    def material(_texels):  # the images are made after edge_free_view empties the scene
        colour = make_image("colour", random_texture(size, size, seed=3, levels=255))
        opacity = make_image("opacity", opacity_texels, colorspace="Non-Color")
        return _opacity_material(colour, opacity, wiring, size)

    edge_free_view(None, material, size=(14, 14) if size == 4 else (4, 4))
    principled = wiring.startswith("principled")
    ref = render_cycles_exr(tmp_path / "ref.exr", 256 if principled or size > 4 else 4)
    ours, ex = parasat_render()
    assert not ex.warnings, ex.warnings
    assert ex.scene.materials[0].texture_alpha == "TRANSPARENCY"
    rgb, alpha = error(ours[..., :3], ref[..., :3]), error(ours[..., 3], ref[..., 3])
    c16 = render_cycles_exr(tmp_path / "c16.exr", 16, seed=5)
    e16 = error(c16, ref)[0]
    print(f"opacity map ({wiring}, {size}x{size}): RGB mean |error| {rgb[0]:.2e} max {rgb[1]:.2e}; alpha mean "
          f"{alpha[0]:.2e} max {alpha[1]:.2e}; Cycles 16 spp mean |error| {e16:.2e}")
    assert ref[..., 3].min() < 0.5
    if principled or size > 4:  # stochastic transparency / many texels per pixel: against 16 spp
        assert error(ours, ref)[0] < e16
    else:
        assert rgb[1] < 2e-3 and alpha[1] < 2e-3


def _specular_scene(roughness):
    """A sunlit Principled plane (sun towards the camera: highlights): Base Color from a photo, the
    Specular IOR Level from the red channel of a Non-Color map (0 .. 1)."""
    scene, plane, mat, nt, out, colour = _photo_plane("shiny", 16)
    spec = nt.nodes.new("ShaderNodeTexImage")
    spec.image = make_image("spec", random_texture(8, 8, seed=21, levels=255), colorspace="Non-Color")
    spec.interpolation = "Closest"
    sep = nt.nodes.new("ShaderNodeSeparateColor")
    nt.links.new(spec.outputs["Color"], sep.inputs[0])
    bsdf = nt.nodes.new("ShaderNodeBsdfPrincipled")
    bsdf.inputs["Roughness"].default_value = roughness
    nt.links.new(colour.outputs["Color"], bsdf.inputs["Base Color"])
    nt.links.new(sep.outputs["Red"], bsdf.inputs["Specular IOR Level"])
    nt.links.new(bsdf.outputs[0], out.inputs["Surface"])
    plane.data.materials.append(mat)
    _sun_and_camera(scene, plane, (-55.0, 0.0, 10.0))


def test_specular_ior_level_map_whole_image_at_or_below_cycles_16_spp(addon_module, tmp_path):
    _specular_scene(0.5)
    ours, ex = parasat_render()
    assert not [w for w in ex.warnings if "Specular" in w or "does not evaluate" in w], ex.warnings
    material = ex.scene.materials[0]
    assert sorted(material.parameter_images) == ["specular_ior_level"]
    ours_err, cycles_err, rmse = whole_image_errors(tmp_path, ours)
    from parasat.render import render

    material.parameter_images = {}  # the socket's constant 0.5 instead
    without = rmse(render(ex.scene, "msat").image.astype(np.float64))
    print(f"specular IOR level map: whole-image RMSE against Cycles 1024 spp: parasat {ours_err:.4f}, Cycles 16 "
          f"spp {cycles_err:.4f}, parasat with the constant level {without:.4f}")
    assert ours_err <= cycles_err < without


def test_a_bump_of_a_procedural_height_is_named_in_a_warning_and_a_combine_of_two_images_read(addon_module):
    _bump_scene("diffuse", 1.0, 0.1, False)
    nt = bpy.data.materials["bumped"].node_tree
    bump = next(n for n in nt.nodes if n.type == "BUMP")
    noise = nt.nodes.new("ShaderNodeTexNoise")
    nt.links.new(noise.outputs["Fac"], bump.inputs["Height"])
    photo = next(n for n in nt.nodes if n.type == "TEX_IMAGE" and n.image.name == "photo")
    other = next(n for n in nt.nodes if n.type == "TEX_IMAGE" and n.image.name == "height")
    sep_a, sep_b = nt.nodes.new("ShaderNodeSeparateColor"), nt.nodes.new("ShaderNodeSeparateColor")
    comb = nt.nodes.new("ShaderNodeCombineColor")
    nt.links.new(photo.outputs["Color"], sep_a.inputs[0])
    nt.links.new(other.outputs["Color"], sep_b.inputs[0])
    nt.links.new(sep_a.outputs[0], comb.inputs[0])
    nt.links.new(sep_b.outputs[1], comb.inputs[1])
    bsdf = next(n for n in nt.nodes if n.type == "BSDF_DIFFUSE")
    nt.links.new(comb.outputs[0], bsdf.inputs["Color"])
    _, ex = parasat_render()
    image = ex.scene.materials[0].image
    assert ex.scene.materials[0].bump_map is None and image.combination is not None
    assert image.combination.exact  # a Combine Color (RGB) of two images' channels is affine in them
    assert any("'Normal'" in w and "Bump" in w for w in ex.warnings), ex.warnings
    assert not any("combin" in w for w in ex.warnings), ex.warnings
