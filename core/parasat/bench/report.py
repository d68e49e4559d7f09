"""``bench/REPORT.md``, ``bench/results.json`` and the PNG plots from a bench run's results.

Everything in the report is read from the results dict (:mod:`parasat.bench.run`); the
recommended msat settings are computed from the measured rows by
:func:`recommend_msat`, not written by hand. Plots need matplotlib (the ``plot`` extra);
without it the report says so and lists only tables. Every file is written atomically
(temporary file + rename), so an interrupted run leaves the previous report intact.
"""
from __future__ import annotations

import json
import math
import os
from typing import Dict, List, Optional

import numpy as np

from ..commit import write_atomic
from ..imageio import linear_to_srgb
from .metrics import pareto_front
from .run import SCHEMA
from .suite import DEFAULT_LABEL, PREVIOUS_LABEL

#: Filter RMSE thresholds of the recommendations, in linear units of a [0, 1] texture.
RECOMMEND_THRESHOLDS = (("fast", 2.0 / 255), ("balanced", 1.0 / 255), ("quality", 0.5 / 255))

MAIN_PLOT = "error_vs_time.png"


def _atomic_write(path: str, write) -> None:
    """One report file, atomically (:func:`parasat.commit.write_atomic`)."""
    write_atomic(path, write)


def write_json(results: dict, path: str) -> None:
    """Write *results* as indented JSON, atomically (NaN/inf must already be None)."""
    def w(tmp):
        with open(tmp, "w", encoding="utf-8") as fh:
            json.dump(results, fh, indent=1, allow_nan=False)
            fh.write("\n")
    _atomic_write(path, w)


def _e(x, digits=2) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "n/a"
    return f"{x:.{digits}e}"


def _f(x, digits=1) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "n/a"
    return f"{x:,.{digits}f}"


def _psnr(x) -> str:
    return "inf" if x is None else f"{x:.1f}"


def recommend_msat(results: dict) -> List[dict]:
    """For each threshold of :data:`RECOMMEND_THRESHOLDS`: the msat setting with the
    lowest total time over the scenes whose filter RMSE (against the parallelogram
    truth, i.e. the error the settings control) is under the threshold on every scene.
    Only the filter-tuning rows (one coverage sample and one footprint per pixel, group
    ``"filter"``) compete: the parallelogram truth is a per-pixel reference.

    Returns a list of ``{"name", "threshold", "label" (None if none qualifies),
    "rmse_by_scene", "ms_per_mpx_by_scene"}``.
    """
    scenes = results.get("scenes", [])
    labels = None
    for sc in scenes:
        here = {r["label"] for r in sc["runs"] if r["method"] == "msat" and _group(r) == "filter"}
        labels = here if labels is None else labels & here
    out = []
    for name, threshold in RECOMMEND_THRESHOLDS:
        best = None
        for label in sorted(labels or ()):
            rows = [next(r for r in sc["runs"] if r["label"] == label) for sc in scenes]
            errs = [r["vs_parallelogram"]["rmse"] for r in rows]
            if all(e is not None and e <= threshold for e in errs):
                cost = sum(r["ms_per_mpx"] for r in rows)
                if best is None or cost < best[0]:
                    best = (cost, label, rows)
        entry = {"name": name, "threshold": threshold, "label": None, "rmse_by_scene": {}, "ms_per_mpx_by_scene": {}}
        if best is not None:
            entry["label"] = best[1]
            for sc, r in zip(scenes, best[2]):
                entry["rmse_by_scene"][sc["name"]] = r["vs_parallelogram"]["rmse"]
                entry["ms_per_mpx_by_scene"][sc["name"]] = r["ms_per_mpx"]
        out.append(entry)
    return out


def _group(row: dict) -> str:
    """A row's group, ``"filter"`` or ``"viewer"`` (:class:`parasat.bench.suite.Setting`);
    results written before groups existed have only filter rows."""
    return row.get("group", "filter")


def _options_cell(row: dict) -> str:
    """The settings cell of a parasat row: its filter options and its render path (one
    coverage sample per pixel, or exact edges and/or the perspective split)."""
    opts = row.get("options", {})
    parts = [f"{k}={tuple(v) if isinstance(v, list) else v}" for k, v in opts.items() if k not in ("edges", "split")]
    if row.get("kind", "parasat") != "parasat":
        return ", ".join(parts) or "-"
    if "group" not in row:  # results from before edges and split: every row was per-pixel
        edges = split = False
    else:
        edges, split = bool(opts.get("edges", True)), bool(opts.get("split", True))
    path = {(False, False): "one coverage sample", (True, True): "edges + split",
            (True, False): "edges, no split", (False, True): "split, one coverage sample"}[(edges, split)]
    if row.get("group") == "viewer" and not opts:
        path = "render() defaults: edges + split"
    return ", ".join(parts + [path])


# ---------------------------------------------------------------------------- markdown
def _scene_table(sc: dict) -> List[str]:
    lines = ["| method | settings | ms per Mpx | median s (runs) | peak MiB | RMSE seen | PSNR dB | max error "
             "| edge RMSE | far RMSE | filter RMSE (vs parallelogram) | Pareto |",
             "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|:---:|"]
    front = set(sc.get("pareto", []))
    for r in sc["runs"]:
        vq, vp = r["vs_screen"], r["vs_parallelogram"]
        opts = _options_cell(r)
        mark = "**yes**" if r["label"] in front else ""
        if r["kind"] == "oiio":
            mark = "(not ranked)"
        peak = _f(r["peak_mib"], 1) if r.get("peak_mib") is not None else "n/a"
        lines.append(f"| {r['label']} | {opts} | {_f(r['ms_per_mpx'], 0)} | {r['seconds']:.3f} ({len(r['times'])}) "
                     f"| {peak} | {_e(vq['rmse'])} | {_psnr(vq['psnr_db'])} | {_e(vq['max_error'])} "
                     f"| {_e(vq.get('edge_rmse'))} | {_e(vq['far_rmse'])} | {_e(vp['rmse'])} | {mark} |")
    return lines


