"""The ``parasat.render`` operator ("Render Active Mesh").

Flow: read the Blender scene into a core scene on the main thread (pure numpy from
then on), run the core renderer, then write the image datablock (and the optional
EXR) on the main thread. Interactively the core render runs in a Python thread: it
touches no Blender data; a modal timer polls its progress and Esc sets the cancel
flag the renderer checks between tiles. In background mode (``blender -b``, tests)
and when called from scripts (``bpy.ops.parasat.render()``, EXEC) it runs
synchronously. Any failure reports an error and returns CANCELLED with nothing
changed: no image created or modified, no file written, no stored summary changed.
"""
from __future__ import annotations

import os
import threading
import time
import warnings as pywarnings

import bpy

from . import extract, output
from .core_import import ensure_core
from .properties import DEFAULT_IMAGE_NAME


def render_options(settings) -> dict:
    """Keyword arguments for ``parasat.render.render`` from the scene settings."""
    from parasat.plan import DEFAULT_TOLERANCE

    opts = {"method": settings.method, "jacobian": settings.jacobian, "edges": bool(settings.exact_edges)}
    # the property is float32: its default stands for the core's default (msat keeps its
    # two-level rule); any other value is the knob, msat's staircase bound included
    if abs(float(settings.tolerance) - DEFAULT_TOLERANCE) > 1e-6 * DEFAULT_TOLERANCE:
        opts["tolerance"] = float(settings.tolerance)
    if settings.method == "msat":
        opts["subdivisions"] = (int(settings.sub_i), int(settings.sub_j))
        opts["k"] = float(settings.k)
    return opts


def exr_target(settings):
    """Absolute EXR path from the settings ('' when none), checked writable.

    Raises
    ------
    extract.ExtractionError
        If the directory does not exist or is not writable, or the path is a directory.
    """
    raw = settings.exr_path.strip()
    if not raw:
        return ""
    path = os.path.abspath(bpy.path.abspath(raw))
    if os.path.isdir(path):
        raise extract.ExtractionError(f"EXR path {path!r} is a directory; give a file name ending in .exr")
    directory = os.path.dirname(path)
    if not os.path.isdir(directory):
        raise extract.ExtractionError(f"cannot write EXR {path!r}: directory {directory!r} does not exist")
    if not os.access(directory, os.W_OK):
        raise extract.ExtractionError(f"cannot write EXR {path!r}: directory {directory!r} is not writable")
    return path


class RenderJob:
    """One core render, safe to run off the main thread (it holds no Blender data)."""

    def __init__(self, extraction, options, image_name, exr_path):
        self.extraction = extraction
        self.options = options
        self.image_name = image_name
        self.exr_path = exr_path
        self.progress = 0.0
        self.cancel_requested = False
        self.result = None
        self.error = None
        self.cancelled = False
        self.done = False
        self.caught_warnings = []

    def _progress(self, fraction):
        self.progress = float(fraction)

    def _should_cancel(self):
        return self.cancel_requested

    def run(self, record_warnings=True):
        """Render; sets ``result``, or ``cancelled``, or ``error``; then ``done``."""
        core = ensure_core()
        from parasat.render import RenderCancelled, render

        try:
            if record_warnings:
                with pywarnings.catch_warnings(record=True) as caught:
                    pywarnings.simplefilter("always")
                    self.result = render(self.extraction.scene, progress=self._progress,
                                         should_cancel=self._should_cancel, **self.options)
                self.caught_warnings = [str(w.message) for w in caught]
            else:
                self.result = render(self.extraction.scene, progress=self._progress,
                                     should_cancel=self._should_cancel, **self.options)
        except RenderCancelled:
            self.cancelled = True
        except Exception as exc:  # reported to the user on the main thread
            self.error = exc
        finally:
            self.done = True
        del core


def _error_text(exc) -> str:
    ensure_core()
    from parasat.errors import SceneError

    if isinstance(exc, SceneError):
        return f"parasat: scene cannot be rendered: {exc}"
    if isinstance(exc, (extract.ExtractionError, output.OutputError, ValueError)):
        return f"parasat: {exc}"
    return f"parasat: render failed: {type(exc).__name__}: {exc}"


def finish(context, job, report):
    """Write the outputs of a finished *job* on the main thread; return the operator result.

    A cancelled or failed job changes nothing (previous image, files and stored summary
    stay as they were). *report* is ``Operator.report``.
    """
    if job.cancelled:
        report({"WARNING"}, "parasat: render cancelled; the previous result is unchanged")
        return {"CANCELLED"}
    if job.error is not None:
        report({"ERROR"}, _error_text(job.error))
        return {"CANCELLED"}
    for text in job.caught_warnings:
        report({"WARNING"}, f"parasat: {text}")
    result = job.result
    if job.exr_path:
        from .exr import write_exr

        try:
            write_exr(job.exr_path, result.image)
        except Exception as exc:
            report({"ERROR"}, f"parasat: cannot write EXR {job.exr_path!r}: {exc}")
            return {"CANCELLED"}
    try:
        image = output.write_image(job.image_name, result.image)
    except Exception as exc:
        report({"ERROR"}, _error_text(exc))
        return {"CANCELLED"}
    settings = context.scene.parasat
    settings.last_plan = str(result.plan)
    settings.last_time = f"{result.seconds:.3f} s"
    settings.last_image = image.name
    output.show_in_image_editor(context, image)
    w, h = job.extraction.resolution
    where = f" and {job.exr_path!r}" if job.exr_path else ""
    report({"INFO"}, f"parasat: rendered {job.extraction.object_name!r} at {w} x {h} with "
                     f"{job.options['method']} in {result.seconds:.2f} s -> image {image.name!r}{where}")
    return {"FINISHED"}


