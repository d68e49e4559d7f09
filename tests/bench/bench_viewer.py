"""What the viewer sees, side by side in one run: parasat's previous default, its new
default (exact edge coverage + perspective split) and Cycles, against the screen-space
truth, on the three built-in scenes at their own resolution (512 x 384).

    PYTHONPATH=core .venv/bin/python tests/bench/bench_viewer.py [--out bench/crops] [--cache DIR]

(``make bench-crops``; ``make bench-viewer`` is the whole-frame variant inside ``parasat
bench``, whose truth costs much more). What it measures:

* **truth**: :func:`screen_truth.screen_truth`, the crop rendered k times finer with
  the ``exact`` filter, one centre sample per fine pixel and neither edge coverage nor
  the split (the renderer's code path before issue 10, so the truth does not share the
  code it judges), box-averaged k x k. Its residual is about 1/k of the contrast on
  edge pixels and 1/k^2 of the one-footprint perspective error inside; it is stated
  as the RMSE between the k and k/2 truths.
* **crops**: the truth is too costly for whole frames, so each scene is judged on
  crops of its 512 x 384 frame: checker-plane on three full-height stripes of 32
  columns (left, centre, right; the plane, the horizon and the sky; k = 32),
  wood-cylinder on two 96 x 64 crops and rock-terrain on two 64 x 48 crops (k = 16),
  with silhouettes, occlusion and interior.
  RMSE is over every pixel of the crops, of the image composited over the world colour
  (what the viewer sees).
* **parasat**: for the scenes in ``--full-frame`` (default: all three) parasat and
  Cycles render the whole 512 x 384 frame (its time), judged on the crops' pixels;
  best of ``--frame-repeats`` wall times after one warm render (of at least
  :data:`SHORT_REPEATS` when the warm render took under :data:`SHORT_RENDER_SECONDS`).
  The others render
  each crop (``render(crop_scene, "msat", **setting)``, best of ``--repeats``, summed
  over the crops): crops carry each render's fixed costs (plan, feature edges) once
  per crop, which a whole frame pays once. Whole frames are rendered by one process
  per core (render's default, :mod:`parasat.forked`; a crop of one tile by one).
  Settings: previous default (``tolerance=None, edges=False, split=False``), new
  default (no options), and the new renderer at tolerances 0.03, 0.12, 0.2 and 0.3
  (from 0.2 on the edge pass colours the fragments of one smooth surface in a pixel as
  one: :data:`parasat.fragments.MERGE_TOLERANCE`).
  Judging whole-frame renders on crops chosen for their edges and horizon is
  conservative for parasat: its error concentrates there, Cycles' noise does not.
* **Cycles** 4.5 (pip bpy, both cores, :mod:`parasat.bench.cycles`: box filter of
  width 1, Closest texture, no denoising, lights with shadows, world light, film
  transparent) on the same views at :data:`CYCLES_SAMPLES` (or ``--cycles-samples``),
  render time (median of 3 timed renders below 256 samples, 1 from there on; summed
  over the crops if cropped); equal-error: Cycles' time at a parasat row's RMSE,
  interpolated log-log (extrapolated along the last segment beyond the largest
  sample count; "below-first": the fewest samples already reach it, their time).
* **cost**: previous default against new default on whole 512 x 384 frames: the rows
  above for the scenes rendered whole, else interleaved renders, best of
  ``--repeats``: the ratio the issue's 1.5x budget is about.

Writes ``OUT/viewer.json``, ``OUT/VIEWER.md`` and the Pareto plot ``OUT/viewer-pareto.png``
and prints the tables; ``--replot`` rewrites the last two from ``OUT/viewer.json``.
"""
from __future__ import annotations

import argparse
import copy
import datetime
import json
import os
import sys
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
from screen_truth import crop_camera, screen_truth  # noqa: E402

from parasat.bench.cycles import CyclesSettings, render_cycles_series  # noqa: E402
from parasat.bench.metrics import equal_error, extrapolate_cost  # noqa: E402
from parasat.bench.truth import over_world  # noqa: E402
from parasat.render import render  # noqa: E402
from parasat.scenes import builtin  # noqa: E402

REPO = os.path.dirname(os.path.dirname(HERE))
SCRIPT = os.path.join(REPO, "blender_scripts", "bench_cycles.py")

