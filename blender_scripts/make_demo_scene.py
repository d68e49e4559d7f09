"""Build the demo .blend from nothing: the paper's figure 4 checkerboard plane.

Usage::

    blender -b --python-exit-code 1 -P blender_scripts/make_demo_scene.py -- OUT.blend [--res W H]

A large ground plane (400 m x 400 m) textured with a generated black-and-white
checker image (8 x 8 squares per image, repeat; the UVs span 50 periods, so one
square is 1 m), an Emission material whose colour is an Image Texture node with
Closest interpolation, and a camera 1.5 m above the plane looking towards the
horizon: the far part of the plane is where point sampling turns to moire. The
image is packed into the .blend. Works in Blender 3.4 and 4.x (also as pip ``bpy``:
import this file and call :func:`build_demo_scene`).
"""
from __future__ import annotations

import argparse
import math
import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import _common  # noqa: E402

PLANE_SIZE = 400.0          # metres
UV_PERIODS = 50.0           # texture repeats across the plane
CHECKS_PER_IMAGE = 8        # squares per image side
TEXELS_PER_CHECK = 16       # image is CHECKS_PER_IMAGE * TEXELS_PER_CHECK texels square


def checker_pixels(checks=CHECKS_PER_IMAGE, texels=TEXELS_PER_CHECK) -> np.ndarray:
    """RGBA float32 checker, shape (n, n, 4) with n = checks * texels; texel (0, 0) is white.

    Values are exactly 0 or 1 (identical in sRGB and linear).
    """
    n = checks * texels
    idx = np.arange(n) // texels
    white = ((idx[:, None] + idx[None, :]) % 2 == 0).astype(np.float32)
    px = np.ones((n, n, 4), dtype=np.float32)
    px[:, :, :3] = white[:, :, None]
    return px


def build_demo_scene(resolution=(640, 360), pack=True):
    """Replace the current file's content with the demo scene; return ``(scene, plane, camera)``.

    Parameters
    ----------
    resolution : (int, int)
        Render size in pixels (resolution percentage is set to 100).
    pack : bool
        Pack the generated image into the .blend (needed for the image to survive a save).
    """
    import bpy

    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    scene.name = "parasat_demo"
    scene.render.resolution_x, scene.render.resolution_y = int(resolution[0]), int(resolution[1])
    scene.render.resolution_percentage = 100
    scene.render.engine = "CYCLES"
    scene.view_settings.view_transform = "Standard"
    scene.view_settings.look = "None"
    scene.view_settings.exposure = 0.0
    scene.view_settings.gamma = 1.0

    world = bpy.data.worlds.new("parasat_world")
    world.color = (0.0, 0.0, 0.0)
    world.use_nodes = True
    bg = world.node_tree.nodes.get("Background")
    if bg is not None:
        bg.inputs["Color"].default_value = (0.0, 0.0, 0.0, 1.0)
        bg.inputs["Strength"].default_value = 1.0
    scene.world = world

    n = CHECKS_PER_IMAGE * TEXELS_PER_CHECK
    image = bpy.data.images.new("checker", n, n, alpha=True)
    image.pixels.foreach_set(checker_pixels().reshape(-1))
    image.update()
    if pack:
        image.pack()

    half = PLANE_SIZE / 2.0
    mesh = bpy.data.meshes.new("checker_plane")
    mesh.from_pydata([(-half, -half, 0.0), (half, -half, 0.0), (half, half, 0.0), (-half, half, 0.0)], [],
                     [(0, 1, 2, 3)])
    mesh.update()
    uv = mesh.uv_layers.new(name="UVMap")
    corner_uv = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], dtype=np.float32) * UV_PERIODS
    loop_vertex = np.empty(len(mesh.loops), dtype=np.int32)
    mesh.loops.foreach_get("vertex_index", loop_vertex)
    uv.data.foreach_set("uv", corner_uv[loop_vertex].reshape(-1))

    mat = bpy.data.materials.new("checker_emission")
    mat.use_nodes = True
    nodes, links = mat.node_tree.nodes, mat.node_tree.links
    for node in list(nodes):
        nodes.remove(node)
    out = nodes.new("ShaderNodeOutputMaterial")
    out.location = (300, 0)
    emission = nodes.new("ShaderNodeEmission")
    emission.location = (100, 0)
    emission.inputs["Strength"].default_value = 1.0
    tex = nodes.new("ShaderNodeTexImage")
    tex.location = (-200, 0)
    tex.image = image
    tex.interpolation = "Closest"
    tex.extension = "REPEAT"
    links.new(tex.outputs["Color"], emission.inputs["Color"])
    links.new(emission.outputs["Emission"], out.inputs["Surface"])
    mesh.materials.append(mat)

    plane = bpy.data.objects.new("CheckerPlane", mesh)
    scene.collection.objects.link(plane)

    cam_data = bpy.data.cameras.new("Camera")
    cam_data.lens = 35.0
    cam_data.clip_start = 0.1
    cam_data.clip_end = 1000.0
    camera = bpy.data.objects.new("Camera", cam_data)
    camera.location = (0.0, -half + 10.0, 1.5)
    camera.rotation_euler = (math.radians(84.0), 0.0, 0.0)
    scene.collection.objects.link(camera)
    scene.camera = camera

    bpy.context.view_layer.objects.active = plane
    plane.select_set(True)
    return scene, plane, camera


def main(argv):
    import bpy

    parser = argparse.ArgumentParser(
        prog="blender -b --python-exit-code 1 -P blender_scripts/make_demo_scene.py --",
        description="Write the parasat demo scene (checkerboard plane to the horizon) to a .blend file.")
    parser.add_argument("out", metavar="OUT.blend", help="where to save the .blend")
    parser.add_argument("--res", nargs=2, type=int, default=(640, 360), metavar=("W", "H"),
                        help="render resolution stored in the file (default 640 360)")
    args = parser.parse_args(argv)
    if min(args.res) < 1:
        parser.error(f"--res W H must be >= 1, got {args.res[0]} {args.res[1]}")
    out = _common.check_writable_file(args.out, ".blend")
    build_demo_scene(args.res)
    result = bpy.ops.wm.save_as_mainfile(filepath=out, check_existing=False)
    if "FINISHED" not in result or not os.path.isfile(out):
        raise _common.ScriptError(f"could not save {out!r}")
    print(f"parasat demo scene written to {out}")


if __name__ == "__main__":
    _common.run(main, "make_demo_scene.py")
