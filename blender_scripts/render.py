"""Render a .blend with parasat, headless.

Usage::

    blender -b scene.blend --python-exit-code 1 -P blender_scripts/render.py -- \\
        --out out.exr [--object NAME] [--res W H] [--frame N] [--occluders none|holdout|render] \\
        [render settings: --filter msat --sub I J --k K --tolerance TAU --no-edges --no-split ...]
    blender -b scene.blend --python-exit-code 1 -P blender_scripts/render.py -- \\
        --frames A-B[:STEP] --out DIR/frame_####.exr [options as above]

Registers the add-on from this repository (no install), sets the scene's parasat
settings from the options (the .blend is not saved), runs the ``parasat.render``
operator synchronously on the active object (or ``--object``), writes the output and
prints the render plan and time. With ``--frames`` it runs the ``parasat.render_animation``
operator over that range instead: one EXR per frame, ``#`` in ``--out`` replaced by the
frame number as in Blender's output path, one progress line per frame; a failed frame
stops the run (the frames before it are written). ``--out`` names the format: ``.exr`` writes linear
OpenEXR, ``.png`` an 8-bit sRGB preview; any other extension is refused. The render
settings' flags are those of ``parasat render`` (the core's declaration,
:mod:`parasat.settings`; docs/settings.md), a flag not given keeps the scene's parasat
setting. Options are honoured exactly or refused: a filter option of another filter
(``--sub``/``--k`` with a filter other than msat), values beyond the core's limits, or a
value the scene settings cannot hold exit 2. Exit
status: 0 on success, 1 on any error (with a message on stderr), 2 for bad options;
``--help`` prints the options and exits 0. Warnings are printed as one line each.
"""
from __future__ import annotations

import argparse
import os
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import _common  # noqa: E402

PROG = "render.py"


def build_parser():
    """The argument parser of the options after ``--`` (the render settings' flags from
    their declaration, as ``parasat render`` has them)."""
    parser = argparse.ArgumentParser(
        prog="blender -b FILE.blend --python-exit-code 1 -P blender_scripts/render.py --",
        description="Render the active mesh (or --object) of a .blend with parasat and write an OpenEXR or PNG "
                    "file.")
    parser.add_argument("--out", required=True, metavar="PATH",
                        help="output file, written atomically: .exr (linear OpenEXR) or .png (8-bit sRGB preview)")
    parser.add_argument("--object", metavar="NAME", help="mesh object to render (default: the active object)")
    parser.add_argument("--res", nargs=2, type=int, metavar=("W", "H"),
                        help="render size in pixels (default: the scene's resolution x percentage)")
    which = parser.add_mutually_exclusive_group()
    which.add_argument("--frame", type=int, help="scene frame to render (default: the current frame)")
    which.add_argument("--frames", metavar="A-B[:STEP]",
                       help="render frames A to B (every STEP-th) into one EXR each; # in --out = frame number")
    parser.add_argument("--occluders", choices=("none", "holdout", "render"),
                        help="other visible mesh objects: ignored (none), hide what is behind them leaving a "
                             "transparent hole (holdout), or rendered with their materials (render); default: the "
                             "scene's parasat setting (none unless changed)")
    # the render settings, as parasat render has them; a flag not given keeps the scene's setting
    _common.settings_bridge().add_arguments(parser, "render_script")
    return parser


def parse_args(argv):
    """Options after ``--`` (argparse; exits 2 on bad options, 0 on --help)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.res is not None and min(args.res) < 1:
        parser.error(f"--res W H must be >= 1, got {args.res[0]} {args.res[1]}")
    args.frame_list = None
    _common.check_frame_option(parser, args.frame)
    if args.frames is not None:  # a range; the scene's frame range holds frames from 0 only
        args.frame_list = _common.parse_frames_option(parser, args.frames, "frame_start")
        if not args.out.lower().endswith(".exr"):
            parser.error(f"--frames writes OpenEXR files: --out must end in .exr, got {args.out!r}")
    return args  # the settings are checked by their declaration: check_request


OUT_FORMATS = {".exr": "EXR", ".png": "PNG"}
#: Each format's name and the first bytes of its files (the written files are checked).
FORMAT_MAGIC = {"EXR": ("an OpenEXR", b"v/1\x01"), "PNG": ("a PNG", b"\x89PNG\r\n\x1a\n")}


def check_written(path, out_format):
    """Raise :class:`_common.ScriptError` unless *path* exists and is an *out_format* file (by its first bytes)."""
    name, magic = FORMAT_MAGIC[out_format]
    try:
        with open(path, "rb") as fh:
            head = fh.read(len(magic))
    except OSError:
        raise _common.ScriptError(f"the render finished but {path!r} was not written") from None
    if head != magic:
        raise _common.ScriptError(f"the render finished but {path!r} is not {name} file (it starts with {head!r})")


def requested_settings(args) -> dict:
    """The render settings given on the command line, by name (:func:`parasat.settings.given_settings`)."""
    return _common.settings_bridge().given_settings(args, "render_script")


def check_request(settings, args):
    """Refuse options that would not be honoured exactly (exit 2), with the core's checks.

    The render settings given go through their declaration
    (:func:`parasat.settings.validate_settings`) for the filter from ``--filter`` or the
    scene's setting: refused if that filter does not take one (``--sub``/``--k`` with
    another filter than msat) or a value is out of its range; the message starts with
    the flag. ``--res`` sides must be within the core's largest dimension (the
    pixel-count and memory limit is the operator's, the same core check as for the panel).
    """
    from parasat.limits import MAX_RENDER_DIMENSION, LimitError, check_int
    from parasat.settings import flag_message, validate_settings

    given = requested_settings(args)
    try:
        validate_settings({"method": settings.method, **given})
    except ValueError as exc:
        raise _common.OptionError(flag_message(exc)) from None
    try:
        if args.res is not None:
            for name, value in zip(("W", "H"), args.res):
                check_int(f"--res {name}", value, 1, MAX_RENDER_DIMENSION)
    except LimitError as exc:
        raise _common.OptionError(str(exc)) from None


def check_settings_hold(settings, args):
    """Refuse (exit 2) if the resolution override did not store exactly the size asked for
    (Blender clamps properties to their range silently; the render settings are checked
    as they are stored, :func:`apply_settings`)."""
    if args.res is None:
        return
    for option, prop, value in (("--res W", "resolution_x", args.res[0]), ("--res H", "resolution_y", args.res[1])):
        stored = getattr(settings, prop)
        if stored != value:
            raise _common.OptionError(f"{option} {value} cannot be honoured: the scene setting holds {stored}")


def write_png_from_image(image_name, out_path):
    """Write the rendered float image datablock *image_name* as an sRGB PNG, atomically."""
    import bpy
    import numpy as np

    from parasat.imageio import write_png

    image = bpy.data.images.get(image_name)
    if image is None:
        raise _common.ScriptError(f"the render finished but image {image_name!r} is missing")
    w, h = image.size
    px = np.empty(w * h * 4, dtype=np.float32)
    image.pixels.foreach_get(px)
    try:
        write_png(out_path, px.reshape(h, w, 4))
    except OSError as exc:
        raise _common.ScriptError(str(exc)) from None


def apply_settings(settings, args, out_path):
    """Copy the command-line options onto ``scene.parasat`` (*out_path*: the EXR path, or
    "" when the output is a PNG written from the image afterwards); the render settings
    through the add-on's bridge, which refuses (exit 2) a value the property cannot hold."""
    try:
        _common.settings_bridge().store_settings(settings, requested_settings(args))
    except (ValueError, TypeError, OverflowError) as exc:
        raise _common.OptionError(str(exc)) from None
    if args.occluders is not None:
        settings.occluders = args.occluders
    if args.res is not None:
        settings.use_resolution_override = True
        settings.resolution_x, settings.resolution_y = args.res
    settings.exr_path = out_path


