"""An object's own Ray Visibility read by the add-on in the real Blender binary (3.4 on CI;
the same ``Object.visible_camera`` / ``visible_shadow`` / ``visible_diffuse`` /
``visible_glossy`` properties as 4.5 and 5.0) and rendered against that Blender's Cycles.

A grey ground plane (Diffuse BSDF) and a cube above it, 48 x 36 px: the cube hidden from
the camera under a sun (its shadow shows), and diffuse-invisible under a uniform world
(Cycles 3.4 as 4.5: the ground is not darkened). Whole-image RMSE against Cycles at 1024
samples must be at or below Cycles at 16 (box filter 1 px, no bounces, transparent film).
"""
from headless_helpers import run_blender_result

MAKE = r'''
import json, math, sys, bpy
import numpy as np
sys.path.insert(0, {repo!r})
sys.path.insert(0, {scripts!r})
import _common
_common.enable_addon()
import bench_cycles
from addon import extract
from parasat.render import render

def build(light, flags):
    bpy.ops.wm.read_homefile(use_empty=True)
    scene = bpy.context.scene
    scene.render.resolution_x, scene.render.resolution_y = 48, 36
    scene.render.resolution_percentage = 100
    bpy.ops.mesh.primitive_plane_add(size=4.0)
    ground = bpy.context.active_object
    mat = bpy.data.materials.new("grey")
    mat.use_nodes = True
    nt = mat.node_tree
    nt.nodes.remove([n for n in nt.nodes if n.type == "BSDF_PRINCIPLED"][0])
    bsdf = nt.nodes.new("ShaderNodeBsdfDiffuse")
    bsdf.inputs["Color"].default_value = (0.7, 0.7, 0.7, 1.0)
    out = [n for n in nt.nodes if n.type == "OUTPUT_MATERIAL"][0]
    nt.links.new(bsdf.outputs["BSDF"], out.inputs["Surface"])
    ground.data.materials.append(mat)
    bpy.ops.mesh.primitive_cube_add(size=0.8, location=(0.2, 0.3, 0.75))
    cube = bpy.context.active_object
    cube.data.materials.append(mat)
    for k, v in flags.items():
        setattr(cube, k, v)
    world = bpy.data.worlds.new("w")
    world.use_nodes = True
    grey = 0.0 if light == "sun" else 0.6
    world.node_tree.nodes["Background"].inputs["Color"].default_value = (grey, grey, grey, 1.0)
    scene.world = world
    if light == "sun":
        sun = bpy.data.objects.new("sun", bpy.data.lights.new("sun", "SUN"))
        sun.data.energy, sun.data.angle = 3.0, 0.0
        sun.rotation_euler = (math.radians(35), 0, math.radians(-40))
        scene.collection.objects.link(sun)
    cam = bpy.data.objects.new("Camera", bpy.data.cameras.new("Camera"))
    cam.location, cam.rotation_euler, cam.data.lens = (0.0, -4.4, 3.2), (math.radians(52), 0, 0), 32
    scene.collection.objects.link(cam)
    scene.camera = cam
    bpy.context.view_layer.objects.active = ground
    scene.parasat.occluders = "render"
    bench_cycles.setup_cycles(scene, 0, threads=0)  # transparent film for both renders
    return scene

def cycles(scene, samples, seed, path):
    bench_cycles.setup_cycles(scene, seed, threads=0)
    scene.cycles.samples = samples
    scene.render.filepath = path
    bpy.ops.render.render(write_still=True)
    img = bpy.data.images.load(path)
    w, h = img.size
    px = np.empty(w * h * 4, dtype=np.float32)
    img.pixels.foreach_get(px)
    return px.reshape(h, w, 4).astype(np.float64)

result = {{"version": bpy.app.version_string}}
for label, light, flags in (("camera off, sun", "sun", {{"visible_camera": False}}),
                            ("diffuse off, world", "world", {{"visible_diffuse": False}})):
    scene = build(light, flags)
    ex = extract.build_scene(bpy.context, scene.parasat)
    ours = render(ex.scene, "msat").image.astype(np.float64)
    ref = cycles(scene, 1024, 0, {tmp!r} + "/ref.exr")
    c16 = cycles(scene, 16, 3, {tmp!r} + "/c16.exr")
    rmse = lambda a: float(np.sqrt(np.mean((a - ref) ** 2)))
    cube = ex.scene.meshes[1]
    result[label] = {{"ours": rmse(ours), "cycles16": rmse(c16), "warnings": ex.warnings,
                      "flags": [cube.visible_camera, cube.visible_shadow, cube.visible_diffuse, cube.visible_glossy]}}
print("RESULT " + json.dumps(result))
'''


def test_object_ray_visibility_in_the_blender_binary_matches_its_cycles(tmp_path, blender_version):
    result = run_blender_result(tmp_path, MAKE.replace("{tmp!r}", repr(str(tmp_path))))
    for label, flags in (("camera off, sun", [False, True, True, True]),
                         ("diffuse off, world", [True, True, False, True])):
        r = result[label]
        print(f"\nBlender {result['version']}, {label}: whole-image RMSE against Cycles 1024 spp: parasat "
              f"{r['ours']:.4f}, Cycles 16 spp {r['cycles16']:.4f}")
        assert r["flags"] == flags
        assert not [w for w in r["warnings"] if "not supported" in w or "not simulated" in w], r["warnings"]
        assert r["ours"] <= r["cycles16"]
