"""Bench (not a test): time and peak memory of the exact edge pass on hostile meshes.

Three meshes at 128 x 96, one process each run (peak RSS is per process, so every
case runs in its own interpreter):

- ``needle``: long thin triangles crossing the frame (each covers a row of pixels);
- ``coincident``: many copies of one triangle (deep stacks in every edge pixel);
- ``sub``: triangles much smaller than a pixel (many per pixel).

Usage::

    python tests/bench/bench_edge_memory.py                     # all six runs (3 meshes, edges on/off)
    python tests/bench/bench_edge_memory.py 20000 needle edges  # one run: count, kind, edges|no

Each run prints the kind, triangle count, edges on/off, wall time of ``render`` and
the process's peak RSS (``resource.getrusage``, Linux kilobytes).
"""
import resource
import subprocess
import sys
import time

import numpy as np

CASES = ((20000, "needle"), (10000, "coincident"), (200000, "sub"))


def hostile_scene(n: int, kind: str):
    """The bench scene: *n* triangles of *kind* ('needle', 'coincident', 'sub')."""
    from parasat.scene import Camera, ImageTexture, Material, Mesh, Scene
    from parasat.texture import Texture

    rng = np.random.default_rng(0)
    if kind == "needle":
        y = rng.uniform(-1, 1, n)
        x0, x1 = rng.uniform(-1.5, -0.5, n), rng.uniform(0.5, 1.5, n)
        z = rng.uniform(-0.5, 0.5, n)
        p = np.stack([np.stack([x0, y, z], 1), np.stack([x1, y + 0.002, z], 1),
                      np.stack([x1, y + 0.004, z + 0.01], 1)], 1)
    elif kind == "coincident":
        base = np.array([[-1, -1, 0], [1, -1, 0], [0, 1, 0.0]])
        p = np.repeat(base[None], n, 0) + rng.normal(0, 1e-9, (n, 3, 3))
    elif kind == "sub":
        c = np.stack([rng.uniform(-1, 1, n), rng.uniform(-1, 1, n), rng.uniform(-0.1, 0.1, n)], 1)
        p = c[:, None, :] + rng.normal(0, 0.004, (n, 3, 3))
    else:
        raise SystemExit(f"unknown mesh kind {kind!r}: use needle, coincident or sub")
    mesh = Mesh("m", p.reshape(-1, 3), np.arange(3 * n).reshape(n, 3), rng.random((n, 3, 2)))
    tex = Texture(rng.random((64, 64, 3)))
    cam = Camera(matrix_world=np.array([[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 3.0], [0, 0, 0, 1.0]]), type="PERSP",
                 lens=50, resolution_x=128, resolution_y=96)
    return Scene(camera=cam, meshes=[mesh], materials=[Material("m", image=ImageTexture(tex), shading="EMISSION")])


def run_one(n: int, kind: str, edges: bool) -> None:
    """Render once in this process and print time and peak RSS."""
    from parasat.render import render

    scene = hostile_scene(n, kind)
    t0 = time.perf_counter()
    render(scene, "msat", edges=edges, processes=1)
    dt = time.perf_counter() - t0
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e6
    print(f"{kind:10s} {n:7d} {'edges' if edges else 'no-edges':8s} {dt:6.1f} s  peak RSS {rss:.2f} GB", flush=True)


def main(argv) -> None:
    if len(argv) == 3:
        run_one(int(argv[0]), argv[1], argv[2] == "edges")
        return
    if argv:
        raise SystemExit("usage: bench_edge_memory.py [COUNT KIND edges|no]")
    for n, kind in CASES:
        for mode in ("edges", "no"):
            subprocess.run([sys.executable, __file__, str(n), kind, mode], check=True)


if __name__ == "__main__":
    main(sys.argv[1:])
