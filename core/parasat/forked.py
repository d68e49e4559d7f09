"""One render's tiles shared among forked worker processes.

:func:`parasat.render.render` colours its image tile by tile; tiles are independent
(each writes only its own pixels), so they can be rendered by several processes at
once. The processes are *forked* from the rendering process: they start with its
scene, plan, prepared geometry and texture tables in memory (copy-on-write), render
the tiles handed to them one at a time, and send back each tile's pixels and what it
counted. The image is the same, bit for bit, as a render in one process.

What comes back from a worker besides the pixels:

* the stats and stage timings its tiles added (``seconds_by_stage`` is then the sum
  over the processes, not wall-clock time);
* the texture tables it had to build (first one wins), so that the next render in
  this process finds them, as after a one-process render;
* the shadow/world ray counts, the BVH and the world-visibility cache of
  :class:`parasat.lighting.Occlusion` (the next render finds them, as after a
  one-process render);
* the warnings it raised, re-raised here;
* an exception it raised, raised here (a worker that dies mid-tile raises
  :class:`parasat.errors.RenderWorkerError`).

Forking is used only where it is safe (:func:`processes_for`): the ``fork`` start
method exists (Linux, macOS), the process runs no other thread, and ``bpy`` is not
imported (never fork Blender; this module imports :mod:`multiprocessing` only when it
may fork).
"""
from __future__ import annotations

import copy
import os
import pickle
import signal
import sys
import threading
import warnings
from typing import Callable, Dict, Optional

import numpy as np

from .errors import RenderWorkerError
from .texture import Texture

#: Renders with fewer tiles than this stay in one process when ``processes`` is None
#: (starting the workers costs about 10-30 ms).
MIN_TILES_FOR_PROCESSES = 4

#: Seconds between checks of ``should_cancel`` while waiting for a worker.
POLL_SECONDS = 0.05

_JOB = None  # set in the parent just before forking, read by the workers


