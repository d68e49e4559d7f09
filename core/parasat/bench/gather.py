"""The bare-gather bound of the SAT-family filters: how fast the same table reads could be.

The cost of every SAT-family query is its table reads, and a bare numpy gather of those
entries is the floor a numpy implementation can reach. :func:`same_reads_bound` wraps
the cached :class:`~parasat.tables.sat.SummedAreaTable`'s single read path
(``SummedAreaTable._gather``) while a filter runs and times, before each of the filter's
own gathers, a bare ``np.take`` of exactly the same entries from the same table, so the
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

    Two kinds of instrumented runs, ``repeats`` of each, the fastest total kept:
    (A) before each of the method's gathers, a bare ``np.take`` of the same indices;
    (B) a method that reads each point's 2 x 2 block as one gather per block entry
    (the same index array at the shifts of ``_block_offsets()``) is instead charged
    ONE gather of the interleaved indices (point by point), timed before its first
    gather of the group. So the bound never profits from a method's own access order,
    and every timed take sees the cache as the method's own gather would.
    Returns ``(seconds, entries)``, or ``(0.0, 0)`` when the texture has no SAT or
    ``run`` gathers nothing from it.
    """
    if "sat" not in tex.tables_built:
        return 0.0, 0
    sat = sat_for(tex)
    inner = sat._gather
    offsets = tuple(sat._block_offsets()) if hasattr(sat, "_block_offsets") else None
    best, entries = np.inf, 0
    for mode in ("A", "B") if offsets else ("A",):
        for _ in range(repeats):
            st = {"total": 0.0, "entries": 0, "idx": None, "shifts": [], "plain": 0.0, "inter": 0.0}

            def flush(st=st):
                if st["idx"] is not None:
                    if mode == "B" and tuple(st["shifts"]) == offsets:
                        st["total"] += st["inter"]
                    else:
                        st["total"] += st["plain"]
                st["idx"], st["shifts"], st["plain"], st["inter"] = None, [], 0.0, 0.0

            def hooked(idx, shift=0, st=st):
                if idx is not st["idx"]:
                    flush()
                    st["idx"] = idx
                    if mode == "B" and shift == 0:
                        inter = (idx[:, None] + np.asarray(offsets, dtype=np.intp)).ravel()
                        t0 = time.perf_counter()
                        sat._flat.take(inter, axis=0, mode="clip")  # only used for block groups
                        st["inter"] = time.perf_counter() - t0
                src = sat._flat[shift:] if shift else sat._flat
                t0 = time.perf_counter()
                src.take(idx, axis=0)
                st["plain"] += time.perf_counter() - t0
                st["shifts"].append(shift)
                st["entries"] += idx.size
                return inner(idx, shift) if shift else inner(idx)

            sat._gather = hooked
            try:
                run()
                flush()
            finally:
                del sat._gather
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
        opts = validate_options(setting.method, setting.options)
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
