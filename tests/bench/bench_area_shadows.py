"""How close the area-light shadows come to tracing every ray: the torus knot under a square
light, rendered as it is and against a reference that traces every lattice ray and every one
of 32 x 32 penumbra cells from every pixel and edge fragment (no anchors, no fragment groups).

    .venv/bin/python tests/bench/bench_area_shadows.py [--res W H] [--shape SQUARE] [--tolerance T ...]

Prints, per accuracy knob (the reference is rendered at the same knob, its penumbra at
k = 32), the RMSE and the largest difference of the RGB image against the reference, its
peak, and the shadow rays of both.
"""
from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path
from unittest import mock

import numpy as np

from parasat import lighting, render_setup
from parasat.area_lights import MAX_PENUMBRA_CELLS
from parasat.render import render
from parasat.scenes import builtin

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_lights import area_like_the_sun  # noqa: E402


def trace_every_lattice_ray(occlusion, area, lattice, gid, ng_view, n_shading, pixel_ij=None):
    """Stand-in for ``lighting._lattice_seen``: every lattice ray of every point traced, (n, L) bool
    (no coarse-first lattice, no neighbour logic). Also used by tests/render/test_area_lights.py."""
    probes = lighting._emitter_arrivals(area.light, area.points, lattice, None, area.radiance)
    return np.stack(lighting.light_visibility(occlusion, probes, area.points, gid, ng_view, n_shading), axis=1)


def trace_every_penumbra_cell(occlusion, fine, seen, above, surface):
    """Stand-in for ``lighting._penumbra_cells``: every penumbra cell of every point traced, (n, C) bool."""
    points, gid, ng_view, n_shading = surface
    return np.stack(lighting.light_visibility(occlusion, fine, points, gid, ng_view, n_shading), axis=1)


def reference(scene, **knob):
    """*scene* rendered with every area-light ray traced and k = 32 penumbra cells, at the
    accuracy knob *knob* (``tolerance=...``, or none: the default)."""
    with mock.patch.object(lighting, "_lattice_seen", trace_every_lattice_ray), \
            mock.patch.object(lighting, "_penumbra_cells", trace_every_penumbra_cell), \
            mock.patch.object(render_setup, "penumbra_cells", lambda t: MAX_PENUMBRA_CELLS):
        return render(scene, "msat", processes=1, **knob)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--res", type=int, nargs=2, default=(128, 96), metavar=("W", "H"))
    ap.add_argument("--shape", default="SQUARE")
    ap.add_argument("--tolerance", type=float, nargs="*", default=[None, 0.015],
                    help="accuracy knobs (default: the render's default and 0.015)")
    args = ap.parse_args(argv)
    base = builtin("torus-knot", tuple(args.res))
    sun = next(li for li in base.lights if li.type == "SUN")
    scene = dataclasses.replace(base, lights=[area_like_the_sun(sun, args.shape)])
    print(f"torus-knot {args.res[0]} x {args.res[1]}, {args.shape.lower()} area light, against every ray at k = 32")
    print(f"{'knob':<8} {'RMSE':>9} {'largest':>9} {'peak':>6} {'rays':>9} {'ref rays':>9}")
    for tol in args.tolerance:
        kw = {} if tol is None else {"tolerance": tol}
        got = render(scene, "msat", processes=1, **kw)
        ref = reference(scene, **kw)
        diff = got.image[..., :3] - ref.image[..., :3]
        print(f"{'default' if tol is None else tol:<8} {np.sqrt((diff ** 2).mean()):9.2e} {np.abs(diff).max():9.2e} "
              f"{ref.image[..., :3].max():6.2f} {got.stats['shadow_rays']:9d} {ref.stats['shadow_rays']:9d}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
