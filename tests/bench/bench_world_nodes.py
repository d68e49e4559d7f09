"""Bench (not a test): world visibility on the screen lattice (parasat.world_nodes) against per vertex.

    PYTHONPATH=core .venv/bin/python tests/bench/bench_world_nodes.py [--scenes dense-knot torus-knot]
        [--res W H] [--reference-rays N]

Each built-in scene renders in one process at the defaults (the lattice wherever
:func:`parasat.world_nodes.make_world_nodes` picks it), then with the world visibility
forced per vertex (the renderer before the lattice), then as a reference per vertex with
N rays a vertex instead of :data:`parasat.shadows.WORLD_RAYS` (slow: 8x the rays). Prints
each render's seconds, stage times and world rays, and the RMSE of the first two against
the reference: the measurement behind the lattice's defaults.
"""
from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
CORE = os.path.join(os.path.dirname(os.path.dirname(HERE)), "core")
if CORE not in sys.path:
    sys.path.insert(0, CORE)

from parasat import lighting, render_setup  # noqa: E402
from parasat.render import render  # noqa: E402
from parasat.scenes import builtin  # noqa: E402


def _render(name, resolution, per_vertex: bool, rays: int):
    """One single-process render of *name*; the world visibility per vertex when asked,
    with *rays* rays a sample. Returns (image, seconds, stats)."""
    make, world_rays = render_setup.make_world_nodes, lighting.WORLD_RAYS
    lighting._CACHE.clear()  # no per-vertex values kept from an earlier render
    try:
        if per_vertex:
            render_setup.make_world_nodes = lambda *args, **kwargs: None
        lighting.WORLD_RAYS = rays
        t0 = time.perf_counter()
        result = render(builtin(name, resolution), "msat", processes=1)
        return result.image[..., :3].astype(np.float64), time.perf_counter() - t0, result.stats
    finally:
        render_setup.make_world_nodes, lighting.WORLD_RAYS = make, world_rays


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", nargs="+", default=["dense-knot", "torus-knot"])
    ap.add_argument("--res", nargs=2, type=int, default=[256, 192], metavar=("W", "H"))
    ap.add_argument("--reference-rays", type=int, default=8 * lighting.WORLD_RAYS)
    args = ap.parse_args(argv)
    for name in args.scenes:
        runs = {"default": _render(name, tuple(args.res), False, lighting.WORLD_RAYS),
                "per vertex": _render(name, tuple(args.res), True, lighting.WORLD_RAYS),
                f"reference ({args.reference_rays} rays)": _render(name, tuple(args.res), True, args.reference_rays)}
        ref = runs[f"reference ({args.reference_rays} rays)"][0]
        print(f"{name} {args.res[0]} x {args.res[1]}, one process:")
        for label, (image, seconds, stats) in runs.items():
            stages = " ".join(f"{k} {v:.2f}" for k, v in stats["seconds_by_stage"].items())
            rmse = np.sqrt(((image - ref) ** 2).mean())
            print(f"  {label:>22}: {seconds:6.2f} s, world rays {stats['world_rays']:>9,}, RMSE against the "
                  f"reference {rmse:.2e} | {stages}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
