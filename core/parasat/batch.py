"""Render many scene files as one batch on a Dask cluster (``parasat render-batch``).

Each scene file (:func:`parasat.scene.save_scene`) is one task. A task renders the
scene with exactly the code path of ``parasat render`` (:func:`render_scene`) and
writes ``OUT_DIR/<scene stem>.exr`` atomically on the worker, or returns the image to
the client, which writes it (``gather=True``: for workers that do not share the
client's file system). The images are bit for bit those of ``parasat render`` of the
same file with the same options.

What a farm needs
-----------------
* **Resumable.** A frame whose output is *complete* is skipped unless
  ``overwrite=True``. Complete means: the file is a readable OpenEXR image with R, G,
  B and A channels and exactly the scene's resolution (``--res`` if given). Outputs
  are only ever written atomically (temporary file + rename), so a killed run leaves
  either a complete file or none; the check catches files truncated or replaced by
  something else.
* **Worker deaths cost one task.** A worker process that dies mid-task (killed, out
  of memory) is restarted by its nanny and the scheduler runs the task elsewhere, up
  to ``retries`` deaths (Dask's ``distributed.scheduler.allowed-failures``, set on the
  local cluster; an external scheduler uses its own setting). Unexpected exceptions
  (``MemoryError``, ``OSError`` ...) are retried ``retries`` times (``submit(...,
  retries=)``). A scene that cannot be rendered (:class:`~parasat.errors.SceneError`,
  bad options) fails at once, alone, with its message; the others complete.
* **Options are checked before any task.** The worker count (at most what the
  machine holds: :func:`parasat.limits.check_process_count`) and the scheduler
  address (:func:`parasat.limits.check_scheduler_address`) are checked first; a
  scheduler that cannot be reached within ``connect_timeout`` seconds
  (:data:`DEFAULT_CONNECT_TIMEOUT`) raises :class:`SchedulerError` before any task is
  submitted (the first scene files are read meanwhile).
* **Interrupts are clean.** The local cluster's workers ignore SIGINT (a terminal's
  Ctrl-C reaches the whole process group; the client alone acts on it, cancels the
  tasks and closes the cluster); the outcomes recorded so far stay in the
  ``summary`` passed to :func:`render_batch`, so the caller can say what was written.
  A frame whose task is cancelled while it renders (a running task cannot be
  stopped, e.g. on an external cluster) does not write its file.
* **Textures (and unchanged geometry) are sent once.** The client reads each scene
  file, hashes every texture's texels and every mesh array of at least
  :data:`SHARE_MIN_BYTES` (BLAKE2b over dtype, shape and bytes) and sends each distinct
  array to the cluster once, as a task of its own keyed by the hash
  (``parasat-array-<hash>``; a task rather than scattered data, so that it survives the
  death of the worker holding it: the scheduler recomputes it from its input). A frame
  task carries only what is left (camera, lights, materials, small meshes) plus the
  references. A worker fetches a shared array the first time one of its frames needs
  it, and keeps the :class:`~parasat.texture.Texture` it builds (with its lazily built
  tables, e.g. the summed-area table) for the following frames
  (:data:`TEXTURE_CACHE_SIZE` textures per worker process).

Dask (``pip install 'parasat[distributed]'``) is imported only when a batch runs; the
rest of parasat needs numpy alone.
"""
from __future__ import annotations

import hashlib
import json
import logging
import os
import signal
import statistics
import sys
import threading
import time
import uuid
import warnings
from collections import OrderedDict, deque
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Callable, Dict, List, Optional, Sequence

import numpy as np

from .errors import OutputError, ParasatError
from .imageio import write_exr
from .limits import check_process_count, check_scheduler_address, usable_cores
from .plan import make_plan
from .render import render
from .scene import ImageTexture, Scene
from .settings import settings_for, validate_settings
from .texture import Texture

#: Default number of retries per frame (worker deaths and unexpected exceptions).
DEFAULT_RETRIES = 2

#: Seconds to try reaching an external scheduler (``--scheduler``) before giving up.
DEFAULT_CONNECT_TIMEOUT = 10.0


class SchedulerError(ParasatError, ConnectionError):
    """The Dask scheduler given by address could not be reached (the message names it
    and the time-out). Raised before any task is submitted."""

#: Textures (with their tables) a worker process keeps between frames: at most this
#: many, and at most :data:`TEXTURE_CACHE_BYTES` of texels (tables add about as much).
TEXTURE_CACHE_SIZE = 4
TEXTURE_CACHE_BYTES = 1 << 30

#: The client reads scene files (decompress, hash) in this many threads, this many
#: files ahead of the tasks it submits.
READ_THREADS = 2
READ_AHEAD = 4