PREVIOUS = {"tolerance": None, "edges": False, "split": False}
#: The rows: the previous default (one coverage sample and one footprint per pixel), the
#: default, and the accuracy knob's sweep (``tolerance``; the default is 0.06).
TOLERANCES = (0.015, 0.03, 0.12, 0.2, 0.3)
SETTINGS = (("previous default", PREVIOUS), ("default", {}),
            *((f"tolerance {t:g}", {"tolerance": t}) for t in TOLERANCES))
#: Scenes whose renders take tens of seconds get fewer rows (labels of SETTINGS).
SCENE_ROWS = {"dense-knot": ("previous default", "default", "tolerance 0.03", "tolerance 0.2")}
QUICK_SETTINGS = (("previous default", PREVIOUS), ("default", {}), ("tolerance 0.2", {"tolerance": 0.2}))
#: The frame of every built-in scene (their own resolution); ``--quick`` scales it.
VIEWER_FRAME = (512, 384)

#: parasat renders shorter than this (the warm render's seconds) are timed best of
#: SHORT_REPEATS (at least): on this 2-core VM their wall time varies by up to 1.5x.
SHORT_RENDER_SECONDS = 3.0
SHORT_REPEATS = 5
LEVELS = (4e-3, 1e-3, 5e-4)

#: Cycles sample counts per scene: whole frames of wood-cylinder and rock-terrain at 4096
#: samples would take 10 and 25 minutes on 2 cores; 1024 samples already reach the
#: parasat rows' errors there (wood-cylinder starts at 4 samples: 16 are below 4e-3).
CYCLES_SAMPLES = {"checker-plane": [16, 64, 256, 1024], "wood-cylinder": [4, 16, 64, 256, 1024],
                  "rock-terrain": [16, 64, 256, 1024], "torus-knot": [16, 64, 256, 1024],
                  "dense-knot": [16, 64, 256]}
#: Cycles adaptive sampling: its noise threshold (Cycles' default 0.01) and the maximum
#: sample counts of its series (a second Cycles series per scene).
ADAPTIVE_THRESHOLD = 0.01
ADAPTIVE_SAMPLES = {"checker-plane": [16, 64, 256, 1024], "wood-cylinder": [4, 16, 64, 256],
                    "rock-terrain": [16, 64, 256], "torus-knot": [16, 64, 256], "dense-knot": [16, 64]}
#: ``--quick`` (a smoke run of the whole pipeline, not a measurement): frames and crops
#: scaled by QUICK_SCALE, truth k = QUICK_K, Cycles at QUICK_SAMPLES (adaptive at the last).
QUICK_SCALE = 0.25
QUICK_K = 4
QUICK_SAMPLES = [1, 4]

#: Crops (x0, y0, w, h) of each 512 x 384 frame (pixel rows from the bottom) and the
#: truth's supersampling k.
CROPS = {"checker-plane": ([(0, 0, 32, 384), (240, 0, 32, 384), (480, 0, 32, 384)], 32),
         "wood-cylinder": ([(256, 120, 96, 64), (150, 30, 96, 64)], 16),
         "rock-terrain": ([(216, 278, 64, 48), (416, 258, 64, 48)], 16),
         # the knot's central crossing (silhouettes over the tube behind, UV seams, cast shadow)
         # and its left loop (silhouette against the world, self-occlusion); 8x on the dense knot,
         # whose truth renders 262k triangles at k^2 times the crop's pixels
         "torus-knot": ([(220, 150, 96, 64), (60, 100, 96, 64)], 16),
         "dense-knot": ([(220, 150, 96, 64), (60, 100, 96, 64)], 8)}


def crop_scene(scene, box, k=1):
    """*scene* seen through the crop *box* (x0, y0, w, h) of its frame, k times finer."""
    sc = copy.copy(scene)
    sc.camera = crop_camera(scene.camera, *box, k)
    return sc


def truth_for(name, scene, box, k, cache):
    """The crop's truth RGBA (h, w, 4) (cached as .npy) and the seconds it took."""
    path = os.path.join(cache, f"truth-{name}-{'-'.join(map(str, box))}-k{k}.npy") if cache else None
    if path and os.path.exists(path):
        return np.load(path), 0.0
    t0 = time.perf_counter()
    img = screen_truth(scene, *box, k=k)
    sec = time.perf_counter() - t0
    if path:
        np.save(path, img)
    return img, sec


def seen(img, world):
    return over_world(img, world)


