"""Colours combining two Image Texture nodes (issue 23) read by the add-on in the real Blender
binary (3.4 on CI): a legacy MixRGB Multiply of two images (the second behind a Mapping) into the
Base Color, a Mix (colour) Add of two images into the Emission Color, a Math Multiply of two
images' channels into the Roughness and a Vector Math Subtract into a Diffuse colour, with no warning about them, and rendered."""
import numpy as np

from headless_helpers import SUNLIT_PLANE, run_blender, run_blender_result, script

MAKE = SUNLIT_PLANE + r'''

def image(name, seed):
    img = bpy.data.images.new(name, 8, 8, alpha=True, float_buffer=True)
    img.colorspace_settings.name = "Non-Color"
    px = np.random.default_rng(seed).random((8 * 8, 4)).astype(np.float32)
    px[:, 3] = 1.0
    img.pixels.foreach_set(px.ravel())
    img.pack()  # kept in the saved .blend (a generated image's pixels are not)
    return img

def tex(nt, name, seed, scale=None):
    node = nt.nodes.new("ShaderNodeTexImage")
    node.image = image(name, seed)
    if scale is not None:
        coord, mapping = nt.nodes.new("ShaderNodeTexCoord"), nt.nodes.new("ShaderNodeMapping")
        mapping.inputs["Scale"].default_value = (scale, scale, 1.0)
        nt.links.new(coord.outputs["UV"], mapping.inputs["Vector"])
        nt.links.new(mapping.outputs["Vector"], node.inputs["Vector"])
    return node.outputs["Color"]

mat = bpy.data.materials.new("m")
mat.use_nodes = True
nt = mat.node_tree
bsdf = [n for n in nt.nodes if n.type == "BSDF_PRINCIPLED"][0]
multiply = nt.nodes.new("ShaderNodeMixRGB")
multiply.blend_type = "MULTIPLY"
multiply.inputs["Fac"].default_value = 0.9
nt.links.new(tex(nt, "a", 0), multiply.inputs["Color1"])
nt.links.new(tex(nt, "b", 1, scale=3.0), multiply.inputs["Color2"])
nt.links.new(multiply.outputs["Color"], bsdf.inputs["Base Color"])
add = nt.nodes.new("ShaderNodeMix")
add.data_type = "RGBA"
add.blend_type = "ADD"
sockets = dict((s.identifier, s) for s in add.inputs)
sockets["Factor_Float"].default_value = 0.5
nt.links.new(tex(nt, "c", 2), sockets["A_Color"])
nt.links.new(tex(nt, "d", 3, scale=2.0), sockets["B_Color"])
nt.links.new(add.outputs[2], bsdf.inputs["Emission Color" if "Emission Color" in bsdf.inputs else "Emission"])
bsdf.inputs["Emission Strength"].default_value = 0.5
sep_sym = "ShaderNodeSeparateColor" if bpy.app.version >= (3, 3) else "ShaderNodeSeparateRGB"
sep1, sep2 = nt.nodes.new(sep_sym), nt.nodes.new(sep_sym)
nt.links.new(tex(nt, "g", 6), sep1.inputs[0])
nt.links.new(tex(nt, "h", 7, scale=2.5), sep2.inputs[0])
product = nt.nodes.new("ShaderNodeMath")
product.operation = "MULTIPLY"
nt.links.new(sep1.outputs[0], product.inputs[0])
nt.links.new(sep2.outputs[1], product.inputs[1])
nt.links.new(product.outputs[0], bsdf.inputs["Roughness"])
plane.data.materials.append(mat)
mat2 = bpy.data.materials.new("m2")
mat2.use_nodes = True
nt2 = mat2.node_tree
for n in list(nt2.nodes):
    if n.type == "BSDF_PRINCIPLED":
        nt2.nodes.remove(n)
diffuse = nt2.nodes.new("ShaderNodeBsdfDiffuse")
vmath = nt2.nodes.new("ShaderNodeVectorMath")
vmath.operation = "SUBTRACT"
nt2.links.new(tex(nt2, "e", 4), vmath.inputs[0])
nt2.links.new(tex(nt2, "f", 5, scale=0.5), vmath.inputs[1])
nt2.links.new(vmath.outputs["Vector"], diffuse.inputs["Color"])
out2 = [n for n in nt2.nodes if n.type == "OUTPUT_MATERIAL"][0]
nt2.links.new(diffuse.outputs[0], out2.inputs["Surface"])
plane.data.materials.append(mat2)
bpy.context.view_layer.objects.active = plane
ex = extract.build_scene(bpy.context, scene.parasat)
m, m2 = ex.scene.materials
res = render(ex.scene, "msat")
def desc(image):
    c = image.combination
    return None if c is None else [c.tree.kind, c.tree.operation, c.exact, c.layers[0].uv_transform is not None]
result = {{"version": bpy.app.version_string, "warnings": ex.warnings, "base": desc(m.image),
    "emission": desc(m.parameter_images["emission"]) if "emission" in m.parameter_images else None,
    "roughness": desc(m.parameter_images["roughness"]) if "roughness" in m.parameter_images else None,
    "diffuse": desc(m2.image), "finite": bool(np.isfinite(res.image).all())}}
np.save("IMAGEPATH", res.image)
bpy.ops.wm.save_as_mainfile(filepath="BLENDPATH")
print("RESULT " + json.dumps(result))
_common.disable_addon()
'''


def test_two_images_combined_are_read_in_the_blender_binary(tmp_path, blender_version):
    blend, image = tmp_path / "two.blend", tmp_path / "image.npy"
    r = run_blender_result(tmp_path, MAKE.replace("BLENDPATH", str(blend)).replace("IMAGEPATH", str(image)))
    print(r["version"], r["warnings"], r["base"], r["emission"], r["diffuse"])
    assert not r["warnings"], r["warnings"]
    assert r["base"] == ["MIX", "MULTIPLY", False, True]  # not affine: 4 x 4 parts of the footprint
    assert r["emission"] == ["MIX", "ADD", True, True]  # affine: the averages added
    assert r["diffuse"] == ["VECTOR_MATH", "SUBTRACT", True, True]
    assert r["roughness"] == ["MATH", "MULTIPLY", False, True]  # the second image, mapped
    assert r["finite"]

    # export_scene.py carries the combinations to the scene file, which the CLI renders alike
    from parasat import cli
    from parasat.render import render
    from parasat.scene import load_scene

    npz = tmp_path / "two.npz"
    proc = run_blender("-P", script("export_scene.py"), "--", "--out", npz, blend=blend)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    scene = load_scene(npz)
    assert scene.materials[0].image.combination is not None and scene.materials[1].image.combination is not None
    assert np.abs(render(scene, "msat").image - np.load(image)).max() <= 1e-6
    assert cli.main(["render", str(npz), "-q", "--out", str(tmp_path / "cli.exr")]) == 0