#: Mesh arrays from this size (bytes) on are sent once per batch by content hash, as
#: textures always are; smaller ones travel inside each frame's task.
SHARE_MIN_BYTES = 64 * 1024

#: The render settings a batch passes on (keyword arguments of :func:`parasat.plan.make_plan`):
#: those its command line offers, from their declaration (:mod:`parasat.settings`).
SETTING_NAMES = tuple(s.name for s in settings_for("batch"))

_INSTALL_HINT = "pip install 'parasat[distributed]' (Dask's distributed scheduler)"


def import_distributed():
    """Import and return :mod:`distributed` (Dask's distributed scheduler).

    Raises
    ------
    ImportError
        With the install command, if ``dask[distributed]`` is not installed.
    """
    try:
        import distributed  # lazy: optional dependency (parasat[distributed])
    except ImportError as exc:
        raise ImportError(f"parasat render-batch needs Dask's distributed scheduler: {_INSTALL_HINT}") from exc
    return distributed


# ------------------------------------------------------------------ the render
def render_scene(scene, settings: dict, *, progress=None, should_cancel=None, plan=None, processes=1):
    """Render *scene* with the options of ``parasat render``: the one code path the
    CLI's single render and every batch task share.

    Parameters
    ----------
    scene : parasat.scene.Scene
    settings : dict
        Render settings, keyword arguments of :func:`parasat.plan.make_plan` (keys
        among :data:`SETTING_NAMES`; ``method`` is required).
    progress, should_cancel : callable or None
        As for :func:`parasat.render.render`.
    plan : RenderPlan or None
        A plan made with the same *settings* (made here when None).
    processes : int or None
        As for :func:`parasat.render.render`; 1 (default: batch tasks are one per
        worker process already), None for one per CPU core.

    Returns
    -------
    parasat.render.RenderResult
        ``image`` is float32 (H, W, 4), linear RGBA, row 0 at the bottom.

    Raises
    ------
    SceneError, ValueError
        Invalid scene or options.
    """
    if plan is None:
        plan = make_plan(scene, **settings)
    opts = dict(settings)
    method = opts.pop("method")
    return render(scene, method, plan=plan, progress=progress, should_cancel=should_cancel, processes=processes,
                  **opts)


# ------------------------------------------------------------- outputs, resume
def output_path(scene_file, out_dir) -> str:
    """``out_dir/<stem of scene_file>.exr`` as an absolute path."""
    stem = os.path.splitext(os.path.basename(os.fspath(scene_file)))[0]
    return os.path.join(os.path.abspath(os.fspath(out_dir)), stem + ".exr")


def scene_resolution(scene_file) -> tuple:
    """``(width, height)`` in pixels stored in a scene file, read from its header only.

    Raises
    ------
    ValueError
        If the file is not a readable parasat scene.
    """
    try:
        with np.load(os.fspath(scene_file), allow_pickle=False) as data:
            header = json.loads(bytes(data["header"]).decode("utf-8"))
        cam = header["camera"]
        return int(cam["resolution_x"]), int(cam["resolution_y"])
    except Exception as exc:
        raise ValueError(f"{scene_file}: cannot read the scene header ({type(exc).__name__}: {exc})") from exc


def output_is_complete(path, resolution) -> bool:
    """True if *path* is a readable OpenEXR image with R, G, B, A channels and exactly
    ``resolution = (width, height)`` pixels (all pixel data decoded, so a truncated file
    is not complete)."""
    path = os.fspath(path)
    if not os.path.isfile(path):
        return False
    try:
        import OpenEXR  # lazy: optional dependency (parasat[exr])

        with OpenEXR.File(path, separate_channels=True) as f:
            chans = f.channels()
            if not {"R", "G", "B", "A"} <= set(chans):
                return False
            w, h = int(resolution[0]), int(resolution[1])
            return all(np.asarray(chans[c].pixels).shape[:2] == (h, w) for c in "RGBA")
    except Exception:  # unreadable, truncated, not an EXR
        return False


# ------------------------------------------------------------------- textures
def array_key(pixels) -> str:
    """Content hash of an array (texels, mesh data): BLAKE2b-160 over dtype, shape and bytes, as hex."""
    arr = np.ascontiguousarray(pixels)
    h = hashlib.blake2b(digest_size=20)
    h.update(f"{arr.dtype.str}{arr.shape}".encode())
    h.update(memoryview(arr).cast("B"))
    return h.hexdigest()


@dataclass
class TextureRef:
    """A material's image texture, with the texels replaced by their content hash."""

    material_index: int
    key: str
    wrap: str
    name: str
    interpolation: str
    colorspace: str
    source: str


