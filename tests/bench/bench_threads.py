"""Render time with both cores busy: as installed against OPENBLAS_NUM_THREADS=1.

Starts two CPU-bound processes (pure-Python loops), then times one render of a built-in scene
in a fresh interpreter, alternating the two settings, best of N each, and prints the ratio.
The renderer holds numpy's OpenBLAS pool at one thread (parasat.threads), so the two should
take the same time.

    python tests/bench/bench_threads.py [--scene rock-terrain] [--res 96 72] [--repeats 3]
"""
import argparse
import os
import subprocess
import sys
import time

_RENDER = """
import time
from parasat.render import render
from parasat.scenes import builtin
scene = builtin({scene!r}, ({w}, {h}))
t0 = time.perf_counter()
render(scene, "msat")
print(time.perf_counter() - t0)
"""

_BUSY = "while True: pass"


def _time_render(code, env):
    out = subprocess.run([sys.executable, "-c", code], env=env, check=True, capture_output=True, text=True)
    return float(out.stdout.split()[-1])


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--scene", default="rock-terrain")
    parser.add_argument("--res", type=int, nargs=2, default=(96, 72))
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--busy", type=int, default=2, help="CPU-bound processes beside the render")
    args = parser.parse_args(argv)
    code = _RENDER.format(scene=args.scene, w=args.res[0], h=args.res[1])
    installed = {k: v for k, v in os.environ.items() if k != "OPENBLAS_NUM_THREADS"}
    single = {**installed, "OPENBLAS_NUM_THREADS": "1"}
    busy = [subprocess.Popen([sys.executable, "-c", _BUSY]) for _ in range(args.busy)]
    try:
        time.sleep(0.5)
        times = {"as installed": [], "OPENBLAS_NUM_THREADS=1": []}
        for _ in range(args.repeats):
            times["as installed"].append(_time_render(code, installed))
            times["OPENBLAS_NUM_THREADS=1"].append(_time_render(code, single))
    finally:
        for proc in busy:
            proc.kill()
            proc.wait()
    best = {k: min(v) for k, v in times.items()}
    print(f"{args.scene} {args.res[0]} x {args.res[1]}, {args.busy} busy processes, {os.cpu_count()} cores, "
          f"best of {args.repeats}:")
    for name, seconds in best.items():
        print(f"  {name:24s} {seconds:7.2f} s   (all: {', '.join(f'{s:.2f}' for s in times[name])})")
    print(f"  ratio {best['as installed'] / best['OPENBLAS_NUM_THREADS=1']:.2f}")


if __name__ == "__main__":
    main()
