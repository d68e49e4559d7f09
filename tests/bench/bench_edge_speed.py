"""Bench (not a test): where the exact edge pass spends its time, wall and CPU, before/after.

Renders a built-in scene at its default settings (``parasat.render.render``) and prints,
for the best of ``--repeats`` runs (the machine may be shared: the least disturbed run
is the best one):

* the whole render: wall time and CPU time of this process and its forked workers
  (``resource.getrusage``, self + children), with ``--processes`` (default 1: one
  process, the stage figures below are then this process's own);
* the render's ``seconds_by_stage`` (wall seconds, summed over processes);
* the edge pass's coverage steps, timed around :mod:`parasat.coverage`'s functions in
  this process: ``resolve_depth`` (all of the depth resolution), inside it the
  sampled deep cells (``_sample_cells``) and the exact overlaps (``_overlap_pieces``),
  and the clipping of candidate pairs (``cell_fragments``); wall and CPU each;
* the load average before and after (``os.getloadavg``), to judge how busy the machine was.

``--against DIR`` runs the same measurement with another tree's ``core`` first on the
Python path (e.g. ``git archive <commit> core | tar -x -C DIR``), interleaved with this
tree's run by run, prints both side by side, and the largest pixel difference between
the two images::

    .venv/bin/python tests/bench/bench_edge_speed.py --scene rock-terrain --repeats 2 --against /tmp/base
"""
from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time

import numpy as np

#: The coverage functions timed (name in parasat.coverage, label).
TIMED = (("resolve_depth", "resolve_depth"), ("_sample_cells", "  deep cells sampled"),
         ("_overlap_pieces", "  exact overlaps"), ("cell_fragments", "clip candidate pairs"))


def _cpu() -> float:
    """CPU seconds (user + system) of this process and its waited-for children."""
    s, c = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return s.ru_utime + s.ru_stime + c.ru_utime + c.ru_stime


def _timers(cov):
    """Wrap the :data:`TIMED` functions of module *cov* to add up their wall and CPU
    seconds (outermost calls only); returns the totals dict (name -> [wall, cpu])."""
    totals = {name: [0.0, 0.0] for name, _ in TIMED}
    depth = {name: 0 for name, _ in TIMED}
    for name, _ in TIMED:
        inner = getattr(cov, name)

        def timed(*args, _inner=inner, _name=name, **kwargs):
            depth[_name] += 1
            t0, c0 = time.perf_counter(), time.process_time()
            try:
                return _inner(*args, **kwargs)
            finally:
                depth[_name] -= 1
                if depth[_name] == 0:
                    totals[_name][0] += time.perf_counter() - t0
                    totals[_name][1] += time.process_time() - c0

        setattr(cov, name, timed)
    return totals


def measure(scene_name: str, resolution, processes: int, image_out=None) -> dict:
    """One render with the timers; returns the figures (and saves the image to *image_out*)."""
    import parasat
    import parasat.coverage as cov
    from parasat.render import render
    from parasat.scenes import builtin

    totals = _timers(cov)
    scene = builtin(scene_name, resolution)
    load0 = os.getloadavg()[0]
    t0, c0 = time.perf_counter(), _cpu()
    res = render(scene, "msat", processes=processes)
    wall, cpu = time.perf_counter() - t0, _cpu() - c0
    if image_out:
        np.save(image_out, res.image)
    return {"tree": os.path.dirname(os.path.dirname(parasat.__file__)), "wall": wall, "cpu": cpu,
            "stages": dict(res.stats.get("seconds_by_stage", {})), "coverage": totals,
            "edge_pixels": int(res.stats.get("edge_pixels", 0)), "deep_cells": int(res.stats.get("edge_deep_cells", 0)),
            "load": [load0, os.getloadavg()[0]]}