@dataclass
class MeshArrayRef:
    """A mesh array (``positions``, ``triangles``, ``uvs``, ``material_index`` or
    ``normals`` of ``scene.meshes[mesh_index]``) replaced by its content hash."""

    mesh_index: int
    attribute: str
    key: str


MESH_ARRAYS = ("positions", "triangles", "uvs", "material_index", "normals")


def split_shared(scene, min_bytes: int = None):
    """Take the arrays a batch shares by content out of *scene* (in place).

    Every texture's texels, and every mesh array of at least *min_bytes* bytes
    (default :data:`SHARE_MIN_BYTES`): geometry that does not change between frames (a
    camera move, a turntable of a rigid object) is then sent once, like a texture.

    Returns
    -------
    (list of TextureRef, list of MeshArrayRef, dict key -> ndarray)
        The references and the arrays by hash (texels as stored: integer arrays as
        they are, float arrays as float64).
    """
    min_bytes = SHARE_MIN_BYTES if min_bytes is None else int(min_bytes)
    textures, meshes, arrays = [], [], {}
    for k, mat in enumerate(scene.materials):
        image = mat.image
        if image is None:
            continue
        tex = image.texture
        pixels = tex.integer_pixels if tex.integer_pixels is not None else tex.pixels
        key = array_key(pixels)
        arrays.setdefault(key, pixels)
        textures.append(TextureRef(k, key, tex.wrap, tex.name, image.interpolation, image.colorspace, image.source))
        mat.image = None
    for k, mesh in enumerate(scene.meshes):
        for attribute in MESH_ARRAYS:
            arr = getattr(mesh, attribute, None)
            if arr is None or arr.nbytes < min_bytes:
                continue
            key = array_key(arr)
            arrays.setdefault(key, arr)
            meshes.append(MeshArrayRef(k, attribute, key))
            setattr(mesh, attribute, None)
    return textures, meshes, arrays


def _shared_array(array):
    """The array itself: the task that holds one shared array on the cluster.

    Shared arrays are submitted as tasks (not scattered) so that the scheduler keeps
    their input and recomputes them if the worker holding one dies; scattered data
    would be lost with that worker, and with it every frame that needs it. Each worker
    fetches the result once, from a peer, the first time one of its frames needs it.
    """
    return array


_CACHE: "OrderedDict[tuple, object]" = OrderedDict()
_CACHE_LOCK = threading.Lock()


def _cached_texture(ref: TextureRef, pixels):
    """The worker's :class:`Texture` for *ref* (least recently used dropped first beyond
    :data:`TEXTURE_CACHE_SIZE` textures or :data:`TEXTURE_CACHE_BYTES`)."""
    key = (ref.key, ref.wrap, ref.name)
    with _CACHE_LOCK:
        tex = _CACHE.get(key)
        if tex is not None:
            _CACHE.move_to_end(key)
            return tex
    tex = Texture(pixels, wrap=ref.wrap, name=ref.name)
    with _CACHE_LOCK:
        _CACHE[key] = tex
        while len(_CACHE) > 1 and (len(_CACHE) > TEXTURE_CACHE_SIZE or
                                   sum(t.pixels.nbytes for t in _CACHE.values()) > TEXTURE_CACHE_BYTES):
            _CACHE.popitem(last=False)
    return tex


def attach_shared(scene, textures: Sequence[TextureRef], meshes: Sequence[MeshArrayRef],
                  arrays: Dict[str, np.ndarray]):
    """Put the shared arrays back on *scene* (the inverse of :func:`split_shared`).

    Mesh arrays are made read-only: a worker hands the same array to every frame that
    shares it, so nothing may change it in place.
    """
    for ref in textures:
        tex = _cached_texture(ref, arrays[ref.key])
        scene.materials[ref.material_index].image = ImageTexture(texture=tex, interpolation=ref.interpolation,
                                                                 colorspace=ref.colorspace, source=ref.source)
    for ref in meshes:
        arr = arrays[ref.key]
        arr.setflags(write=False)
        setattr(scene.meshes[ref.mesh_index], ref.attribute, arr)
    return scene


# ---------------------------------------------------------------------- tasks
@dataclass
class FrameTask:
    """What one batch task needs: the scene without its shared arrays, the references
    to them, the render settings and where to write (None: return the image)."""

    name: str
    scene: object
    textures: List[TextureRef]
    settings: dict
    output: Optional[str]
    half: bool = False
    meshes: List[MeshArrayRef] = field(default_factory=list)

    @property
    def keys(self) -> List[str]:
        """The hashes of the shared arrays the task needs, each once, in a fixed order."""
        return list(dict.fromkeys([r.key for r in self.textures] + [r.key for r in self.meshes]))


