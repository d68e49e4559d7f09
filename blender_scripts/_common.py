"""Shared helpers of the headless scripts (run inside Blender: ``blender -b ... -P script.py -- args``).

The scripts load the add-on straight from this repository (no install): the repository
root goes on ``sys.path`` and the add-on folder ``addon/`` is enabled as the module
``addon``; the add-on then finds the core in ``core/``.
"""
from __future__ import annotations

import os
import sys

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
ADDON_MODULE = "addon"


class ScriptError(Exception):
    """A user-facing failure: printed as ``<script>: error: <message>``, exit status 1."""


class OptionError(ScriptError):
    """A bad option found after parsing (e.g. one the chosen filter does not use): exit status 2."""


def one_line_warnings(prog):
    """Show Python warnings as one ``<prog>: warning: <message>`` line each on stderr."""
    import warnings

    def show(message, category, filename, lineno, file=None, line=None):
        print(f"{prog}: warning: {' '.join(str(message).split())}", file=sys.stderr if file is None else file)

    warnings.showwarning = show


def script_argv(argv=None):
    """The script's own arguments: everything after the first ``--`` (empty if none)."""
    argv = sys.argv if argv is None else argv
    return argv[argv.index("--") + 1:] if "--" in argv else []


def enable_addon():
    """Register the repository's add-on in this Blender session; return its module.

    Raises
    ------
    ScriptError
        If the add-on (or the core it imports) fails to load.
    """
    import addon_utils

    import bpy

    if REPO not in sys.path:
        sys.path.insert(0, REPO)
    # An installed copy (legacy "parasat_addon" or extension "bl_ext.<repo>.parasat_addon") registers the
    # same operator and settings: switch it off for this session (preferences are not saved).
    for entry in list(bpy.context.preferences.addons):
        if entry.module.split(".")[-1] == "parasat_addon":
            addon_utils.disable(entry.module, default_set=False)
    errors = []
    mod = addon_utils.enable(ADDON_MODULE, default_set=False, handle_error=lambda exc: errors.append(exc))
    if mod is None or errors:
        detail = f": {errors[0]}" if errors else ""
        raise ScriptError(f"cannot enable the parasat add-on from {os.path.join(REPO, 'addon')}{detail}")
    return mod


def disable_addon():
    """Unregister the add-on again (quietly if it is not enabled)."""
    import addon_utils

    try:
        addon_utils.disable(ADDON_MODULE, default_set=False)
    except Exception:  # best effort at exit
        pass


def select_object(context, name):
    """Make object *name* the active object of the view layer.

    Raises
    ------
    ScriptError
        If no object has that name or it is not in the current view layer.
    """
    import bpy

    obj = bpy.data.objects.get(name)
    if obj is None:
        names = sorted(o.name for o in bpy.data.objects)
        raise ScriptError(f"no object called {name!r} in this file; objects: {names}")
    if context.view_layer.objects.get(obj.name) is None:
        raise ScriptError(f"object {name!r} is not in view layer {context.view_layer.name!r}")
    context.view_layer.objects.active = obj
    return obj


def select_frame_and_object(context, frame=None, name=None):
    """Go to *frame* (if given) and make the object called *name* active (if given)."""
    if frame is not None:
        context.scene.frame_set(frame)
    if name is not None:
        select_object(context, name)


def _addon_file_module(stem):
    """The add-on's bpy-free module ``addon/<stem>.py``, loaded by path under a private
    name, so the add-on package itself is imported only by :func:`enable_addon`."""
    import importlib.util

    name = f"_parasat_addon_{stem}"
    if name not in sys.modules:
        spec = importlib.util.spec_from_file_location(name, os.path.join(REPO, ADDON_MODULE, f"{stem}.py"))
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        sys.modules[name] = module
    return sys.modules[name]


def frames_module():
    """The add-on's bpy-free ``frames`` module (frame ranges, ``#`` output paths)."""
    return _addon_file_module("frames")


