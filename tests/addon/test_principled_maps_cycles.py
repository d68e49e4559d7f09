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
