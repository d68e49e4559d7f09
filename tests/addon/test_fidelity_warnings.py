"""What parasat does not simulate is named: in the extraction, the plan, the panel (operator report
and stored plan) and the exported scene (so render.py and the CLI print it too)."""
import numpy as np
import pytest

import bpy
from addon_helpers import textured_scene


def _tree(plane):
    mat = plane.data.materials[0]
    nt = mat.node_tree
    return nt, next(n for n in nt.nodes if n.type == "TEX_IMAGE"), next(n for n in nt.nodes if n.type == "EMISSION")


def _principled(plane):
    mat = bpy.data.materials.new("p")
    mat.use_nodes = True
    plane.data.materials[0] = mat
    nt = mat.node_tree
    bsdf = next(n for n in nt.nodes if n.type == "BSDF_PRINCIPLED")
    tex = nt.nodes.new("ShaderNodeTexImage")
    tex.image = bpy.data.images["tex"]
    nt.links.new(tex.outputs["Color"], bsdf.inputs["Base Color"])
    return nt, bsdf


def glass(plane):
    nt, _, em = _tree(plane)
    node = nt.nodes.new("ShaderNodeBsdfGlass")
    nt.links.new(node.outputs[0], next(n for n in nt.nodes if n.type == "OUTPUT_MATERIAL").inputs["Surface"])


def noise_colour(plane):
    nt, _, em = _tree(plane)
    noise = nt.nodes.new("ShaderNodeTexNoise")
    nt.links.new(noise.outputs["Color"], em.inputs["Color"])


def noise_roughness(plane):
    nt, bsdf = _principled(plane)
    noise = nt.nodes.new("ShaderNodeTexNoise")
    nt.links.new(noise.outputs["Fac"], bsdf.inputs["Roughness"])


def normal_map(plane):
    nt, bsdf = _principled(plane)
    nmap = nt.nodes.new("ShaderNodeNormalMap")
    nt.links.new(nmap.outputs["Normal"], bsdf.inputs["Normal"])


def bump(plane):
    nt, bsdf = _principled(plane)
    node = nt.nodes.new("ShaderNodeBump")
    nt.links.new(node.outputs["Normal"], bsdf.inputs["Normal"])


def volume(plane):
    nt, _, _ = _tree(plane)
    vol = nt.nodes.new("ShaderNodeVolumePrincipled")
    nt.links.new(vol.outputs[0], next(n for n in nt.nodes if n.type == "OUTPUT_MATERIAL").inputs["Volume"])


def displacement(plane):
    nt, _, _ = _tree(plane)
    disp = nt.nodes.new("ShaderNodeDisplacement")
    nt.links.new(disp.outputs[0], next(n for n in nt.nodes if n.type == "OUTPUT_MATERIAL").inputs["Displacement"])


def mapping(plane):
    nt, tex, _ = _tree(plane)
    node = nt.nodes.new("ShaderNodeMapping")
    nt.links.new(node.outputs[0], tex.inputs["Vector"])


def mix_two_shaders(plane):
    nt, tex, em = _tree(plane)
    mix = nt.nodes.new("ShaderNodeMixShader")
    diffuse = nt.nodes.new("ShaderNodeBsdfDiffuse")
    nt.links.new(em.outputs[0], mix.inputs[1])
    nt.links.new(diffuse.outputs[0], mix.inputs[2])
    nt.links.new(mix.outputs[0], next(n for n in nt.nodes if n.type == "OUTPUT_MATERIAL").inputs["Surface"])


def narrow_area_light(plane):
    data = bpy.data.lights.new("Area", "AREA")
    data.spread = 0.5  # radians: a spread below 180 degrees is not simulated
    ob = bpy.data.objects.new("Area", data)
    bpy.context.scene.collection.objects.link(ob)


def cubic(plane):
    _tree(plane)[1].interpolation = "Cubic"


def box_projection(plane):
    _tree(plane)[1].projection = "BOX"


#: (builder, words every warning for it must contain)
CASES = [
    (glass, ["Glass BSDF"]),
    (noise_colour, ["Noise Texture"]),
    (noise_roughness, ["Roughness", "Noise Texture"]),
    (normal_map, ["Normal", "Normal Map"]),
    (bump, ["Normal", "Bump"]),
    (volume, ["Volume", "Principled Volume"]),
    (displacement, ["Displacement"]),
    (mapping, ["Mapping"]),
    (mix_two_shaders, ["Mix Shader"]),
    (narrow_area_light, ["area light spread"]),
    (cubic, ["Cubic"]),
    (box_projection, ["BOX"]),
]


@pytest.mark.parametrize("builder,words", CASES, ids=[c[0].__name__ for c in CASES])
def test_unsimulated_feature_is_named_everywhere(clean, tmp_path, capfd, builder, words):
    from addon import extract
    from parasat.plan import make_plan
    from parasat.scene import load_scene

    plane = textured_scene(resolution=(8, 6))
    builder(plane)
    ex = extract.build_scene(clean, clean.scene.parasat)
    named = [w for w in ex.warnings if all(word in w for word in words)]
    assert named, ex.warnings
    # carried by the scene (exports) into every plan
    assert all(w in ex.scene.warnings for w in named)
    path = tmp_path / "s.npz"
    ex.scene.save(path)
    plan = make_plan(load_scene(path), "point")
    assert all(w in plan.warnings for w in named) and all(f"WARNING: {w}" in str(plan) for w in named)
    # the panel: the operator reports it and the stored plan shows it
    capfd.readouterr()
    assert bpy.ops.parasat.render() == {"FINISHED"}
    out = "".join(capfd.readouterr())
    assert all(w in clean.scene.parasat.last_plan for w in named)
    assert all(w in out for w in named), out[-2000:]


def test_supported_scene_has_no_warning(clean):
    from addon import extract

    textured_scene(resolution=(8, 6))
    assert extract.build_scene(clean, clean.scene.parasat).warnings == []


def test_old_scene_files_load_with_the_old_meaning(tmp_path):
    """Files written before texture_alpha/srgb_encoded/udim/warnings existed load with defaults."""
    import json

    from parasat.scene import Camera, ImageTexture, Material, Scene, load_scene
    from parasat.texture import Texture

    rgba = np.random.default_rng(0).random((4, 4, 4))
    scene = Scene(camera=Camera(), materials=[Material(image=ImageTexture(Texture(rgba)))])
    path = tmp_path / "new.npz"
    scene.save(path)
    with np.load(path) as data:
        arrays = dict(data)
    header = json.loads(bytes(arrays["header"]).decode())
    header.pop("warnings")
    for m in header["materials"]:
        m.pop("texture_alpha")
        m["image"].pop("alpha_mode")
    arrays["header"] = np.frombuffer(json.dumps(header).encode(), dtype=np.uint8)
    old = tmp_path / "old.npz"
    np.savez(old, **arrays)
    back = load_scene(old)
    assert back.warnings == [] and back.materials[0].texture_alpha == "TRANSPARENCY"
    assert back.materials[0].image.alpha_mode == "STRAIGHT" and back.materials[0].image.srgb_encoded is None
