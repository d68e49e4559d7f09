"""Render a .blend with parasat, headless.

Usage::

    blender -b scene.blend --python-exit-code 1 -P blender_scripts/render.py -- \\
        --out out.exr [--object NAME] [--filter msat] [--sub I J] [--k K] \\
        [--res W H] [--frame N] [--jacobian analytic] [--occluders none|holdout|render]

Registers the add-on from this repository (no install), sets the scene's parasat
settings from the options (the .blend is not saved), runs the ``parasat.render``
operator synchronously on the active object (or ``--object``), writes the EXR and
prints the render plan and time. Exit status: 0 on success, 1 on any error (with a
message on stderr), 2 for bad options; ``--help`` prints the options and exits 0.
"""
from __future__ import annotations

import argparse
import os
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import _common  # noqa: E402

PROG = "render.py"
METHODS = ("point", "bilinear", "mipmap", "sat", "msat", "ewa", "exact")


def parse_args(argv):
    """Options after ``--`` (argparse; exits 2 on bad options, 0 on --help)."""
    parser = argparse.ArgumentParser(
        prog="blender -b FILE.blend --python-exit-code 1 -P blender_scripts/render.py --",
        description="Render the active mesh (or --object) of a .blend with parasat and write an OpenEXR file.")
    parser.add_argument("--out", required=True, metavar="PATH", help="output OpenEXR file (written atomically)")
    parser.add_argument("--object", metavar="NAME", help="mesh object to render (default: the active object)")
    parser.add_argument("--filter", choices=METHODS, help="texture filter (default: the scene's parasat setting)")
    parser.add_argument("--sub", nargs=2, type=int, metavar=("I", "J"),
                        help="msat subdivisions per corner triangle for S/T <= k and S/T > k")
    parser.add_argument("--k", type=float, help="msat threshold on parallelogram/box area ratio, in [0, 1]")
    parser.add_argument("--res", nargs=2, type=int, metavar=("W", "H"),
                        help="render size in pixels (default: the scene's resolution x percentage)")
    parser.add_argument("--frame", type=int, help="scene frame to render (default: the current frame)")
    parser.add_argument("--jacobian", choices=("analytic", "central", "quad"), help="screen-to-texture Jacobian")
    parser.add_argument("--occluders", choices=("none", "holdout", "render"),
                        help="other visible mesh objects: ignored (none), hide what is behind them leaving a "
                             "transparent hole (holdout), or rendered with their materials (render); default: the "
                             "scene's parasat setting (none unless changed)")
    args = parser.parse_args(argv)
    if args.sub is not None and min(args.sub) < 1:
        parser.error(f"--sub I J must be >= 1, got {args.sub[0]} {args.sub[1]}")
    if args.k is not None and not 0.0 <= args.k <= 1.0:
        parser.error(f"--k must be in [0, 1], got {args.k}")
    if args.res is not None and min(args.res) < 1:
        parser.error(f"--res W H must be >= 1, got {args.res[0]} {args.res[1]}")
    if args.sub is not None and args.filter not in (None, "msat"):
        parser.error("--sub only applies to --filter msat")
    return args


def apply_settings(settings, args, out_path):
    """Copy the command-line options onto ``scene.parasat``."""
    if args.filter is not None:
        settings.method = args.filter
    if args.sub is not None:
        settings.sub_i, settings.sub_j = args.sub
    if args.k is not None:
        settings.k = args.k
    if args.jacobian is not None:
        settings.jacobian = args.jacobian
    if args.occluders is not None:
        settings.occluders = args.occluders
    if args.res is not None:
        settings.use_resolution_override = True
        settings.resolution_x, settings.resolution_y = args.res
    settings.exr_path = out_path


def main(argv):
    args = parse_args(argv)
    import bpy

    out_path = _common.check_writable_file(args.out, "EXR")
    _common.enable_addon()
    try:
        context = bpy.context
        scene = context.scene
        _common.select_frame_and_object(context, args.frame, args.object)
        apply_settings(scene.parasat, args, out_path)
        started = time.perf_counter()
        try:
            bpy.ops.parasat.render()
        except RuntimeError as exc:
            message = str(exc).strip()
            if message.startswith("Error: "):
                message = message[len("Error: "):]
            raise _common.ScriptError(message.splitlines()[0] if message else "render failed") from None
        wall = time.perf_counter() - started
        settings = scene.parasat
        if not os.path.isfile(out_path):
            raise _common.ScriptError(f"the render finished but {out_path!r} was not written")
        print("parasat render plan:")
        print(settings.last_plan)
        print(f"parasat render time: {settings.last_time} (wall {wall:.3f} s including scene extraction)")
        print(f"parasat wrote: {out_path}")
    finally:
        _common.disable_addon()


if __name__ == "__main__":
    _common.run(main, PROG)
