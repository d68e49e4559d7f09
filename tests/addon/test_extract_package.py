"""The addon/extract/ package: its layout (no import cycle) and the helpers its modules share."""
import ast
import os
from types import SimpleNamespace

import numpy as np
import pytest

from addon_helpers import REPO, node_material

bpy = pytest.importorskip("bpy")

PACKAGE = os.path.join(REPO, "addon", "extract")

#: The order the package's docstring gives: each module imports only modules before it.
MODULE_ORDER = ("versions", "common", "nodes", "chains", "combos", "principled", "images", "materials", "mesh",
                "camera", "lights", "world", "occluders", "__init__")


def _parsed(name):
    with open(os.path.join(PACKAGE, f"{name}.py"), encoding="utf-8") as fh:
        return ast.parse(fh.read())


def test_modules_import_only_earlier_modules_and_only_at_module_level():
    assert sorted(f"{m}.py" for m in MODULE_ORDER) == sorted(n for n in os.listdir(PACKAGE) if n.endswith(".py"))
    for position, name in enumerate(MODULE_ORDER):
        tree = _parsed(name)
        top = {id(node) for node in tree.body}
        nested = [node.lineno for node in ast.walk(tree) if isinstance(node, (ast.Import, ast.ImportFrom))
                  and id(node) not in top]
        assert nested == [], f"{name}.py imports inside functions at lines {nested}"
        for node in tree.body:
            if isinstance(node, ast.ImportFrom) and node.level == 1:
                assert node.module in MODULE_ORDER[:position], f"{name}.py imports .{node.module}, not before it"


def test_the_names_other_modules_import_are_exported(addon_module):
    from addon import extract

    used = ("build_scene", "ExtractionError", "Extraction", "render_resolution", "world_color_of",
            "render_evaluated_mesh", "occluder_meshes", "modifier_render_settings", "MAX_RENDER_PIXELS",
            "corner_normals", "texture_from_image_node", "surface_of", "shader_node_tree")
    assert [name for name in used if not hasattr(extract, name)] == []
    assert sorted(extract.__all__) == sorted(set(extract.__all__))
    assert [name for name in extract.__all__ if not hasattr(extract, name)] == []
    assert issubclass(extract.ExtractionError, ValueError)


def test_blender_version_flags_follow_the_running_blender(addon_module):
    from addon.extract import versions

    major, minor = bpy.app.version[:2]
    assert versions.blender_at_least(major, minor) and versions.blender_at_least(3, 4)
    assert not versions.blender_at_least(major + 1)
    assert not versions.blender_at_least(major, minor + 1)
    assert versions.NODE_TREES_ALWAYS_ON == (bpy.app.version >= (5, 0, 0))
    assert versions.MESH_CORNER_NORMALS  # pip bpy is 4.5 or 5.0


def test_shadow_terminator_offset_and_matrices(clean):
    import mathutils

    from addon.extract.common import matrix_to_numpy
    from addon.extract.versions import DEFAULT_TERMINATOR_OFFSET, shadow_terminator_offset

    ob = bpy.data.objects.new("o", bpy.data.meshes.new("m"))
    assert shadow_terminator_offset(ob) == pytest.approx(DEFAULT_TERMINATOR_OFFSET)
    ob.shadow_terminator_geometry_offset = 0.25
    assert shadow_terminator_offset(ob) == pytest.approx(0.25)
    assert shadow_terminator_offset(SimpleNamespace()) == pytest.approx(DEFAULT_TERMINATOR_OFFSET)  # 3.4's objects
    m = matrix_to_numpy(mathutils.Matrix.Translation((1.0, 2.0, 3.0)) @ mathutils.Matrix.Scale(2.0, 4))
    assert m.dtype == np.float64 and m.shape == (4, 4)
    np.testing.assert_allclose(m @ [1.0, 1.0, 1.0, 1.0], [3.0, 4.0, 5.0, 1.0], atol=1e-12)


def test_walks_follow_reroutes_and_muted_nodes(clean):
    from addon.extract.nodes import socket_by_identifier, socket_named, upstream

    _mat, nt, out = node_material("m")
    tex = nt.nodes.new("ShaderNodeTexImage")
    reroute = nt.nodes.new("NodeReroute")
    invert = nt.nodes.new("ShaderNodeInvert")
    emission = nt.nodes.new("ShaderNodeEmission")
    nt.links.new(tex.outputs["Color"], reroute.inputs[0])
    nt.links.new(reroute.outputs[0], invert.inputs["Color"])
    nt.links.new(invert.outputs["Color"], emission.inputs["Color"])
    nt.links.new(emission.outputs[0], out.inputs["Surface"])
    assert upstream(emission.inputs["Color"]) == (invert, invert.outputs["Color"])
    invert.mute = True  # a muted node passes its Color input on
    assert upstream(emission.inputs["Color"]) == (tex, tex.outputs["Color"])
    emission.inputs["Color"].links[0].is_muted = True
    assert upstream(emission.inputs["Color"]) == (None, None)
    assert upstream(emission.inputs["Strength"]) == (None, None)
    principled = nt.nodes.new("ShaderNodeBsdfPrincipled")
    assert socket_named(principled, "No Such Input", "Emission Color", "Emission").name == "Emission Color"
    assert socket_named(principled, "No Such Input") is None
    mix = nt.nodes.new("ShaderNodeMix")
    mix.data_type = "RGBA"
    assert socket_by_identifier(mix, "B_Color").name == "B" and socket_by_identifier(mix, "nothing") is None


