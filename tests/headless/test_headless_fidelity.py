"""Blender fidelity (issue 12) in the real Blender binary (3.4 on CI): render-level modifiers, smooth
normals through the 3.x API (calc_normals_split, Auto Smooth, custom split normals), texture alpha
through 3.x socket names, and unsimulated features named in render.py's output and the CLI summary."""
import os
import subprocess
import sys

import numpy as np
import pytest

from headless_helpers import REPO, run_blender, run_blender_result, script

MAKE = r'''
import json, math, sys, bpy, addon_utils
import numpy as np
sys.path.insert(0, {repo!r})
sys.path.insert(0, {scripts!r})
import _common
_common.enable_addon()
from addon import extract
bpy.ops.wm.read_homefile(use_empty=True)
scene = bpy.context.scene
scene.render.resolution_x, scene.render.resolution_y = 24, 18
cam = bpy.data.objects.new("Camera", bpy.data.cameras.new("Camera"))
cam.location = (0.0, -6.0, 0.0)
cam.rotation_euler = (math.radians(90), 0.0, 0.0)
scene.collection.objects.link(cam)
scene.camera = cam
img = bpy.data.images.new("tex", 4, 4, alpha=True)
px = np.ones((4, 4, 4), dtype=np.float32)
px[..., :3] = 0.6
px[0, :, 3] = 0.0
img.pixels.foreach_set(px.ravel())
result = {{}}

def material(name, cutout):
    mat = bpy.data.materials.new(name)
    mat.use_nodes = True
    nt = mat.node_tree
    bsdf = [n for n in nt.nodes if n.type == "BSDF_PRINCIPLED"][0]
    tex = nt.nodes.new("ShaderNodeTexImage")
    tex.image = img
    nt.links.new(tex.outputs["Color"], bsdf.inputs["Base Color"])
    if cutout:
        nt.links.new(tex.outputs["Alpha"], bsdf.inputs["Alpha"])
    return mat

def run(obj):
    bpy.context.view_layer.objects.active = obj
    ex = extract.build_scene(bpy.context, scene.parasat)
    mesh = ex.scene.meshes[0]
    return ex, mesh

# 1. Subdivision at Blender's defaults: render level 2, settings restored
bpy.ops.mesh.primitive_cube_add(size=2.0)
cube = bpy.context.active_object
cube.data.materials.append(material("opaque", False))
sub = cube.modifiers.new("Subdivision", "SUBSURF")
ex, mesh = run(cube)
result["subdiv"] = [int(mesh.triangles.shape[0]), sub.levels, sub.render_levels,
                    len(cube.evaluated_get(bpy.context.evaluated_depsgraph_get()).data.polygons)]
sub.show_render = False
result["subdiv_off_for_render"] = int(run(cube)[1].triangles.shape[0])
sub.show_render = True
result["texture_alpha_colour_only"] = ex.scene.materials[0].texture_alpha
bpy.data.objects.remove(cube)

# 2. smooth normals: flat, Shade Smooth, Auto Smooth at 30 degrees, custom split normals
bpy.ops.mesh.primitive_uv_sphere_add(segments=12, ring_count=6, radius=1.0)
sphere = bpy.context.active_object
sphere.data.materials.append(material("cutout", True))
ex, mesh = run(sphere)
result["flat_normals"] = mesh.normals is None
result["texture_alpha_cutout"] = ex.scene.materials[0].texture_alpha
bpy.ops.object.shade_smooth()
ex, mesh = run(sphere)
vn = np.array([v.normal[:] for v in sphere.data.vertices])  # Blender's own vertex normals
n = mesh.normals / np.linalg.norm(mesh.normals, axis=2, keepdims=True)
result["smooth_dev"] = float(np.abs(n - vn[mesh.triangles]).max())
sphere.data.use_auto_smooth = True
sphere.data.auto_smooth_angle = math.radians(1)  # every edge of a 12 x 6 sphere is sharper: faceted
ex, mesh = run(sphere)
tri = mesh.positions[mesh.triangles]
geo = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
geo /= np.linalg.norm(geo, axis=1, keepdims=True)
n = mesh.normals / np.linalg.norm(mesh.normals, axis=2, keepdims=True)
result["autosmooth_flat_dev"] = float(np.abs(n - geo[:, None, :]).max())
up = [(0.0, 0.0, 1.0)] * len(sphere.data.loops)
sphere.data.normals_split_custom_set(up)
ex, mesh = run(sphere)
n = mesh.normals / np.linalg.norm(mesh.normals, axis=2, keepdims=True)
result["custom_dev"] = float(np.abs(n - np.array([0.0, 0.0, 1.0])).max())
print("RESULT " + json.dumps(result))
_common.disable_addon()
'''


