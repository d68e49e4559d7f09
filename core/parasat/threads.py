"""The renderer owns its threads: numpy's BLAS pool is held at one thread while it runs.

OpenBLAS starts one thread per core in every process that loads it, and numpy hands it
every matrix product above a few elements. The renderer's products are small or batched
(per-triangle 3 x 3 maps, rays against a few hundred planes), where the threads only add
hand-over cost; and when other processes hold the cores (Blender's own threads, other
jobs on a farm node, the renderer's own forked workers, one per core) the pool's threads
wait for each other: measured 200k 3 x 3 solves at 1.5 s with two threads against 0.07 s
with one, and 33 s with both cores busy. Parallelism in parasat comes from its worker
processes (:mod:`parasat.forked`), one thread each.

:func:`single_threaded_blas` sets the pool of every OpenBLAS library loaded in this process
to one thread and restores the previous count afterwards (the caller's numpy keeps its
setting outside a render). Workers forked inside it inherit the single thread. Where no
OpenBLAS is found (another BLAS, another platform) it does nothing: the render is the same,
only the pool is not managed.
"""
from __future__ import annotations

import ctypes
import functools
import threading
from contextlib import contextmanager
from typing import List, Tuple

import numpy  # noqa: F401  (loads numpy's BLAS, so that openblas_pools finds it mapped)

#: (getter, setter) symbol pairs an OpenBLAS build exports (plain, 64-bit-integer ABI).
_SYMBOLS = (("openblas_get_num_threads", "openblas_set_num_threads"),
            ("openblas_get_num_threads64_", "openblas_set_num_threads64_"),
            ("scipy_openblas_get_num_threads64_", "scipy_openblas_set_num_threads64_"))

_LOCK = threading.Lock()
_DEPTH = [0]
_SAVED: List[Tuple[object, object, int]] = []


def _loaded_library_paths() -> List[str]:
    """Paths of the shared libraries mapped into this process whose names say OpenBLAS."""
    paths = []
    try:
        with open("/proc/self/maps", encoding="utf-8", errors="replace") as maps:
            for line in maps:
                path = line.rsplit(None, 1)[-1] if "/" in line else ""
                if "openblas" in path.lower() and path not in paths:
                    paths.append(path)
    except OSError:  # not Linux: no /proc
        pass
    return paths


def openblas_pools() -> List[Tuple[object, object]]:
    """``(get_num_threads, set_num_threads)`` ctypes functions of each loaded OpenBLAS.

    Returns
    -------
    list of (callable, callable)
        One pair per loaded OpenBLAS library that exports the thread-count functions;
        empty when numpy was not built against OpenBLAS or the platform has no
        ``/proc/self/maps``.
    """
    pools = []
    for path in _loaded_library_paths():
        try:
            lib = ctypes.CDLL(path)
        except OSError:
            continue
        for get_name, set_name in _SYMBOLS:
            getter, setter = getattr(lib, get_name, None), getattr(lib, set_name, None)
            if getter is not None and setter is not None:
                getter.restype, getter.argtypes = ctypes.c_int, []
                setter.restype, setter.argtypes = None, [ctypes.c_int]
                pools.append((getter, setter))
                break
    return pools


def blas_thread_counts() -> List[int]:
    """The current thread count of each loaded OpenBLAS pool (see :func:`openblas_pools`)."""
    return [int(getter()) for getter, _ in openblas_pools()]


@contextmanager
def single_threaded_blas():
    """Hold every loaded OpenBLAS pool at one thread inside the block, then restore it.

    Re-entrant (a render inside a batch inside a render): only the outermost block
    changes and restores the counts. Thread-safe against concurrent renders in one process.
    """
    with _LOCK:
        _DEPTH[0] += 1
        if _DEPTH[0] == 1:
            for getter, setter in openblas_pools():
                before = int(getter())
                _SAVED.append((getter, setter, before))
                if before != 1:
                    setter(1)
    try:
        yield
    finally:
        with _LOCK:
            _DEPTH[0] -= 1
            if _DEPTH[0] == 0:
                for _getter, setter, before in _SAVED:
                    if before != 1:
                        setter(before)
                _SAVED.clear()


def owns_blas_threads(function):
    """Decorator: run *function* inside :func:`single_threaded_blas` (signature kept)."""

    @functools.wraps(function)
    def wrapper(*args, **kwargs):
        with single_threaded_blas():
            return function(*args, **kwargs)

    return wrapper