def _gather_table(rows: List[dict]) -> List[str]:
    if not rows:
        return []
    lines = ["Filter cost against the bare-gather bound (the filter alone on this scene's footprints, tables "
             "built beforehand, median of the timed runs; bound: a bare `np.take` of exactly the table entries "
             "the filter gathers, from the same table, timed in the same run):", "",
             "| setting | filter ms | gather bound ms | filter / bound | entries gathered / table_reads |",
             "|---|---:|---:|---:|---:|"]
    for r in rows:
        ratio = f"{r['ratio']:.1f}" if r.get("ratio") else "n/a"
        seen = f"{r['entries'] / r['reads']:.2f}" if r.get("reads") else "n/a"
        lines.append(f"| {r['label']} | {r['filter_seconds'] * 1e3:.1f} | {r['bound_seconds'] * 1e3:.2f} | {ratio} "
                     f"| {seen} |")
    return lines + [""]


def _level_cells(lv: dict, cy_last_seconds: float) -> tuple:
    """Cells (parasat, Cycles, speed-up) of one equal-error level."""
    par = (f"{lv['parasat_label']} ({_e(lv['parasat_rmse'])}, {lv['parasat_seconds']:.3f} s)"
           if lv["parasat_label"] else "no row reaches it")
    status = lv["cycles_status"]
    if status == "not-reached":
        cyc = f"not reached (> {cy_last_seconds:.1f} s)"
    elif status == "extrapolated":
        cyc = f"{lv['cycles_seconds']:.1f} (extrapolated)"
    elif status == "below-first":
        cyc = f"{lv['cycles_seconds']:.3f} (1 sample is enough)"
    else:
        cyc = f"{lv['cycles_seconds']:.2f}"
    sp = "-"
    if lv["speedup"] is not None:
        sp = f"**{lv['speedup']:.1f}**" if lv["speedup"] >= 1 else f"{lv['speedup']:.2f}"
        if not lv["resolved"]:
            sp += " (under 2x the truth's residual)"
    return par, cyc, sp


def _cycles_section(cy: dict) -> List[str]:
    if not cy or not cy.get("available"):
        reason = (cy or {}).get("reason", "not run")
        return ["## Against Cycles", "", f"Not measured in this run: {reason}.", ""]
    lines = ["## Against Cycles", "",
             f"Cycles {cy['blender_version']} ({cy['device']}, {cy['threads']} threads) on "
             f"{', '.join('`%s`' % s['scene'] for s in cy['scenes'])}: {cy.get('setup', '')}. Cycles converges to "
             "the box-filtered image of what the camera sees, so both renderers are measured against the same "
             "screen-space truth, on what the viewer sees (composited over the world colour) at every pixel where "
             "a surface is seen. parasat runs single-threaded numpy; Cycles uses all its threads.", "",
             "Equal-error speed-ups: at each RMSE level, the fastest parasat row reaching it against the Cycles "
             "time at that RMSE (its curve of RMSE against median seconds interpolated on log-log axes; beyond "
             "its largest sample count extrapolated along the last segment, marked). A level under twice the "
             "truth's stated residual is marked: there the comparison measures the truth as much as the "
             "renderers.", "",
             "| scene | RMSE level | fastest parasat row (RMSE, s) | Cycles s at that RMSE | speed-up |",
             "|---|---:|---|---:|---:|"]
    for sc in cy["scenes"]:
        last = sc["series"][-1]["seconds"]
        for lv in sc["levels"]:
            par, cyc, sp = _level_cells(lv, last)
            lines.append(f"| {sc['scene']} | {lv['level']:.0e} | {par} | {cyc} | {sp} |")
    lines.append("")
    for sc in cy["scenes"]:
        lines += [f"### Cycles on `{sc['scene']}`", "",
                  f"{sc['pixels_compared']} pixels compared ({sc['resolution'][0]} x {sc['resolution'][1]}).", "",
                  "| Cycles samples | median s (runs) | ms per Mpx | RMSE seen | edge RMSE | far RMSE |",
                  "|---:|---:|---:|---:|---:|---:|"]
        for r in sc["series"]:
            v = r["vs_screen"]
            lines.append(f"| {r['samples']} | {r['seconds']:.3f} ({len(r['times'])}) | {_f(r['ms_per_mpx'], 0)} "
                         f"| {_e(v['rmse'])} | {_e(v.get('edge_rmse'))} | {_e(v['far_rmse'])} |")
        lines += ["", "| parasat | median s | RMSE seen | Cycles samples at equal RMSE | Cycles s at equal RMSE "
                  "| speed-up |", "|---|---:|---:|---:|---:|---:|"]
        for r in sc["parasat"]:
            status = r["equal_error_status"]
            if status == "not-reached":
                n_s, t_s, sp = "not reached", "not reached", f"> {sc['series'][-1]['seconds'] / r['seconds']:.1f}"
            elif status == "below-first":
                n_s, t_s, sp = "below 1 sample", "-", "-"
            else:
                n_s = f"{r['cycles_samples_equal_error']:.0f}"
                t_s = f"{r['cycles_seconds_equal_error']:.2f}"
                sp = f"**{r['speedup']:.1f}**" if r["speedup"] >= 1 else f"{r['speedup']:.2f}"
            lines.append(f"| {r['label']} | {r['seconds']:.3f} | {_e(r['vs_screen']['rmse'])} | {n_s} | {t_s} "
                         f"| {sp} |")
        lines.append("")
    return lines


