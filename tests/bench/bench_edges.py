"""Measure edge coverage and the perspective split: accuracy against the screen-space
truth and cost against the previous default, on the built-in scenes.

    PYTHONPATH=core .venv/bin/python tests/bench/bench_edges.py [--stripes 4] [--k 16] [--repeats 3]

* accuracy: checker-plane at 512 x 384, RMSE over full-height stripes of 32 columns
  (``--stripes`` of them, spread across the frame) against :func:`screen_truth.screen_truth`
  (k x k exact supersampling; rows above the horizon are sky in both and count as
  zero error, as in a full-frame RMSE), for the previous default (one coverage
  sample, one footprint, msat two-level rule), edges only, and the new default at
  several tolerances;
* cost: wall time of render() on the three built-in scenes at 512 x 384, previous
  default against the new default, interleaved, best of ``--repeats`` (the machine
  is shared: the best run is the least disturbed one).
"""
from __future__ import annotations

import argparse
import copy
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from screen_truth import crop_camera, screen_truth  # noqa: E402

from parasat.render import render  # noqa: E402
from parasat.scenes import builtin  # noqa: E402

OLD = dict(tolerance=None, edges=False, split=False)


def accuracy(stripes: int, k: int, tolerances, cache_dir=None):
    sc = builtin("checker-plane")
    w, h = sc.camera.resolution_x, sc.camera.resolution_y
    rows = 272  # the horizon is at row 259; above it both are the world colour exactly
    xs = np.linspace(0, w - 32, stripes).astype(int)
    settings = [("previous default", OLD), ("edges only", dict(tolerance=None, split=False))]
    # msat's staircase bound at the same value: what an explicit tolerance did when this was measured
    settings += [(f"tolerance {t:g}", dict(tolerance=t, staircase_tolerance=t)) for t in tolerances]
    sq = {name: 0.0 for name, _ in settings}
    n = 0
    for x0 in xs:
        t0 = time.perf_counter()
        cache = os.path.join(cache_dir, f"truth-checker-{x0}-{rows}-k{k}.npy") if cache_dir else None
        if cache and os.path.exists(cache):
            truth = np.load(cache)
        else:
            truth = screen_truth(sc, int(x0), 0, 32, rows, k=k)[..., :3]
            if cache:
                np.save(cache, truth)
        crop = copy.copy(sc)
        crop.camera = crop_camera(sc.camera, int(x0), 0, 32, rows, 1)
        for name, kw in settings:
            img = render(crop, "msat", **kw).image[..., :3].astype(np.float64)
            sq[name] += float(((img - truth) ** 2).sum())
        n += 32 * h * 3
        print(f"  stripe x0={x0}: truth {time.perf_counter() - t0:.1f} s", flush=True)
    print(f"checker-plane 512x384, RMSE against the screen-space truth (k={k}, {stripes} stripes of 32 columns):")
    for name, _ in settings:
        print(f"  {name:18s} {np.sqrt(sq[name] / n):.2e}")


def cost(repeats: int, tolerance=None):
    new = {} if tolerance is None else dict(tolerance=tolerance, staircase_tolerance=tolerance)
    print(f"cost at 512x384, best of {repeats} (seconds): previous default / new default {new or ''}")
    for name in ("checker-plane", "wood-cylinder", "rock-terrain"):
        sc = builtin(name)
        render(sc, "msat", **OLD)  # tables
        best = {"old": np.inf, "new": np.inf}
        stats = None
        for _ in range(repeats):
            for key, kw in (("old", OLD), ("new", new)):
                r = render(sc, "msat", **kw)
                best[key] = min(best[key], r.seconds)
                if key == "new":
                    stats = r.stats
        print(f"  {name:14s} {best['old']:6.2f} {best['new']:6.2f}  x{best['new'] / best['old']:.2f}  "
              f"(split {stats['pixels_split']} px -> {stats['subpixels']} sub-pixels; edge pixels "
              f"{stats.get('edge_pixels', 0)} {stats.get('edge_pixels_by_reason', {})}; edges "
              f"{stats['seconds_by_stage'].get('edges', 0):.2f} s)", flush=True)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--stripes", type=int, default=4)
    ap.add_argument("--k", type=int, default=16)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--tolerances", type=float, nargs="*", default=[0.025, 0.05, 0.1])
    ap.add_argument("--skip-accuracy", action="store_true")
    ap.add_argument("--skip-cost", action="store_true")
    ap.add_argument("--cache", metavar="DIR", help="keep the screen-space truths here and reuse them")
    ap.add_argument("--cost-tolerance", type=float, default=None, help="tolerance of the new setting timed")
    a = ap.parse_args(argv)
    if not a.skip_accuracy:
        accuracy(a.stripes, a.k, a.tolerances, a.cache)
    if not a.skip_cost:
        cost(a.repeats, a.cost_tolerance)


if __name__ == "__main__":
    main()