def scaled_crops(name, scale):
    """The crops of *name* (x0, y0, w, h) in a frame scaled by *scale* (rounded to pixels)."""
    boxes, k = CROPS[name]
    return [tuple(max(1, int(round(v * scale))) if i >= 2 else int(round(v * scale)) for i, v in enumerate(b))
            for b in boxes], k


def bench_scene(name, scale):
    """The built-in scene *name* at its own resolution (512 x 384) times *scale*."""
    w, h = VIEWER_FRAME
    return builtin(name, (int(round(w * scale)), int(round(h * scale))))


def scene_run(name, args, log):
    """Truth, parasat rows and Cycles series (plain and adaptive) on the crops of one scene."""
    scene = bench_scene(name, args.scale)
    world = np.asarray(scene.world_color, dtype=np.float64)
    boxes, k = scaled_crops(name, args.scale)
    k = args.truth_k or k
    out = {"scene": name, "crops": boxes, "k": k, "truth_seconds": 0.0, "pixels": 0,
           "resolution": [scene.camera.resolution_x, scene.camera.resolution_y],
           "triangles": int(sum(len(m.triangles) for m in scene.meshes))}
    truths, res_sq = [], 0.0
    for box in boxes:
        t, sec = truth_for(f"{name}@{args.scale:g}", scene, box, k, args.cache)
        half, sec2 = truth_for(f"{name}@{args.scale:g}", scene, box, k // 2, args.cache)
        out["truth_seconds"] += sec + sec2
        res_sq += float(((seen(t, world) - seen(half, world)) ** 2).sum())
        truths.append(seen(t, world))
        out["pixels"] += box[2] * box[3]
        log(f"  {name} crop {box}: truth k={k} and k={k // 2} in {sec + sec2:.0f} s")
    n = out["pixels"] * 3
    out["truth_residual_rmse"] = float(np.sqrt(res_sq / n))
    full = name in args.full_frame
    out["full_frame"] = full
    # full frame: both renderers render the whole frame (its time), judged on the crops'
    # pixels; otherwise each renders the crops (times summed)
    views = [(scene, [(box, truth, box) for box, truth in zip(boxes, truths)])] if full else \
        [(crop_scene(scene, box), [(box, truth, None)]) for box, truth in zip(boxes, truths)]

    def crop_sq(img, parts):
        total = 0.0
        for box, truth, cut in parts:
            part = img if cut is None else img[cut[1]:cut[1] + cut[3], cut[0]:cut[0] + cut[2]]
            total += float(((seen(part, world) - truth) ** 2).sum())
        return total

    wanted = SCENE_ROWS.get(name) if not args.quick else None
    rows = [parasat_row(label, kw, views, crop_sq, n, args, log, name) for label, kw in args.settings
            if wanted is None or label in wanted]
    out["parasat"] = rows
    out["cycles"] = cycles_series(views, crop_sq, n, args.cycles_samples or CYCLES_SAMPLES[name], 0.0, args, log, name)
    adaptive = args.adaptive_samples or ADAPTIVE_SAMPLES[name]
    out["cycles_adaptive"] = cycles_series(views, crop_sq, n, adaptive, ADAPTIVE_THRESHOLD, args, log, name) \
        if adaptive else None
    _equal_error_rows(out)
    if full and args.memory:
        out["peak_memory"] = peak_memory(name, args.scale)
        log(f"  {name}: peak RSS {out['peak_memory']}")
    return out


def parasat_row(label, kw, views, crop_sq, n, args, log, name):
    """One parasat setting: best wall time over the views (summed), RMSE on the crops, stats and stage times."""
    sq, seconds, stats, stages = 0.0, 0.0, {"edge_pixels": 0, "pixels_split": 0, "subpixels": 0}, {}
    repeats = args.frame_repeats if len(views) == 1 and views[0][1][0][2] is not None else args.repeats
    for sc, parts in views:
        warm = render(sc, "msat", **kw)  # warm: tables, plan caches
        best, img, best_r = np.inf, None, warm
        # renders of a few seconds vary most with the machine's load: more of them
        for _ in range(repeats if warm.seconds > SHORT_RENDER_SECONDS or args.quick else max(repeats, SHORT_REPEATS)):
            r = render(sc, "msat", **kw)
            if r.seconds < best:
                best, img, best_r = r.seconds, r.image, r
        seconds += best
        for key in stats:
            stats[key] += int(best_r.stats.get(key, 0))
        for stage, sec in best_r.stats.get("seconds_by_stage", {}).items():
            stages[stage] = stages.get(stage, 0.0) + float(sec)
        sq += crop_sq(img, parts)
    row = {"label": label, "options": dict(kw), "seconds": seconds, "rmse": float(np.sqrt(sq / n)),
           "processes": best_r.processes, "seconds_by_stage": stages, **stats}
    log(f"  {name} {label}: RMSE {row['rmse']:.2e} in {seconds:.2f} s")
    return row


def cycles_series(views, crop_sq, n, spp, threshold, args, log, name):
    """Cycles on the views at each of *spp* (adaptive sampling at noise *threshold* if > 0):
    RMSE on the crops and seconds (median of 3 timed renders below 256 samples, 1 from there on)."""
    spp = list(spp)
    sq, secs, version = np.zeros(len(spp)), np.zeros(len(spp)), None
    for sc, parts in views:
        series = {"samples": [], "times": [], "images": {}}
        for group, repeats in (([v for v in spp if v < 256], 1 if args.quick else 3), ([v for v in spp if v >= 256], 1)):
            if group:
                part = render_cycles_series(sc, group, script=SCRIPT, python=args.cycles_python,
                                            settings=CyclesSettings(repeats=repeats, adaptive_threshold=threshold))
                series["samples"] += list(part["samples"])
                series["times"] += list(part["times"])
                series["images"].update(part["images"])
                version = part.get("blender_version")
        for i, s_ in enumerate(series["samples"]):
            sq[i] += crop_sq(series["images"][s_], parts)
            secs[i] += float(np.median(series["times"][i]))
    kind = f"adaptive {threshold:g}" if threshold else "plain"
    err = np.sqrt(sq / n)
    floor = model_floor(spp, err)
    log(f"  {name}: Cycles ({kind}) {spp} spp in {secs.sum():.0f} s, RMSE {np.sqrt(sq / n)}")
    return {"blender_version": version, "samples": spp, "seconds": secs.tolist(), "rmse": err.tolist(),
            "adaptive_threshold": threshold, "model_floor": floor}


def model_floor(samples, rmse):
    """Cycles' error that more samples would not remove (its converged image against the
    truth), from its two highest sample counts assuming noise variance ~ 1/samples:
    ``e^2 = f^2 + v / s`` solved for f (None with fewer than two counts; 0 if the two
    points fall faster than that)."""
    if len(samples) < 2:
        return None
    (s1, e1), (s2, e2) = sorted(zip(samples, rmse))[-2:]
    f_sq = (s2 * e2 ** 2 - s1 * e1 ** 2) / (s2 - s1)
    return float(np.sqrt(max(f_sq, 0.0)))


def _equal_error_rows(out):
    """Cycles' time at each parasat row's RMSE and at each RMSE level, plain and adaptive."""
    rows = out["parasat"]
    for key, suffix in (("cycles", ""), ("cycles_adaptive", "_adaptive")):
        c = out.get(key)
        if not c:
            for row in rows:
                row["cycles_seconds_equal_error" + suffix], row["cycles_status" + suffix] = None, "-"
                row["speedup" + suffix] = None
            continue
        err, secs = np.asarray(c["rmse"]), np.asarray(c["seconds"])
        floor = out["cycles"].get("model_floor")
        for row in rows:
            row["cycles_seconds_equal_error" + suffix], row["cycles_status" + suffix] = _cycles_at(err, secs, row["rmse"],
                                                                                                   floor)
            row["speedup" + suffix] = (row["cycles_seconds_equal_error" + suffix] / row["seconds"]
                                       if row["cycles_seconds_equal_error" + suffix] else None)
    out["levels"] = []
    for level in LEVELS:
        ok = [r for r in rows if r["rmse"] <= level]
        best = min(ok, key=lambda r: r["seconds"]) if ok else None
        entry = {"level": level, "parasat": best["label"] if best else None,
                 "parasat_seconds": best["seconds"] if best else None,
                 "resolved": level >= 2 * out["truth_residual_rmse"]}
        for key, suffix in (("cycles", ""), ("cycles_adaptive", "_adaptive")):
            c = out.get(key)
            cs, status = (_cycles_at(np.asarray(c["rmse"]), np.asarray(c["seconds"]), level,
                                     out["cycles"].get("model_floor")) if c else (None, "-"))
            entry["cycles_seconds" + suffix], entry["cycles_status" + suffix] = cs, status
            entry["speedup" + suffix] = cs / best["seconds"] if best and cs else None
        out["levels"].append(entry)


PEAK_SCRIPT = """
import resource, sys
from parasat.render import render
sys.path.insert(0, {here!r})
from bench_viewer import bench_scene
render(bench_scene({name!r}, {scale!r}), "msat")
# VmHWM: this process's own peak (ru_maxrss would carry the launching process's over exec)
hwm = [int(line.split()[1]) for line in open("/proc/self/status") if line.startswith("VmHWM:")][0]
print(hwm, resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss)
"""


def peak_memory(name, scale):
    """Peak resident memory (GB) of the default render of *name* in a fresh interpreter:
    ``{"parent_gb", "worker_gb"}``: the render process's own peak (Linux ``VmHWM``) and its
    largest forked worker's (``ru_maxrss`` of the children, which counts the pages a worker
    shares with the render process at the fork)."""
    import subprocess

    env = dict(os.environ, PYTHONPATH=os.pathsep.join([os.path.join(REPO, "core"), os.environ.get("PYTHONPATH", "")]))
    got = subprocess.run([sys.executable, "-c", PEAK_SCRIPT.format(here=HERE, name=name, scale=scale)],
                         capture_output=True, text=True, env=env, check=True)
    parent, worker = (int(v) for v in got.stdout.split()[-2:])
    return {"parent_gb": parent / 2 ** 20, "worker_gb": worker / 2 ** 20}


#: Extrapolating Cycles' cost to an error is refused under this multiple of its model floor
#: (:func:`model_floor`): more samples approach the floor, they do not pass it.
FLOOR_MARGIN = 1.25


def _cycles_at(errors, seconds, target, floor=None):
    """Cycles' seconds at RMSE *target* and how they were found: interpolated log-log, the first
    point, extrapolated along the last segment, or ``"beyond Cycles' floor"`` (None) when the
    target is under FLOOR_MARGIN x its floor and its points do not reach it."""
    got = equal_error(errors, seconds, target)
    if got["status"] == "not-reached":
        if floor is not None and target < FLOOR_MARGIN * floor:
            return None, "beyond Cycles' floor"
        got = extrapolate_cost(errors, seconds, target)
    return got["cost"], got["status"]


def frame_cost(names, repeats, log, scale=1.0):
    """Whole-frame time of the previous and the new default, interleaved, best of *repeats*."""
    out = []
    for name in names:
        sc = bench_scene(name, scale)
        render(sc, "msat", **PREVIOUS)
        best = {"previous default": np.inf, "new default": np.inf}
        stats = {}
        for _ in range(repeats):
            for label, kw in (("previous default", PREVIOUS), ("new default", {})):
                r = render(sc, "msat", **kw)
                best[label] = min(best[label], r.seconds)
                if label == "new default":
                    stats = r.stats
        out.append({"scene": name, "previous_seconds": best["previous default"], "new_seconds": best["new default"],
                    "ratio": best["new default"] / best["previous default"],
                    "pixels_split": stats.get("pixels_split", 0), "subpixels": stats.get("subpixels", 0),
                    "edge_pixels": stats.get("edge_pixels", 0),
                    "seconds_by_stage": stats.get("seconds_by_stage", {})})
        log(f"  {name}: previous {out[-1]['previous_seconds']:.2f} s, new {out[-1]['new_seconds']:.2f} s, "
            f"x{out[-1]['ratio']:.2f}")
    return out


def _frame_cost_of_rows(sr):
    """The cost entry of a scene rendered whole: its previous and new default rows."""
    rows = {r["label"]: r for r in sr["parasat"]}
    prev, new = rows["previous default"], rows["default"]
    return {"scene": sr["scene"], "previous_seconds": prev["seconds"], "new_seconds": new["seconds"],
            "ratio": new["seconds"] / prev["seconds"], "pixels_split": new["pixels_split"],
            "subpixels": new["subpixels"], "edge_pixels": new["edge_pixels"]}


def plot(result, path) -> None:
    """The Pareto plot of *result* (``viewer.json``): per scene, RMSE against seconds
    (log-log) of Cycles' sample series (a curve, labelled by samples per pixel) and of
    the parasat rows (points), the report's RMSE levels (dotted) and twice the truth's
    residual (shaded: errors below it are not resolved by the truth). Written to *path*
    (PNG)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    scenes = result["scenes"]
    fig, axes = plt.subplots(1, len(scenes), figsize=(5.2 * len(scenes), 4.4), squeeze=False)
    for ax, sr in zip(axes[0], scenes):
        for key, style, label in (("cycles", "o-", "Cycles 4.5 (2 cores)"),
                                  ("cycles_adaptive", "o--", "Cycles 4.5 adaptive")):
            c = sr.get(key)
            if not c:
                continue
            ax.loglog(c["seconds"], c["rmse"], style, color="tab:gray", label=label, alpha=1.0 if key == "cycles" else 0.6)
            for s_, t_, e_ in zip(c["samples"], c["seconds"], c["rmse"]):
                ax.annotate(f"{s_}", (t_, e_), textcoords="offset points", xytext=(4, 4), fontsize=7, color="tab:gray")
        marks = {"previous default": ("s", "tab:red"), "default": ("*", "tab:blue"), "new default": ("*", "tab:blue"),
                 "tolerance 0.015": ("<", "tab:cyan"),
                 "tolerance 0.03": ("^", "tab:green"), "tolerance 0.12": ("v", "tab:orange"),
                 "tolerance 0.2": ("D", "tab:purple"), "tolerance 0.3": ("P", "tab:brown")}
        for r in sr["parasat"]:
            m, col = marks.get(r["label"], ("o", "k"))
            ax.loglog([r["seconds"]], [r["rmse"]], m, color=col, markersize=11 if m == "*" else 8,
                      label=f"parasat {r['label']}")
        for lv in LEVELS:
            ax.axhline(lv, color="k", linestyle=":", linewidth=0.7)
        floor = 2 * sr["truth_residual_rmse"]
        ax.axhspan(ax.get_ylim()[0] * 0.5, floor, color="tab:gray", alpha=0.15, linewidth=0)
        ax.set_title(f"{sr['scene']} ({'whole frame' if sr.get('full_frame') else 'crops'})")
        ax.set_xlabel("seconds")
        ax.set_ylabel("RMSE against the screen-space truth")
        ax.grid(True, which="both", alpha=0.25)
    axes[0][0].legend(fontsize=7, loc="lower left")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _s(v, fmt="{:.2f}"):
    return "-" if v is None else fmt.format(v)


def _speedup_cell(seconds, status, speedup):
    return f"{_s(seconds)} ({status}) | {_s(speedup, '{:.1f}x')}"


def _scene_markdown(sr):
    """The report's section of one scene."""
    how = ("both renderers render the whole frame (timed whole), judged on the crops"
           if sr.get("full_frame") else "both renderers render the crops (times summed)")
    w, h = sr.get("resolution", VIEWER_FRAME)
    lines = [f"## {sr['scene']}", "",
             f"{w} x {h} frame, {sr.get('triangles', '?')} triangles. Crops (x0, y0, w, h): "
             f"{[tuple(b) for b in sr['crops']]}, {sr['pixels']} pixels; {how}; truth k = {sr['k']} "
             f"({sr['truth_seconds']:.0f} s), its residual (k against k/2) RMSE {sr['truth_residual_rmse']:.1e}.", "",
             "| parasat | RMSE | s | edge pixels | split pixels | Cycles s at that RMSE | speed-up | "
             "adaptive Cycles s | speed-up |", "|---|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for r in sr["parasat"]:
        lines.append(f"| {r['label']} | {r['rmse']:.2e} | {r['seconds']:.2f} | {r['edge_pixels']} | "
                     f"{r['pixels_split']} | "
                     f"{_speedup_cell(r['cycles_seconds_equal_error'], r['cycles_status'], r['speedup'])} | "
                     f"{_speedup_cell(r.get('cycles_seconds_equal_error_adaptive'), r.get('cycles_status_adaptive', '-'), r.get('speedup_adaptive'))} |")
    for key, title in (("cycles", "Cycles samples (plain)"), ("cycles_adaptive", "Cycles max samples (adaptive)")):
        c = sr.get(key)
        if not c:
            continue
        if key == "cycles_adaptive":
            title += f", noise threshold {c['adaptive_threshold']:g}"
        lines += ["", f"| {title} | " + " | ".join(str(v) for v in c["samples"]) + " |",
                  "|---|" + "---:|" * len(c["samples"]),
                  "| RMSE / s | " + " | ".join(f"{e:.2e} / {t:.1f}" for e, t in zip(c["rmse"], c["seconds"])) + " |"]
    floor = (sr.get("cycles") or {}).get("model_floor")
    if floor is not None:
        lines += ["", f"Cycles' floor against the truth (from its two highest sample counts, noise variance ~ 1/spp): "
                      f"{floor:.1e}; a level below it is reached by Cycles only by extrapolation."]
    lines += ["", "| RMSE level | fastest parasat row | parasat s | Cycles s (plain) | speed-up | "
              "Cycles s (adaptive) | speed-up |", "|---:|---|---:|---:|---:|---:|---:|"]
    for lv in sr["levels"]:
        note = "" if lv["resolved"] else " (under 2x the truth's residual)"
        lines.append(f"| {lv['level']:g}{note} | {lv['parasat'] or 'none reaches it'} | {_s(lv['parasat_seconds'])} | "
                     f"{_speedup_cell(lv['cycles_seconds'], lv['cycles_status'], lv['speedup'])} | "
                     f"{_speedup_cell(lv.get('cycles_seconds_adaptive'), lv.get('cycles_status_adaptive', '-'), lv.get('speedup_adaptive'))} |")
    default = next((r for r in sr["parasat"] if r["label"] == "default"), None)
    if default and default.get("seconds_by_stage"):
        stages = ", ".join(f"{k} {v:.2f}" for k, v in sorted(default["seconds_by_stage"].items(), key=lambda kv: -kv[1])
                           if v >= 0.005)
        lines += ["", f"Stage seconds of the default (summed over processes): {stages}."]
    if sr.get("peak_memory"):
        pm = sr["peak_memory"]
        lines += ["", f"Peak resident memory of the default render in a fresh interpreter: {pm['parent_gb']:.2f} GB "
                      f"(render process), {pm['worker_gb']:.2f} GB (largest worker)."]
    return lines + [""]


def markdown(result) -> str:
    """The report (REPORT.md / VIEWER.md) of *result*."""
    lines = ["# What accuracy costs: parasat against Cycles, side by side", "",
             f"Generated by `{result['command']}`, {result['started']} to {result['finished']} "
             f"({result['minutes']:.1f} min). {result['machine']}", "",
             "Method: see the docstring of `tests/bench/bench_viewer.py`. RMSE of what the viewer sees (the "
             "image over the world colour) against the screen-space truth on crops of each frame; "
             "times of whole frames, or summed over the crops where a scene is rendered as crops; parasat "
             "on both cores (one process per core, render's default), Cycles 4.5 on both cores, plain "
             "sampling and adaptive sampling. Speed-up: Cycles' time at parasat's RMSE (log-log "
             "interpolated between its sample counts; extrapolated along the last segment beyond them) over "
             "parasat's time.", ""]
    if result.get("memory_note"):
        lines += [result["memory_note"], ""]
    if result.get("quick"):
        lines += ["**Quick mode** (`--quick`): frames scaled down, coarse truth, few Cycles samples: a smoke run "
                  "of the pipeline, not a measurement.", ""]
    for sr in result["scenes"]:
        lines += _scene_markdown(sr)
    lines += [f"![RMSE against seconds: Cycles' curve and the parasat rows per scene]({result.get('plot', 'viewer-pareto.png')})", "",
              "The plot: RMSE against seconds, log-log; Cycles' series labelled by samples "
              "per pixel; dotted lines at the RMSE levels; shaded: under twice the truth's residual.", ""]
    lines += ["## Cost of the default against the previous default (whole frames)", "",
              "| scene | previous default s | default s | ratio | split pixels -> sub-pixels | edge pixels |",
              "|---|---:|---:|---:|---:|---:|"]
    for c in result["cost"]:
        lines.append(f"| {c['scene']} | {c['previous_seconds']:.2f} | {c['new_seconds']:.2f} | {c['ratio']:.2f}x | "
                     f"{c['pixels_split']} -> {c['subpixels']} | {c['edge_pixels']} |")
    return "\n".join(lines) + "\n"


#: The files the run writes into ``--out``.
REPORT_JSON, REPORT_MD, REPORT_PLOT = "report.json", "REPORT.md", "report-pareto.png"


def parse_args(argv):
    """The command line (``--quick`` fills in the quick mode's scale, truth k, samples and rows)."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default=os.path.join(REPO, "bench"))
    ap.add_argument("--cache", default=os.path.join(REPO, "out", "viewer-cache"),
                    help="keep the truths here and reuse them ('' for none)")
    ap.add_argument("--scenes", nargs="+", default=list(CROPS))
    ap.add_argument("--quick", action="store_true", help="smoke run: frames x0.25, truth k 4, Cycles 1 and 4 spp")
    ap.add_argument("--scale", type=float, default=None, help="frame and crop scale (default 1: 512 x 384)")
    ap.add_argument("--truth-k", type=int, default=None,
                    help="supersampling of every scene's truth (default: CROPS, 32 on checker-plane, 16 else)")
    ap.add_argument("--repeats", type=int, default=3, help="timed parasat renders per crop (best counts)")
    ap.add_argument("--frame-repeats", type=int, default=2, help="timed parasat renders per whole frame")
    ap.add_argument("--cycles-samples", nargs="+", type=int, default=None,
                    help="Cycles samples per pixel (default: CYCLES_SAMPLES of each scene)")
    ap.add_argument("--adaptive-samples", nargs="*", type=int, default=None,
                    help="maximum samples of the adaptive Cycles series (default ADAPTIVE_SAMPLES; none: no series)")
    ap.add_argument("--cycles-python", default=sys.executable)
    ap.add_argument("--full-frame", nargs="*", default=list(CROPS),
                    help="scenes both renderers render whole (timed whole, judged on the crops)")
    ap.add_argument("--no-memory", dest="memory", action="store_false",
                    help="skip the peak-memory render (a fresh interpreter per scene)")
    ap.add_argument("--replot", action="store_true",
                    help=f"only rewrite {REPORT_MD} and the plot from OUT/{REPORT_JSON} (no rendering)")
    a = ap.parse_args(argv)
    a.settings = QUICK_SETTINGS if a.quick else SETTINGS
    if a.quick:
        a.scale = a.scale or QUICK_SCALE
        a.truth_k = a.truth_k or QUICK_K
        a.cycles_samples = a.cycles_samples or QUICK_SAMPLES
        a.adaptive_samples = QUICK_SAMPLES[-1:] if a.adaptive_samples is None else a.adaptive_samples
        a.repeats, a.frame_repeats = 1, 1
    a.scale = a.scale or 1.0
    unknown = [n for n in a.scenes if n not in CROPS]
    if unknown:
        ap.error(f"unknown scene(s) {unknown}; the bench scenes are {list(CROPS)}")
    return a


def main(argv=None):
    """Run the bench (or ``--replot``) and write ``OUT/REPORT.md``, ``OUT/report.json`` and the plot."""
    a = parse_args(argv)
    if a.replot:
        with open(os.path.join(a.out, REPORT_JSON)) as f:
            result = json.load(f)
        _write_report(result, a.out)
        return
    if a.cache:
        os.makedirs(a.cache, exist_ok=True)
    os.makedirs(a.out, exist_ok=True)

    def log(msg):
        print(msg, flush=True)

    t0 = time.time()
    started = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ")
    import platform

    result = {"command": "python tests/bench/bench_viewer.py " + " ".join(argv if argv is not None else sys.argv[1:]),
              "started": started, "machine": f"{os.cpu_count()} cores, {platform.platform()}, numpy {np.__version__}.",
              "quick": a.quick, "scale": a.scale, "plot": REPORT_PLOT,
              "scenes": [scene_run(name, a, log) for name in a.scenes]}
    # the whole-frame rows of the previous and the new default are the cost comparison;
    # scenes judged on crops are timed whole here
    result["cost"] = [_frame_cost_of_rows(sr) for sr in result["scenes"] if sr["full_frame"]] + \
        frame_cost([n for n in a.scenes if n not in a.full_frame], a.repeats, log, a.scale)
    result["finished"] = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ")
    result["minutes"] = (time.time() - t0) / 60.0
    with open(os.path.join(a.out, REPORT_JSON), "w") as f:
        json.dump(result, f, indent=1)
    _write_report(result, a.out)
    return result


def _write_report(result, out):
    """Write OUT/REPORT.md and the plot from *result* and print the tables."""
    plot(result, os.path.join(out, REPORT_PLOT))
    md = markdown(result)
    with open(os.path.join(out, REPORT_MD), "w") as f:
        f.write(md)
    print(md)


if __name__ == "__main__":
    main()
