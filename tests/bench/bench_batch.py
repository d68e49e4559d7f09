"""Throughput of ``parasat render-batch``: frames per minute against the number of workers.

Run (``make bench-batch``)::

    .venv/bin/python tests/bench/bench_batch.py [--scene rock-terrain] [--frames 8] [--res 320 240]
        [--workers 1 2] [--filter msat] [--no-default-env] [--keep]

Setup (untimed): the built-in scene is built once and saved as ``--frames`` scene files,
the camera dollying 2 m along x per frame, so every frame shares the scene's one
texture (rock-terrain: 1024 x 1024 RGB float64, 24 MiB) and its geometry. Then, each timed on fresh
output directories:

* ``sequential``: one process renders the files one after the other exactly as
  ``parasat render FILE --out F.exr`` does (load, render, write EXR), without
  process start-up: the baseline a shell loop over ``parasat render`` cannot beat.
* ``workers=N``: :func:`parasat.batch.render_batch` on a ``LocalCluster`` of N
  single-threaded worker processes (:func:`parasat.batch.start_local_cluster`),
  started before the clock starts (its start-up time is printed apart: a farm starts
  its workers once).
* ``workers=1, Dask's env``: the same on a plain ``LocalCluster`` whose workers get
  Dask's default ``MALLOC_TRIM_THRESHOLD_=65536`` (what ``dask worker`` does unless
  configured otherwise; ``start_local_cluster`` removes it).

Printed per row: wall seconds, frames per minute, median per-frame wall and CPU
seconds on the worker (render + write; the CPU time is what a frame costs when the
worker has a core to itself), and the speed-up over ``sequential``. Also printed: what a
batch sends (pickled bytes of one frame task; bytes of each distinct texture, sent once
per batch) and the client's own work per frame (read the scene file, hash its texels),
which are the inputs of the scaling estimate in docs/batch.md.

The machine this ran on is shared: quote figures with the command and the core count.
"""
from __future__ import annotations

import argparse
import os
import shutil
import statistics
import sys
import tempfile
import time

import numpy as np


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--scene", default="rock-terrain", help="built-in scene (default rock-terrain)")
    parser.add_argument("--frames", type=int, default=8, help="frames in the batch (default 8)")
    parser.add_argument("--res", nargs=2, type=int, default=(320, 240), metavar=("W", "H"))
    parser.add_argument("--workers", nargs="+", type=int, default=(1, 2), metavar="N")
    parser.add_argument("--filter", dest="method", default="msat")
    parser.add_argument("--no-default-env", action="store_true",
                        help="skip the row with Dask's own worker environment (MALLOC_TRIM_THRESHOLD_=65536)")
    parser.add_argument("--keep", action="store_true", help="keep the scene files and outputs (default: removed)")
    args = parser.parse_args(argv)
    root = tempfile.mkdtemp(prefix="parasat-bench-batch-")
    try:
        return run(args, root)
    finally:
        if args.keep:
            print(f"kept {root}")
        else:
            shutil.rmtree(root, ignore_errors=True)