def run_frame_task(task: FrameTask, *shared_arrays) -> dict:
    """Render one frame on a worker (the function every batch task runs).

    Parameters
    ----------
    task : FrameTask
    *shared_arrays : ndarray
        The shared arrays of ``task.keys``, in that order (Dask resolves the futures
        to the worker's copies).

    Returns
    -------
    dict
        ``status`` ("done" or "failed"), ``seconds`` (render + write on the worker,
        wall), ``cpu_seconds`` (CPU time of the task's thread, when done), ``message``
        when failed, ``image`` (float32 (H, W, 4)) when ``task.output`` is
        None, ``worker`` (host:pid).
    """
    t0, cpu0 = time.perf_counter(), time.thread_time()
    where = f"{os.uname().nodename}:{os.getpid()}" if hasattr(os, "uname") else str(os.getpid())
    arrays = dict(zip(task.keys, shared_arrays))
    try:
        scene = attach_shared(task.scene, task.textures, task.meshes, arrays)
        result = render_scene(scene, task.settings)
    except (ParasatError, ValueError) as exc:  # the scene or options: deterministic, not retried
        return {"status": "failed", "message": str(exc), "seconds": time.perf_counter() - t0, "worker": where}
    out = {"status": "done", "worker": where}
    if task.output is None:
        out["image"] = result.image
    elif _task_cancelled():  # the client stopped the batch while this frame rendered: nothing more is written
        return {"status": "failed", "message": "cancelled", "seconds": time.perf_counter() - t0, "worker": where}
    else:
        directory = os.path.dirname(task.output)
        if not os.path.isdir(directory):
            return {"status": "failed", "worker": where, "seconds": time.perf_counter() - t0,
                    "message": f"output directory {directory} does not exist on worker {where} (workers that do "
                               f"not share the client's file system need --gather)"}
        try:
            write_exr(task.output, result.image, half=task.half)
        except OutputError as exc:
            return {"status": "failed", "message": str(exc), "seconds": time.perf_counter() - t0, "worker": where}
    out["seconds"] = time.perf_counter() - t0
    out["cpu_seconds"] = time.thread_time() - cpu0
    return out


def _task_cancelled() -> bool:
    """True if the Dask task running this frame was cancelled while it rendered (the
    client was interrupted and cancelled it: a running task cannot be stopped, but it
    must not write its frame after the client said what was written). False outside a
    Dask worker."""
    try:
        from distributed import get_worker  # lazy: optional dependency (parasat[distributed])

        worker = get_worker()
        state = worker.state.tasks.get(worker.get_current_task())
    except Exception:  # not in a worker, or Dask internals changed: write as usual
        return False
    return state is not None and state.state in ("cancelled", "released", "forgotten")


# -------------------------------------------------------------------- summary
@dataclass
class FrameOutcome:
    """What happened to one scene file of a batch."""

    scene_file: str
    output: str
    status: str  # "done", "skipped" or "failed"
    seconds: Optional[float] = None
    message: str = ""
    worker: str = ""
    cpu_seconds: Optional[float] = None


@dataclass
class BatchSummary:
    """Outcomes of a batch, in the order of the scene files, and its wall time in seconds."""

    outcomes: List[FrameOutcome] = field(default_factory=list)
    seconds: float = 0.0
    workers: int = 0
    #: Distinct shared arrays (textures, large mesh arrays) sent to the cluster, each
    #: once however many frames use it, and their total size in bytes.
    arrays_sent: int = 0
    bytes_shared: int = 0

    def _with(self, status):
        return [o for o in self.outcomes if o.status == status]

    @property
    def done(self) -> List[FrameOutcome]:
        return self._with("done")

    @property
    def skipped(self) -> List[FrameOutcome]:
        return self._with("skipped")

    @property
    def failed(self) -> List[FrameOutcome]:
        return self._with("failed")

    @property
    def median_seconds(self) -> Optional[float]:
        """Median per-frame time on the workers (render + write) of the rendered frames."""
        times = [o.seconds for o in self.done if o.seconds is not None]
        return statistics.median(times) if times else None

    @property
    def median_cpu_seconds(self) -> Optional[float]:
        """Median CPU seconds per rendered frame on the workers (render + write)."""
        times = [o.cpu_seconds for o in self.done if o.cpu_seconds is not None]
        return statistics.median(times) if times else None

    @property
    def frames_per_minute(self) -> Optional[float]:
        """Rendered frames per minute of wall time (None if nothing was rendered)."""
        return 60.0 * len(self.done) / self.seconds if self.done and self.seconds > 0 else None

    def text(self) -> str:
        """The summary printed by ``parasat render-batch``."""
        med = self.median_seconds
        fpm = self.frames_per_minute
        lines = [f"parasat render-batch: {len(self.outcomes)} frames: {len(self.done)} done, {len(self.skipped)} "
                 f"skipped, {len(self.failed)} failed in {self.seconds:.2f} s"
                 + (f" on {self.workers} workers" if self.workers else "")
                 + (f"; per frame median {med:.3f} s" if med is not None else "")
                 + (f"; {fpm:.1f} frames/min" if fpm is not None else "")]
        for o in self.failed:
            lines.append(f"  FAILED {o.scene_file}: {o.message}")
        return "\n".join(lines)


