"""Accuracy against time for every filter on the same random minifying footprints.

Run::

    .venv/bin/python tests/bench/bench_filters.py [--pixels N] [--quick] [--seed S]
        [--sweep] [--texture-size N] [--methods sat,msat] [--repeats R] [--ref-cache F]

Setup: a deterministic 1024 x 1024 RGBA test texture (8-texel checker, a fine diagonal
sine grating near the texel frequency, and uniform noise: lots of energy at high
frequency, so bad filters alias visibly); ``--pixels`` (default 1 Mpx) random minifying
footprints: centres uniform in [0, 1)^2, Jacobians ``R(theta) diag(a m, m) R(psi)`` in
texel units with minor size m log-uniform in [1, 32] texels, anisotropy a log-uniform
in [1, 16], theta and psi uniform (all rotations, sheared parallelograms), repeat wrap.
Footprints are sorted by 32 x 32-texel tile of their centre (what a renderer's tiles
give) before filtering.

For each method/setting the table lists: seconds (filtering only; tables are built
before timing and their build time is printed separately), table entries read per
pixel (mean of the method's ``table_reads``), RMSE against ``exact`` (over all channels,
texture values in [0, 1]), the *gather bound* and time / gather bound.

The gather bound is the time a bare ``np.take(table, idx, axis=0)`` of the same table
entries takes, measured in the same run:

* ``same reads`` (sat, msat): every gather of the summed-area table goes through
  ``SummedAreaTable.gather(idx)``; the bench observes it on the cached table and,
  before each of the method's own gathers, times a bare ``np.take`` of exactly those
  entries on the same table (same dtype, same order, same chunking, same locality: the entries near
  each footprint that the real queries read). The ``seen / reads`` column is the number
  of entries gathered divided by the sum of ``table_reads`` (1.00 = the count is exact).
  The bound is the best over ``--repeats`` instrumented runs.
* ``synthetic`` (the other methods, and printed for sat/msat as a cross-check): a
  float64 table shaped like the SAT ((H+1)(W+1), C) read in groups of about 2^18
  entries; per footprint, ``reads / 4`` points drawn uniformly in its bounding box,
  each read as the 2 x 2 block of lattice entries a bilinear lookup touches.

The footprint ORDER measured is the 32 x 32-texel tile order of the centres (what a
renderer's screen tiles give), not the random order they are drawn in.
Seconds are the best of ``--repeats`` runs (one run for exact and ewa). A method whose
module is missing is skipped with a note.
"""
from __future__ import annotations

import argparse
import importlib
import os
import sys
import time

import numpy as np

try:
    from parasat.texture import Texture
    from parasat.filters import filter_footprints, to_texel_units, DEFAULT_CHUNK
    from parasat.bench.gather import same_reads_bound
except ImportError as exc:  # pragma: no cover
    sys.exit(f"cannot import parasat ({exc}); run with the project's .venv/bin/python")