def _operator_message(exc):
    message = str(exc).strip()
    if message.startswith("Error: "):
        message = message[len("Error: "):]
    return message.splitlines()[0] if message else "render failed"


def render_frames(scene, args, template):
    """Render ``args.frame_list`` with the ``parasat.render_animation`` operator (one
    progress line per frame: the operator's reports) and check every file was written."""
    import bpy

    frames = args.frame_list
    scene.frame_start, scene.frame_end = frames[0], frames[-1]
    scene.frame_step = frames[1] - frames[0] if len(frames) > 1 else 1
    scene.parasat.animation_path = template
    scene.parasat.exr_path = ""
    started = time.perf_counter()
    try:
        bpy.ops.parasat.render_animation()
    except RuntimeError as exc:
        raise _common.ScriptError(_operator_message(exc)) from None
    frame_path = _common.frames_module().frame_path
    missing = [frame_path(template, f) for f in frames if not os.path.isfile(frame_path(template, f))]
    if missing:
        raise _common.ScriptError(f"the animation finished but {len(missing)} frame(s) were not written: {missing}")
    for f in frames:  # whatever the extension's case (.EXR), each file must be OpenEXR
        check_written(frame_path(template, f), "EXR")
    print(f"parasat rendered {len(frames)} frames in {time.perf_counter() - started:.2f} s: "
          f"{frame_path(template, frames[0])} ... {frame_path(template, frames[-1])}")


def output_target(args, what):
    """``--out`` as an absolute path, with the panel's rules.

    ``//`` is the .blend file's folder, refused in an unsaved file with the panel's message
    (the add-on's ``frames.output_path``). With ``--frames`` missing folders are created by
    Render Animation, as from the panel; a single frame's folder must exist.

    Raises
    ------
    _common.ScriptError
    """
    import bpy

    try:
        path = _common.frames_module().output_path(args.out, bpy.data.filepath, "--out")
    except ValueError as exc:
        raise _common.ScriptError(str(exc)) from None
    if args.frame_list is None:
        return _common.check_writable_file(path, what)
    if os.path.isdir(path):
        raise _common.ScriptError(f"--out {path!r} is a directory; give a file name such as frame_####.exr")
    return path


def main(argv):
    args = parse_args(argv)
    import bpy

    out_format = OUT_FORMATS.get(os.path.splitext(args.out)[1].lower())
    out_path = output_target(args, out_format or "output")
    if out_format is None:
        raise _common.OptionError(f"--out {args.out}: the extension must be .exr (OpenEXR) or .png (sRGB "
                                  f"preview); the format is taken from it")
    _common.enable_addon()
    try:
        context = bpy.context
        scene = context.scene
        _common.select_frame_and_object(context, args.frame, args.object)
        check_request(scene.parasat, args)
        apply_settings(scene.parasat, args, out_path if out_format == "EXR" else "")
        check_settings_hold(scene.parasat, args)
        if args.frame_list is not None:
            render_frames(scene, args, out_path)
            return
        started = time.perf_counter()
        try:
            bpy.ops.parasat.render()
        except RuntimeError as exc:
            raise _common.ScriptError(_operator_message(exc)) from None
        wall = time.perf_counter() - started
        settings = scene.parasat
        if out_format == "PNG":
            write_png_from_image(settings.last_image, out_path)
        check_written(out_path, out_format)
        print("parasat render plan:")
        print(settings.last_plan)
        print(f"parasat render time: {settings.last_time} (wall {wall:.3f} s including scene extraction)")
        print(f"parasat wrote: {out_path}")
    finally:
        _common.disable_addon()


if __name__ == "__main__":
    _common.run(main, PROG)