class _FrameBar:
    """Progress over frames: tqdm on stderr if installed, else one line per frame."""

    def __init__(self, total, enabled):
        self.enabled, self.total, self.count, self.bar = enabled, total, 0, None
        if enabled and total:
            try:
                from tqdm import tqdm  # lazy: optional dependency (parasat[progress])

                self.bar = tqdm(total=total, desc="frames", unit="frame", file=sys.stderr)
            except ImportError:
                self.bar = None

    def update(self, outcome: FrameOutcome):
        self.count += 1
        if not self.enabled:
            return
        if self.bar is not None:
            self.bar.update(1)
            if outcome.status == "failed":
                self.bar.write(f"failed: {outcome.scene_file}: {outcome.message}", file=sys.stderr)
        else:
            took = f" in {outcome.seconds:.2f} s" if outcome.seconds is not None else ""
            sys.stderr.write(f"frame {self.count}/{self.total} {outcome.status}: {os.path.basename(outcome.output)}"
                             f"{took}{': ' + outcome.message if outcome.message else ''}\n")
            sys.stderr.flush()

    def close(self):
        if self.bar is not None:
            self.bar.close()


def _default_loader(path):
    return Scene.load(path)


def _read_scene(loader, path, share_min_bytes):
    scene = loader(path)
    return (scene,) + split_shared(scene, share_min_bytes)


def _read_ahead(items, read, threads=READ_THREADS, ahead=READ_AHEAD):
    """Yield ``(item, concurrent.futures.Future of read(item))`` in order, reading up to
    *ahead* items in *threads* threads while the caller submits the previous ones
    (decompressing scene files and hashing their arrays release the GIL)."""
    it = iter(items)
    with ThreadPoolExecutor(max_workers=threads, thread_name_prefix="parasat-read") as pool:
        window = deque((item, pool.submit(read, item)) for item in _take(it, ahead))
        try:
            while window:
                item, fut = window.popleft()
                for nxt in _take(it, 1):
                    window.append((nxt, pool.submit(read, nxt)))
                yield item, fut
                del fut
        finally:
            for _, fut in window:
                fut.cancel()


def _take(it, n):
    out = []
    for _ in range(n):
        try:
            out.append(next(it))
        except StopIteration:
            break
    return out


#: The worker environment settings :func:`start_local_cluster` removes from Dask's
#: ``distributed.nanny.pre-spawn-environ`` (see there).
UNSET_WORKER_ENVIRON = {"MALLOC_TRIM_THRESHOLD_": "65536"}


def dask_setup(worker=None):
    """Dask preload hook (``distributed.worker.preload: [parasat.batch]``): the worker
    process ignores SIGINT.

    A terminal's Ctrl-C goes to the whole process group, the local cluster's worker
    processes included; their own KeyboardInterrupt would print Dask tracebacks while
    the client, which does act on it, cancels the tasks and closes the cluster. Runs
    on the worker's main thread, as Dask starts it.
    """
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, signal.SIG_IGN)


def start_local_cluster(workers: int, retries: int = DEFAULT_RETRIES):
    """A :class:`distributed.LocalCluster` of *workers* single-threaded worker processes
    (dashboard on a free port) whose scheduler allows each task *retries* worker
    deaths; and its Client. Returns ``(cluster, client)``.

    Dask starts workers with ``MALLOC_TRIM_THRESHOLD_=65536`` by default, which makes
    glibc hand every freed block above 64 KiB back to the system: a render, whose numpy
    temporaries are mostly larger, then costs up to twice the CPU time (the
    ``workers=1, Dask's worker environment`` row of ``tests/bench/bench_batch.py``
    against the ``workers=1`` row). This cluster's workers start without it (Dask's value
    is also removed from this process's environment, which the nanny copies to the
    workers it starts); the other pre-spawn settings (one OpenMP/BLAS thread) stay.
    The workers ignore SIGINT (:func:`dask_setup`, as a worker preload) and log only
    CRITICAL messages: whatever goes wrong with a frame reaches the client as that
    frame's outcome, while a worker closed after an interrupt with a cancelled frame
    still rendering logs Dask connection errors (heartbeats to the closing scheduler)
    that are noise.

    Raises
    ------
    parasat.limits.LimitError
        If *workers* is more than this machine holds (:func:`parasat.limits.check_process_count`).
    """
    workers = check_process_count("workers", workers)
    distributed = import_distributed()
    import dask  # lazy: optional dependency (parasat[distributed])

    for name, dask_value in UNSET_WORKER_ENVIRON.items():
        if os.environ.get(name) == dask_value:
            del os.environ[name]
    preload = dask.config.get("distributed.worker.preload", None) or []
    preload = [preload] if isinstance(preload, str) else list(preload)
    config = {"distributed.scheduler.allowed-failures": int(retries),
              "distributed.worker.preload": preload + [__name__]}
    config.update({f"distributed.nanny.pre-spawn-environ.{name}": None for name in UNSET_WORKER_ENVIRON})
    with dask.config.set(config):
        cluster = distributed.LocalCluster(n_workers=int(workers), threads_per_worker=1, processes=True,
                                           dashboard_address=":0", silence_logs=logging.CRITICAL)
    return cluster, distributed.Client(cluster)