def make_texture(size: int, seed: int = 0) -> np.ndarray:
    """Deterministic RGBA test pattern (H, W, 4) in [0, 1]."""
    rng = np.random.default_rng(seed)
    y, x = np.mgrid[0:size, 0:size].astype(np.float64)
    checker = ((x // 8 + y // 8) % 2).astype(np.float64)
    grating = 0.5 + 0.5 * np.sin(2 * np.pi * (x + 0.7 * y) / 2.3)
    noise = rng.random((size, size))
    px = np.empty((size, size, 4))
    px[..., 0] = 0.6 * checker + 0.4 * noise
    px[..., 1] = 0.5 * checker + 0.5 * grating
    px[..., 2] = 0.3 * grating + 0.7 * noise
    px[..., 3] = 0.8 * checker + 0.2 * rng.random((size, size))
    return px


def make_footprints(n: int, size: int, seed: int = 0):
    """Random minifying footprints: uv (n, 2), jacobian in UV (n, 2, 2), texel jac."""
    rng = np.random.default_rng(seed + 1000)
    uv = rng.random((n, 2))
    m = np.exp(rng.uniform(np.log(1.0), np.log(32.0), n))
    a = np.exp(rng.uniform(0.0, np.log(16.0), n))
    th = rng.uniform(0, np.pi, n)
    ps = rng.uniform(0, np.pi, n)

    def rot(t):
        c, s = np.cos(t), np.sin(t)
        return np.stack([np.stack([c, -s], -1), np.stack([s, c], -1)], -2)

    d = np.zeros((n, 2, 2))
    d[:, 0, 0] = a * m
    d[:, 1, 1] = m
    jt = rot(th) @ d @ rot(ps)
    # tile order of the centres (32-texel tiles), as a renderer would visit them
    tile = (np.floor(uv[:, 1] * size / 32) * 1e6 + np.floor(uv[:, 0] * size / 32)).astype(np.int64)
    order = np.argsort(tile, kind="stable")
    uv, jt = uv[order], jt[order]
    jac_uv = jt / np.array([size, size], dtype=np.float64)[None, :, None]
    return uv, jac_uv, jt


def gather_bound(reads, jt, center, shape, rng, entries_per_take=1 << 18, repeats=2):
    """Seconds for a bare np.take of as many entries per footprint (synthetic, see module doc).

    Footprints are taken in consecutive groups of about ``entries_per_take`` entries;
    per footprint ``reads // 4`` points are drawn uniformly inside its bounding box and
    read as 2 x 2 lattice blocks (plus ``reads % 4`` single entries); only the
    ``np.take`` calls are timed (best of ``repeats``).
    """
    h, w, c = shape
    table = np.empty(((h + 1) * (w + 1), c))
    table[:] = rng.random((table.shape[0], 1))  # touch the memory
    counts = np.maximum(np.rint(reads).astype(np.int64), 0)
    ex = 0.5 * (np.abs(jt[:, 0, 0]) + np.abs(jt[:, 0, 1]))
    ey = 0.5 * (np.abs(jt[:, 1, 0]) + np.abs(jt[:, 1, 1]))
    ends = np.searchsorted(np.cumsum(counts), np.arange(entries_per_take, counts.sum() + entries_per_take,
                                                        entries_per_take), side="right")
    block = np.array([0, 1, w + 1, w + 2], dtype=np.intp)
    total = 0.0
    start = 0
    for end in np.unique(np.append(ends, counts.size)):
        if end <= start:
            continue
        sl = slice(start, end)
        start = end
        k = counts[sl]
        pts = k // 4
        owner = np.repeat(np.arange(k.size), pts)
        single = np.repeat(np.arange(k.size), k - 4 * pts)
        xs = (center[sl, 0][owner] + (2 * rng.random(owner.size) - 1) * ex[sl][owner]) % w
        ys = (center[sl, 1][owner] + (2 * rng.random(owner.size) - 1) * ey[sl][owner]) % h
        base = ys.astype(np.intp) * (w + 1) + xs.astype(np.intp)
        xs1 = (center[sl, 0][single] + (2 * rng.random(single.size) - 1) * ex[sl][single]) % w
        ys1 = (center[sl, 1][single] + (2 * rng.random(single.size) - 1) * ey[sl][single]) % h
        idx = np.concatenate([(base[:, None] + block).ravel(),
                              ys1.astype(np.intp) * (w + 1) + xs1.astype(np.intp)])
        best = np.inf
        for _ in range(repeats):
            t0 = time.perf_counter()
            table.take(idx, axis=0)
            best = min(best, time.perf_counter() - t0)
        total += best
    return total


def settings(sweep: bool):
    base = [("point", {}), ("bilinear", {}), ("mipmap", {}), ("ewa", {}), ("sat", {})]
    msat = [(1, 1, 0.5), (2, 2, 0.5), (4, 4, 0.5), (8, 8, 0.5), (16, 16, 0.5),
            (8, 4, 0.5), (16, 8, 0.5)]
    if sweep:
        msat += [(32, 32, 0.5), (8, 2, 0.5), (8, 4, 0.25), (16, 4, 0.5), (16, 8, 0.25), (16, 8, 0.75),
                 (32, 8, 0.5), (32, 16, 0.5), (24, 12, 0.5)]
    from parasat.filters import msat as msat_mod
    default = (*msat_mod.DEFAULT_SUBDIVISIONS, msat_mod.DEFAULT_K)
    if default not in msat:
        msat.append(default)
    out = base + [("msat", {"subdivisions": (i, j), "k": k}) for i, j, k in msat]
    return out


def select(all_settings, picked):
    """Filter ``[(method, opts)]`` by ``--methods`` tokens (None keeps all): a method
    name keeps all its settings, ``msat=I:J:k`` one msat setting."""
    if picked is None:
        return all_settings
    out = []
    for tok in picked:
        if "=" in tok:
            name, vals = tok.split("=", 1)
            i, j, k = vals.split(":")
            out.append((name, {"subdivisions": (int(i), int(j)), "k": float(k)}))
        else:
            out.extend(item for item in all_settings if item[0] == tok)
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--pixels", type=int, default=1 << 20, help="footprints (default 1048576)")
    ap.add_argument("--quick", action="store_true", help="65536 footprints, no sweep")
    ap.add_argument("--sweep", action="store_true", help="more msat (I, J, k) settings")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--texture-size", type=int, default=1024)
    ap.add_argument("--repeats", type=int, default=2, help="timing runs per method (best is kept)")
    ap.add_argument("--methods", default=None,
                    help="run only these, comma separated: names (sat,msat,...) or msat=I:J:k, "
                         "e.g. 'sat,msat=16:8:0.5'; RMSE needs exact (listed, or --ref-cache)")
    ap.add_argument("--ref-cache", default=None,
                    help="npz file caching the exact results for these footprints (written if missing)")
    args = ap.parse_args(argv)
    n = 1 << 16 if args.quick else args.pixels
    size = args.texture_size
    tex = Texture(make_texture(size, args.seed), wrap="repeat", name="bench")
    uv, jac_uv, jt = make_footprints(n, size, args.seed)
    center, jtex = to_texel_units(tex, uv, jac_uv)
    print(f"# bench_filters: {n} footprints, {size}x{size} RGBA repeat, seed {args.seed}, "
          f"chunk {DEFAULT_CHUNK}, footprints in 32x32-texel tile order")
    picked = [t.strip() for t in args.methods.split(",") if t.strip()] if args.methods else None
    todo = select([("exact", {})] + settings(args.sweep and not args.quick), picked)
    results = {}
    if args.ref_cache and os.path.exists(args.ref_cache):
        cached = np.load(args.ref_cache)
        if tuple(cached["key"]) == (n, size, args.seed):
            results["exact"] = cached["exact"]
            print(f"# exact results from {args.ref_cache}")
    if "exact" not in results and args.ref_cache and not any(m == "exact" for m, _ in todo):
        todo = [("exact", {})] + todo
    rows = []
    rng = np.random.default_rng(12345)
    for method, opts in todo:
        label = method + ("" if not opts else " I,J=%d,%d k=%g" % (*opts["subdivisions"], opts["k"]))
        try:
            mod = importlib.import_module(f"parasat.filters.{method}")
        except ImportError as exc:
            print(f"# skipped {method}: module not available ({exc})")
            continue
        t0 = time.perf_counter()
        # build tables once, outside the timing
        filter_footprints(tex, uv[:8], jac_uv[:8], method, **opts)
        build = time.perf_counter() - t0
        secs = np.inf
        for _ in range(1 if method in ("exact", "ewa") else args.repeats):
            t0 = time.perf_counter()
            res = filter_footprints(tex, uv, jac_uv, method, **opts)
            secs = min(secs, time.perf_counter() - t0)
        reads = np.asarray(mod.table_reads(jtex, **opts), dtype=np.float64)
        if method == "exact":
            results["exact"] = res
            if args.ref_cache:
                np.savez(args.ref_cache, key=np.array([n, size, args.seed]), exact=res)
        ref = results.get("exact")
        rmse = float(np.sqrt(np.mean((res - ref) ** 2))) if ref is not None else float("nan")
        synth = gather_bound(reads, jtex, center, tex.shape, rng)
        kind, gb, seen = "synthetic", synth, float("nan")
        if "sat" in getattr(mod, "TABLES", ()):
            same, entries = same_reads_bound(tex, lambda: filter_footprints(tex, uv, jac_uv, method, **opts),
                                             repeats=args.repeats)
            if entries:
                kind, gb, seen = "same reads", same, entries / reads.sum()
        rows.append((label, secs, reads.mean(), rmse, gb, secs / gb if gb > 0 else float("nan"), kind, seen,
                     synth, build))
        print(f"# {label}: {secs:.2f} s (first call incl. table build {build:.2f} s)", flush=True)
    print()
    print("| method | seconds | table reads / px | RMSE vs exact | gather bound (s) | time / gather bound "
          "| bound | seen / reads | synthetic bound (s) |")
    print("|---|---:|---:|---:|---:|---:|---|---:|---:|")
    for label, secs, rd, rmse, gb, ratio, kind, seen, synth, _ in rows:
        print(f"| {label} | {secs:.3f} | {rd:.1f} | {rmse:.5f} | {gb:.3f} | {ratio:.2f} | {kind} "
              f"| {seen:.2f} | {synth:.3f} |")
    return rows


if __name__ == "__main__":
    main()
