"""LEAN / Toksvig widening of the Principled highlight under a minified normal map, against Cycles
4.5 (pip bpy): the sunlit bumpy plane of test_nodes_cycles (a 32 x 32 tangent-space normal map of
bumps, slopes up to 0.6) at roughness 0.35 with the sun's highlight in view, the map tiled 4 x 4
and 12 x 12 times (minified). Cycles averages the highlight over the normals inside each pixel,
which spreads it; one shading normal per pixel (the footprint's mean) with the constant roughness
keeps it sharp. parasat shades each of 2 x 2 parts of the footprint at the part's mean normal with
the GGX roughness widened by the slope variance of the map inside the part (alpha'^2 = alpha^2 +
2 sigma^2, from the filtered first and second slope moments): the whole image (edges included)
is at or below Cycles at 16 spp against its 1024-sample reference."""
import math

import numpy as np
import pytest

import bpy
from test_fidelity_cycles import parasat_render
from test_nodes_cycles import _normal_map_scene, _tile_the_normal_map, whole_image_errors


@pytest.mark.parametrize("tiles", [4, 12])
def test_a_minified_normal_map_widens_the_highlight_as_cycles_does(addon_module, tmp_path, monkeypatch, tiles):
    import parasat.parameters as parameters
    from parasat.render import render

    _normal_map_scene("principled", 1.0)
    bsdf = next(n for n in bpy.data.materials["bumpy"].node_tree.nodes if n.type == "BSDF_PRINCIPLED")
    bsdf.inputs["Roughness"].default_value = 0.35
    bpy.data.objects["Sun"].rotation_euler = tuple(math.radians(a) for a in (-40.0, 0.0, 20.0))
    _tile_the_normal_map(tiles)
    ours, ex = parasat_render()
    assert ex.scene.materials[0].normal_map is not None
    ours_err, cycles_err, rmse = whole_image_errors(tmp_path, ours)
    monkeypatch.setattr(parameters, "NORMAL_PARTS", 1)  # one lobe widened by the whole footprint's variance
    one_lobe = rmse(render(ex.scene, "msat").image.astype(np.float64))
    monkeypatch.setattr(parameters, "LEAN_SCALE", 0.0)  # the mean normal alone, as before
    unwidened = rmse(render(ex.scene, "msat").image.astype(np.float64))
    print(f"normal map tiled {tiles} x {tiles}, roughness 0.35, highlight in view: whole-image RMSE against "
          f"Cycles 1024 spp: parasat {ours_err:.4f} (one widened lobe {one_lobe:.4f}, the mean normal alone "
          f"{unwidened:.4f}), Cycles 16 spp {cycles_err:.4f}")
    assert ours_err <= cycles_err < unwidened
    assert ours_err < one_lobe