def settings_bridge():
    """The add-on's ``settings_bridge`` (render settings <-> ``scene.parasat``), after
    making the core importable the add-on's way (``core_import.ensure_core``).

    Raises
    ------
    ScriptError
        If the core cannot be imported.
    """
    try:
        _addon_file_module("core_import").ensure_core()
    except ImportError as exc:
        raise ScriptError(f"cannot import the parasat core: {exc}") from None
    return _addon_file_module("settings_bridge")


#: Blender's frame limits (``MINAFRAME``, ``MAXFRAME``: ``Scene.frame_current``; ``frame_start`` and
#: ``frame_end`` from 0), used where ``bpy`` is not importable; inside Blender its own are read.
BLENDER_FRAME_LIMITS = {"frame_current": (-1048574, 1048574), "frame_start": (0, 1048574)}


def blender_frame_limits(prop="frame_current"):
    """``(lowest, highest)`` frame Blender stores in ``Scene.<prop>`` (``frame_current``:
    what ``frame_set`` reaches; ``frame_start``: a scene frame range). Blender clamps
    anything outside silently (checked: 3.4 and 4.5)."""
    try:
        import bpy

        rna = bpy.types.Scene.bl_rna.properties[prop]
        return int(rna.hard_min), int(rna.hard_max)
    except (ImportError, AttributeError, KeyError):
        return BLENDER_FRAME_LIMITS[prop]


def parse_frames_option(parser, text, prop="frame_current"):
    """The frames of a ``--frames A-B[:STEP]`` option as a ``range`` (never a list: a
    range of 10^9 frames costs nothing until it is used); argparse error (exit 2) if
    malformed or outside Blender's frame limits for ``Scene.<prop>``
    (:func:`blender_frame_limits`), before anything is written."""
    frames = frames_module()
    try:
        start, end, step = frames.parse_frame_range(text)
    except ValueError as exc:
        parser.error(f"--frames: {exc}")
    lo, hi = blender_frame_limits(prop)
    if start < lo or end > hi:
        parser.error(f"--frames {text.strip()}: frames must be within {lo}..{hi} (Blender's frame limits; it "
                     f"clamps frames outside them silently), got {start}-{end}")
    return range(start, end + 1, step)


def check_frame_option(parser, frame):
    """Refuse (argparse error, exit 2) a ``--frame N`` outside Blender's frame limits."""
    lo, hi = blender_frame_limits("frame_current")
    if frame is not None and not lo <= frame <= hi:
        parser.error(f"--frame {frame}: must be within {lo}..{hi} (Blender's frame limits)")


def check_writable_file(path, what="output"):
    """Absolute path of *path*, after checking its directory exists and is writable.

    Raises
    ------
    ScriptError
    """
    path = os.path.abspath(path)
    if os.path.isdir(path):
        raise ScriptError(f"{what} path {path!r} is a directory; give a file name")
    directory = os.path.dirname(path)
    if not os.path.isdir(directory):
        raise ScriptError(f"cannot write {what} {path!r}: directory {directory!r} does not exist")
    if not os.access(directory, os.W_OK):
        raise ScriptError(f"cannot write {what} {path!r}: directory {directory!r} is not writable")
    return path


def run(main, prog):
    """Run ``main(argv)`` as a Blender script: exit 0, or print the error and exit 1
    (2 for an :class:`OptionError`). Python warnings are shown as one line each.

    ``SystemExit`` (argparse's ``--help`` -> 0, bad options -> 2) passes through.
    """
    one_line_warnings(prog)
    try:
        main(script_argv())
    except ScriptError as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
        sys.stderr.flush()
        sys.exit(2 if isinstance(exc, OptionError) else 1)
    except SystemExit:
        raise
    except BaseException as exc:  # any unexpected failure must still fail the process
        import traceback

        traceback.print_exc()
        print(f"{prog}: error: {type(exc).__name__}: {exc}", file=sys.stderr)
        sys.stderr.flush()
        sys.exit(1)
    sys.stdout.flush()
