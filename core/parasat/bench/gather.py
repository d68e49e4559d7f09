"""The bare-gather bound of the SAT-family filters: how fast the same table reads could be.

The cost of every SAT-family query is its table reads, and a bare numpy gather of those
entries is the floor a numpy implementation can reach. :func:`same_reads_bound` wraps
the cached :class:`~parasat.tables.sat.SummedAreaTable`'s single read path
(``SummedAreaTable.gather``, through its ``gather_observer``) while a filter runs and
times, before each of the filter's own gathers, a bare ``np.take`` of exactly the same entries from the same table, so the
bound sees the same indices, order, chunking and cache state. :func:`gather_rows`
applies it to a scene's pixel footprints (the bench's "gather bound" section).
"""
from __future__ import annotations

import time
from typing import List, Sequence

import numpy as np

from ..filters import filter_footprints, filter_module, to_texel_units, validate_options
from ..tables.sat import sat_for
from .timing import time_runs


def same_reads_bound(tex, run, repeats=2):
    """Bare-gather time (seconds) of exactly the SAT entries ``run()`` gathers from *tex*'s table.

    ``repeats`` instrumented runs of ``run()``, the fastest total kept: before each of
    the method's gathers (:meth:`~parasat.tables.sat.SummedAreaTable.gather`, through
    its ``gather_observer``), a bare ``np.take`` of the same indices from the same
    entries is timed, so the bound sees the same indices, order, chunking and cache
    state as the method's own gather.
    Returns ``(seconds, entries)``, or ``(0.0, 0)`` when the texture has no SAT or
    ``run`` gathers nothing from it.
    """
    if "sat" not in tex.tables_built:
        return 0.0, 0
    sat = sat_for(tex)
    best, entries = np.inf, 0
    for _ in range(repeats):
        st = {"total": 0.0, "entries": 0}

        def observe(idx, st=st):
            t0 = time.perf_counter()
            sat.entries.take(idx, axis=0)
            st["total"] += time.perf_counter() - t0
            st["entries"] += idx.size

        sat.gather_observer = observe
        try:
            run()
        finally:
            sat.gather_observer = None
        best, entries = min(best, st["total"]), st["entries"]
    return best, entries


def gather_rows(scene, footprints, settings: Sequence, repeats: int = 5) -> List[dict]:
    """Filter-only time against the same-reads gather bound on a scene's pixel footprints.

    Parameters
    ----------
    scene : Scene, whose textured materials the footprints use.
    footprints : :class:`~parasat.bench.footprints.PixelFootprints` of the scene.
    settings : sequence of :class:`~parasat.bench.suite.Setting` of SAT-family methods
        (their module's ``TABLES`` include ``"sat"``); others are skipped.
    repeats : timed filter runs (median quoted); the bound is the best of 2 instrumented runs.

    Returns
    -------
    list of dict
        Per setting: ``label``, ``filter_seconds`` (median, tables built beforehand),
        ``times``, ``bound_seconds``, ``entries`` (table entries gathered),
        ``reads`` (sum of the method's ``table_reads`` over the footprints), ``ratio``
        (filter seconds / bound), ``footprints``.
    """
    rows = []
    for setting in settings:
        mod = filter_module(setting.method)
        if "sat" not in getattr(mod, "TABLES", ()):
            continue
        opts = validate_options(setting.method, setting.filter_options())  # edges/split are render options
        jobs = []
        for m, mat in enumerate(scene.materials):
            sel = footprints.material == m
            if mat.image is None or not sel.any():
                continue
            tex = mat.image.texture
            sat_for(tex)
            jobs.append((tex, footprints.uv[sel], footprints.jacobian[sel]))

        def run_all(_arg=None):
            for tex, uv, jac in jobs:
                filter_footprints(tex, uv, jac, setting.method, **opts)

        t = time_runs(run_all, repeats=repeats, warmup=1)
        bound, entries, reads = 0.0, 0, 0.0
        for tex, uv, jac in jobs:
            b, e = same_reads_bound(tex, lambda: filter_footprints(tex, uv, jac, setting.method, **opts))
            bound += b
            entries += e
            _, jt = to_texel_units(tex, uv, jac)
            reads += float(np.sum(mod.table_reads(jt, **opts)))
        rows.append({"label": setting.label, "filter_seconds": t["median"], "times": t["times"],
                     "bound_seconds": bound, "entries": int(entries), "reads": reads,
                     "ratio": t["median"] / bound if bound > 0 else None,
                     "footprints": int(sum(uv.shape[0] for _, uv, _ in jobs))})
    return rows
