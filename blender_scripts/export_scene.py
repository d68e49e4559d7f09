"""Export the parasat core scene of a .blend to ``.npz``, so the same render runs without Blender.

Usage::

    blender -b scene.blend --python-exit-code 1 -P blender_scripts/export_scene.py -- \\
        --out scene.npz [--object NAME] [--res W H] [--frame N] [--occluders none|holdout|render]

The scene is extracted exactly as the ``parasat.render`` operator extracts it (active
object or ``--object``, evaluated mesh, active-render UV map, scene camera, image
texture, lights, world colour; with ``--occluders holdout|render`` the other visible
mesh objects too, after the active one, each with its ``holdout`` flag stored) and
written with :func:`parasat.scene.save_scene` (atomically). Load it with :func:`parasat.scene.load_scene` and render it with
:func:`parasat.render.render`. Exit status 0, 1 on errors, 2 on bad options.
"""
from __future__ import annotations

import argparse
import importlib
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import _common  # noqa: E402

PROG = "export_scene.py"


def parse_args(argv):
    parser = argparse.ArgumentParser(
        prog="blender -b FILE.blend --python-exit-code 1 -P blender_scripts/export_scene.py --",
        description="Write the parasat core scene (.npz) of the active mesh (or --object) of a .blend.")
    parser.add_argument("--out", required=True, metavar="PATH", help="output .npz file")
    parser.add_argument("--object", metavar="NAME", help="mesh object (default: the active object)")
    parser.add_argument("--res", nargs=2, type=int, metavar=("W", "H"),
                        help="render size in pixels (default: the scene's resolution x percentage)")
    parser.add_argument("--frame", type=int, help="scene frame (default: the current frame)")
    parser.add_argument("--occluders", choices=("none", "holdout", "render"),
                        help="other visible mesh objects: left out (none), stored as holdout meshes (holdout) or "
                             "stored with their materials (render); default: the scene's parasat setting")
    args = parser.parse_args(argv)
    if args.res is not None and min(args.res) < 1:
        parser.error(f"--res W H must be >= 1, got {args.res[0]} {args.res[1]}")
    return args


def main(argv):
    args = parse_args(argv)
    import bpy

    out_path = _common.check_writable_file(args.out, "scene")
    mod = _common.enable_addon()
    try:
        context = bpy.context
        scene = context.scene
        _common.select_frame_and_object(context, args.frame, args.object)
        settings = scene.parasat
        if args.occluders is not None:
            settings.occluders = args.occluders
        if args.res is not None:
            settings.use_resolution_override = True
            settings.resolution_x, settings.resolution_y = args.res
        extract = importlib.import_module(f"{mod.__name__}.extract")
        try:
            extraction = extract.build_scene(context, settings)
        except extract.ExtractionError as exc:
            raise _common.ScriptError(str(exc)) from None
        for text in extraction.warnings:
            print(f"{PROG}: warning: {text}", file=sys.stderr)
        from parasat.scene import save_scene

        save_scene(extraction.scene, out_path)
        w, h = extraction.resolution
        print(f"parasat scene {extraction.scene.name!r} ({w} x {h}) written to {out_path}")
    finally:
        _common.disable_addon()


if __name__ == "__main__":
    _common.run(main, PROG)