def test_blender_34_render_levels_smooth_normals_and_alpha(tmp_path, blender_version):
    r = run_blender_result(tmp_path, MAKE)
    print(blender_version, r)
    assert r["subdiv"] == [6 * 16 * 2, 1, 2, 6 * 4]  # render level 2; viewport level 1 kept
    assert r["subdiv_off_for_render"] == 12
    assert r["texture_alpha_colour_only"] == "ASSOCIATED" and r["texture_alpha_cutout"] == "TRANSPARENCY"
    assert r["flat_normals"] is True
    assert r["smooth_dev"] < 1e-5  # Shade Smooth: the vertex normals
    assert r["autosmooth_flat_dev"] < 1e-3
    assert r["custom_dev"] < 1e-3


WARN = r'''
import bpy, sys
sys.path.insert(0, {scripts!r})
import make_demo_scene
scene, plane, camera = make_demo_scene.build_demo_scene((16, 9))
mat = plane.material_slots[0].material
nt = mat.node_tree
glass = nt.nodes.new("ShaderNodeBsdfGlass")
out = [n for n in nt.nodes if n.type == "OUTPUT_MATERIAL"][0]
nmap = nt.nodes.new("ShaderNodeNormalMap")
disp = nt.nodes.new("ShaderNodeDisplacement")
nt.links.new(disp.outputs[0], out.inputs["Displacement"])
area_data = bpy.data.lights.new("Area", "AREA")
area_data.spread = 0.5  # radians: a spread below 180 degrees is not simulated
area = bpy.data.objects.new("Area", area_data)
scene.collection.objects.link(area)
bpy.ops.wm.save_as_mainfile(filepath={blend!r})
'''


def test_unsimulated_features_named_by_render_py_and_the_cli(tmp_path, blender_version):
    blend = tmp_path / "warn.blend"
    make = tmp_path / "make.py"
    make.write_text(WARN.format(scripts=os.path.join(REPO, "blender_scripts"), blend=str(blend)))
    proc = run_blender("-P", make)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    out = tmp_path / "out.exr"
    proc = run_blender("-P", script("render.py"), "--", "--out", out, blend=blend)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    for words in (["Displacement"], ["area light spread"]):
        assert any(all(w in l for w in words) and "WARNING" in l for l in proc.stdout.splitlines()), proc.stdout
    npz = tmp_path / "s.npz"
    proc = run_blender("-P", script("export_scene.py"), "--", "--out", npz, blend=blend)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    env = dict(os.environ, PYTHONPATH=os.path.join(REPO, "core"))
    cli = subprocess.run([sys.executable, "-m", "parasat.cli", "render", str(npz), "--out", str(tmp_path / "c.exr"),
                          "--quiet"], capture_output=True, text=True, env=env, timeout=300)
    assert cli.returncode == 0, cli.stdout + cli.stderr
    lines = cli.stdout.splitlines()
    assert any("warning(s)" in l for l in lines), cli.stdout
    assert any(l.startswith("parasat: warning:") and "Displacement" in l for l in lines), cli.stdout
    assert any(l.startswith("parasat: warning:") and "area light spread" in l for l in lines), cli.stdout