def _viewer_level_cells(lv: dict, row: dict, cy_last_seconds: float) -> tuple:
    """Cells (Cycles s at the level, speed-up) of render()'s default row at one level."""
    rmse = row["vs_screen"]["rmse"]
    if rmse is None or rmse > lv["level"]:
        return "-", f"not reached (RMSE {_e(rmse)})"
    status, cyc_s = lv.get("cycles_status"), lv.get("cycles_seconds")
    if cyc_s is None:
        return f"not reached (> {cy_last_seconds:.1f} s)", f"> {cy_last_seconds / row['seconds']:.1f}"
    cyc = {"extrapolated": f"{cyc_s:.1f} (extrapolated)", "below-first": f"{cyc_s:.3f} (first sample count)"}.get(
        status, f"{cyc_s:.2f}")
    sp = cyc_s / row["seconds"]
    cell = f"**{sp:.1f}**" if sp >= 1 else f"{sp:.2f}"
    if not lv.get("resolved", True):
        cell += " (under 2x the truth's residual)"
    return cyc, cell


def _own_equal_error_cell(eq: Optional[dict], last: float) -> str:
    """The last column of the viewer's Cycles table: Cycles' samples and seconds at the
    new default's own RMSE and the speed-up (*eq*: its equal-error row, *last*: Cycles'
    time at its largest sample count), or why there is none."""
    if eq is None:
        return "n/a"
    status = eq.get("equal_error_status")
    if status == "not-reached":
        return f"beyond Cycles' largest count, > {last / eq['seconds']:.1f}x"
    if status == "below-first":
        return "below Cycles' first sample count"
    if eq.get("speedup") is not None:
        return (f"{eq['cycles_samples_equal_error']:.0f} / {eq['cycles_seconds_equal_error']:.2f} s, "
                f"{eq['speedup']:.1f}x")
    return "n/a"


def _viewer_section(results: dict) -> List[str]:
    """"What the viewer sees": render()'s new default against the previous default per
    scene (and the other viewer rows), and the new default's equal-error speed-ups
    against Cycles at each level."""
    lines = ["## What the viewer sees", ""]
    scenes = results.get("scenes", [])
    have = [sc for sc in scenes if any(r["label"] == DEFAULT_LABEL for r in sc["runs"])]
    if not have:
        return lines + [f"Not measured in this run (no `{DEFAULT_LABEL}` row).", ""]
    lines += [f"`{DEFAULT_LABEL}` is `render(scene, \"msat\")` as a user calls it: exact coverage of the pixels "
              "crossed by feature edges (silhouettes, occlusion, material borders) and the perspective sub-pixel "
              f"split at the default tolerance. `{PREVIOUS_LABEL}` is the renderer before both "
              "(`tolerance=None, edges=False, split=False`: one coverage sample and one footprint per pixel, "
              "msat's two-level rule). RMSE seen and edge RMSE are against the screen-space truth, as the viewer "
              "sees it (over the world colour, every pixel where a surface is seen; edge: partially covered "
              "pixels); times are medians of the timed renders, tables included.", "",
              "| scene | setting | median s | cost / previous default | RMSE seen | edge RMSE | interior RMSE |",
              "|---|---|---:|---:|---:|---:|---:|"]
    for sc in have:
        prev = next((r for r in sc["runs"] if r["label"] == PREVIOUS_LABEL), None)
        rows = [r for r in sc["runs"] if _group(r) == "viewer"]
        rows.sort(key=lambda r: (r["label"] != PREVIOUS_LABEL, r["label"] != DEFAULT_LABEL))
        for r in rows:
            v = r["vs_screen"]
            ratio = f"x{r['seconds'] / prev['seconds']:.2f}" if prev and prev["seconds"] else "n/a"
            name = f"**{r['label']}**" if r["label"] == DEFAULT_LABEL else r["label"]
            lines.append(f"| {sc['name']} | {name} | {r['seconds']:.2f} | {ratio} | {_e(v['rmse'])} "
                         f"| {_e(v.get('edge_rmse'))} | {_e(v.get('interior_rmse'))} |")
    lines.append("")
    cy = results.get("cycles") or {}
    if not cy.get("available"):
        return lines + [f"Against Cycles: not measured in this run ({cy.get('reason', 'not run')}).", ""]
    lines += [f"`{DEFAULT_LABEL}` against Cycles (same screen-space truth; Cycles' time at each RMSE level "
              "interpolated on log-log axes over its sample counts, beyond the largest extrapolated along the last "
              "segment): the speed-up is Cycles' time to reach the level over the new default's time, where "
              "the new default reaches it. Last column: at the new default's own RMSE.", "",
              "| scene | new default s | its RMSE seen | RMSE level | Cycles s at that level | speed-up "
              "| Cycles samples / s at equal RMSE, speed-up |",
              "|---|---:|---:|---:|---:|---:|---|"]
    for cs in cy.get("scenes", []):
        sc = next((x for x in have if x["name"] == cs["scene"]), None)
        row = sc and next(r for r in sc["runs"] if r["label"] == DEFAULT_LABEL)
        eq = next((r for r in cs.get("parasat", []) if r["label"] == DEFAULT_LABEL), None)
        if row is None:
            continue
        last = cs["series"][-1]["seconds"] if cs.get("series") else float("nan")
        own = _own_equal_error_cell(eq, last)
        for i, lv in enumerate(cs.get("levels", [])):
            cyc, sp = _viewer_level_cells(lv, row, last)
            lead = (f"| {cs['scene']} | {row['seconds']:.2f} | {_e(row['vs_screen']['rmse'])} " if i == 0
                    else "| | | ")
            lines.append(lead + f"| {lv['level']:.0e} | {cyc} | {sp} | {own if i == 0 else ''} |")
    lines.append("")
    return lines


