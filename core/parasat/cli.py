"""The ``parasat`` command line.

``parasat render [SCENE.npz | --scene NAME] --filter METHOD --out out.exr [options]``
renders a saved scene (:meth:`parasat.scene.Scene.save`) or a built-in one
(:mod:`parasat.scenes`) and writes a linear EXR (and optionally an sRGB PNG preview).
``--plan`` prints the render plan and exits without rendering. A scene file stores each
mesh's ``holdout`` flag (:mod:`parasat.scene`); ``--occluders none|holdout|render``
overrides them for the meshes after the first (built-in scenes have one mesh).

``parasat render-batch SCENE.npz [...] --out-dir DIR [render options] [--workers N |
--scheduler ADDRESS [--connect-timeout S]] [--gather] [--overwrite]`` renders many scene
files on a Dask cluster (:mod:`parasat.batch`), one ``DIR/<stem>.exr`` each. Its run-wide
options (worker count, scheduler address and reachability, ``--res``, ``--texture``,
``--out-dir``) are checked once, before any task.

``parasat bench [--quick | --viewer] [--out DIR] [options]`` runs the benchmark
(:mod:`parasat.bench`) and writes ``DIR/results.json``, ``DIR/REPORT.md`` and PNG plots.

Exit codes: 0 success, 1 some frames of a batch failed (listed), 2 bad arguments,
unreadable inputs, inputs beyond a limit (:mod:`parasat.limits`) or unwritable outputs
(a one-line message says which, with the OS error for a failed write), 130 interrupted
(SIGINT), 143 terminated (SIGTERM): one line saying what was written (a batch: how many
frames), never a traceback. All outputs of one render are committed together
(:mod:`parasat.commit`): a failed or interrupted render never leaves a partial or
temporary file and never replaces an existing one. Python warnings are printed as one
``parasat: warning:`` line each.
"""
from __future__ import annotations

import argparse
import os
import sys
import time
import warnings

from . import __version__
from .batch import (DEFAULT_CONNECT_TIMEOUT, DEFAULT_RETRIES, BatchOptions, BatchSummary, SchedulerError,
                    import_distributed, render_batch, render_scene)
from .commit import OutputSet, Terminated, sigterm_raises
from .errors import OutputError, ParasatError, RenderWorkerError, SceneError
from .filters import METHODS
from .imageio import read_image, write_exr, write_png
from .limits import (MAX_RENDER_DIMENSION, check_int, check_process_count, check_render_size,
                     check_scheduler_address, check_texture_alpha)
from .plan import make_plan
from .scene import ImageTexture, Scene, apply_occluders
from .scenes import NAMES, builtin
from .settings import add_arguments, flag_message, given_settings, validate_settings
from .texture import Texture

EXIT_OK = 0
EXIT_FAILED = 1
EXIT_USAGE = 2
EXIT_INTERRUPTED = 130
EXIT_TERMINATED = 143


class _Usage(Exception):
    """A user error: printed as ``parasat: error: ...``, exit code 2."""


