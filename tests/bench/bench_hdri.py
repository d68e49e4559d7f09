"""What an HDRI world costs against a sun: the same scene rendered under each, timed in one run.

    .venv/bin/python tests/bench/bench_hdri.py [--res W H] [--scene NAME] [--repeat N] [--map W]

Prints the wall time of the whole render (best of N, one process), of its shading stage,
and the ratio to the sun: the scene with its own sun and uniform world; the same without
the sun, lit by a synthetic equirectangular map (sky gradient, ground, a 6 degree sun where
the scene's sun is) of the given width, first render (the map's tables built) and later
renders (the tables kept on the map).
"""
from __future__ import annotations

import argparse
import dataclasses
import math
import time

import numpy as np

from parasat.environment import EnvironmentMap, equirect_to_direction
from parasat.render import render
from parasat.scenes import builtin


def synthetic_map(width: int, sun_direction, sun_degrees: float = 6.0, sun_radiance: float = 120.0) -> np.ndarray:
    """(width / 2, width, 3) lat-long map: sky brightening to the zenith, dark ground, a sun."""
    h, w = width // 2, width
    d = equirect_to_direction(np.stack(np.meshgrid((np.arange(w) + 0.5) / w, (np.arange(h) + 0.5) / h), axis=-1))
    z = np.clip(d[..., 2], 0.0, 1.0)[..., None]
    rgb = np.where(d[..., 2:3] < 0.0, np.array([0.18, 0.13, 0.09]),
                   np.array([0.25, 0.35, 0.55]) + z * np.array([0.1, 0.25, 0.5]))
    s = np.asarray(sun_direction, dtype=np.float64) / np.linalg.norm(sun_direction)
    rgb[(d @ s) > math.cos(math.radians(sun_degrees / 2.0))] = sun_radiance
    return rgb


def timed(scene, repeat: int):
    """Best wall time (s) of *repeat* one-process renders, that render's shading seconds, and
    the first render's wall time."""
    best, shade, first = np.inf, 0.0, None
    for _ in range(repeat):
        t0 = time.perf_counter()
        res = render(scene, "msat", processes=1)
        dt = time.perf_counter() - t0
        first = dt if first is None else first
        if dt < best:
            best, shade = dt, res.stats["seconds_by_stage"]["shade"]
    return best, shade, first


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--res", type=int, nargs=2, default=(256, 192), metavar=("W", "H"))
    ap.add_argument("--scene", default="torus-knot")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--map", type=int, default=512, help="width of the synthetic map (texels)")
    args = ap.parse_args(argv)
    base = builtin(args.scene, tuple(args.res))
    sun = next(li for li in base.lights if li.type == "SUN")
    env = EnvironmentMap(synthetic_map(args.map, sun.matrix_world[:3, 2]))
    hdri = dataclasses.replace(base, lights=[li for li in base.lights if li is not sun], environment=env,
                               world_color=env.mean_radiance())
    print(f"{args.scene} {args.res[0]} x {args.res[1]}, msat, one process, best of {args.repeat}; "
          f"map {args.map} x {args.map // 2}")
    print(f"{'world':<22} {'render s':>9} {'shade s':>9} {'first s':>9} {'x sun':>7}")
    ref = None
    for name, scene in (("sun + uniform world", base), ("HDRI (no sun)", hdri)):
        wall, shade, first = timed(scene, args.repeat)
        ref = wall if ref is None else ref
        print(f"{name:<22} {wall:9.2f} {shade:9.2f} {first:9.2f} {wall / ref:7.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