class PARASAT_OT_render(bpy.types.Operator):
    """Render the active mesh with parasat's anti-aliased texture filtering into a float image"""

    bl_idname = "parasat.render"
    bl_label = "Render Active Mesh"
    bl_options = {"REGISTER"}

    _running = False  # one interactive render at a time

    @classmethod
    def poll(cls, context):
        return context.scene is not None and not cls._running

    # -------------------------------------------------------------- phases
    def _prepare(self, context):
        """Extract the scene and check outputs; returns a RenderJob or None (reported)."""
        settings = context.scene.parasat
        try:
            ensure_core()
            with pywarnings.catch_warnings(record=True) as caught:
                pywarnings.simplefilter("always")
                extraction = extract.build_scene(context, settings)
            exr_path = exr_target(settings)
            image_name = output.target_image_name(settings.image_name)
            options = render_options(settings)
            from parasat.plan import make_plan

            # Validates scene and options before any pixel work; the render reuses it.
            plan = make_plan(extraction.scene, **options)
        except Exception as exc:
            self.report({"ERROR"}, _error_text(exc))
            return None
        for text in extraction.warnings + [str(w.message) for w in caught]:
            self.report({"WARNING"}, f"parasat: {text}")
        if image_name != (settings.image_name.strip() or DEFAULT_IMAGE_NAME):
            self.report({"INFO"}, f"parasat: image {settings.image_name!r} is yours, so the render goes to "
                                  f"{image_name!r}")
        for text in getattr(plan, "warnings", []) or []:
            self.report({"WARNING"}, f"parasat: {text}")
        options["plan"] = plan
        return RenderJob(extraction, options, image_name, exr_path)

    def _finish(self, context, job):
        return finish(context, job, self.report)

    # ----------------------------------------------------------- execution
    def execute(self, context):
        job = self._prepare(context)
        if job is None:
            return {"CANCELLED"}
        wm = context.window_manager
        wm.progress_begin(0, 100)
        try:
            job._progress = lambda f: (setattr(job, "progress", float(f)), wm.progress_update(int(100 * f)))
            job.run()
        finally:
            wm.progress_end()
        return self._finish(context, job)

    def invoke(self, context, event):
        if bpy.app.background or context.window is None:
            return self.execute(context)
        job = self._prepare(context)
        if job is None:
            return {"CANCELLED"}
        self._job = job
        self._thread = threading.Thread(target=job.run, kwargs={"record_warnings": False},
                                        name="parasat-render", daemon=True)
        wm = context.window_manager
        wm.progress_begin(0, 100)
        self._timer = wm.event_timer_add(0.1, window=context.window)
        wm.modal_handler_add(self)
        type(self)._running = True
        self._started = time.perf_counter()
        self._thread.start()
        self._status(context, "parasat: rendering 0 % (Esc to cancel)")
        return {"RUNNING_MODAL"}

    def _status(self, context, text):
        workspace = getattr(context, "workspace", None)
        if workspace is not None:
            workspace.status_text_set(text)

    def _cleanup(self, context):
        wm = context.window_manager
        if getattr(self, "_timer", None) is not None:
            wm.event_timer_remove(self._timer)
            self._timer = None
        wm.progress_end()
        self._status(context, None)
        type(self)._running = False

    def modal(self, context, event):
        job = self._job
        if event.type == "ESC" and event.value == "PRESS":
            job.cancel_requested = True
            self._status(context, "parasat: cancelling after the current tile ...")
            return {"RUNNING_MODAL"}
        if event.type == "TIMER":
            if not job.done:
                context.window_manager.progress_update(int(100 * job.progress))
                if not job.cancel_requested:
                    self._status(context, f"parasat: rendering {100 * job.progress:.0f} % (Esc to cancel)")
                return {"PASS_THROUGH"}
            self._thread.join()
            self._cleanup(context)
            try:
                return self._finish(context, job)
            except Exception as exc:  # never leave the operator stuck in the running state
                self.report({"ERROR"}, _error_text(exc))
                return {"CANCELLED"}
        return {"PASS_THROUGH"}

    def cancel(self, context):
        # Blender calls this when the window closes while the operator is modal.
        job = getattr(self, "_job", None)
        if job is not None:
            job.cancel_requested = True
            self._thread.join()
        self._cleanup(context)


CLASSES = (PARASAT_OT_render,)


def register():
    for cls in CLASSES:
        bpy.utils.register_class(cls)


def unregister():
    PARASAT_OT_render._running = False
    for cls in reversed(CLASSES):
        bpy.utils.unregister_class(cls)