def _scaling_section(sc: Optional[dict]) -> List[str]:
    if not sc:
        return ["## How cost grows", "", "Not measured in this run (--no-scaling).", ""]
    lines = ["## How cost grows", "", "Fitted exponents b of time ~ x^b (least squares on log-log axes, r^2 in "
             "brackets); each point is the median of the sweep's timed runs.", "",
             "| sweep | x | series | points (x: value) | exponent b |", "|---|---|---|---|---:|"]

    def row(sweep, x, series, data, key="seconds", unit="s"):
        pts = ", ".join(f"{p['x']:g}: {p[key]:.3g}" for p in data["points"])
        fit = data.get("fit_large") or data["fit"]
        lines.append(f"| {sweep} | {x} | {series} ({unit}) | {pts} | {fit['exponent']:.2f} ({fit['r2']:.2f}) |")

    for label, data in sc["pixels"].items():
        row("pixel count", "Mpx", f"render, {label}", data)
    ts = sc["texture_size"]
    row("texture size", "texels per side", "SAT build", ts["build"])
    row("texture size", "texels per side", "sat query", ts["query_sat"], "us_per_footprint", "us per footprint")
    row("texture size", "texels per side", "msat query", ts["query_msat"], "us_per_footprint", "us per footprint")
    row("Sub", "Sub (fit over Sub >= 4)", "msat (Sub, Sub)", sc["sub"], "us_per_footprint", "us per footprint")
    for method, data in sc["footprint_size"].items():
        row("footprint size", "longer side, texels", method, data, "us_per_footprint", "us per footprint")
    lines += ["", "Reads per footprint of msat against Sub: " +
              ", ".join(f"{p['x']}: {p['reads_per_footprint']:.0f}" for p in sc["sub"]["points"]) + ".", ""]
    return lines


def _intro_lines(results: dict) -> List[str]:
    """The report's title, provenance and machine."""
    m = results["machine"]
    cfg = results["config"]
    lines = ["# parasat benchmark report", ""]
    if cfg.get("quick"):
        lines += ["**Quick run (`--quick`): a smoke test of the pipeline at small sizes and few runs, not a "
                  "measurement. Run `make bench` for the figures.**", ""]
    if cfg.get("viewer"):
        lines += ["**Viewer run (`--viewer`, `make bench-viewer`): render()'s previous default against its new "
                  "default (exact edges + perspective split) at three tolerances, `exact` on both paths, and Cycles, "
                  "on the built-in scenes at their own resolution; no OpenImageIO, no scaling sweeps, no peak "
                  "memory.**", ""]
    cmd = " ".join(results.get("command") or ["parasat", "bench"])
    lines += [f"Generated by `{cmd}`, {results['started']} to {results['finished']} "
              f"({results['seconds'] / 60:.1f} min).", "",
              f"Machine: {m['cpu']}, {m['cores']} cores usable, {m['memory_gib']} GiB; {m['platform']}; "
              f"Python {m['python']}, numpy {m['numpy']}, parasat {m['parasat']}.", ""]
    return lines


def _measured_lines(results: dict) -> List[str]:
    """The "What is measured" section."""
    cfg = results["config"]
    lines = ["## What is measured", "",
              f"* Scenes at {cfg['resolution'][0]} x {cfg['resolution'][1]} pixels, rendered by "
              "`parasat.render.render` with `magnification=\"filter\"` (every pixel, magnified or not, gets the "
              "method's box filter) and a transparent film.",
              "* Two groups of rows. The filter-tuning rows (the base methods, msat's (I,J,k) grid and "
              "error-bounded rows, `exact`) take **one coverage sample and one footprint per pixel** "
              "(`edges=False, split=False`; settings column: \"one coverage sample\"): they measure the texture "
              "filter. The viewer rows are `render()` as a user calls it: `msat default` (exact edge coverage and "
              "the perspective split at the default tolerance), the same at other tolerances (msat's "
              "staircase bound `staircase_tolerance` set to the same value), `msat previous default` (`tolerance=None, edges=False, "
              "split=False`) and `exact + edges + split`. The filter RMSE of a viewer row with edges or split "
              "is not a filter error (the parallelogram truth is per pixel), and the msat recommendations use "
              "the filter-tuning rows only.",
              "* **Error seen** (RMSE seen, PSNR with peak 1.0, max error, edge RMSE, far RMSE; the Pareto front "
              "and the error-against-time plot's top row): what the viewer sees, i.e. the premultiplied render "
              "composited over the scene's world colour, against the **screen-space truth** composited the same "
              "way, over every pixel where a surface is seen (truth coverage > 0, grown by one pixel). The truth is "
              "what a box pixel filter of width 1 converges to: the pixel average of what the camera sees "
              f"(`parasat.bench.truth.screen_truth`), from {cfg.get('screen_truth_base')} x "
              f"{cfg.get('screen_truth_base')} sub-pixels per pixel, each filtered exactly (`exact` on the "
              f"sub-pixel's own footprint), refined to {cfg.get('screen_truth_refine')} x "
              f"{cfg.get('screen_truth_refine')} where that level and the one below differ by more than "
              f"{cfg.get('screen_truth_threshold'):g} and to {cfg.get('screen_truth_edge_refine')} x "
              f"{cfg.get('screen_truth_edge_refine')} around partially covered pixels; its residual (finest "
              "level against the level below, per scene) is stated. Edge RMSE: over the partially covered "
              "pixels (silhouettes against the world), where one coverage sample per pixel costs most.",
              "* **Filter RMSE** (last column, the plot's bottom row): against the **parallelogram truth**, "
              "`exact`'s own output (the exact average over each pixel's linearised footprint), at the covered "
              "pixel centres: the error the filter's settings control, without coverage and linearisation.",
              "* Far RMSE: over the pixels whose footprint's longer side spans at least the scene's `far_texels` "
              "(8 texels: one checker square), where point sampling aliases.",
              f"* Time: median of {cfg['repeats']} timed renders"
              + (f" (one for a row whose first render takes over {cfg['long_render_seconds']:g} s)"
                 if cfg.get("long_render_seconds") else "")
              + " in one process (warmed up by one untimed render "
              "of every setting at the start and one render per scene), each from a fresh texture (so it builds its own tables), wall clock, including rasterisation; ms per Mpx is "
              "per million *covered* pixels. Peak memory: one more render under tracemalloc (numpy buffers and "
              "Python objects)" + ("" if cfg.get("peak_memory", True) else ", not measured in this run") + ".",
              "* OpenImageIO rows: OIIO's TextureSystem on exactly the renderer's footprints (s = u, t = 1 - v, "
              "derivatives from the Jacobian), shaded like the render. Its Python binding makes one lookup per "
              "call, so its time is measured but not ranked (not on the Pareto front).", ""]
    return lines


