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

    Returns a list of ``{"name", "threshold", "label" (None if none qualifies),
    "rmse_by_scene", "ms_per_mpx_by_scene"}``.
    """
    scenes = results.get("scenes", [])
    labels = None
    for sc in scenes:
        here = {r["label"] for r in sc["runs"] if r["method"] == "msat"}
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


# ---------------------------------------------------------------------------- markdown
def _scene_table(sc: dict) -> List[str]:
    lines = ["| method | settings | ms per Mpx | median s (runs) | peak MiB | RMSE | PSNR dB | max error | far RMSE "
             "| filter RMSE (vs parallelogram) | Pareto |",
             "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|:---:|"]
    front = set(sc.get("pareto", []))
    for r in sc["runs"]:
        vq, vp = r["vs_quad"], r["vs_parallelogram"]
        opts = ", ".join(f"{k}={tuple(v) if isinstance(v, list) else v}" for k, v in r["options"].items()) or "-"
        mark = "**yes**" if r["label"] in front else ""
        if r["kind"] == "oiio":
            mark = "(not ranked)"
        peak = _f(r["peak_mib"], 1) if r.get("peak_mib") is not None else "n/a"
        lines.append(f"| {r['label']} | {opts} | {_f(r['ms_per_mpx'], 0)} | {r['seconds']:.3f} ({len(r['times'])}) "
                     f"| {peak} | {_e(vq['rmse'])} | {_psnr(vq['psnr_db'])} | {_e(vq['max_error'])} "
                     f"| {_e(vq['far_rmse'])} | {_e(vp['rmse'])} | {mark} |")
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


def _cycles_section(cy: dict) -> List[str]:
    if not cy or not cy.get("available"):
        reason = (cy or {}).get("reason", "not run")
        return ["## Against Cycles", "", f"Not measured in this run: {reason}.", ""]
    st = cy["screen_truth"]
    lines = ["## Against Cycles", "",
             f"Scene `{cy['scene']}` at {cy['resolution'][0]} x {cy['resolution'][1]}, Cycles {cy['blender_version']} "
             f"(CPU, {cy['threads']} threads; box pixel filter width 1, Closest interpolation, emission, "
             f"no denoising, no adaptive sampling). Cycles converges to the screen-space box average of each pixel, "
             f"so both renderers are measured here against the *screen-space truth*: the exact average over the "
             f"true preimage quad of each of {st['factor']} x {st['factor']} sub-pixels, box-downsampled "
             f"({st['seconds']:.1f} s; its residual against the limit is estimated at "
             f"{_e(st['residual_rmse_estimate'])} RMSE from the {st['factor'] // 2 or 1}x{st['factor'] // 2 or 1} one). "
             f"{cy['pixels_compared']} fully covered pixels are compared. parasat runs single-threaded numpy; "
             f"Cycles uses all {cy['threads']} threads.", "",
             "| Cycles samples | median s (runs) | RMSE vs screen truth | far RMSE | RMSE vs quad truth |",
             "|---:|---:|---:|---:|---:|"]
    for r in cy["series"]:
        lines.append(f"| {r['samples']} | {r['seconds']:.3f} ({len(r['times'])}) | {_e(r['vs_screen']['rmse'])} "
                     f"| {_e(r['vs_screen']['far_rmse'])} | {_e(r['vs_quad']['rmse'])} |")
    lines += ["", "Equal error: the Cycles curve (RMSE against samples and against median seconds) interpolated "
              "on log-log axes at each parasat row's RMSE; speed-up = Cycles seconds at equal RMSE / parasat seconds "
              "(\"not reached\": Cycles at the largest sample count is still worse; \"below 1 sample\": parasat is "
              "worse than Cycles at 1 sample).", "",
              "| parasat | median s | RMSE vs screen truth | Cycles samples at equal RMSE | Cycles s at equal RMSE "
              "| speed-up |", "|---|---:|---:|---:|---:|---:|"]
    for r in cy["parasat"]:
        status = r["equal_error_status"]
        if status == "not-reached":
            n_s, t_s, sp = "not reached", "not reached", f"> {cy['series'][-1]['seconds'] / r['seconds']:.1f}"
        elif status == "below-first":
            n_s, t_s, sp = "below 1 sample", "-", "-"
        else:
            n_s = f"{r['cycles_samples_equal_error']:.0f}"
            t_s = f"{r['cycles_seconds_equal_error']:.2f}"
            sp = f"**{r['speedup']:.1f}**" if r["speedup"] >= 1 else f"{r['speedup']:.2f}"
        lines.append(f"| {r['label']} | {r['seconds']:.3f} | {_e(r['vs_screen']['rmse'])} | {n_s} | {t_s} | {sp} |")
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


def write_markdown(results: dict, path: str, plots: Dict[str, str]) -> None:
    """Write the report (markdown) to *path*; *plots* maps plot names to file names."""
    m = results["machine"]
    cfg = results["config"]
    lines = ["# parasat benchmark report", ""]
    if cfg.get("quick"):
        lines += ["**Quick run (`--quick`): a smoke test of the pipeline at small sizes and few runs, not a "
                  "measurement. Run `make bench` for the figures.**", ""]
    cmd = " ".join(results.get("command") or ["parasat", "bench"])
    lines += [f"Generated by `{cmd}`, {results['started']} to {results['finished']} "
              f"({results['seconds'] / 60:.1f} min).", "",
              f"Machine: {m['cpu']}, {m['cores']} cores usable, {m['memory_gib']} GiB; {m['platform']}; "
              f"Python {m['python']}, numpy {m['numpy']}, parasat {m['parasat']}.", "",
              "## What is measured", "",
              f"* Scenes at {cfg['resolution'][0]} x {cfg['resolution'][1]} pixels, rendered by "
              "`parasat.render.render` with `magnification=\"filter\"` (every pixel, magnified or not, gets the "
              "method's box filter) and a transparent film; errors are over the RGB values of the covered pixels.",
              "* Ground truth: **quad truth**, the exact average of the (piecewise-constant) texture over each "
              "pixel's true projective preimage quad (`jacobian=\"quad\"`, `filter_quads`), and **parallelogram "
              "truth**, the exact average over the linearised footprint (`exact`). RMSE, PSNR (peak 1.0), max error "
              "and far RMSE are against the quad truth; the *filter RMSE* column is against the parallelogram "
              "truth, so the linearisation's own error (quoted per scene) is separated from the filter's.",
              "* Far RMSE: over the pixels whose footprint's longer side spans at least the scene's `far_texels` "
              "(8 texels: one checker square), where point sampling aliases.",
              f"* Time: median of {cfg['repeats']} timed renders in one process (warmed up by one untimed render "
              "of every setting at the start and one render per scene), each from a fresh texture (so it builds its own tables), wall clock, including rasterisation; ms per Mpx is "
              "per million *covered* pixels. Peak memory: one more render under tracemalloc (numpy buffers and "
              "Python objects).",
              "* OpenImageIO rows: OIIO's TextureSystem on exactly the renderer's footprints (s = u, t = 1 - v, "
              "derivatives from the Jacobian), shaded like the render. Its Python binding makes one lookup per "
              "call, so its time is measured but not ranked (not on the Pareto front).", ""]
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
    if MAIN_PLOT in plots.values():
        lines += [f"![error against time]({MAIN_PLOT})", "",
                  "Error (RMSE against the quad truth) against time (ms per Mpx), log-log; the line joins the "
                  "Pareto front; msat points are labelled (I,J,k).", ""]
    elif plots.get("_skipped"):
        lines += [f"Plots skipped: {plots['_skipped']}.", ""]
    for sc in results["scenes"]:
        lin = sc["truth"]["linearisation"]
        fpt = sc["footprint_texels"]
        lines += [f"## Scene `{sc['name']}`", "",
                  f"{sc['pixels_covered']} of {sc['pixels']} pixels covered, {sc['far_pixels']} in the far region; "
                  f"texture {sc['texture']['name']} {sc['texture']['shape']} ({sc['texture']['wrap']}); footprint "
                  f"longer side in texels: median {fpt['median']:.2g}, 90th percentile {fpt['p90']:.3g}, max "
                  f"{fpt['max']:.3g}. Quad truth {sc['truth']['quad_seconds']:.2f} s, parallelogram truth "
                  f"{sc['truth']['parallelogram_seconds']:.2f} s. Linearisation error (parallelogram against quad "
                  f"truth): RMSE {_e(lin['rmse'])}, max {_e(lin['max_error'])}, far RMSE {_e(lin['far_rmse'])}.", ""]
        if sc.get("oiio_error"):
            lines += [f"OpenImageIO failed on this scene (no oiio rows): {sc['oiio_error']}", ""]
        lines += _scene_table(sc)
        lines += ["", "Pareto front (time against RMSE): " + ", ".join(sc.get("pareto", [])) + ".", ""]
        lines += _gather_table(sc.get("gather") or [])
        crop = plots.get(f"crops:{sc['name']}")
        if crop:
            lines += [f"![{sc['name']} crops]({crop})", "",
                      "Crops of the far region (sRGB), each method beside the quad truth.", ""]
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
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return {"_skipped": "matplotlib is not installed (pip install 'parasat[plot]')"}
    plots = {}

    def save(fig, name):
        _atomic_write(os.path.join(out_dir, name), lambda tmp: fig.savefig(tmp, dpi=110, format="png"))
        plt.close(fig)
        return name

    scenes = results["scenes"]
    from matplotlib.ticker import NullFormatter

    fig, axes = plt.subplots(2, len(scenes), figsize=(5.4 * len(scenes), 9.0), squeeze=False)
    for col, sc in enumerate(scenes):
        for row, key in enumerate(("vs_quad", "vs_parallelogram")):
            ax = axes[row, col]
            parasat_rows = [r for r in sc["runs"] if r["kind"] == "parasat" and (r[key]["rmse"] or 0) > 0]
            for r in sc["runs"]:
                x, y = r["ms_per_mpx"], r[key]["rmse"]
                if y is None or y <= 0:
                    continue
                if r["kind"] == "oiio":
                    ax.scatter([x], [y], marker="s", facecolors="none", edgecolors="tab:purple", s=40)
                    ax.annotate(r["label"], (x, y), fontsize=6, xytext=(3, 3), textcoords="offset points")
                elif r["method"] == "msat":
                    bounded = "tolerance" in r["options"]
                    ax.scatter([x], [y], color="tab:orange" if bounded else "tab:red", s=18, zorder=3,
                               marker="D" if bounded else "o")
                    ax.annotate(r["label"][5:].replace(" default", "*").replace("bounded tau=", "tau "), (x, y),
                                fontsize=5.5, xytext=(3, -6), textcoords="offset points")
                else:
                    ax.scatter([x], [y], color="tab:blue", s=24, zorder=3)
                    ax.annotate(r["label"], (x, y), fontsize=7, xytext=(3, 3), textcoords="offset points")
            idx = pareto_front([r["ms_per_mpx"] for r in parasat_rows], [r[key]["rmse"] for r in parasat_rows])
            pts = [parasat_rows[i] for i in idx]
            ax.plot([p["ms_per_mpx"] for p in pts], [p[key]["rmse"] for p in pts], "-", color="0.4", lw=1,
                    zorder=2, label="Pareto front")
            if key == "vs_quad":
                lin = sc["truth"]["linearisation"]["rmse"]
                if lin:
                    ax.axhline(lin, color="0.6", ls=":", lw=1, label="linearisation error (exact's floor)")
                ax.set_title(f"{sc['name']}: error seen (vs quad truth)", fontsize=9)
                ax.set_ylabel("RMSE vs quad truth")
            else:
                ax.set_title(f"{sc['name']}: filter error (vs parallelogram truth; exact = 0)", fontsize=9)
                ax.set_ylabel("RMSE vs parallelogram truth")
            ax.set_xscale("log")
            ax.set_yscale("log")
            ax.xaxis.set_minor_formatter(NullFormatter())
            ax.set_xlabel("ms per Mpx (median)")
            ax.grid(True, which="both", alpha=0.25)
            ax.scatter([], [], color="tab:red", s=18, label="msat two-level (I,J,k); * default")
            ax.scatter([], [], color="tab:orange", marker="D", s=18, label="msat error-bounded tau")
            ax.legend(fontsize=6.5, loc="lower left")
    fig.tight_layout()
    plots["main"] = save(fig, MAIN_PLOT)

    for sc in scenes:
        crops = images.get(sc["name"], {})
        if not crops:  # --replot without saved crops: keep the crop plot already there, if any
            name = f"crops_{sc['name']}.png"
            if os.path.isfile(os.path.join(out_dir, name)):
                plots[f"crops:{sc['name']}"] = name
            continue
        labels = ["truth (quad)"] + [r["label"] for r in sc["runs"] if r["label"] in crops and
                                     (r["method"] != "msat" or r["label"].endswith("default"))]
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
        plots[f"crops:{sc['name']}"] = save(fig, f"crops_{sc['name']}.png")

    cy = results.get("cycles") or {}
    if cy.get("available"):
        fig, ax = plt.subplots(figsize=(6.4, 4.6))
        ser = cy["series"]
        ax.plot([r["seconds"] for r in ser], [r["vs_screen"]["rmse"] for r in ser], "o-", color="tab:green",
                label="Cycles")
        for r in ser:
            ax.annotate(f"{r['samples']} spp", (r["seconds"], r["vs_screen"]["rmse"]), fontsize=7,
                        xytext=(3, 3), textcoords="offset points")
        for r in cy["parasat"]:
            if r["vs_screen"]["rmse"]:
                ax.scatter([r["seconds"]], [r["vs_screen"]["rmse"]], color="tab:red", s=16)
                if r["label"].split()[0] in ("point", "sat", "exact", "mipmap", "ewa") or "default" in r["label"]:
                    ax.annotate(r["label"], (r["seconds"], r["vs_screen"]["rmse"]), fontsize=6,
                                xytext=(3, -7), textcoords="offset points")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("seconds (median)")
        ax.set_ylabel("RMSE vs screen-space truth")
        ax.set_title(f"{cy['scene']}: Cycles samples against parasat")
        ax.grid(True, which="both", alpha=0.25)
        ax.legend(fontsize=8)
        fig.tight_layout()
        plots["cycles"] = save(fig, "cycles_vs_parasat.png")

    sc = results.get("scaling")
    if sc:
        fig, axes = plt.subplots(2, 2, figsize=(10, 7.5))
        ax = axes[0, 0]
        for label, data in sc["pixels"].items():
            _series(ax, data["points"], "seconds", "o-", f"{label} (b={data['fit']['exponent']:.2f})")
        ax.set_xlabel("megapixels")
        ax.set_ylabel("render seconds")
        ax.set_title("time against pixel count")
        ax = axes[0, 1]
        ts = sc["texture_size"]
        _series(ax, ts["build"]["points"], "seconds", "o-", f"SAT build, s (b={ts['build']['fit']['exponent']:.2f})")
        for key in ("query_sat", "query_msat"):
            ax.plot([p["x"] for p in ts[key]["points"]], [p["us_per_footprint"] * 1e-6 * p["footprints"]
                                                          for p in ts[key]["points"]], "s--",
                    label=f"{key.split('_')[1]} query of {ts[key]['points'][0]['footprints']} footprints, s "
                          f"(b={ts[key]['fit']['exponent']:.2f})")
        ax.set_xlabel("texels per side")
        ax.set_title("time against texture size")
        ax = axes[1, 0]
        _series(ax, sc["sub"]["points"], "us_per_footprint", "o-",
                f"msat (Sub, Sub) (b={sc['sub']['fit_large']['exponent']:.2f} for Sub >= 4)")
        ax.set_xlabel("Sub")
        ax.set_ylabel("us per footprint")
        ax.set_title("time against Sub")
        ax = axes[1, 1]
        for method, data in sc["footprint_size"].items():
            _series(ax, data["points"], "us_per_footprint", "o-", f"{method} (b={data['fit']['exponent']:.2f})")
        ax.set_xlabel("footprint longer side, texels")
        ax.set_ylabel("us per footprint")
        ax.set_title("time against footprint size")
        for ax in axes.ravel():
            ax.set_xscale("log")
            ax.set_yscale("log")
            ax.xaxis.set_minor_formatter(NullFormatter())
            ax.grid(True, which="both", alpha=0.25)
            ax.legend(fontsize=7)
        fig.tight_layout()
        plots["scaling"] = save(fig, "scaling.png")
    return plots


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
    from .run import SCHEMA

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
