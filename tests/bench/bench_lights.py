"""What an area light costs against a sun: the same scene rendered under each, timed in one run.

    .venv/bin/python tests/bench/bench_lights.py [--res W H] [--scene NAME] [--repeat N]

Prints, per light, the wall time of the whole render (best of N, one process) and of its
shading stage, the ratio to the sun, and the same ratio of the render's CPU time (the
process's, best of N: less moved by other programs on a shared machine). The scene's own
sun is replaced by a square, a disk, a rectangle and an ellipse area light placed where
the sun comes from (4 m from the scene's centre, 1.5 m across, the rectangle and the
ellipse 0.6 x that high, the power giving the sun's irradiance at the centre), so the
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
    """Best wall time (s) of *repeat* one-process renders, that render's shading seconds,
    and the best CPU time (s) of the process over a render."""
    best, shade, cpu = np.inf, 0.0, np.inf
    for _ in range(repeat):
        t0, c0 = time.perf_counter(), time.process_time()
        res = render(scene, "msat", processes=1)
        dt, dc = time.perf_counter() - t0, time.process_time() - c0
        cpu = min(cpu, dc)
        if dt < best:
            best, shade = dt, res.stats["seconds_by_stage"]["shade"]
    return best, shade, cpu


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--res", type=int, nargs=2, default=(256, 192), metavar=("W", "H"))
    ap.add_argument("--scene", default="torus-knot")
    ap.add_argument("--repeat", type=int, default=2)
    args = ap.parse_args(argv)
    base = builtin(args.scene, tuple(args.res))
    sun = next(li for li in base.lights if li.type == "SUN")
    rows = [("sun", base)]
    for shape in ("SQUARE", "DISK", "RECTANGLE", "ELLIPSE"):
        rows.append((f"area {shape.lower()}", dataclasses.replace(base, lights=[area_like_the_sun(sun, shape)])))
    print(f"{args.scene} {args.res[0]} x {args.res[1]}, msat, one process, best of {args.repeat}")
    print(f"{'light':<16} {'render s':>9} {'shade s':>9} {'x sun':>7} {'cpu s':>7} {'cpu x sun':>10}")
    ref = ref_cpu = None
    for name, scene in rows:
        wall, shade, cpu = timed(scene, args.repeat)
        ref = wall if ref is None else ref
        ref_cpu = cpu if ref_cpu is None else ref_cpu
        print(f"{name:<16} {wall:9.2f} {shade:9.2f} {wall / ref:7.2f} {cpu:7.2f} {cpu / ref_cpu:10.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