def _recommend_lines(results: dict) -> List[str]:
    """The "Recommended msat settings" section."""
    lines = []
    rec = recommend_msat(results)
    lines += ["## Recommended msat settings", "",
              "Computed from the tables below: for each threshold, the msat setting with the lowest total time over "
              "the scenes whose filter RMSE is under the threshold on every scene.", "",
              "| use | filter RMSE under | setting | " + " | ".join(
                  f"{sc['name']} RMSE / ms per Mpx" for sc in results["scenes"]) + " |",
              "|---|---:|---|" + "---:|" * len(results["scenes"])]
    for r in rec:
        if r["label"] is None:
            lines.append(f"| {r['name']} | {r['threshold'] * 255:.1f}/255 | none of the measured settings | "
                         + " | ".join("-" for _ in results["scenes"]) + " |")
        else:
            lines.append(f"| {r['name']} | {r['threshold'] * 255:.1f}/255 | {r['label']} | " + " | ".join(
                f"{_e(r['rmse_by_scene'][sc['name']])} / {_f(r['ms_per_mpx_by_scene'][sc['name']], 0)}"
                for sc in results["scenes"]) + " |")
    lines.append("")
    return lines


def _scene_lines(sc: dict, plots: Dict[str, str]) -> List[str]:
    """One scene's section: coverage, truths, its table, Pareto front, gather bound, crops."""
    lines = []
    st = sc["truth"]["screen"]
    res = st["residual"]
    fpt = sc["footprint_texels"]
    by_factor = ", ".join(f"{n} at {f} x {f}" for f, n in sorted(st["pixels_by_factor"].items(),
                                                                 key=lambda kv: int(kv[0])))
    exact = next((r for r in sc["runs"] if r["label"] == "exact"), None)
    floor = (f" `exact` (one coverage sample and one footprint per pixel) is at RMSE seen "
             f"{_e(exact['vs_screen']['rmse'])}, edge RMSE {_e(exact['vs_screen'].get('edge_rmse'))}: the "
             f"floor of every one-footprint row." if exact else "")
    lines += [f"## Scene `{sc['name']}`", "",
              f"{sc['pixels_covered']} of {sc['pixels']} pixel centres covered, {sc['pixels_seen']} pixels "
              f"where a surface is seen ({sc['pixels_edge']} partially covered), {sc['far_pixels']} in the far "
              f"region; texture {sc['texture']['name']} {sc['texture']['shape']} ({sc['texture']['wrap']}); "
              f"footprint longer side in texels: median {fpt['median']:.2g}, 90th percentile {fpt['p90']:.3g}, "
              f"max {fpt['max']:.3g}. Screen-space truth {st['seconds']:.1f} s ({by_factor} sub-pixels per "
              f"side; {st['subpixels'] / 1e6:.1f} M exactly filtered sub-pixels); its stated residual (finest "
              f"level against the one below): RMSE {_e(res['rmse'])}, edge RMSE {_e(res.get('edge_rmse'))}, "
              f"max {_e(res['max_error'])}. Parallelogram truth {sc['truth']['parallelogram_seconds']:.2f} s."
              + floor, ""]
    if sc.get("oiio_error"):
        lines += [f"OpenImageIO failed on this scene (no oiio rows): {sc['oiio_error']}", ""]
    lines += _scene_table(sc)
    lines += ["", "Pareto front (time against RMSE): " + ", ".join(sc.get("pareto", [])) + ".", ""]
    lines += _gather_table(sc.get("gather") or [])
    crop = plots.get(f"crops:{sc['name']}")
    if crop:
        lines += [f"![{sc['name']} crops]({crop})", "",
                  "Crops of the far region as the viewer sees them (over the world colour, sRGB), each method "
                  "beside the screen-space truth (and Cycles at its largest sample count, when it ran).", ""]
    return lines