@dataclass(frozen=True)
class BatchOptions:
    """Keyword options of :func:`render_batch`.

    Attributes
    ----------
    resolution : (int, int) or None
        The resolution *loader* imposes (``--res``), for the completeness check;
        None: the scene file's own.
    loader : callable(path) -> Scene, or None
        Reads a scene file (and applies overrides); default :meth:`Scene.load`.
        Runs on the client; an exception fails that frame alone.
    workers : int or None
        Start a local cluster of this many worker processes (default: the number
        of CPU cores). Ignored when *scheduler* or a client is given.
    scheduler : str or None
        Address of a running Dask scheduler (``tcp://host:8786``).
    gather : bool
        Return images to the client, which writes them (workers without the
        client's file system).
    overwrite : bool
        Render frames whose output is already complete (:func:`output_is_complete`).
    half : bool
        Write half-float EXR.
    retries : int
        Worker deaths (local cluster) and unexpected exceptions allowed per frame.
    progress : bool
        Progress bar over frames on stderr.
    share_min_bytes : int or None
        Mesh arrays of at least this many bytes are shared by content hash like
        textures (default :data:`SHARE_MIN_BYTES`).
    connect_timeout : float
        Seconds to try reaching *scheduler* (default :data:`DEFAULT_CONNECT_TIMEOUT`).
    """

    resolution: Optional[tuple] = None
    loader: Optional[Callable] = None
    workers: Optional[int] = None
    scheduler: Optional[str] = None
    gather: bool = False
    overwrite: bool = False
    half: bool = False
    retries: int = DEFAULT_RETRIES
    progress: bool = True
    share_min_bytes: Optional[int] = None
    connect_timeout: float = DEFAULT_CONNECT_TIMEOUT


def _batch_outputs(scene_files, out_dir):
    """The scene files, the absolute *out_dir* and each file's output path (checked to differ)."""
    files = [os.fspath(f) for f in scene_files]
    if not files:
        raise ValueError("no scene files given")
    out_dir = os.path.abspath(os.fspath(out_dir))
    if not os.path.isdir(out_dir):
        raise ValueError(f"output directory {out_dir} does not exist")
    outputs = [output_path(f, out_dir) for f in files]
    seen = {}
    for f, o in zip(files, outputs):
        if o in seen:
            raise ValueError(f"{seen[o]} and {f} would both write {o}; scene file names must differ")
        seen[o] = f
    return files, out_dir, outputs


def _skip_complete(files, outputs, options: BatchOptions):
    """Outcomes (``"skipped"`` for complete outputs, else None) and the indices still to render."""
    outcomes: List[Optional[FrameOutcome]] = [None] * len(files)
    pending = []
    for i, (f, o) in enumerate(zip(files, outputs)):
        if not options.overwrite and os.path.exists(o):
            try:
                res = tuple(options.resolution) if options.resolution is not None else scene_resolution(f)
            except ValueError:
                res = None
            if res is not None and output_is_complete(o, res):
                outcomes[i] = FrameOutcome(f, o, "skipped", message="output complete")
                continue
        pending.append(i)
    return outcomes, pending


def _future_outcome(fut, f, o, options: BatchOptions) -> FrameOutcome:
    """The outcome of the finished frame future *fut* of scene *f* (written to *o* with *gather*)."""
    if fut.status != "finished":
        exc = fut.exception() if fut.status == "error" else None
        text = f"{type(exc).__name__}: {exc}" if exc is not None else f"the task was {fut.status}"
        if "deserializ" in text:
            text = (text.split("\n")[0] + " (the scheduler and every worker must be able to import parasat: "
                    "install it, pip install 'parasat[distributed]', in their environments too)")
        return FrameOutcome(f, o, "failed", message=text)
    r = fut.result()
    outcome = FrameOutcome(f, o, r["status"], seconds=r.get("seconds"), message=r.get("message", ""),
                           worker=r.get("worker", ""), cpu_seconds=r.get("cpu_seconds"))
    if outcome.status == "done" and options.gather:
        write_start = time.perf_counter()
        try:
            write_exr(o, r["image"], half=options.half)
            outcome.seconds += time.perf_counter() - write_start
        except OutputError as exc:
            outcome.status, outcome.message = "failed", str(exc)
    return outcome


