"""Bench (not a test): what the Occluders setting costs and gains when other meshes are in view.

    .venv/bin/python tests/bench/bench_occluders.py [--res W H] [--reference-samples N]

One Blender scene (pip bpy, in-process): a textured ground plane (the active mesh) with a
textured cube standing on it and a sphere beside it, a sun casting their shadows on the
ground, a grey world. parasat renders it through the add-on's extraction with each
Occluders mode (None, Holdout, Render) at the defaults, and Cycles at 16 samples; each
is compared with a Cycles reference (``--reference-samples``, box filter, direct light
only, as the agreement tests), on the whole image and on the pixels the active mesh
covers in the reference's own view (where the ground is seen). Prints the wall time of
each and both RMSEs: the measurement behind the add-on's default.
"""
from __future__ import annotations

import argparse
import math
import os
import sys
import tempfile
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.dirname(os.path.dirname(HERE))
for path in (REPO, os.path.join(REPO, "tests", "addon"), os.path.join(REPO, "core")):
    if path not in sys.path:
        sys.path.insert(0, path)

import bpy  # noqa: E402
from addon_helpers import (emission_material, make_camera, make_image, random_texture,  # noqa: E402,F401
                           render_cycles_exr, setup_cycles_box_filter)


def _principled(name, seed):
    mat = bpy.data.materials.new(name)
    mat.use_nodes = True
    tex = mat.node_tree.nodes.new("ShaderNodeTexImage")
    tex.image = make_image(name, random_texture(32, 32, seed=seed, levels=255))
    tex.interpolation = "Closest"
    mat.node_tree.links.new(tex.outputs["Color"], mat.node_tree.nodes["Principled BSDF"].inputs["Base Color"])
    return mat


def build_scene(resolution):
    """The three meshes, sun, world and camera; the ground is active. Returns the ground."""
    bpy.ops.wm.read_homefile(use_factory_startup=True, use_empty=True)
    scene = bpy.context.scene
    scene.render.resolution_x, scene.render.resolution_y = resolution
    scene.render.resolution_percentage = 100
    bpy.ops.mesh.primitive_plane_add(size=4.0)
    ground = bpy.context.active_object
    ground.data.materials.append(_principled("ground", 1))
    bpy.ops.mesh.primitive_cube_add(size=0.9, location=(-0.4, 0.3, 0.45), rotation=(0, 0, math.radians(25)))
    bpy.context.active_object.data.materials.append(_principled("cube", 2))
    bpy.ops.mesh.primitive_uv_sphere_add(radius=0.45, location=(0.7, -0.3, 0.45))
    bpy.ops.object.shade_smooth()
    bpy.context.active_object.data.materials.append(_principled("sphere", 3))
    sun = bpy.data.objects.new("sun", bpy.data.lights.new("sun", "SUN"))
    sun.data.energy = 3.0
    sun.rotation_euler = (math.radians(40), 0, math.radians(35))
    scene.collection.objects.link(sun)
    world = bpy.data.worlds.new("world")
    world.use_nodes = True
    world.node_tree.nodes["Background"].inputs["Color"].default_value = (0.2, 0.2, 0.2, 1.0)
    scene.world = world
    make_camera(location=(0.0, -4.6, 2.4), rotation=(math.radians(62), 0, 0), lens=40)
    for ob in bpy.context.view_layer.objects:
        ob.select_set(False)
    bpy.context.view_layer.objects.active = ground
    ground.select_set(True)
    setup_cycles_box_filter(scene)
    return ground


def parasat_image(mode):
    """(image (H, W, 4) float64, wall seconds of extraction + render) with Occluders *mode*."""
    import addon_utils  # noqa: F401
    from addon import extract
    from parasat.render import render

    bpy.context.scene.parasat.occluders = mode
    t0 = time.perf_counter()
    ex = extract.build_scene(bpy.context, bpy.context.scene.parasat)
    image = render(ex.scene).image.astype(np.float64)
    return image, time.perf_counter() - t0


def ground_mask(reference_dir, samples):
    """Pixels where the ground is what the camera sees: the reference rendered with the
    ground alone holding out the others (an object-index style mask from a holdout pass)."""
    ground = bpy.context.view_layer.objects.active
    others = [ob for ob in bpy.context.scene.objects if ob.type == "MESH" and ob is not ground]
    for ob in others:
        ob.is_holdout = True
    alpha = render_cycles_exr(os.path.join(reference_dir, "mask.exr"), max(16, samples // 16))[..., 3]
    for ob in others:
        ob.is_holdout = False
    return alpha > 0.999


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--res", type=int, nargs=2, default=(128, 96), metavar=("W", "H"))
    ap.add_argument("--reference-samples", type=int, default=512)
    args = ap.parse_args(argv)
    import addon_utils

    bpy.ops.wm.read_factory_settings(use_empty=True)
    addon_utils.enable("addon", default_set=False)
    build_scene(tuple(args.res))
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        reference = render_cycles_exr(os.path.join(tmp, "ref.exr"), args.reference_samples)
        t_ref = time.perf_counter() - t0
        mask = ground_mask(tmp, args.reference_samples)
        rows = []
        for mode in ("none", "holdout", "render"):
            image, seconds = parasat_image(mode)
            rows.append((f"parasat, Occluders {mode}", image, seconds))
        t0 = time.perf_counter()
        c16 = render_cycles_exr(os.path.join(tmp, "c16.exr"), 16, seed=3)
        rows.append(("Cycles 16 spp", c16, time.perf_counter() - t0))
    print(f"three meshes (ground active, cube, sphere), sun, {args.res[0]} x {args.res[1]}; reference Cycles "
          f"{args.reference_samples} spp ({t_ref:.1f} s); ground seen on {int(mask.sum())} of {mask.size} pixels")
    print(f"{'':28s}{'wall s':>8s}{'RMSE whole':>12s}{'RMSE ground':>13s}")
    for label, image, seconds in rows:
        whole = float(np.sqrt(np.mean((image - reference) ** 2)))
        on_ground = float(np.sqrt(np.mean((image[mask] - reference[mask]) ** 2)))
        print(f"{label:28s}{seconds:8.2f}{whole:12.4f}{on_ground:13.4f}")
    addon_utils.disable("addon", default_set=False)
    sys.stdout.flush()
    os._exit(0)  # pip bpy can hang in its exit handlers (see tests/conftest.py)


if __name__ == "__main__":
    sys.exit(main())