def test_udim_tile_paths():
    from addon.extract.images import tile_path

    assert tile_path("/t/wood.<UDIM>.png", 1001) == "/t/wood.1001.png"
    assert tile_path("/t/wood.<UDIM>.png", 1012) == "/t/wood.1012.png"
    assert tile_path("/t/wood_<UVTILE>.png", 1012) == "/t/wood_u2_v2.png"  # 1012: u 1..2, v 1..2


def _image(space="sRGB", alpha_mode="STRAIGHT", is_float=False):
    return SimpleNamespace(colorspace_settings=SimpleNamespace(name=space), alpha_mode=alpha_mode, is_float=is_float)


def test_8bit_texels_are_associated_by_cycles_integer_rule():
    from parasat.imageio import srgb_to_linear

    from addon.extract.images import texels_as_cycles

    # 1 x 2 RGBA, encoded bytes; 101 * 201 / 255 = 79.6 is stored as 79 (floor, not rounded)
    byte = np.array([[[101, 255, 0, 201], [255, 255, 255, 0]]], dtype=np.float64)
    raw = (byte / 255.0).astype(np.float32)
    stored = (byte[..., :3].astype(np.int64) * byte[..., 3:].astype(np.int64)) // 255  # c * a // 255
    warnings = []
    kw, use = texels_as_cycles(raw, _image(), False, True, "image 'i'", warnings)
    assert use == "ASSOCIATED" and warnings == [] and kw["alpha_mode"] == "STRAIGHT"
    np.testing.assert_allclose(kw["pixels"], srgb_to_linear(stored / 255.0), atol=1e-12)
    np.testing.assert_array_equal(kw["srgb_encoded"], stored.astype(np.uint8))  # interpolated encoded, as Cycles
    # Alpha used as opacity: unassociated per texel, decoded, times alpha (premultiplied)
    kw, use = texels_as_cycles(raw, _image(), True, False, "image 'i'", warnings)
    alpha = byte[..., 3:] / 255.0
    unassociated = np.where((alpha > 0) & (alpha < 1), (stored / 255.0) / np.where(alpha > 0, alpha, 1.0),
                            stored / 255.0)
    assert use == "TRANSPARENCY" and kw["alpha_mode"] == "PREMULTIPLIED" and kw["srgb_encoded"] is None
    np.testing.assert_allclose(kw["pixels"][..., :3], srgb_to_linear(unassociated) * alpha, atol=1e-12)
    np.testing.assert_allclose(kw["pixels"][..., 3:], alpha, atol=1e-12)
    # data: no association, no decoding
    kw, use = texels_as_cycles(raw, _image("Non-Color"), False, True, "image 'i'", warnings)
    assert use == "STRAIGHT" and kw["srgb_encoded"] is None
    np.testing.assert_allclose(kw["pixels"], byte[..., :3] / 255.0, atol=1e-12)
    # an unsupported 8-bit colour space is decoded as sRGB, with a warning
    texels_as_cycles(raw, _image("Filmic Log"), False, False, "image 'i'", warnings)
    assert warnings == ["image 'i': colour space 'Filmic Log' is not supported for 8-bit images; decoding it as sRGB"]


def test_float_texels_keep_blenders_associated_values():
    from addon.extract.images import texels_as_cycles

    raw = np.array([[[0.4, 0.2, 0.1, 0.5], [0.3, 0.3, 0.3, 0.0]]], dtype=np.float32)
    kw, use = texels_as_cycles(raw, _image("Linear Rec.709", is_float=True), False, True, "image 'f'", [])
    assert use == "ASSOCIATED" and kw["srgb_encoded"] is None
    np.testing.assert_allclose(kw["pixels"], raw[..., :3], atol=1e-7)
    kw, use = texels_as_cycles(raw, _image("Linear Rec.709", is_float=True), True, True, "image 'f'", [])
    assert use == "TRANSPARENCY" and kw["alpha_mode"] == "PREMULTIPLIED"
    np.testing.assert_allclose(kw["pixels"][0, 0], raw[0, 0], atol=1e-7)
    np.testing.assert_allclose(kw["pixels"][0, 1], [0.0, 0.0, 0.0, 0.0], atol=1e-7)  # alpha 0 shows nothing
    kw, use = texels_as_cycles(raw[..., :3], _image("Linear Rec.709", is_float=True), True, True, "image 'f'", [])
    assert use == "STRAIGHT" and kw["pixels"].shape == (1, 2, 3)  # no alpha channel: nothing to use
