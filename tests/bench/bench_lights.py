"""What an area light costs against a sun: the same scene rendered under each, timed in one run.

    .venv/bin/python tests/bench/bench_lights.py [--res W H] [--scene NAME] [--repeat N]

Prints, per light, the wall time of the whole render (best of N, one process) and of its
shading stage, and the ratio to the sun. The scene's own sun is replaced by a square, a
disk and a rectangle area light placed where the sun comes from (4 m from the scene's
centre, 1.5 m across, the power giving the sun's irradiance at the centre), so the
shadows are those of the same direction, soft.
"""
from __future__ import annotations

import argparse
import dataclasses
import time

import numpy as np

from parasat.render import render
from parasat.scene import Light
from parasat.scenes import builtin


def area_like_the_sun(sun: Light, shape: str, distance: float = 4.0, size: float = 1.5) -> Light:
    """An area light *distance* from the origin towards *sun*'s direction, facing the origin,
    with the irradiance the sun gives at the origin (for a small light: E = L A / d^2)."""
    to_sun = sun.matrix_world[:3, 2] / np.linalg.norm(sun.matrix_world[:3, 2])
    m = np.array(sun.matrix_world, dtype=np.float64)
    m[:3, :3] /= np.linalg.norm(m[:3, :3], axis=0)[None, :]
    m[:3, 3] = to_sun * distance
    power = sun.power * np.pi * distance ** 2  # L = power / (pi A) and E = L A / d^2 give E = power / (pi d^2)
    return Light(type="AREA", color=sun.color, power=float(power), matrix_world=m, shape=shape, size=size,
                 size_y=0.6 * size)


def timed(scene, repeat: int):
    """Best wall time (s) of *repeat* one-process renders, and that render's shading seconds."""
    best, shade = np.inf, 0.0
    for _ in range(repeat):
        t0 = time.perf_counter()
        res = render(scene, "msat", processes=1)
        dt = time.perf_counter() - t0
        if dt < best:
            best, shade = dt, res.stats["seconds_by_stage"]["shade"]
    return best, shade


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--res", type=int, nargs=2, default=(256, 192), metavar=("W", "H"))
    ap.add_argument("--scene", default="torus-knot")
    ap.add_argument("--repeat", type=int, default=2)
    args = ap.parse_args(argv)
    base = builtin(args.scene, tuple(args.res))
    sun = next(li for li in base.lights if li.type == "SUN")
    rows = [("sun", base)]
    for shape in ("SQUARE", "DISK", "RECTANGLE"):
        rows.append((f"area {shape.lower()}", dataclasses.replace(base, lights=[area_like_the_sun(sun, shape)])))
    print(f"{args.scene} {args.res[0]} x {args.res[1]}, msat, one process, best of {args.repeat}")
    print(f"{'light':<16} {'render s':>9} {'shade s':>9} {'x sun':>7}")
    ref = None
    for name, scene in rows:
        wall, shade = timed(scene, args.repeat)
        ref = wall if ref is None else ref
        print(f"{name:<16} {wall:9.2f} {shade:9.2f} {wall / ref:7.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
