"""Node chains (Mapping, Mix with a tint, Invert), a Color Attribute, packed roughness/metallic
maps and a tangent-space normal map read by the add-on in the real Blender binary (3.4 on CI:
its Mix node is the new ShaderNodeMix), with no warning about the nodes, and rendered."""
import numpy as np

from headless_helpers import SUNLIT_PLANE, run_blender_result

MAKE = SUNLIT_PLANE + r'''
img = bpy.data.images.new("tex", 8, 8, alpha=True)
img.pixels.foreach_set(np.random.default_rng(0).random(8 * 8 * 4).astype(np.float32))
mat = bpy.data.materials.new("m")
mat.use_nodes = True
nt = mat.node_tree
bsdf = [n for n in nt.nodes if n.type == "BSDF_PRINCIPLED"][0]
tex = nt.nodes.new("ShaderNodeTexImage")
tex.image = img
coord = nt.nodes.new("ShaderNodeTexCoord")
mapping = nt.nodes.new("ShaderNodeMapping")
mapping.inputs["Scale"].default_value = (3.0, 2.0, 1.0)
mapping.inputs["Rotation"].default_value = (0.0, 0.0, 0.4)
nt.links.new(coord.outputs["UV"], mapping.inputs["Vector"])
nt.links.new(mapping.outputs["Vector"], tex.inputs["Vector"])
mix = nt.nodes.new("ShaderNodeMix")
mix.data_type = "RGBA"
mix.blend_type = "MULTIPLY"
sockets = dict((s.identifier, s) for s in mix.inputs)
sockets["Factor_Float"].default_value = 0.6
sockets["B_Color"].default_value = (1.0, 0.4, 0.2, 1.0)
inv = nt.nodes.new("ShaderNodeInvert")
inv.inputs["Fac"].default_value = 0.25
nt.links.new(tex.outputs["Color"], sockets["A_Color"])
nt.links.new(mix.outputs[2], inv.inputs["Color"])
nt.links.new(inv.outputs["Color"], bsdf.inputs["Base Color"])
plane.data.materials.append(mat)
bpy.context.view_layer.objects.active = plane
ex = extract.build_scene(bpy.context, scene.parasat)
image = ex.scene.materials[0].image
res = render(ex.scene, "msat")
result = {{"version": bpy.app.version_string, "warnings": ex.warnings,
    "ops": [op.to_dict() for op in image.color_ops], "transform": image.uv_transform.tolist(),
    "finite": bool(np.isfinite(res.image).all()), "mean": float(res.image[..., :3].mean())}}
# a Color Attribute node into the Base Color (per-corner float colours)
layer = plane.data.color_attributes.new("paint", "FLOAT_COLOR", "CORNER")
layer.data.foreach_set("color", np.tile([0.2, 0.5, 0.9, 1.0], len(layer.data)).astype(np.float32))
attr = nt.nodes.new("ShaderNodeVertexColor")
attr.layer_name = "paint"
nt.links.new(attr.outputs["Color"], bsdf.inputs["Base Color"])
ex = extract.build_scene(bpy.context, scene.parasat)
result["attribute_warnings"] = ex.warnings
result["colors"] = ex.scene.meshes[0].colors[0].tolist()
result["color_attribute"] = ex.scene.materials[0].color_attribute
# a packed map: Separate Color's Green into the Roughness, the image's Color into the Metallic
sep = nt.nodes.new("ShaderNodeSeparateColor")
nt.links.new(tex.outputs["Color"], sep.inputs[0])
nt.links.new(sep.outputs["Green"], bsdf.inputs["Roughness"])
nt.links.new(tex.outputs["Color"], bsdf.inputs["Metallic"])
ex = extract.build_scene(bpy.context, scene.parasat)
maps = ex.scene.materials[0].parameter_images
result["maps"] = {{k: [op.kind for op in im.color_ops] for k, im in maps.items()}}
result["map_warnings"] = ex.warnings
res = render(ex.scene, "msat")
result["maps_finite"] = bool(np.isfinite(res.image).all())
# a tangent-space normal map into the Normal
nimg = bpy.data.images.new("normals", 4, 4, alpha=True, float_buffer=True)
nimg.colorspace_settings.name = "Non-Color"
nimg.pixels.foreach_set(np.tile([0.7, 0.5, 0.9, 1.0], 16).astype(np.float32))
ntex = nt.nodes.new("ShaderNodeTexImage")
ntex.image = nimg
nmap = nt.nodes.new("ShaderNodeNormalMap")
nt.links.new(ntex.outputs["Color"], nmap.inputs["Color"])
nt.links.new(nmap.outputs["Normal"], bsdf.inputs["Normal"])
ex = extract.build_scene(bpy.context, scene.parasat)
result["normal_map"] = ex.scene.materials[0].normal_map is not None
result["tangent"] = ex.scene.meshes[0].tangents[0, 0].tolist()
result["normal_warnings"] = ex.warnings
print("RESULT " + json.dumps(result))
_common.disable_addon()
'''


def test_mapping_and_colour_nodes_are_read_in_the_blender_binary(tmp_path, blender_version):
    r = run_blender_result(tmp_path, MAKE)
    print(r["version"], r["warnings"])
    assert not [w for w in r["warnings"] if "does not evaluate" in w or "not simulate" in w], r["warnings"]
    assert [op["kind"] for op in r["ops"]] == ["MIX", "INVERT"]
    assert r["ops"][0]["blend"] == "MULTIPLY" and abs(r["ops"][0]["factor"] - 0.6) < 1e-6
    c, s = np.cos(0.4), np.sin(0.4)
    assert np.allclose(r["transform"], [[3 * c, -2 * s, 0.0], [3 * s, 2 * c, 0.0]], atol=1e-6)
    assert r["finite"] and r["mean"] > 0.0
    assert r["color_attribute"] is True and not r["attribute_warnings"], r["attribute_warnings"]
    assert np.allclose(r["colors"], [[0.2, 0.5, 0.9, 1.0]] * 3, atol=1e-6)
    assert r["maps"] == {"metallic": ["RGB_TO_BW"], "roughness": ["CHANNEL"]}, r["maps"]
    assert not r["map_warnings"] and r["maps_finite"], r["map_warnings"]
    assert r["normal_map"] and not r["normal_warnings"], r["normal_warnings"]
    assert np.allclose(r["tangent"][:3], [1.0, 0.0, 0.0], atol=1e-5) and r["tangent"][3] in (1.0, -1.0)
