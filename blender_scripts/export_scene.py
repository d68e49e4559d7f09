"""Export the parasat core scene of a .blend to ``.npz``, so the same render runs without Blender.

Usage::

    blender -b scene.blend --python-exit-code 1 -P blender_scripts/export_scene.py -- \\
        --out scene.npz [--object NAME] [--res W H] [--frame N] [--occluders none|holdout|render]
    blender -b scene.blend --python-exit-code 1 -P blender_scripts/export_scene.py -- \\
        --frames A-B[:STEP] --out DIR/frame_####.npz [--object NAME] [--res W H] [--occluders ...]

The scene is extracted exactly as the ``parasat.render`` operator extracts it (active
object or ``--object``, evaluated mesh, active-render UV map, scene camera, image
texture, lights, world colour; with ``--occluders holdout|render`` the other visible
mesh objects too, after the active one, each with its ``holdout`` flag stored) and
written with :func:`parasat.scene.save_scene` (atomically). With ``--frames`` one file
per frame: the scene goes to each frame in turn (``scene.frame_set``: animated camera,
object, lights and modifiers evaluated there, by the add-on's own extraction) and ``#``
in ``--out`` becomes the frame number as in Blender's output path (``frame_####.npz`` ->
``frame_0007.npz``; no ``#``: 4 digits before the extension); one progress line per
frame; the frames must lie within Blender's frame limits (-1048574..1048574) and
``--out`` must end in ``.npz`` (exit 2 before anything is written). Load a file with :func:`parasat.scene.load_scene` and render it with
:func:`parasat.render.render`, or render them all with ``parasat render-batch``. A scene
file holds the scene, not the render settings (filter, tolerance, edges ...): give those
to ``parasat render`` / ``render-batch``, whose flags are the render settings'
declaration (:mod:`parasat.settings`, docs/settings.md) as render.py's are; the scene
options here (``--res``, ``--occluders``) are the ones render.py and the CLI share. Exit
status 0, 1 on errors, 2 on bad options.
"""
from __future__ import annotations

import argparse
import importlib
import os
import sys
import time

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
    which = parser.add_mutually_exclusive_group()
    which.add_argument("--frame", type=int, help="scene frame (default: the current frame)")
    which.add_argument("--frames", metavar="A-B[:STEP]",
                       help="export frames A to B (every STEP-th): one file per frame, # in --out = frame number")
    parser.add_argument("--occluders", choices=("none", "holdout", "render"),
                        help="other visible mesh objects: left out (none), stored as holdout meshes (holdout) or "
                             "stored with their materials (render); default: the scene's parasat setting")
    args = parser.parse_args(argv)
    args.frame_list = None
    if os.path.splitext(args.out)[1].lower() != ".npz":
        parser.error(f"--out must end in .npz (a parasat scene archive), got {args.out!r}")
    _common.check_frame_option(parser, args.frame)
    if args.frames is not None:  # a range (frame_set reaches Blender's whole frame range, negative frames too)
        args.frame_list = _common.parse_frames_option(parser, args.frames, "frame_current")
    if args.res is not None and min(args.res) < 1:
        parser.error(f"--res W H must be >= 1, got {args.res[0]} {args.res[1]}")
    return args


def export_frame(extract, context, settings, obj, out_path):
    """Extract the scene at the current frame and write it to *out_path*; returns the extraction."""
    try:
        extraction = extract.build_scene(context, settings, obj)
    except extract.ExtractionError as exc:
        raise _common.ScriptError(str(exc)) from None
    for text in extraction.warnings:
        print(f"{PROG}: warning: {text}", file=sys.stderr)
    from parasat.scene import save_scene

    save_scene(extraction.scene, out_path)
    return extraction


def main(argv):
    args = parse_args(argv)
    import bpy

    frame_path = _common.frames_module().frame_path

    if args.frame_list is None:
        targets = [(None, _common.check_writable_file(args.out, "scene"))]
    else:
        template = os.path.abspath(args.out)  # frame_path changes the file name only: one directory
        _common.check_writable_file(os.path.join(os.path.dirname(template), "x.npz"), "scene")
        targets = ((f, frame_path(template, f)) for f in args.frame_list)
    mod = _common.enable_addon()
    try:
        context = bpy.context
        scene = context.scene
        _common.select_frame_and_object(context, args.frame, args.object)
        obj = context.view_layer.objects.active
        settings = scene.parasat
        if args.occluders is not None:
            settings.occluders = args.occluders
        if args.res is not None:
            settings.use_resolution_override = True
            settings.resolution_x, settings.resolution_y = args.res
        extract = importlib.import_module(f"{mod.__name__}.extract")
        for k, (frame, out_path) in enumerate(targets):
            started = time.perf_counter()
            if frame is not None:
                scene.frame_set(frame)
            extraction = export_frame(extract, context, settings, obj, out_path)
            w, h = extraction.resolution
            where = "" if frame is None else f"frame {frame} ({k + 1}/{len(args.frame_list)}): "
            print(f"{where}parasat scene {extraction.scene.name!r} ({w} x {h}) written to {out_path}"
                  + ("" if frame is None else f" in {time.perf_counter() - started:.2f} s"), flush=True)
    finally:
        _common.disable_addon()


if __name__ == "__main__":
    _common.run(main, PROG)
