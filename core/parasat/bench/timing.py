"""Wall-clock timing, peak memory and the machine description of a benchmark run.

Timing protocol (:func:`time_runs`): optional untimed warm-up calls (the bench warms
the process up once per scene and once per sweep series), then ``repeats`` timed calls
in the same process (``time.perf_counter``); the figure quoted is the median.
Every call gets fresh inputs from ``setup`` (untimed), so cached tables never leak from
one run into the next. Peak memory (:func:`peak_memory`) is measured in a separate,
untimed call under :mod:`tracemalloc`, which sees numpy's array buffers and Python
objects (not memory-mapped files or C libraries' private heaps).
"""
from __future__ import annotations

import os
import platform
import statistics
import sys
import time
import tracemalloc
from typing import Callable, Dict, List, Optional

import numpy as np

from .. import __version__


def time_runs(run: Callable[[object], object], setup: Optional[Callable[[], object]] = None, *,
              repeats: int = 5, warmup: int = 1, long_seconds: Optional[float] = None) -> Dict[str, object]:
    """Time ``run(setup())`` *repeats* times after *warmup* untimed calls.

    Parameters
    ----------
    run : callable taking the value returned by *setup* (or None).
    setup : callable, optional; called before every call, untimed.
    repeats : int >= 1.
    warmup : int >= 0.
    long_seconds : float or None
        When the first timed call takes longer than this, it is the only one (a long
        render is timed once); None: always *repeats*.

    Returns
    -------
    dict
        ``times`` (list of seconds, in run order), ``median``, ``min`` (seconds) and
        ``result`` (the value returned by the last timed call).
    """
    if repeats < 1:
        raise ValueError(f"repeats must be >= 1, got {repeats}")
    result = None
    for _ in range(warmup):
        run(setup() if setup else None)
    times: List[float] = []
    for _ in range(repeats):
        result = None  # drop the previous result before the next setup (bounds memory: one at a time)
        arg = setup() if setup else None
        t0 = time.perf_counter()
        result = run(arg)
        times.append(time.perf_counter() - t0)
        if long_seconds is not None and times[0] > long_seconds:
            break
    return {"times": times, "median": statistics.median(times), "min": min(times), "result": result}


def peak_memory(run: Callable[[object], object], setup: Optional[Callable[[], object]] = None) -> float:
    """Peak traced memory of one ``run(setup())`` call, in MiB above what was live before it.

    Only the call is traced (the setup value is built before tracing starts).
    """
    arg = setup() if setup else None
    was_tracing = tracemalloc.is_tracing()
    if not was_tracing:
        tracemalloc.start()
    try:
        tracemalloc.reset_peak()
        base = tracemalloc.get_traced_memory()[0]
        run(arg)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        if not was_tracing:
            tracemalloc.stop()
    return max(peak - base, 0) / (1024.0 * 1024.0)


def _cpu_model() -> str:
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as fh:
            for line in fh:
                if line.lower().startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def machine_info() -> Dict[str, object]:
    """What the benchmark ran on: CPU model, logical cores usable by this process, total
    memory (GiB, Linux), OS, Python, numpy and parasat versions, BLAS thread settings."""
    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        cores = os.cpu_count() or 1
    mem_gib = None
    try:
        with open("/proc/meminfo", encoding="utf-8") as fh:
            for line in fh:
                if line.startswith("MemTotal:"):
                    mem_gib = round(int(line.split()[1]) / 1024 ** 2, 1)
                    break
    except OSError:
        pass
    return {
        "cpu": _cpu_model(),
        "cores": cores,
        "memory_gib": mem_gib,
        "platform": platform.platform(),
        "python": sys.version.split()[0],
        "numpy": np.__version__,
        "parasat": __version__,
        "threads_env": {k: os.environ.get(k) for k in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")},
    }