def _connect(distributed, options: BatchOptions):
    """A client for the batch and what to close afterwards (the client, or client and local cluster).

    Raises
    ------
    SchedulerError
        If ``options.scheduler`` cannot be reached within ``options.connect_timeout`` seconds.
    """
    if options.scheduler is not None:
        client = connect_scheduler(distributed, options.scheduler, options.connect_timeout)
        return client, client
    cluster, client = start_local_cluster(options.workers or usable_cores(), options.retries)
    return client, (client, cluster)


def connect_scheduler(distributed, address: str, timeout: float = DEFAULT_CONNECT_TIMEOUT):
    """A :class:`distributed.Client` of the running scheduler at *address*.

    The address is parsed first (:func:`parasat.limits.check_scheduler_address`), then
    reached within *timeout* seconds.

    Raises
    ------
    parasat.limits.LimitError
        If the address is malformed.
    SchedulerError
        If no scheduler answers there in time (one line naming it and the time-out).
    """
    address = check_scheduler_address(address)
    try:
        return distributed.Client(address, timeout=f"{float(timeout)}s")
    except (OSError, TimeoutError, ValueError) as exc:
        detail = " ".join(str(exc).split()) or type(exc).__name__
        raise SchedulerError(f"cannot reach the Dask scheduler at {address} within {float(timeout):g} s "
                             f"({detail}); is it running there? (--connect-timeout sets the wait)") from None


def _scatter_arrays(client, arrays, scattered, summary):
    """Submit one task per array of *arrays* not yet in *scattered* (see :func:`_shared_array`)."""
    for key, arr in arrays.items():
        if key not in scattered:
            with warnings.catch_warnings():  # "Sending large graph": yes, once per array
                warnings.filterwarnings("ignore", message="Sending large graph")
                scattered[key] = client.submit(_shared_array, arr, key=f"parasat-array-{key}", pure=False)
            summary.arrays_sent += 1
            summary.bytes_shared += arr.nbytes


def _note_written_meanwhile(outcomes, indices, files, outputs, since: float) -> None:
    """Record as done the frames of *indices* (submitted, not yet collected) whose output
    a worker wrote after *since* (wall clock): outputs are renamed into place whole, so
    a file written then is complete."""
    for i in indices:
        try:
            written = os.stat(outputs[i]).st_mtime >= since
        except OSError:
            written = False
        if written and outcomes[i] is None:
            outcomes[i] = FrameOutcome(files[i], outputs[i], "done", message="written as the batch stopped")


def _release_batch(scattered, own_cluster):
    """Release the shared arrays and close what the batch started (see :func:`_connect`)."""
    for fut in scattered.values():  # the textures leave the cluster with the batch
        try:
            fut.release()
        except Exception:
            pass
    if isinstance(own_cluster, tuple):
        own_cluster[0].close()
        own_cluster[1].close()
    elif own_cluster is not None:
        own_cluster.close()


def _cancel_quietly(client, futures) -> None:
    """Cancel the batch's unfinished frame *futures* (an interrupted or failed batch); a
    client that is already gone is no error."""
    if futures and client is not None:
        try:
            client.cancel(list(futures))
        except Exception:  # the scheduler may be gone with the interrupt
            pass


def _read_failure(scene_file, output, exc) -> "FrameOutcome":
    """The outcome of a frame whose scene file could not be read (the message names the file)."""
    text = str(exc)
    return FrameOutcome(scene_file, output, "failed", message=text if scene_file in text else
                        f"cannot read scene {scene_file}: {type(exc).__name__}: {text}")


def _submit_frame(client, parts, output, run, scattered, summary):
    """Submit one frame: scatter its large arrays (once per content), then the render task.

    *parts*: (scene, textures, meshes, arrays) as read; *run*: (settings, options) of the
    batch. Returns the task's future."""
    settings, options = run
    scene, textures, meshes, arrays = parts
    _scatter_arrays(client, arrays, scattered, summary)
    stem = os.path.splitext(os.path.basename(output))[0]
    task = FrameTask(name=stem, scene=scene, textures=textures, settings=dict(settings),
                     output=None if options.gather else output, half=options.half, meshes=meshes)
    return client.submit(run_frame_task, task, *[scattered[key] for key in task.keys],
                         key=f"parasat-frame-{stem}-{uuid.uuid4().hex[:8]}", retries=int(options.retries),
                         pure=False)