def cpu_cores() -> int:
    """The CPU cores this process may run on (at least 1)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


def fork_unsafe_reason() -> Optional[str]:
    """Why this process must not fork render workers, or None if it may."""
    # checked first: with multiprocessing imported, the headless render script made Blender
    # 3.4 crash at exit (in addon_utils.disable_all)
    if "bpy" in sys.modules:
        return "running inside Blender (bpy is imported)"
    if threading.active_count() > 1:
        return f"this process runs {threading.active_count()} threads"
    import multiprocessing  # lazy: not imported where forking is unsafe (Blender), see the module docstring

    if "fork" not in multiprocessing.get_all_start_methods():
        return "this platform has no fork start method"
    return None


def processes_for(processes: Optional[int], n_tiles: int) -> int:
    """How many processes render *n_tiles* tiles.

    Parameters
    ----------
    processes : int or None
        1: this process alone. N > 1: up to N forked workers (at most one per tile);
        one process where forking is unsafe (:func:`fork_unsafe_reason`). None: one
        worker per CPU core (:func:`cpu_cores`) when the render has at least
        :data:`MIN_TILES_FOR_PROCESSES` tiles and forking is safe, else 1.
    n_tiles : int

    Raises
    ------
    ValueError
        If *processes* is not None or an integer >= 1.
    """
    if processes is not None:
        if isinstance(processes, bool) or not isinstance(processes, (int, np.integer)) or processes < 1:
            raise ValueError(f"processes must be None (one per CPU core) or an integer >= 1, got {processes!r}")
    if processes == 1 or n_tiles < 2:
        return 1
    if processes is None:
        if n_tiles < MIN_TILES_FOR_PROCESSES:
            return 1
        processes = cpu_cores()
    if fork_unsafe_reason() is not None:
        return 1
    return int(min(processes, n_tiles))


def _texture_tree(textures) -> Dict[int, object]:
    """Every texture reachable from *textures* (derived textures cached as tables
    included), by ``id``."""
    seen, todo = {}, list(textures)
    while todo:
        t = todo.pop()
        if id(t) in seen:
            continue
        seen[id(t)] = t
        todo.extend(v for v in t.built_tables().values() if isinstance(v, Texture))
    return seen


def _is_number(x) -> bool:
    return isinstance(x, (int, float, np.integer, np.floating)) and not isinstance(x, bool)


def _delta(after: dict, before: dict) -> dict:
    """What a worker's tile added to a stats dict: numbers subtracted, dicts per key,
    any other value that changed as its new value (unchanged ones left out)."""
    out = {}
    for k, v in after.items():
        b = before.get(k)
        if isinstance(v, dict):
            out[k] = _delta(v, b if isinstance(b, dict) else {})
        elif _is_number(v) and _is_number(b):
            out[k] = v - b
        elif v != b:
            out[k] = v
    return out


def _add(target: dict, delta: dict) -> None:
    """Apply a :func:`_delta` to *target*."""
    for k, v in delta.items():
        if isinstance(v, dict):
            _add(target.setdefault(k, {}), v)
        elif _is_number(v) and _is_number(target.get(k)):
            target[k] = target[k] + v
        else:
            target[k] = v


class TileJob:
    """One render's tiles for :func:`render_tiles`: what the workers inherit.

    Parameters
    ----------
    render_tile : callable(tile, image, tally)
        Colours the pixels of one :class:`parasat.raster.Tile` into *image* (only
        those of the tile) and counts into *tally*.
    tiles : list of Tile
    image : ndarray (H, W, 4), already holding the background.
    tally : the render's tally (``stats``, ``timing``, ``ran``)
    textures : iterable of Texture, whose tables the workers may build (sent back).
    occlusion : parasat.lighting.Occlusion or None
    """

    def __init__(self, render_tile, tiles, image, tally, textures, occlusion):
        self.render_tile = render_tile
        self.tiles = tiles
        self.image = image
        self.tally = tally
        self.tree = _texture_tree(textures)
        self.before = {key: set(t.built_tables()) for key, t in self.tree.items()}
        self.occlusion = occlusion
        # in a worker these advance past what was sent back, so each table, the BVH and
        # each world-cache entry is sent once
        self.had_bvh = occlusion is not None and occlusion.built_bvh is not None
        self.world_marks = occlusion.world_cache_marks() if occlusion is not None else None


def _worker_init() -> None:
    """Signals in a worker: SIGTERM (``Pool.terminate``) ends it quietly, whatever
    handler the caller had installed (e.g. :func:`parasat.commit.sigterm_raises`);
    Ctrl-C is left to the caller, which stops the workers."""
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _picklable(exc: BaseException) -> BaseException:
    try:
        pickle.loads(pickle.dumps(exc))
        return exc
    except Exception:  # an exception type that cannot cross processes: its text survives
        return RuntimeError(f"{type(exc).__name__}: {exc}")


def _work(index: int):
    """In a worker: render tile *index*; return its pixels and what it added."""
    job = _JOB
    tile = job.tiles[index]
    tally = job.tally
    stats0, timing0, ran0 = copy.deepcopy(tally.stats), dict(tally.timing), set(tally.ran)
    occ = job.occlusion
    occ0 = dict(occ.stats) if occ is not None else None
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            job.render_tile(tile, job.image, tally)
    except BaseException as exc:  # noqa: BLE001 - sent to the parent, which raises it
        return {"index": index, "error": _picklable(exc)}
    tables = []
    for key, tex in job.tree.items():
        built = tex.built_tables()
        new = set(built) - job.before[key]
        job.before[key] |= new
        tables.extend((key, name, built[name]) for name in new)
    out = {"index": index, "pixels": job.image[tile.y0:tile.y1, tile.x0:tile.x1].copy(),
           "stats": _delta(tally.stats, stats0), "timing": {k: v - timing0.get(k, 0.0) for k, v in tally.timing.items()},
           "ran": set(tally.ran) - ran0, "tables": tables,
           "warnings": [(str(w.message), w.category) for w in caught]}
    if occ is not None:
        out["occlusion"] = {k: v - occ0.get(k, 0) for k, v in occ.stats.items()}
        out["world_cache"] = occ.world_cache_since(job.world_marks)
        if not job.had_bvh and occ.built_bvh is not None:
            job.had_bvh = True
            out["bvh"] = occ.built_bvh
    return out


def render_tiles(job: TileJob, processes: int, progress: Optional[Callable[[float], None]] = None,
                 should_cancel: Optional[Callable[[], bool]] = None, cancelled: Callable = None) -> None:
    """Render the tiles of *job* in *processes* forked workers, filling its image and
    tally as ``job.render_tile`` called on every tile in this process would.

    Parameters
    ----------
    job : TileJob
    processes : int >= 2
    progress, should_cancel : as for :func:`parasat.render.render`, called here.
    cancelled : callable(n_done) -> exception to raise when ``should_cancel()`` is True.

    Raises
    ------
    Exception
        What a worker raised; :class:`parasat.errors.RenderWorkerError` if a worker
        ended before finishing its tile.
    """
    import multiprocessing  # lazy: not imported where forking is unsafe (Blender), see the module docstring

    global _JOB
    tiles = job.tiles
    _JOB = job  # until the pool is gone: a worker the pool restarts forks with it too
    done = 0
    pool = None
    try:
        pool = multiprocessing.get_context("fork").Pool(processes, initializer=_worker_init)
        workers = list(getattr(pool, "_pool", ()))  # the processes forked now
        results = pool.imap_unordered(_work, range(len(tiles)), chunksize=1)
        while done < len(tiles):
            if should_cancel is not None and should_cancel():
                raise cancelled(done)
            try:
                out = results.next(timeout=POLL_SECONDS)
            except multiprocessing.TimeoutError:
                # a worker killed mid-tile (out of memory, a signal) never answers for
                # that tile: stop rather than wait for ever
                dead = [w for w in workers if w.exitcode is not None]
                if dead:
                    raise RenderWorkerError(
                        f"a render worker process (pid {dead[0].pid}) ended with exit code {dead[0].exitcode} "
                        f"after {done} of {len(tiles)} tiles (killed, e.g. out of memory?); nothing was "
                        f"written; render with processes=1 (CLI: --processes 1) to use one process") from None
                continue
            if "error" in out:
                raise out["error"]
            _merge(job, out)
            done += 1
            if progress is not None:
                progress(done / len(tiles))
        pool.close()
    finally:
        if pool is not None:
            pool.terminate()
            pool.join()
        _JOB = None


def _merge(job: TileJob, out: dict) -> None:
    tile = job.tiles[out["index"]]
    job.image[tile.y0:tile.y1, tile.x0:tile.x1] = out["pixels"]
    _add(job.tally.stats, out["stats"])
    for k, v in out["timing"].items():
        job.tally.timing[k] = job.tally.timing.get(k, 0.0) + v
    job.tally.ran |= out["ran"]
    for key, name, table in out["tables"]:
        job.tree[key].table(name, lambda _texture, built=table: built)  # kept unless already there
    if job.occlusion is not None:
        for k, v in out["occlusion"].items():
            job.occlusion.stats[k] = job.occlusion.stats.get(k, 0) + v
        if "bvh" in out:
            job.occlusion.adopt_bvh(out["bvh"])
        job.occlusion.merge_world_cache(out["world_cache"])
    for message, category in out["warnings"]:
        warnings.warn(message, category, stacklevel=3)