def write_markdown(results: dict, path: str, plots: Dict[str, str]) -> None:
    """Write the report (markdown) to *path*; *plots* maps plot names to file names."""
    lines = _intro_lines(results) + _viewer_section(results) + _measured_lines(results) + _recommend_lines(results)
    if MAIN_PLOT in plots.values():
        lines += [f"![error against time]({MAIN_PLOT})", "",
                  "Top row: error seen (RMSE against the screen-space truth) against time (ms per Mpx of covered "
                  "pixels), log-log, with Cycles' curve (green, samples per pixel marked) where Cycles ran; the grey "
                  "line joins parasat's Pareto front, the dotted line is the truth's stated residual. Bottom row: "
                  "filter error against the parallelogram truth. msat points are labelled (I,J,k).", ""]
    elif plots.get("_skipped"):
        lines += [f"Plots skipped: {plots['_skipped']}.", ""]
    for sc in results["scenes"]:
        lines += _scene_lines(sc, plots)
    lines += _cycles_section(results.get("cycles"))
    if plots.get("cycles"):
        lines += [f"![Cycles against parasat]({plots['cycles']})", ""]
    oi = results.get("oiio") or {}
    lines += ["## OpenImageIO", "",
              (f"OpenImageIO {oi.get('version')}, modes {', '.join(oi.get('modes', []))}: rows `oiio (...)` in the "
               "scene tables." if oi.get("available") else f"Not measured: {oi.get('reason')}."), ""]
    lines += _scaling_section(results.get("scaling"))
    if plots.get("scaling"):
        lines += [f"![scaling]({plots['scaling']})", ""]
    lines += ["Raw runs (every timed run, every error figure) are in `results.json`.", ""]
    text = "\n".join(lines)

    def w(tmp):
        with open(tmp, "w", encoding="utf-8") as fh:
            fh.write(text)
    _atomic_write(path, w)


# ---------------------------------------------------------------------------- plots
def _srgb(img):
    return np.clip(linear_to_srgb(np.clip(img[..., :3], 0, None)), 0, 1)


def _series(ax, points, key, style, label):
    """Plot one sweep series: x against ``point[key]``."""
    ax.plot([p["x"] for p in points], [p[key] for p in points], style, label=label)


def write_plots(results: dict, images: dict, out_dir: str) -> Dict[str, str]:
    """Write the PNG plots; returns ``{plot name: file name}`` (``{"_skipped": reason}``
    when matplotlib is missing)."""
    try:  # lazy: matplotlib is an optional dependency (parasat[plot])
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return {"_skipped": "matplotlib is not installed (pip install 'parasat[plot]')"}

    def save(fig, name):
        _atomic_write(os.path.join(out_dir, name), lambda tmp: fig.savefig(tmp, dpi=110, format="png"))
        plt.close(fig)
        return name

    cy = results.get("cycles") or {}
    cycles_by_scene = {c["scene"]: c for c in cy.get("scenes", [])} if cy.get("available") else {}
    plots = {"main": _plot_error_vs_time(plt, results["scenes"], cycles_by_scene, save)}
    for sc in results["scenes"]:
        crops = images.get(sc["name"], {})
        name = f"crops_{sc['name']}.png"
        if crops:
            plots[f"crops:{sc['name']}"] = _plot_crops(plt, sc, crops, save)
        elif os.path.isfile(os.path.join(out_dir, name)):  # --replot without saved crops: keep the plot there
            plots[f"crops:{sc['name']}"] = name
    if cycles_by_scene:
        plots["cycles"] = _plot_cycles(plt, list(cycles_by_scene.values()), save)
    if results.get("scaling"):
        plots["scaling"] = _plot_scaling(plt, results["scaling"], save)
    return plots


def _plot_error_vs_time(plt, scenes, cycles_by_scene, save) -> str:
    """The main plot: per scene, RMSE against time vs the screen-space truth (with
    Cycles' curve) and vs the parallelogram truth."""
    fig, axes = plt.subplots(2, len(scenes), figsize=(5.4 * len(scenes), 9.0), squeeze=False)
    for col, sc in enumerate(scenes):
        for row, key in enumerate(("vs_screen", "vs_parallelogram")):
            _error_axis(axes[row, col], sc, key, cycles_by_scene.get(sc["name"]))
    fig.tight_layout()
    return save(fig, MAIN_PLOT)


def _scatter_runs(ax, runs, key) -> None:
    """One marker (and label) per run of a scene: OIIO squares, msat dots/diamonds, others."""
    for r in runs:
        x, y = r["ms_per_mpx"], r[key]["rmse"]
        if y is None or y <= 0:
            continue
        if r["kind"] == "oiio":
            ax.scatter([x], [y], marker="s", facecolors="none", edgecolors="tab:purple", s=40)
            ax.annotate(r["label"], (x, y), fontsize=6, xytext=(3, 3), textcoords="offset points")
        elif _group(r) == "viewer":
            ax.scatter([x], [y], color="tab:brown", marker="*", s=60, zorder=4)
            ax.annotate(r["label"], (x, y), fontsize=6, xytext=(3, 3), textcoords="offset points")
        elif r["method"] == "msat":
            # msat's staircase bound: "staircase_tolerance", "tolerance" in results recorded before the two were split
            bounded = bool({"staircase_tolerance", "tolerance"} & set(r["options"]))
            ax.scatter([x], [y], color="tab:orange" if bounded else "tab:red", s=18, zorder=3,
                       marker="D" if bounded else "o")
            ax.annotate(r["label"][5:].replace(" default rule", "*").replace(" default", "*")
                        .replace("bounded tau=", "tau "), (x, y),
                        fontsize=5.5, xytext=(3, -6), textcoords="offset points")
        else:
            ax.scatter([x], [y], color="tab:blue", s=24, zorder=3)
            ax.annotate(r["label"], (x, y), fontsize=7, xytext=(3, 3), textcoords="offset points")