def render_batch(scene_files: Sequence, out_dir, settings: dict, options: Optional[BatchOptions] = None, *,
                 client=None, summary: Optional[BatchSummary] = None) -> BatchSummary:
    """Render every scene file to ``out_dir/<stem>.exr`` on a Dask cluster.

    Parameters
    ----------
    scene_files : sequence of path
        Scene files (:func:`parasat.scene.save_scene`); their stems must differ.
    out_dir : path
        Existing output directory (shared with the workers unless ``options.gather``).
    settings : dict
        Render options, keyword arguments of :func:`parasat.plan.make_plan`.
    options : BatchOptions or None
        Resolution, loader, cluster, output and progress options (None: the defaults).
    client : distributed.Client or None
        Use this client (and its cluster) as it is; ``options.workers`` and
        ``options.scheduler`` are then ignored.
    summary : BatchSummary or None
        Filled in place as frames finish (and returned): after an interrupt
        (KeyboardInterrupt, :class:`~parasat.commit.Terminated`) its outcomes say which
        frames were written (frames a worker wrote while the batch stopped included; a
        frame still rendering when its task was cancelled is not written).

    Returns
    -------
    BatchSummary
        Outcomes in the order of *scene_files*.

    Raises
    ------
    ValueError
        Duplicate stems, no files, *out_dir* not a directory, or bad *settings*
        (:func:`parasat.settings.validate_settings`: before any task).
    parasat.limits.LimitError
        A malformed scheduler address, or more workers than the machine holds.
    SchedulerError
        If ``options.scheduler`` cannot be reached (before any task is submitted).
    ImportError
        If Dask's distributed scheduler is not installed.
    """
    # Longer than 60 lines on purpose: this is the batch's event loop (read ahead, connect,
    # scatter and submit, finish as frames complete, cancel and account on an interrupt),
    # whose steps share the futures, outcomes and client; the steps themselves are helpers.
    options = options or BatchOptions()
    validate_settings(settings)
    t_start, wall_start = time.perf_counter(), time.time()
    files, out_dir, outputs = _batch_outputs(scene_files, out_dir)
    loader = options.loader or _default_loader
    distributed = import_distributed()
    outcomes, pending = _skip_complete(files, outputs, options)

    own_cluster = None
    summary = BatchSummary() if summary is None else summary
    summary.outcomes = outcomes
    bar = _FrameBar(len(files), options.progress)
    futures, scattered = {}, {}
    completed = None  # distributed.as_completed, once there is a client
    stopped = False  # by an exception or interrupt: the frames written meanwhile are noted after the close

    def finish(fut):
        """Record the outcome of a finished frame future (and write it, with *gather*)."""
        i = futures[fut]
        outcomes[i] = _future_outcome(fut, files[i], outputs[i], options)
        del futures[fut]  # only now: an interrupt while writing (gather) still finds it in futures
        fut.release()
        bar.update(outcomes[i])

    try:
        for done in outcomes:  # the frames already complete (resumed batches)
            if done is not None:
                bar.update(done)
        if pending:
            for i, prepared in _read_ahead(pending,
                                           lambda i: _read_scene(loader, files[i], options.share_min_bytes)):
                f, o = files[i], outputs[i]
                if client is None and options.scheduler is not None:  # reached (or refused) before any task,
                    client, own_cluster = _connect(distributed, options)  # while the first files are read
                try:
                    parts = prepared.result()
                except Exception as exc:
                    outcomes[i] = _read_failure(f, o, exc)
                    bar.update(outcomes[i])
                    continue
                if client is None:  # started once the first scene has loaded
                    client, own_cluster = _connect(distributed, options)
                if completed is None:
                    completed = distributed.as_completed([], loop=client.loop)
                    summary.workers = len(client.nthreads())
                fut = _submit_frame(client, parts, o, (settings, options), scattered, summary)
                futures[fut] = i
                completed.add(fut)
                del parts
                for done in completed.next_batch(block=False):  # frames finished meanwhile
                    finish(done)
            for fut in completed or ():  # the rest, as they finish
                finish(fut)
    except BaseException:
        _cancel_quietly(client, futures)
        stopped = True
        raise
    finally:
        bar.close()
        _release_batch(scattered, own_cluster)
        if stopped:  # after the close: a local cluster's workers write nothing more
            _note_written_meanwhile(outcomes, list(futures.values()), files, outputs, wall_start)
    summary.outcomes = outcomes
    summary.seconds = time.perf_counter() - t_start
    return summary