def _run_child(core_dir, args, image_out) -> dict:
    """:func:`measure` in a fresh interpreter with *core_dir* first on the path."""
    env = dict(os.environ)
    if core_dir:
        env["PYTHONPATH"] = core_dir + os.pathsep + env.get("PYTHONPATH", "")
    cmd = [sys.executable, __file__, "--child", "--scene", args.scene, "--res", *map(str, args.res),
           "--processes", str(args.processes), "--image", image_out]
    out = subprocess.run(cmd, env=env, check=True, capture_output=True, text=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def _best(runs) -> dict:
    """Per figure, the smallest over *runs*."""
    best = dict(runs[0])
    best["wall"] = min(r["wall"] for r in runs)
    best["cpu"] = min(r["cpu"] for r in runs)
    best["stages"] = {k: min(r["stages"].get(k, 0.0) for r in runs) for k in runs[0]["stages"]}
    best["coverage"] = {k: [min(r["coverage"][k][m] for r in runs) for m in (0, 1)] for k in runs[0]["coverage"]}
    best["load"] = [min(r["load"][0] for r in runs), max(r["load"][1] for r in runs)]
    return best


def _report(columns, processes: int = 1) -> None:
    """Print the best figures of each (label, best) column side by side (the coverage
    steps only with one process: forked workers' calls are not timed here)."""
    width = 24
    print(f"{'':{width}s}" + "".join(f"{label:>22s}" for label, _ in columns))
    print(f"{'':{width}s}" + "".join(f"{'wall s':>11s}{'cpu s':>11s}" for _ in columns))
    print(f"{'render':{width}s}" + "".join(f"{b['wall']:11.2f}{b['cpu']:11.2f}" for _, b in columns))
    for name, label in TIMED if processes == 1 else ():
        print(f"{label:{width}s}" + "".join(f"{b['coverage'][name][0]:11.2f}{b['coverage'][name][1]:11.2f}"
                                            for _, b in columns))
    stages = sorted(set().union(*(b["stages"] for _, b in columns)))
    for st in stages:
        print(f"{'stage ' + st:{width}s}" + "".join(f"{b['stages'].get(st, 0.0):11.2f}{'':11s}" for _, b in columns))
    print(f"{'edge pixels / deep cells':{width}s}" + "".join(f"{b['edge_pixels']:>11d}{b['deep_cells']:>11d}"
                                                            for _, b in columns))
    print(f"{'load average before/after':{width}s}" + "".join(f"{b['load'][0]:11.2f}{b['load'][1]:11.2f}"
                                                             for _, b in columns))


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scene", default="rock-terrain")
    ap.add_argument("--res", type=int, nargs=2, default=(512, 384), metavar=("W", "H"))
    ap.add_argument("--processes", type=int, default=1)
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--against", metavar="DIR", help="another tree (with core/) to compare with")
    ap.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--image", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child:
        print(json.dumps(measure(args.scene, tuple(args.res), args.processes, args.image)))
        return
    trees = [("this tree", None)]
    if args.against:
        core = os.path.join(os.path.abspath(args.against), "core")
        if not os.path.isdir(os.path.join(core, "parasat")):
            raise SystemExit(f"--against {args.against}: no core/parasat there")
        trees.insert(0, ("against", core))
    runs = {label: [] for label, _ in trees}
    with tempfile.TemporaryDirectory() as tmp:
        for rep in range(args.repeats):
            for label, core in trees:
                runs[label].append(_run_child(core, args, os.path.join(tmp, f"{len(runs[label])}-{label[0]}.npy")))
        print(f"{args.scene} {args.res[0]} x {args.res[1]}, default settings, processes={args.processes}, "
              f"best of {args.repeats}")
        _report([(f"{label}", _best(runs[label])) for label, _ in trees], args.processes)
        if args.against:
            a, b = np.load(os.path.join(tmp, "0-a.npy")), np.load(os.path.join(tmp, "0-t.npy"))
            print(f"largest pixel difference between the two images: {float(np.abs(a - b).max()):.3g}")


if __name__ == "__main__":
    main(sys.argv[1:])