def _screen_extras(ax, sc, cys):
    """The screen-truth panel's residual line and Cycles curve; returns the (ys, xs) the
    axis limits must include."""
    key = "vs_screen"
    resid = sc["truth"]["screen"]["residual"]["rmse"]
    if resid:
        ax.axhline(resid, color="0.6", ls=":", lw=1, label="screen-space truth's stated residual")
    ys = [r[key]["rmse"] for r in sc["runs"] if (r[key]["rmse"] or 0) > 0]
    xs = [r["ms_per_mpx"] for r in sc["runs"]]
    if cys:
        ser = [r for r in cys["series"] if r["vs_screen"]["rmse"]]
        ax.plot([r["ms_per_mpx"] for r in ser], [r["vs_screen"]["rmse"] for r in ser], "o-",
                color="tab:green", ms=4, lw=1.2, zorder=2, label="Cycles (samples per pixel)")
        for r in ser:
            ax.annotate(f"{r['samples']}", (r["ms_per_mpx"], r["vs_screen"]["rmse"]), fontsize=6,
                        color="tab:green", xytext=(3, 3), textcoords="offset points")
        ys += [r["vs_screen"]["rmse"] for r in ser]
        xs += [r["ms_per_mpx"] for r in ser]
    if resid:
        ys.append(resid)
    return ys, xs


def _error_axis(ax, sc, key, cys) -> None:
    """One panel of the main plot: scene *sc*'s runs against the truth *key*, its Pareto
    front and (screen truth) Cycles' curve *cys*."""
    from matplotlib.ticker import NullFormatter  # lazy: optional, present once write_plots got here

    parasat_rows = [r for r in sc["runs"] if r["kind"] == "parasat" and (r[key]["rmse"] or 0) > 0]
    _scatter_runs(ax, sc["runs"], key)
    idx = pareto_front([r["ms_per_mpx"] for r in parasat_rows], [r[key]["rmse"] for r in parasat_rows])
    pts = [parasat_rows[i] for i in idx]
    ax.plot([p["ms_per_mpx"] for p in pts], [p[key]["rmse"] for p in pts], "-", color="0.4", lw=1,
            zorder=2, label="Pareto front")
    ys = xs = None
    if key == "vs_screen":
        ys, xs = _screen_extras(ax, sc, cys)
        ax.set_title(f"{sc['name']}: error seen (vs screen-space truth)", fontsize=9)
        ax.set_ylabel("RMSE seen (vs screen-space truth)")
    else:
        ax.set_title(f"{sc['name']}: filter error (vs parallelogram truth; exact = 0)", fontsize=9)
        ax.set_ylabel("RMSE vs parallelogram truth")
    ax.set_xscale("log")
    ax.set_yscale("log")
    if ys and xs:
        ax.set_ylim(min(ys) / 1.5, max(ys) * 1.5)
        ax.set_xlim(min(xs) / 1.5, max(xs) * 1.5)
    ax.xaxis.set_minor_formatter(NullFormatter())
    ax.set_xlabel("ms per Mpx (median)")
    ax.grid(True, which="both", alpha=0.25)
    ax.scatter([], [], color="tab:red", s=18, label="msat two-level (I,J,k); * default rule")
    ax.scatter([], [], color="tab:orange", marker="D", s=18, label="msat error-bounded tau")
    if any(_group(r) == "viewer" for r in sc["runs"]):
        ax.scatter([], [], color="tab:brown", marker="*", s=60, label="viewer rows (render() as called)")
    ax.legend(fontsize=6.5, loc="lower left")


