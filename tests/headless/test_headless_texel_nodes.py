"""The per-texel nodes and maps added for issue 23 read by the add-on in the real Blender binary
(3.4 on CI): RGB Curves, Combine Color of Separate Color channels through a Math node, an
Emission Color map as a Mix's factor, a Specular (IOR Level) map, a Bump height and an opacity map from another
image through Map Range (Smooth Step) and Float Curve nodes, with no warning about them, and
rendered."""
from headless_helpers import SUNLIT_PLANE, run_blender_result

MAKE = SUNLIT_PLANE + r'''
from parasat.nodes import apply_color_ops
scene.render.film_transparent = True

def image(name, seed):
    img = bpy.data.images.new(name, 8, 8, alpha=True, float_buffer=True)
    img.colorspace_settings.name = "Non-Color"
    px = np.random.default_rng(seed).random((8 * 8, 4)).astype(np.float32)
    px[:, 3] = 1.0
    img.pixels.foreach_set(px.ravel())
    return img

mat = bpy.data.materials.new("m")
mat.use_nodes = True
nt = mat.node_tree
bsdf = [n for n in nt.nodes if n.type == "BSDF_PRINCIPLED"][0]
tex = nt.nodes.new("ShaderNodeTexImage")
tex.image = image("tex", 0)
curves = nt.nodes.new("ShaderNodeRGBCurve")
curves.mapping.curves[3].points.new(0.3, 0.6)
curves.mapping.curves[0].points.new(0.5, 0.2)
curves.mapping.update()
sep = nt.nodes.new("ShaderNodeSeparateColor" if bpy.app.version >= (3, 3) else "ShaderNodeSeparateRGB")
comb = nt.nodes.new("ShaderNodeCombineColor" if bpy.app.version >= (3, 3) else "ShaderNodeCombineRGB")
madd = nt.nodes.new("ShaderNodeMath")
madd.operation = "MULTIPLY_ADD"
madd.inputs[1].default_value, madd.inputs[2].default_value = 0.5, 0.25
nt.links.new(tex.outputs["Color"], curves.inputs["Color"])
nt.links.new(curves.outputs["Color"], sep.inputs[0])
nt.links.new(sep.outputs[1], madd.inputs[0])
nt.links.new(madd.outputs[0], comb.inputs[0])
nt.links.new(sep.outputs[0], comb.inputs[2])
comb.inputs[1].default_value = 0.4
nt.links.new(comb.outputs[0], bsdf.inputs["Base Color"])
glow = nt.nodes.new("ShaderNodeTexImage")
glow.image = image("glow", 1)
mask = nt.nodes.new("ShaderNodeMix")
mask.data_type = "RGBA"
msock = dict((s.identifier, s) for s in mask.inputs)
msock["A_Color"].default_value, msock["B_Color"].default_value = (1.0, 0.2, 0.1, 1.0), (0.1, 0.2, 1.0, 1.0)
nt.links.new(glow.outputs["Color"], msock["Factor_Float"])
nt.links.new(mask.outputs[2], bsdf.inputs["Emission Color" if "Emission Color" in bsdf.inputs else "Emission"])
bsdf.inputs["Emission Strength"].default_value = 0.5
height = nt.nodes.new("ShaderNodeTexImage")
height.image = image("height", 2)
bump = nt.nodes.new("ShaderNodeBump")
bump.inputs["Distance"].default_value = 0.2
bump.invert = True
nt.links.new(height.outputs["Color"], bump.inputs["Height"])
nt.links.new(bump.outputs["Normal"], bsdf.inputs["Normal"])
cut = nt.nodes.new("ShaderNodeTexImage")
cut.image = image("cut", 3)
sep2 = nt.nodes.new("ShaderNodeSeparateColor" if bpy.app.version >= (3, 3) else "ShaderNodeSeparateRGB")
nt.links.new(cut.outputs["Color"], sep2.inputs[0])
remap = nt.nodes.new("ShaderNodeMapRange")
remap.interpolation_type = "SMOOTHSTEP"
fcurve = nt.nodes.new("ShaderNodeFloatCurve")
fcurve.mapping.curves[0].points.new(0.5, 0.8)
nt.links.new(sep2.outputs[2], remap.inputs["Value"])
nt.links.new(remap.outputs["Result"], fcurve.inputs["Value"])
nt.links.new(fcurve.outputs["Value"], bsdf.inputs["Alpha"])
shiny = nt.nodes.new("ShaderNodeTexImage")
shiny.image = image("shiny", 4)
nt.links.new(shiny.outputs["Color"], bsdf.inputs["Specular IOR Level" if "Specular IOR Level" in bsdf.inputs
                                                 else "Specular"])
plane.data.materials.append(mat)
bpy.context.view_layer.objects.active = plane
ex = extract.build_scene(bpy.context, scene.parasat)
m = ex.scene.materials[0]
res = render(ex.scene, "msat")
# the curves op against Blender's own evaluation of the curves (C, then R)
op = m.image.color_ops[0].branches[0][0]
x = np.array([[0.1, 0.45, 0.8]])
cm = curves.mapping
want = [cm.evaluate(cm.curves[k], cm.evaluate(cm.curves[3], float(x[0, k]))) for k in range(3)]
result = {{"version": bpy.app.version_string, "warnings": ex.warnings,
    "ops": [o.kind for o in m.image.color_ops],
    "branches": [[o.kind for o in b] for b in m.image.color_ops[0].branches],
    "maps": sorted(m.parameter_images), "emission_ops": [o.kind for o in m.parameter_images["emission"].color_ops],
    "bump": m.bump_map is not None, "bump_distance": m.bump_distance,
    "texture_alpha": m.texture_alpha, "curve_error": float(np.abs(apply_color_ops((op,), x)[0] - want).max()),
    "finite": bool(np.isfinite(res.image).all()), "alpha_min": float(res.image[..., 3].min())}}
print("RESULT " + json.dumps(result))
_common.disable_addon()
'''


def test_curves_combine_maps_bump_and_opacity_are_read_in_the_blender_binary(tmp_path, blender_version):
    r = run_blender_result(tmp_path, MAKE)
    print(r["version"], r["warnings"], r["curve_error"])
    assert not r["warnings"], r["warnings"]
    # each Combine input carries its own chain from the image: the curves, a channel, the Math node
    assert r["ops"] == ["COMBINE"] and r["branches"] == [["CURVES", "CHANNEL", "MATH"], [], ["CURVES", "CHANNEL"]]
    assert r["emission_ops"] == ["MIX_OF"]  # a Mix whose factor is the image: between two colours
    assert r["maps"] == ["emission", "specular_ior_level"] and r["bump"] and abs(r["bump_distance"] + 0.2) < 1e-6
    assert r["texture_alpha"] == "TRANSPARENCY" and r["curve_error"] < 1e-3
    assert r["finite"] and r["alpha_min"] < 1.0