def run(args, root) -> int:
    """Build the frames in *root*, time the modes and print the table."""
    import cloudpickle

    from parasat import batch
    from parasat.imageio import write_exr
    from parasat.scene import Scene
    from parasat.scenes import builtin

    settings = {"method": args.method, "subdivisions": None, "k": None, "tolerance": None, "jacobian": "analytic",
                "central_step": 0.5, "magnification": None, "tile_size": 64}
    t0 = time.perf_counter()
    base = builtin(args.scene, tuple(args.res))
    files = []
    for k in range(args.frames):
        base.camera.matrix_world[0, 3] += 2.0 if k else 0.0
        path = os.path.join(root, f"frame_{k:04d}.npz")
        base.save(path)
        files.append(path)
    print(f"setup: {args.frames} scene files of {args.scene} {args.res[0]}x{args.res[1]} in "
          f"{time.perf_counter() - t0:.1f} s ({os.path.getsize(files[0]) / 2**20:.1f} MiB each, in {root})")

    # what a batch sends, and the client's work per frame
    client_times, task_bytes, textures = [], [], {}
    for path in files[:3]:
        t = time.perf_counter()
        scene = Scene.load(path)
        refs, mesh_refs, arrays = batch.split_shared(scene)
        client_times.append(time.perf_counter() - t)
        textures.update({key: arr.nbytes for key, arr in arrays.items()})
        task = batch.FrameTask(name="f", scene=scene, textures=refs, settings=settings, output="/x.exr",
                               meshes=mesh_refs)
        task_bytes.append(len(cloudpickle.dumps(task)))
    rows = []

    # sequential baseline: what `parasat render FILE --out F.exr` does, in one process
    out = os.path.join(root, "sequential")
    os.makedirs(out)
    per, cpu = [], []
    load_before = os.getloadavg()[0]
    t = time.perf_counter()
    for path in files:
        t1, c1 = time.perf_counter(), time.thread_time()
        result = batch.render_scene(Scene.load(path), settings)
        write_exr(batch.output_path(path, out), result.image)
        per.append(time.perf_counter() - t1)
        cpu.append(time.thread_time() - c1)
    rows.append(("sequential (1 process)", time.perf_counter() - t, statistics.median(per), statistics.median(cpu),
                 None))

    import logging

    import distributed

    def dask_default_cluster(n):
        cluster = distributed.LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                                           dashboard_address=":0", silence_logs=logging.ERROR)
        return cluster, distributed.Client(cluster)

    modes = [(f"workers={n}", n, batch.start_local_cluster) for n in args.workers]
    if not args.no_default_env:
        modes.append(("workers=1, Dask's env", 1, dask_default_cluster))
    for label, n, start_cluster in modes:
        t = time.perf_counter()
        cluster, client = start_cluster(n)
        client.wait_for_workers(n)
        start = time.perf_counter() - t
        try:
            out = os.path.join(root, f"mode{len(rows)}")
            os.makedirs(out)
            summary = batch.render_batch(files, out, settings, batch.BatchOptions(progress=False), client=client)
        finally:
            client.close()
            cluster.close()
        if summary.failed:
            print(summary.text(), file=sys.stderr)
            return 1
        same = all(np.array_equal(np.fromfile(batch.output_path(f, out), np.uint8),
                                  np.fromfile(batch.output_path(f, os.path.join(root, "sequential")), np.uint8))
                   for f in files)
        rows.append((label + ("" if same else " (OUTPUT DIFFERS)"), summary.seconds, summary.median_seconds,
                     summary.median_cpu_seconds, start))

    cores = os.cpu_count()
    print(f"\nparasat render-batch throughput: {args.scene} {args.res[0]}x{args.res[1]}, {args.frames} frames, "
          f"{args.method}; {cores} CPU cores; 1-min load average {load_before:.1f} before, "
          f"{os.getloadavg()[0]:.1f} after (other jobs share the machine)")
    print(f"{'mode':<26}{'wall s':>9}{'frames/min':>12}{'median s/frame':>16}{'CPU s/frame':>13}{'speed-up':>10}"
          f"{'cluster start s':>17}")
    base_wall = rows[0][1]
    for name, wall, med, cpu_s, start in rows:
        print(f"{name:<26}{wall:>9.2f}{60 * args.frames / wall:>12.1f}{med:>16.3f}{cpu_s:>13.3f}"
              f"{base_wall / wall:>10.2f}{'' if start is None else f'{start:.2f}':>17}")
    print(f"\nsent per frame task: {statistics.median(task_bytes) / 2**10:.1f} KiB pickled (camera, lights, "
          f"materials, small mesh arrays, references); sent once per batch: {len(textures)} shared array(s) "
          f"(texture, unchanged mesh arrays), {sum(textures.values()) / 2**20:.1f} MiB")
    print(f"client per frame: read scene file + hash texels {statistics.median(client_times):.3f} s (median)")
    print("byte-identical outputs: " + ("yes" if all("DIFFERS" not in r[0] for r in rows) else "NO"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