def _add_render_options(parser, quiet_help="no plan, no progress bar", entry_point="cli") -> None:
    """The render options of ``parasat render``, shared with ``parasat render-batch``: the
    render settings' flags from their declaration (:func:`parasat.settings.add_arguments`)
    and the scene, texture and output options."""
    add_arguments(parser, entry_point)
    parser.add_argument("--res", nargs=2, type=int, metavar=("W", "H"), help="override the resolution")
    parser.add_argument("--occluders", choices=("none", "holdout", "render"),
                        help="meshes after the first one: dropped (none), holdouts that leave a transparent hole "
                             "where they are in front (holdout), or rendered (render); default: as the scene file "
                             "stores them (each mesh's holdout flag)")
    parser.add_argument("--texture", metavar="PATH", help="replace the texture of the first textured material")
    parser.add_argument("--colorspace", choices=("auto", "srgb", "linear"), default="auto",
                        help="how --texture is decoded (default auto: sRGB for 8/16-bit, linear for float)")
    parser.add_argument("--half", action="store_true", help="write half-float EXR")
    parser.add_argument("--max-texture-pixels", type=int, metavar="N",
                        help="raise the --texture size limit, checked from the file header (default 67108864)")
    parser.add_argument("--quiet", "-q", action="store_true", help=quiet_help)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the ``parasat`` command (sub-command ``render``)."""
    parser = argparse.ArgumentParser(prog="parasat", description="Anti-aliased texture rendering over pixel "
                                     "footprints (summed-area tables, the modified SAT, EWA, exact).")
    parser.add_argument("--version", action="version", version=f"parasat {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    r = sub.add_parser("render", help="render a scene to EXR/PNG",
                       description="Render a scene file or a built-in scene with a texture filter.")
    r.add_argument("scene_file", nargs="?", metavar="SCENE.npz", help="scene saved with parasat.scene.Scene.save")
    r.add_argument("--scene", choices=NAMES, help="built-in scene (default checker-plane if no SCENE.npz)")
    _add_render_options(r)
    r.add_argument("--out", metavar="OUT.exr", help="output image (.exr linear, or .png sRGB preview)")
    r.add_argument("--png", metavar="OUT.png", help="also write an 8-bit sRGB PNG preview")
    r.add_argument("--plan", action="store_true", help="print the render plan and exit")
    r.add_argument("--processes", type=int, metavar="N",
                   help="processes sharing the tiles (default: one per CPU core; 1: this process only; at most 2 "
                        "per core and what the memory holds; the image is the same)")

    b = sub.add_parser("bench", help="measure accuracy against time and write a report",
                       description="Render the bench scenes with every method and setting, compare with exact "
                                   "ground truths, OpenImageIO and Cycles, sweep how cost grows, and write "
                                   "results.json, REPORT.md and PNG plots.")
    b.add_argument("--quick", action="store_true", help="small smoke subset (under 2 minutes), not a measurement")
    b.add_argument("--viewer", action="store_true",
                   help="the viewer preset: previous default against the new default (edges + split) and Cycles, "
                        "the built-in scenes at 512 x 384, no OpenImageIO, no scaling sweeps")
    b.add_argument("--out", default="bench", metavar="DIR", help="output directory (default ./bench)")
    b.add_argument("--res", nargs=2, type=int, metavar=("W", "H"),
                   help="resolution of the scene renders (default 512 512, --quick 128 128)")
    b.add_argument("--scenes", nargs="+", metavar="NAME", help="subset of the bench scenes")
    b.add_argument("--repeats", type=int, metavar="N", help="timed runs per setting (default 5, --quick 3)")
    b.add_argument("--cycles-script", metavar="PATH",
                   help="blender_scripts/bench_cycles.py (default: the one in the source checkout parasat runs from)")
    b.add_argument("--cycles-python", metavar="PYTHON",
                   help="Python with pip bpy, or a blender binary, for the Cycles series (default: this Python)")
    b.add_argument("--cycles-samples", nargs="+", type=int, metavar="N", help="Cycles sample counts")
    b.add_argument("--no-cycles", action="store_true", help="skip the Cycles comparison")
    b.add_argument("--no-oiio", action="store_true", help="skip the OpenImageIO comparison")
    b.add_argument("--no-scaling", action="store_true", help="skip the scaling sweeps")
    b.add_argument("--replot", action="store_true",
                   help="only redraw REPORT.md and the plots from DIR/results.json (and DIR/crops.npz)")
    b.add_argument("--quiet", "-q", action="store_true", help="no progress bar")
    _add_batch_parser(sub)
    return parser


def _add_batch_parser(sub) -> None:
    """Register ``parasat render-batch`` (see :mod:`parasat.batch`)."""
    rb = sub.add_parser("render-batch", help="render many scene files on a Dask cluster",
                        description="Render each scene file to OUT_DIR/<stem>.exr as one task on a Dask cluster: a "
                                    "local cluster of worker processes (--workers) or a running scheduler "
                                    "(--scheduler). Frames whose output is complete are skipped unless --overwrite. "
                                    "Exit status 1 if any frame failed (they are listed).")
    rb.add_argument("scene_files", nargs="+", metavar="SCENE.npz", help="scene files (their names must differ)")
    rb.add_argument("--out-dir", required=True, metavar="DIR", help="output directory (created if its parent exists)")
    _add_render_options(rb, quiet_help="no progress bar", entry_point="batch")
    where = rb.add_mutually_exclusive_group()
    where.add_argument("--workers", type=int, metavar="N",
                       help="start a local cluster of N worker processes (default: the number of CPU cores; at "
                            "most 2 per core and what the memory holds)")
    where.add_argument("--scheduler", metavar="ADDRESS", help="connect to a running Dask scheduler (tcp://host:8786)")
    rb.add_argument("--connect-timeout", type=float, default=DEFAULT_CONNECT_TIMEOUT, metavar="SECONDS",
                    help=f"how long to try reaching --scheduler before giving up with exit 2 (default "
                         f"{DEFAULT_CONNECT_TIMEOUT:g} s)")
    rb.add_argument("--gather", action="store_true",
                    help="send images back and write them here (workers that do not share this file system)")
    rb.add_argument("--overwrite", action="store_true", help="render frames whose output is already complete")
    rb.add_argument("--retries", type=int, default=DEFAULT_RETRIES, metavar="N",
                    help=f"worker deaths / unexpected errors allowed per frame (default {DEFAULT_RETRIES})")


def _check_writable(path: str, exts) -> None:
    ext = os.path.splitext(path)[1].lower()
    if ext not in exts:
        raise _Usage(f"output {path!r}: extension must be one of {', '.join(exts)}")
    directory = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(directory):
        raise _Usage(f"cannot write {path}: directory {directory} does not exist")
    if os.path.isdir(path):
        raise _Usage(f"cannot write {path}: it is a directory")
    name = os.path.basename(os.path.abspath(path))
    try:
        name_max = os.pathconf(directory, "PC_NAME_MAX")
    except (OSError, ValueError):
        name_max = 255
    # the temporary next to it is ".parasat-XXXXXXXX" + the extension; the name itself must fit too
    if len(os.fsencode(name)) > name_max:
        raise _Usage(f"cannot write {path[:40]}...: file name is {len(os.fsencode(name))} bytes, the file "
                     f"system's limit is {name_max}")
    if os.path.lexists(path) and not os.path.isfile(path):
        raise _Usage(f"cannot write {path}: it exists and is not a regular file")
    if not os.access(directory, os.W_OK | os.X_OK):
        raise _Usage(f"cannot write {path}: directory {directory} is not writable")
    if os.path.exists(path) and not os.access(path, os.W_OK):
        raise _Usage(f"cannot write {path}: the existing file is read-only")


def _check_output_dir(out: str, flag: str) -> None:
    """Refuse an output folder *out* (given as *flag*) that is empty, a file or whose
    parent folder does not exist (it is created later, by :class:`_OutputDir`)."""
    if not out.strip():
        raise _Usage(f"{flag}: the path is empty; give a directory (e.g. {flag} out)")
    if os.path.exists(out) and not os.path.isdir(out):
        raise _Usage(f"{flag} {out}: exists and is not a directory")
    parent = os.path.dirname(os.path.abspath(out))
    if not os.path.isdir(parent):
        raise _Usage(f"{flag} {out}: parent directory {parent} does not exist")


class _OutputDir:
    """Context manager: the output folder *out* of option *flag*, checked
    (:func:`_check_output_dir`), created if missing (its parent must exist) and
    writable; a folder it created is removed again if the command fails or is
    interrupted before writing anything into it."""

    def __init__(self, out: str, flag: str):
        self.out, self.flag, self.created = out, flag, False

    def __enter__(self):
        _check_output_dir(self.out, self.flag)
        self.created = not os.path.exists(self.out)
        try:
            os.makedirs(self.out, exist_ok=True)
        except OSError as exc:
            raise _Usage(f"{self.flag} {self.out}: cannot create the directory: {exc.strerror or exc}") from None
        if not os.access(self.out, os.W_OK | os.X_OK):
            self._remove_if_created()
            raise _Usage(f"{self.flag} {self.out}: directory is not writable")
        return self.out

    def _remove_if_created(self):
        if self.created:
            try:
                os.rmdir(self.out)  # only if still empty
            except OSError:
                pass

    def __exit__(self, exc_type, exc, tb):
        if exc_type is not None:
            self._remove_if_created()
        return False


def _check_run_options(args) -> None:
    """The run-wide options of ``parasat render`` and ``render-batch``, checked once,
    before any scene is read or task started (a :class:`~parasat.limits.LimitError`:
    exit 2): the render settings (their declaration, :func:`render_settings`; stored as
    ``args.settings``), ``--max-texture-pixels``, ``--res`` (sides and the pixel and
    memory limit), ``--processes`` / ``--workers`` (what the machine holds) and
    ``--scheduler`` (the address's form; reaching it is the batch's)."""
    args.settings = render_settings(args)
    max_pixels = validate_settings(args.settings).max_pixels
    if args.max_texture_pixels is not None:
        args.max_texture_pixels = check_int("--max-texture-pixels", args.max_texture_pixels, 1, 2 ** 62)
    if args.res is not None:  # range checked on the exact integers, before any conversion or allocation
        args.res = [check_int("--res W", args.res[0], 1, MAX_RENDER_DIMENSION),
                    check_int("--res H", args.res[1], 1, MAX_RENDER_DIMENSION)]
        check_render_size(args.res[0], args.res[1], max_pixels, what="--res")
    for flag in ("processes", "workers"):
        if getattr(args, flag, None) is not None:
            setattr(args, flag, check_process_count(f"--{flag}", getattr(args, flag)))
    if getattr(args, "scheduler", None) is not None:
        args.scheduler = check_scheduler_address(args.scheduler)


def _load_scene(args):
    if args.scene_file and args.scene:
        raise _Usage("give either SCENE.npz or --scene, not both")
    if args.scene_file:
        path = args.scene_file
        if not os.path.lexists(path):
            raise _Usage(f"scene file not found: {path}")
        if not os.path.isfile(path):
            raise _Usage(f"scene file {path} is not a regular file (a directory, FIFO or device)")
        try:
            scene = Scene.load(path)
        except Exception as exc:  # corrupt zip, missing entries, bad header: all mean "unreadable"
            raise _Usage(f"cannot read scene {path}: {type(exc).__name__}: {exc}") from exc
        if args.res is not None:
            scene.camera.resolution_x, scene.camera.resolution_y = args.res
        if args.occluders is not None:
            if not scene.meshes:
                raise _Usage(f"--occluders: scene {path} has no mesh")
            scene = apply_occluders(scene, args.occluders)
    else:
        scene = builtin(args.scene or "checker-plane", tuple(args.res) if args.res else None)
    if args.texture:
        replace_texture(scene, args.texture, args.colorspace, args.max_texture_pixels,
                        pixels=getattr(args, "texture_pixels", None))
    return scene


def read_texture_file(path: str, colorspace: str = "auto", max_pixels=None):
    """The texels of the ``--texture`` file *path* (:func:`parasat.imageio.read_image`).

    Raises
    ------
    _Usage
        If the file cannot be read (missing, corrupt, beyond the size or memory limit).
    """
    try:
        return read_image(path, colorspace, max_pixels=max_pixels)
    except (OSError, ValueError, ImportError) as exc:
        raise _Usage(f"cannot read texture {path}: {exc}") from exc


def replace_texture(scene, path: str, colorspace: str = "auto", max_pixels=None, pixels=None):
    """Load *path* and put it on the scene's first textured material (else the first
    material, with Closest interpolation and repeat wrap). Returns that material.

    *max_pixels* is the declared-size limit of :func:`parasat.imageio.read_image`;
    *pixels*, if given, are the file's texels already read (:func:`read_texture_file`).

    Raises
    ------
    _Usage
        If the file cannot be read or the scene has no material.
    """
    if not scene.materials:
        raise _Usage("--texture: the scene has no material to put the texture on")
    if pixels is None:
        pixels = read_texture_file(path, colorspace, max_pixels)
    target = next((m for m in scene.materials if m.image is not None), scene.materials[0])
    old = target.image
    tex = Texture(pixels, wrap=old.texture.wrap if old else "repeat", name=os.path.basename(path))
    target.image = ImageTexture(tex, interpolation=old.interpolation if old else "Closest",
                                colorspace="Non-Color" if colorspace == "linear" else "sRGB", source=path)
    return target


class _Progress:
    """tqdm progress bar on stderr if tqdm is installed, else a plain text bar."""

    def __init__(self, enabled: bool):
        self.enabled = enabled
        self.bar = None
        self.last = -1
        if enabled:
            try:
                from tqdm import tqdm  # lazy: optional dependency (parasat[progress])
                tqdm.monitor_interval = 0  # no monitor thread: render() forks its workers only without threads
                self.bar = tqdm(total=100, desc="render", unit="%", file=sys.stderr, leave=False,
                                bar_format="{desc} {bar} {percentage:3.0f}% {elapsed}<{remaining}")
            except ImportError:
                self.bar = None

    def __call__(self, fraction: float) -> None:
        if not self.enabled:
            return
        pct = int(round(fraction * 100))
        if self.bar is not None:
            self.bar.update(pct - self.bar.n)
        elif pct != self.last:
            filled = pct // 5
            sys.stderr.write(f"\rrender [{'#' * filled}{'.' * (20 - filled)}] {pct:3d}%")
            sys.stderr.flush()
        self.last = pct

    def close(self) -> None:
        if not self.enabled:
            return
        if self.bar is not None:
            self.bar.close()
        else:
            sys.stderr.write("\n")


def render_settings(args) -> dict:
    """The render settings given on a ``parasat render`` / ``render-batch`` command line, as
    keyword arguments of :func:`parasat.plan.make_plan` (and
    :func:`parasat.batch.render_scene`): the flags given, by setting name, with
    ``method`` always (a setting left out takes its declared default), checked by
    :func:`parasat.settings.validate_settings`.

    Raises
    ------
    _Usage
        For a bad value or a filter option the chosen filter does not take; the
        message starts with the flag.
    """
    entry = "batch" if hasattr(args, "scene_files") else "cli"
    settings = {"method": "msat", **given_settings(args, entry)}
    try:
        validate_settings(settings)
    except ValueError as exc:
        raise _Usage(flag_message(exc)) from None
    return settings


def _check_render_outputs(args) -> None:
    """``--out``, ``--png`` and ``--half`` of ``parasat render``: writable, distinct, and
    the EXR writer installed when an EXR is asked for."""
    if args.out:
        _check_writable(args.out, (".exr", ".png"))
    if args.png:
        _check_writable(args.png, (".png",))
    if args.out and args.png and os.path.abspath(args.out) == os.path.abspath(args.png):
        raise _Usage(f"--out and --png are the same file {args.png}")
    if args.half and not (args.out and args.out.lower().endswith(".exr")):
        raise _Usage("--half applies to EXR output only")
    if args.out and args.out.lower().endswith(".exr"):
        try:
            import OpenEXR  # noqa: F401
        except ImportError:
            raise _Usage("EXR output needs the OpenEXR package: pip install 'parasat[exr]' (or use --out x.png)")


def _render_command(args) -> int:
    if not args.plan and not args.out and not args.png:
        raise _Usage("render needs --out OUT.exr (and/or --png OUT.png), or --plan")
    _check_run_options(args)
    _check_render_outputs(args)
    scene = _load_scene(args)
    try:
        plan = make_plan(scene, **args.settings)
    except ValueError as exc:  # SceneError is a ValueError
        raise _Usage(str(exc)) from exc
    if args.plan:
        print(plan)
        return EXIT_OK
    if not args.quiet:
        print(plan)
    else:
        for text in plan.warnings:
            print(f"parasat: warning: {text}", file=sys.stderr)
    bar = _Progress(not args.quiet)
    try:
        result = render_scene(scene, args.settings, progress=bar, plan=plan, processes=args.processes)
    except (SceneError, RenderWorkerError) as exc:  # e.g. a result beyond float32: refused, never written
        raise _Usage(str(exc)) from exc
    finally:
        bar.close()
    t0 = time.perf_counter()
    written = []
    try:
        with OutputSet() as outputs:  # every output of this run, renamed together at the end
            args.outputs = outputs
            if args.out:
                if args.out.lower().endswith(".exr"):
                    write_exr(args.out, result.image, half=args.half, outputs=outputs)
                else:
                    write_png(args.out, result.image, outputs=outputs)
                written.append(args.out)
            if args.png:
                write_png(args.png, result.image, outputs=outputs)
                written.append(args.png)
    except (OutputError, ValueError) as exc:  # ValueError: e.g. --half with values beyond half floats
        raise _Usage(str(exc)) from exc
    st = result.stats
    w, h = plan.resolution
    on = f" on {result.processes} processes" if result.processes > 1 else ""
    print(f"parasat: {w}x{h} = {w * h} pixels in {result.seconds:.2f} s{on} (+{time.perf_counter() - t0:.2f} s "
          f"writing), {plan.method}/{plan.jacobian}: {st['pixels_filtered']} filtered, "
          f"{st['pixels_magnified']} magnified, {st['pixels_clamped']} clamped, {st['pixels_split']} split into "
          f"{st['subpixels']} sub-pixels, {st.get('edge_pixels', 0)} edge pixels resolved exactly; tables built: "
          f"{', '.join(st['tables_built']) or 'none'}; {plan.summary()} -> {', '.join(written)}"
          + (f"; {len(plan.warnings)} warning(s)" if plan.warnings else ""))
    for text in plan.warnings:  # what is not simulated, named (also with --quiet)
        print(f"parasat: warning: {text}")
    return EXIT_OK


def _render_batch_command(args) -> int:
    _check_run_options(args)  # the same checks as parasat render, once, before any task
    if not 0 <= args.retries <= 100:
        raise _Usage(f"--retries must be between 0 and 100, got {args.retries}")
    if not 0 < args.connect_timeout <= 3600:
        raise _Usage(f"--connect-timeout must be in (0, 3600] seconds, got {args.connect_timeout:g}")
    if args.texture and not os.path.isfile(args.texture):
        raise _Usage(f"--texture {args.texture}: file not found")
    try:
        import OpenEXR  # noqa: F401
        import_distributed()
    except ImportError as exc:
        raise _Usage(str(exc) if "distributed" in str(exc) else
                     "render-batch writes EXR and needs the OpenEXR package: pip install 'parasat[exr]'")
    settings = args.settings
    _check_batch_texture(args)

    def load(path):
        return _load_scene(argparse.Namespace(**{**vars(args), "scene_file": path, "scene": None}))

    options = BatchOptions(resolution=tuple(args.res) if args.res else None, loader=load, workers=args.workers,
                           scheduler=args.scheduler, gather=args.gather, overwrite=args.overwrite, half=args.half,
                           retries=args.retries, progress=not args.quiet, connect_timeout=args.connect_timeout)
    args.batch_summary = summary = BatchSummary()  # filled as frames finish: what an interrupt reports
    try:
        with _OutputDir(args.out_dir, "--out-dir") as out:
            render_batch(args.scene_files, out, settings, options, summary=summary)
    except (ValueError, SchedulerError) as exc:
        raise _Usage(str(exc)) from exc
    print(summary.text())
    return EXIT_FAILED if summary.failed else EXIT_OK


def _check_batch_texture(args) -> None:
    """Read a batch's ``--texture`` once, on the client, before any task (every frame uses
    these texels) and check them as a frame's scene check will
    (:func:`parasat.limits.check_texture_alpha`: alpha outside [0, 1] is refused); the
    render settings were checked by their declaration already (:func:`_check_run_options`)."""
    if args.texture:
        args.texture_pixels = read_texture_file(args.texture, args.colorspace, args.max_texture_pixels)
        check_texture_alpha(Texture(args.texture_pixels, name=os.path.basename(args.texture)),
                            f"--texture {args.texture}")


def _bench_command(args, argv) -> int:
    from .bench import BenchSections, full_config, quick_config, run_bench, viewer_config  # lazy: start-up (the bench loads only for `parasat bench`)
    from .bench.cycles import default_script  # lazy: start-up (the bench loads only for `parasat bench`)
    from .bench.report import CROPS_FILE, load_crops, read_results, write_report  # lazy: start-up (the bench loads only for `parasat bench`)

    if args.replot:
        path = os.path.join(args.out, "results.json")
        if not os.path.isfile(path):
            raise _Usage(f"--replot: {path} not found (run parasat bench --out {args.out} first)")
        try:
            results = read_results(path)
        except (ValueError, OSError) as exc:
            raise _Usage(f"--replot: {exc}") from exc
        plots = write_report(results, load_crops(os.path.join(args.out, CROPS_FILE)), args.out, write_results=False)
        print(f"parasat bench: redrew {os.path.join(args.out, 'REPORT.md')} and "
              f"{', '.join(sorted(v for k, v in plots.items() if not k.startswith('_')))}")
        return EXIT_OK

    if args.res is not None and (args.res[0] < 8 or args.res[1] < 8 or args.res[0] * args.res[1] > 16_000_000):
        raise _Usage(f"--res must be two integers >= 8 with at most 16 Mpx, got {args.res[0]} {args.res[1]}")
    if args.quick and args.viewer:
        raise _Usage("--quick and --viewer are two presets: pass one")
    if args.viewer:
        config = viewer_config(*([tuple(args.res)] if args.res else []))
    else:
        config = quick_config(tuple(args.res) if args.res else (128, 128)) if args.quick else \
            full_config(tuple(args.res) if args.res else (512, 512))
    if args.scenes:
        unknown = [n for n in args.scenes if n not in {s.name for s in config.scenes}]
        if unknown:
            raise _Usage(f"--scenes: unknown bench scene(s) {', '.join(unknown)}; expected some of "
                         f"{', '.join(s.name for s in config.scenes)} (built-in scenes: {', '.join(NAMES)})")
        config.scenes = [s for s in config.scenes if s.name in args.scenes]
        config.cycles_scenes = tuple(n for n in config.cycles_scenes if n in args.scenes)
    if args.repeats is not None:
        if not 1 <= args.repeats <= 1000:
            raise _Usage(f"--repeats must be between 1 and 1000, got {args.repeats}")
        config.repeats = args.repeats
    if args.cycles_samples:
        if any(n < 1 or n > 1 << 20 for n in args.cycles_samples):
            raise _Usage(f"--cycles-samples must be between 1 and {1 << 20}, got {args.cycles_samples}")
        config.cycles_samples = tuple(sorted(set(args.cycles_samples)))
    if args.cycles_script and not os.path.isfile(args.cycles_script):
        raise _Usage(f"--cycles-script {args.cycles_script}: file not found")
    with _OutputDir(args.out, "--out") as out:  # a failed or interrupted bench leaves no empty folder it created
        script = args.cycles_script or default_script()
        sections = BenchSections(cycles=not args.no_cycles, oiio=not (args.no_oiio or args.viewer),
                                 scaling=not (args.no_scaling or args.viewer))
        results, images = run_bench(config, cycles_script=script, cycles_python=args.cycles_python,
                                    sections=sections, progress=not args.quiet, argv=["parasat"] + list(argv))
        plots = write_report(results, images, out)
    written = ["results.json", "REPORT.md"] + sorted(v for k, v in plots.items() if not k.startswith("_"))
    print(f"parasat bench: {results['seconds'] / 60:.1f} min; wrote {', '.join(os.path.join(out, w) for w in written)}")
    return EXIT_OK


def _one_line_warning(message, category, filename, lineno, file=None, line=None):
    """``warnings.showwarning`` of the CLI: ``parasat: warning: <message>``, one line."""
    text = " ".join(str(message).split())
    print(f"parasat: warning: {text}", file=sys.stderr if file is None else file)


def main(argv=None) -> int:
    """Run the ``parasat`` command with *argv* (default ``sys.argv[1:]``); returns the exit code.

    SIGTERM is turned into a clean exit 143 (after removing any temporary output) and
    Python warnings are printed as one line each while it runs. An interrupt (SIGINT,
    SIGTERM) gives one line saying what was written, also when it arrives as the
    command finishes (e.g. deferred while outputs were committed), never a traceback.
    """
    run = argparse.Namespace(args=None)  # the parsed arguments, once there are any
    try:
        with warnings.catch_warnings(), sigterm_raises():
            warnings.showwarning = _one_line_warning
            return _main(argv, run)
    except (KeyboardInterrupt, Terminated) as exc:  # arrived after _main's own handler
        return _interrupted(exc, run.args)


def _written_so_far(args) -> list:
    """The files this command has written so far: the committed outputs of a render,
    the frames of a batch."""
    committed = getattr(getattr(args, "outputs", None), "committed", None)
    if committed:
        return list(committed)
    summary = getattr(args, "batch_summary", None)
    if summary is not None:
        return [o.output for o in summary.outcomes if o is not None and o.status == "done"]
    return []


def _interrupted(exc, args) -> int:
    """Print the one line of an interrupted command and return its exit code (130 for
    SIGINT, 143 for SIGTERM)."""
    name = "terminated" if isinstance(exc, Terminated) else "interrupted"
    done = _written_so_far(args)
    summary = getattr(args, "batch_summary", None)
    if summary is not None:
        where = os.path.abspath(args.out_dir)
        total = len(summary.outcomes) or len(args.scene_files)
        skipped = sum(1 for o in summary.outcomes if o is not None and o.status == "skipped")
        what = (f"finished frames are kept: {len(done)} of {total} frame(s) written to {where}"
                + (f" ({skipped} already complete)" if skipped else "") + " (rerun the same command to resume)")
    elif done:
        what = f"after writing {', '.join(done)}"
    else:
        what = "nothing was written"
    print(f"\nparasat: {name}; {what}", file=sys.stderr)
    return EXIT_TERMINATED if isinstance(exc, Terminated) else EXIT_INTERRUPTED


def _main(argv, run=None) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # argparse: --help (0) or usage error (2)
        return int(exc.code or 0)
    if run is not None:
        run.args = args
    try:
        if args.command == "render":
            return _render_command(args)
        if args.command == "render-batch":
            return _render_batch_command(args)
        if args.command == "bench":
            return _bench_command(args, sys.argv[1:] if argv is None else argv)
        parser.error(f"unknown command {args.command!r}")  # pragma: no cover
    except _Usage as exc:
        print(f"parasat: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except (SceneError, OutputError) as exc:
        print(f"parasat: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except (KeyboardInterrupt, Terminated) as exc:
        return _interrupted(exc, args)
    except ParasatError as exc:  # pragma: no cover - other library errors
        print(f"parasat: error: {exc}", file=sys.stderr)
        return 1
    return EXIT_OK


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
