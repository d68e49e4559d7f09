"""The ``parasat.render`` operator ("Render Active Mesh") and ``parasat.render_animation``
("Render Animation": every frame of the scene's range into numbered EXR files).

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

from . import extract, output, settings_bridge
from .core_import import ensure_core
from .properties import DEFAULT_IMAGE_NAME


def render_options(settings) -> dict:
    """Keyword arguments for ``parasat.render.render`` from the scene settings: the render
    settings of the chosen filter, read through :func:`settings_bridge.read_settings`
    (validated by the core's declaration; ValueError for a value out of range)."""
    return settings_bridge.read_settings(settings)


def exr_target(settings):
    """Absolute EXR path from the settings ('' when none), checked writable.

    Raises
    ------
    extract.ExtractionError
        If the directory does not exist or is not writable, or the path is a directory.
    frames.OutputPathError
        For a ``//`` path in an unsaved file (:func:`frames.output_path`).
    """
    from .frames import output_path

    raw = settings.exr_path.strip()
    if not raw:
        return ""
    path = output_path(raw, bpy.data.filepath, "EXR path")
    if os.path.isdir(path):
        raise extract.ExtractionError(f"EXR path {path!r} is a directory; give a file name ending in .exr")
    directory = os.path.dirname(path)
    if not os.path.isdir(directory):
        raise extract.ExtractionError(f"cannot write EXR {path!r}: directory {directory!r} does not exist")
    if not os.access(directory, os.W_OK):
        raise extract.ExtractionError(f"cannot write EXR {path!r}: directory {directory!r} is not writable")
    return path


def own_warnings(caught) -> list:
    """The texts of parasat's own warnings among *caught*; the others go to the console.

    parasat's warnings (the core's :class:`parasat.texture.BadTexelWarning` and any other
    it raises) are :class:`UserWarning` subclasses and are reported to the user. Warnings
    of other categories, such as Blender's own ``DeprecationWarning`` ("'Material.use_nodes'
    is expected to be removed in Blender 6.0") or numpy's ``RuntimeWarning``, are not the
    user's business: they are shown the way Python shows an uncaught warning (stderr).

    Parameters
    ----------
    caught : list of warnings.WarningMessage
        From ``warnings.catch_warnings(record=True)``.

    Returns
    -------
    list of str
    """
    texts = []
    for w in caught:
        if issubclass(w.category, UserWarning):
            texts.append(str(w.message))
        else:
            pywarnings.showwarning(w.message, w.category, w.filename, w.lineno)
    return texts



def begin_modal(operator, context) -> None:
    """Start *operator*'s modal run: Blender's progress bar, a 0.1 s timer polling the render
    thread, the modal handler, the class's running flag, and a redraw (buttons say so)."""
    wm = context.window_manager
    wm.progress_begin(0, 100)
    operator._timer = wm.event_timer_add(0.1, window=context.window)
    wm.modal_handler_add(operator)
    type(operator)._running = True
    output.redraw_all(context)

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
        self.reported_warnings = []  # reported before the render (plan, extraction): the panel lists them too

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
                self.caught_warnings = own_warnings(caught)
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


def render_summary(result, image_name) -> str:
    """The panel's short "Last render" lines (newline-separated), each readable at the
    Properties editor's default width: the image and its size, the filter and time, the
    pixels given exact edge coverage and perspective splitting.

    Parameters
    ----------
    result : parasat.render.RenderResult
    image_name : str
    """
    plan, stats = result.plan, result.stats
    lines = [f"{image_name}: {plan.resolution[0]} x {plan.resolution[1]} px",
             f"{plan.method} filter, {result.seconds:.2f} s"]
    counts = [f"{stats.get('edge_pixels', 0):,} edge px" if (plan.coverage or {}).get("edges") else "edges off",
              f"{stats.get('pixels_split', 0):,} split px"]
    lines.append(", ".join(counts))
    return "\n".join(lines)


def finish(context, job, report, reveal=False):
    """Write the outputs of a finished *job* on the main thread; return the operator result.

    A cancelled or failed job changes nothing (previous image, files and stored summary
    stay as they were). *report* is ``Operator.report``. On success the panel's "Last
    render" summary, its warnings and the Text :data:`output.PLAN_TEXT_NAME` (the full plan)
    are updated; with *reveal* (a render started from the UI) the image is brought into
    view (:func:`output.show_result`), else only open Image Editors show it.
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
        plan_text = output.write_plan_text(str(result.plan))
    except Exception as exc:
        report({"ERROR"}, _error_text(exc))
        return {"CANCELLED"}
    settings = context.scene.parasat
    settings.last_plan = str(result.plan)
    settings.last_time = f"{result.seconds:.3f} s"
    settings.last_image = image.name
    settings.last_summary = render_summary(result, image.name)
    settings.last_warnings = "\n".join(dict.fromkeys(job.reported_warnings + job.caught_warnings))
    settings.last_plan_text = plan_text.name
    if reveal:
        output.show_result(context, image)
    else:
        output.show_in_image_editor(context, image)
    w, h = job.extraction.resolution
    where = f" and {job.exr_path!r}" if job.exr_path else ""
    report({"INFO"}, f"parasat: rendered {job.extraction.object_name!r} at {w} x {h} with "
                     f"{job.options['method']} in {result.seconds:.2f} s -> image {image.name!r}{where}")
    return {"FINISHED"}


class _ModalJob:
    """What the two modal operators share: the status-bar text and the clean-up of the
    timer, the progress bar and the one-at-a-time flag."""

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
        output.redraw_all(context)  # the buttons' labels say the render is over

    def _stop(self, context):
        """Ask the running job (if any) to stop, wait for its thread, then clean up."""
        job = getattr(self, "_job", None)
        if job is not None:
            job.cancel_requested = True
            self._thread.join()
        self._cleanup(context)


def render_running() -> bool:
    """True while an interactive parasat render or animation runs (one at a time)."""
    return PARASAT_OT_render._running or PARASAT_OT_render_animation._running


#: What a click on a render button says while a render runs. The buttons are never greyed out
#: (poll does not look at the running state): a button disabled under the pointer stays dead
#: after the render until the pointer leaves it and comes back (Blender activates buttons on
#: mouse moves only), so the click is refused here instead.
ALREADY_RUNNING = "parasat: a render is already running; wait for it or press Esc to cancel it"


class PARASAT_OT_render(_ModalJob, bpy.types.Operator):
    """Render the active mesh with parasat's anti-aliased texture filtering into a float image"""

    bl_idname = "parasat.render"
    bl_label = "Render Active Mesh"
    bl_options = {"REGISTER"}

    _running = False  # one interactive render at a time

    @classmethod
    def poll(cls, context):
        return context.scene is not None

    # -------------------------------------------------------------- phases
    def _prepare(self, context, exr_path=None):
        """Extract the scene and check outputs; returns a RenderJob or None (reported).

        *exr_path* (absolute, checked by the caller) replaces the settings' EXR path.
        Uses only ``self.report``, so the animation operator shares it.
        """
        settings = context.scene.parasat
        try:
            ensure_core()
            with pywarnings.catch_warnings(record=True) as caught:
                pywarnings.simplefilter("always")
                extraction = extract.build_scene(context, settings)
            exr_path = exr_target(settings) if exr_path is None else exr_path
            image_name = output.target_image_name(settings.image_name)
            options = render_options(settings)
            from parasat.plan import make_plan

            # Validates scene and options before any pixel work; the render reuses it.
            plan = make_plan(extraction.scene, **options)
        except Exception as exc:
            self.report({"ERROR"}, _error_text(exc))
            return None
        # The plan's warnings start with the scene's (what the extraction found that parasat does not
        # simulate); extraction warnings the plan does not carry are reported too, each once.
        plan_warnings = list(getattr(plan, "warnings", []) or [])
        reported = plan_warnings + [w for w in extraction.warnings if w not in plan_warnings] + own_warnings(caught)
        for text in reported:
            self.report({"WARNING"}, f"parasat: {text}")
        if image_name != (settings.image_name.strip() or DEFAULT_IMAGE_NAME):
            self.report({"INFO"}, f"parasat: image {settings.image_name!r} is yours, so the render goes to "
                                  f"{image_name!r}")
        options["plan"] = plan
        job = RenderJob(extraction, options, image_name, exr_path)
        job.reported_warnings = reported
        return job

    def _finish(self, context, job):
        return finish(context, job, self.report, reveal=True)  # only the modal (UI) path calls it

    # ----------------------------------------------------------- execution
    def _start(self, context):
        """The prepared job, or None (reported) when a render runs already or preparing failed."""
        if render_running():
            self.report({"WARNING"}, ALREADY_RUNNING)
            return None
        return self._prepare(context)

    def execute(self, context):
        job = self._start(context)
        if job is None:
            return {"CANCELLED"}
        wm = context.window_manager
        wm.progress_begin(0, 100)
        try:
            job._progress = lambda f: (setattr(job, "progress", float(f)), wm.progress_update(int(100 * f)))
            job.run()
        finally:
            wm.progress_end()
        return finish(context, job, self.report)

    def invoke(self, context, event):
        if bpy.app.background or context.window is None:
            return self.execute(context)
        job = self._start(context)
        if job is None:
            return {"CANCELLED"}
        self._job = job
        self._thread = threading.Thread(target=job.run, kwargs={"record_warnings": False},
                                        name="parasat-render", daemon=True)
        begin_modal(self, context)
        self._started = time.perf_counter()
        self._thread.start()
        self._status(context, "parasat: rendering 0 % (Esc to cancel)")
        return {"RUNNING_MODAL"}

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
        self._stop(context)


# ---------------------------------------------------------------- animation
def animation_targets(context):
    """The frames of the scene's range and their EXR paths: ``[(frame, absolute path)]``.

    Paths come from ``scene.parasat.animation_path`` with ``#`` replaced by the frame
    number as in Blender's output path (:func:`frames.frame_path`); missing output
    directories are created, as Blender does when it renders an animation.

    Raises
    ------
    extract.ExtractionError
        Empty path or frame range, not ``.exr``, or a directory that cannot be created or
        written.
    frames.OutputPathError
        A ``//`` path in an unsaved file (:func:`frames.output_path`).
    """
    from . import frames

    scene = context.scene
    raw = scene.parasat.animation_path.strip()
    if not raw:
        raise extract.ExtractionError("set the animation output path (e.g. //parasat/frame_####.exr)")
    template = frames.output_path(raw, bpy.data.filepath, "animation path")
    if not template.lower().endswith(".exr"):
        raise extract.ExtractionError(f"animation path {raw!r} must end in .exr (e.g. frame_####.exr)")
    numbers = frames.frame_numbers(scene.frame_start, scene.frame_end, scene.frame_step)
    if not numbers:
        raise extract.ExtractionError(f"the scene's frame range {scene.frame_start}-{scene.frame_end} is empty")
    targets = [(f, frames.frame_path(template, f)) for f in numbers]
    for directory in sorted({os.path.dirname(p) for _, p in targets}):
        try:
            os.makedirs(directory, exist_ok=True)
        except OSError as exc:
            raise extract.ExtractionError(f"cannot create output directory {directory!r}: "
                                          f"{exc.strerror or exc}") from None
        if not os.access(directory, os.W_OK):
            raise extract.ExtractionError(f"cannot write frames to {directory!r}: the directory is not writable")
    return targets


class PARASAT_OT_render_animation(_ModalJob, bpy.types.Operator):
    """Render every frame of the scene's frame range with parasat into numbered OpenEXR files"""

    bl_idname = "parasat.render_animation"
    bl_label = "Render Animation"
    bl_options = {"REGISTER"}

    #: Set by invoke when it asked before a long animation (:data:`CONFIRM_FRAMES`); the
    #: confirmation then runs execute, which starts the interactive (modal) render.
    confirmed: bpy.props.BoolProperty(default=False, options={"HIDDEN", "SKIP_SAVE"})

    _running = False

    @classmethod
    def poll(cls, context):
        return context.scene is not None

    # one frame after the other: set the frame, extract + plan (main thread), render, write
    def _start(self, context):
        try:
            ensure_core()
            self._targets = animation_targets(context)
        except Exception as exc:
            self.report({"ERROR"}, _error_text(exc))
            return False
        self._index = 0
        self._cancel = False
        self._original_frame = context.scene.frame_current
        return True

    def _prepare_frame(self, context):
        frame, path = self._targets[self._index]
        context.scene.frame_set(frame)
        return PARASAT_OT_render._prepare(self, context, exr_path=path)

    def _finish_frame(self, context, job):
        frame, path = self._targets[self._index]
        if finish(context, job, self.report) != {"FINISHED"}:
            return False
        self._index += 1
        self.report({"INFO"}, f"parasat: frame {frame} ({self._index}/{len(self._targets)}) written to {path!r}")
        return True

    def _end(self, context, ok, cancelled=False):
        context.scene.frame_set(self._original_frame)
        n, done = len(self._targets), self._index
        if ok:
            first, last = self._targets[0], self._targets[-1]
            self.report({"INFO"}, f"parasat: rendered {n} frames ({first[0]}-{last[0]}) to {first[1]!r} ... "
                                  f"{last[1]!r}")
            return {"FINISHED"}
        if cancelled:
            self.report({"WARNING"}, f"parasat: animation cancelled after {done} of {n} frames (the frames "
                                     f"written are kept)")
        else:
            self.report({"ERROR"}, f"parasat: animation stopped at frame {self._targets[done][0]}: {done} of {n} "
                                   f"frames written")
        return {"CANCELLED"}

    def execute(self, context):
        if self.confirmed and not bpy.app.background and context.window is not None:
            return self._run_modal(context)  # the user said yes to a long animation
        if render_running():
            self.report({"WARNING"}, ALREADY_RUNNING)
            return {"CANCELLED"}
        if not self._start(context):
            return {"CANCELLED"}
        wm = context.window_manager
        for _ in range(len(self._targets)):
            job = self._prepare_frame(context)
            if job is None:
                return self._end(context, False)
            wm.progress_begin(0, 100)
            try:
                job.run()
            finally:
                wm.progress_end()
            if not self._finish_frame(context, job):
                return self._end(context, False, cancelled=job.cancelled)
        return self._end(context, True)

    def invoke(self, context, event):
        if bpy.app.background or context.window is None:
            return self.execute(context)
        from .panel import CONFIRM_FRAMES, frame_count

        if frame_count(context.scene) > CONFIRM_FRAMES and not render_running():
            self.confirmed = True
            return context.window_manager.invoke_confirm(self, event)
        return self._run_modal(context)

    def _run_modal(self, context):
        """Start the frames one after the other in a thread, polled by a modal timer."""
        if render_running():
            self.report({"WARNING"}, ALREADY_RUNNING)
            return {"CANCELLED"}
        if not self._start(context):
            return {"CANCELLED"}
        if not self._launch(context):
            return self._end(context, False)
        begin_modal(self, context)
        return {"RUNNING_MODAL"}

    def _launch(self, context):
        job = self._prepare_frame(context)
        if job is None:
            return False
        self._job = job
        self._thread = threading.Thread(target=job.run, kwargs={"record_warnings": False},
                                        name="parasat-animation", daemon=True)
        self._thread.start()
        return True

    def modal(self, context, event):
        job = self._job
        if event.type == "ESC" and event.value == "PRESS":
            self._cancel = job.cancel_requested = True
            self._status(context, "parasat: cancelling the animation ...")
            return {"RUNNING_MODAL"}
        if event.type != "TIMER":
            return {"PASS_THROUGH"}
        n = len(self._targets)
        if not job.done:
            context.window_manager.progress_update(int(100 * (self._index + job.progress) / n))
            if not self._cancel:
                self._status(context, f"parasat: frame {self._targets[self._index][0]} ({self._index + 1}/{n}) "
                                      f"{100 * job.progress:.0f} % (Esc to cancel)")
            return {"PASS_THROUGH"}
        self._thread.join()
        try:
            if not self._finish_frame(context, job):
                self._cleanup(context)
                return self._end(context, False, cancelled=job.cancelled or self._cancel)
            if self._index >= n or self._cancel:
                self._cleanup(context)
                return self._end(context, self._index >= n, cancelled=self._cancel)
            if not self._launch(context):
                self._cleanup(context)
                return self._end(context, False)
        except Exception as exc:  # never leave the operator stuck in the running state
            self._cleanup(context)
            self.report({"ERROR"}, _error_text(exc))
            return {"CANCELLED"}
        return {"PASS_THROUGH"}

    def cancel(self, context):
        self._stop(context)
        context.scene.frame_set(self._original_frame)


class PARASAT_OT_show_plan(bpy.types.Operator):
    """Open the last render's full plan (the Text datablock "parasat plan") in a Text Editor"""

    bl_idname = "parasat.show_plan"
    bl_label = "Full Plan"
    bl_options = {"REGISTER"}

    @classmethod
    def poll(cls, context):
        return context.scene is not None and bool(context.scene.parasat.last_plan_text)

    def execute(self, context):
        name = context.scene.parasat.last_plan_text
        text = bpy.data.texts.get(name)
        if text is None:
            self.report({"ERROR"}, f"parasat: the plan text {name!r} was deleted; render again to write it")
            return {"CANCELLED"}
        where = show_text(context, text)
        if where:
            self.report({"INFO"}, f"parasat: plan {text.name!r} shown in {where}")
        else:
            self.report({"INFO"}, f"parasat: the full plan is the Text {text.name!r}: open it in a Text Editor")
        return {"FINISHED"}


def show_text(context, text) -> str:
    """Show the Text *text* in an open Text Editor, else in a new window holding one (the
    current area duplicated into a window, then switched to a Text Editor); return where
    ("text editor", "new window") or "" without a window (background mode)."""
    for window in context.window_manager.windows:
        for area in window.screen.areas if window.screen is not None else []:
            if area.type == "TEXT_EDITOR":
                area.spaces.active.text = text
                area.tag_redraw()
                return "text editor"
    if bpy.app.background or context.window is None or context.area is None:
        return ""
    before = set(w.as_pointer() for w in context.window_manager.windows)
    bpy.ops.screen.area_dupli("INVOKE_DEFAULT")
    new = [w for w in context.window_manager.windows if w.as_pointer() not in before]
    if not new or not new[0].screen.areas:
        return ""
    area = new[0].screen.areas[0]
    area.type = "TEXT_EDITOR"
    area.spaces.active.text = text
    return "new window"


CLASSES = (PARASAT_OT_render, PARASAT_OT_render_animation, PARASAT_OT_show_plan)


def register():
    for cls in CLASSES:
        bpy.utils.register_class(cls)


def unregister():
    PARASAT_OT_render._running = False
    PARASAT_OT_render_animation._running = False
    for cls in reversed(CLASSES):
        bpy.utils.unregister_class(cls)
