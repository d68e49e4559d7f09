"""Principled inputs from image maps added for issue 23, against Cycles 4.5 (pip bpy): the
Emission Color from an image (with its own Mapping and colour nodes) and the Bump node's
height into the Normal. Whole 64 x 48 perspective frames, edges included: parasat's RMSE
against a 1024-sample Cycles reference is at or below a 16-sample Cycles render's (figures
printed with ``pytest -s``).
"""
import numpy as np
import pytest

import bpy
from addon_helpers import make_image, random_texture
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


def _bump_scene(shader, strength, distance, invert, tiles=None):
    """A plane under a low sun: Base Color from a photo, its Normal from a Bump node whose Height is
    a Linear Non-Color height image (with a Mapping of *tiles* repeats when given)."""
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
    bsdf = nt.nodes.new("ShaderNodeBsdfPrincipled" if shader == "principled" else "ShaderNodeBsdfDiffuse")
    bsdf.inputs["Roughness"].default_value = 0.7 if shader == "principled" else 0.0
    nt.links.new(colour.outputs["Color"], bsdf.inputs[0])
    nt.links.new(bump.outputs["Normal"], bsdf.inputs["Normal"])
    nt.links.new(bsdf.outputs[0], out.inputs["Surface"])
    plane.data.materials.append(mat)
    _sun_and_camera(scene, plane, (70.0, 0.0, 30.0))  # low sun: the bumps show


@pytest.mark.parametrize("shader,strength,distance,invert,tiles",
                         [("diffuse", 1.0, 0.1, False, None), ("principled", 0.8, 0.1, True, None),
                          ("diffuse", 1.0, 0.02, False, 8)],
                         ids=["diffuse", "principled-inverted", "diffuse-minified"])
def test_bump_whole_image_at_or_below_cycles_16_spp(addon_module, tmp_path, shader, strength, distance, invert,
                                                    tiles):
    _bump_scene(shader, strength, distance, invert, tiles)
    ours, ex = parasat_render()
    assert not [w for w in ex.warnings if "Normal" in w or "Bump" in w or "does not evaluate" in w], ex.warnings
    material = ex.scene.materials[0]
    assert material.bump_map is not None and material.bump_strength == pytest.approx(strength)
    assert material.bump_distance == pytest.approx(-distance if invert else distance)
    ours_err, cycles_err, rmse = whole_image_errors(tmp_path, ours)
    from parasat.render import render

    material.bump_map = None  # the same render without the bump: visibly wrong
    flat_err = rmse(render(ex.scene, "msat").image.astype(np.float64))
    print(f"bump ({shader}, strength {strength}, distance {distance}{', inverted' if invert else ''}"
          f"{f', {tiles}x{tiles} tiles' if tiles else ''}): whole-image RMSE against Cycles 1024 spp: parasat "
          f"{ours_err:.4f}, Cycles 16 spp {cycles_err:.4f}, parasat without the bump {flat_err:.4f}")
    assert ours_err <= cycles_err < flat_err