def _plot_crops(plt, sc, crops, save) -> str:
    """Far-region crops of scene *sc*: the screen-space truth and Cycles beside each
    method (msat: its default rule, render()'s default and the previous default)."""
    labels = ["truth (screen)"] + [k for k in crops if k.startswith("cycles (")] + [
        r["label"] for r in sc["runs"] if r["label"] in crops and
        (r["method"] != "msat" or r["label"].endswith("default") or r["label"].endswith(" default rule"))]
    labels = [k for k in labels if k in crops]
    cols = min(5, len(labels))
    rows = int(math.ceil(len(labels) / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(3.2 * cols, 2.4 * rows), squeeze=False)
    for ax in axes.ravel():
        ax.axis("off")
    for ax, label in zip(axes.ravel(), labels):
        ax.imshow(_srgb(crops[label]), origin="lower", interpolation="nearest")
        ax.set_title(label, fontsize=8)
    fig.suptitle(f"{sc['name']}: far region", fontsize=9)
    fig.tight_layout()
    return save(fig, f"crops_{sc['name']}.png")


def _plot_cycles(plt, panels, save) -> str:
    """Per Cycles scene: Cycles' error against time over its sample counts, with
    parasat's settings and the equal-error levels."""
    fig, axes = plt.subplots(1, len(panels), figsize=(5.6 * len(panels), 4.6), squeeze=False)
    for ax, cys in zip(axes[0], panels):
        ser = [r for r in cys["series"] if r["vs_screen"]["rmse"]]
        ax.plot([r["seconds"] for r in ser], [r["vs_screen"]["rmse"] for r in ser], "o-", color="tab:green",
                label="Cycles")
        for r in ser:
            ax.annotate(f"{r['samples']} spp", (r["seconds"], r["vs_screen"]["rmse"]), fontsize=7,
                        xytext=(3, 3), textcoords="offset points")
        for r in cys["parasat"]:
            if r["vs_screen"]["rmse"]:
                ax.scatter([r["seconds"]], [r["vs_screen"]["rmse"]], color="tab:red", s=16)
                if r["label"].split()[0] in ("point", "sat", "exact", "mipmap", "ewa") or "default" in r["label"]:
                    ax.annotate(r["label"], (r["seconds"], r["vs_screen"]["rmse"]), fontsize=6,
                                xytext=(3, -7), textcoords="offset points")
        for lv in cys.get("levels", []):
            ax.axhline(lv["level"], color="0.75", lw=0.8, ls="--")
        ax.set_xscale("log")
        ax.set_yscale("log")
        _label(ax, "seconds (median)", "RMSE seen (vs screen-space truth)", None)
        ax.set_title(f"{cys['scene']}: Cycles samples against parasat", fontsize=9)
        ax.grid(True, which="both", alpha=0.25)
        ax.legend(fontsize=8)
    fig.tight_layout()
    return save(fig, "cycles_vs_parasat.png")


def _label(ax, xlabel, ylabel, title) -> None:
    """Axis labels (ylabel None: none) and title (None: none) of one panel."""
    ax.set_xlabel(xlabel)
    if ylabel is not None:
        ax.set_ylabel(ylabel)
    if title is not None:
        ax.set_title(title)


def _plot_scaling(plt, sc, save) -> str:
    """The four scaling sweeps (pixels, texture size, Sub, footprint size), log-log."""
    from matplotlib.ticker import NullFormatter  # lazy: optional, present once write_plots got here

    fig, axes = plt.subplots(2, 2, figsize=(10, 7.5))
    ax = axes[0, 0]
    for label, data in sc["pixels"].items():
        _series(ax, data["points"], "seconds", "o-", f"{label} (b={data['fit']['exponent']:.2f})")
    _label(ax, "megapixels", "render seconds", "time against pixel count")
    ax = axes[0, 1]
    ts = sc["texture_size"]
    _series(ax, ts["build"]["points"], "seconds", "o-", f"SAT build, s (b={ts['build']['fit']['exponent']:.2f})")
    for key in ("query_sat", "query_msat"):
        ax.plot([p["x"] for p in ts[key]["points"]], [p["us_per_footprint"] * 1e-6 * p["footprints"]
                                                      for p in ts[key]["points"]], "s--",
                label=f"{key.split('_')[1]} query of {ts[key]['points'][0]['footprints']} footprints, s "
                      f"(b={ts[key]['fit']['exponent']:.2f})")
    _label(ax, "texels per side", None, "time against texture size")
    ax = axes[1, 0]
    _series(ax, sc["sub"]["points"], "us_per_footprint", "o-",
            f"msat (Sub, Sub) (b={sc['sub']['fit_large']['exponent']:.2f} for Sub >= 4)")
    _label(ax, "Sub", "us per footprint", "time against Sub")
    ax = axes[1, 1]
    for method, data in sc["footprint_size"].items():
        _series(ax, data["points"], "us_per_footprint", "o-", f"{method} (b={data['fit']['exponent']:.2f})")
    _label(ax, "footprint longer side, texels", "us per footprint", "time against footprint size")
    for ax in axes.ravel():
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.xaxis.set_minor_formatter(NullFormatter())
        ax.grid(True, which="both", alpha=0.25)
        ax.legend(fontsize=7)
    fig.tight_layout()
    return save(fig, "scaling.png")


CROPS_FILE = "crops.npz"


def save_crops(images: dict, path: str) -> None:
    """Save the crops the plots show (float16, ``<scene>/<label>`` keys) atomically, so
    :func:`load_crops` and ``parasat bench --replot`` can redraw without re-running."""
    arrays = {f"{scene}/{label}": np.asarray(img, dtype=np.float16) for scene, crops in images.items()
              for label, img in crops.items() if not label.startswith("_")}

    def w(tmp):
        with open(tmp, "wb") as fh:
            np.savez_compressed(fh, **arrays)
    _atomic_write(path, w)


def load_crops(path: str) -> dict:
    """The crops saved by :func:`save_crops`, ``{scene: {label: float64 array}}`` ({} if no file)."""
    if not os.path.isfile(path):
        return {}
    out: Dict[str, dict] = {}
    with np.load(path) as data:
        for key in data.files:
            scene, label = key.split("/", 1)
            out.setdefault(scene, {})[label] = data[key].astype(np.float64)
    return out


def read_results(path: str) -> dict:
    """Load a ``results.json`` written by :func:`write_json`, checking its schema tag.

    Raises
    ------
    ValueError
        If the file is not a parasat bench results file.
    """
    with open(path, encoding="utf-8") as fh:
        results = json.load(fh)
    if not isinstance(results, dict) or results.get("schema") != SCHEMA:
        raise ValueError(f"{path}: not a parasat bench results file (schema {SCHEMA!r} expected)")
    return results


def write_report(results: dict, images: dict, out_dir: str, *, write_results: bool = True) -> Dict[str, str]:
    """Write ``results.json`` (unless *write_results* is False), ``crops.npz``, the plots
    and ``REPORT.md`` into *out_dir* (created if needed); returns the plot names written."""
    os.makedirs(out_dir, exist_ok=True)
    if write_results:
        write_json(results, os.path.join(out_dir, "results.json"))
    if images:
        save_crops(images, os.path.join(out_dir, CROPS_FILE))
    plots = write_plots(results, images, out_dir)
    write_markdown(results, os.path.join(out_dir, "REPORT.md"), plots)
    return plots
