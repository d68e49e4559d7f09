"""The benchmark driver: run a :class:`~parasat.bench.suite.BenchConfig`, collect every
measurement into one JSON-ready dict, then hand it to :mod:`parasat.bench.report`.

Sections of the results (``results.json``, schema :data:`SCHEMA`):

* ``scenes``: per scene, the two ground truths and one row per method and setting.
  The **screen-space truth** (:func:`parasat.bench.truth.screen_truth`) is what a box
  pixel filter of width 1 converges to: the pixel average of what the camera sees,
  converged by supersampling with exact per-sub-pixel filtering, with its residual
  stated (``truth.screen.residual``: finest level against the level below). The
  **parallelogram truth** is ``exact``'s own output on the per-pixel path (the exact
  average over each pixel's linearised footprint, one coverage sample per pixel), against
  which the *filter's* own error is measured. Each row (its ``group``, "filter" or
  "viewer", from :class:`~parasat.bench.suite.Setting`):
  the timed runs (seconds), median, ms per megapixel (covered pixels), peak memory,
  ``vs_screen`` (what the viewer sees: the premultiplied render composited over the
  scene's world colour, against the truth composited the same way, over the pixels
  where a surface is seen, with ``edge_rmse`` on the partially covered pixels) and
  ``vs_parallelogram`` (RGB at the covered pixel centres).
  OpenImageIO rows filter the same footprints with OIIO's TextureSystem.
  ``gather``: filter-only time of the SAT-family rows against the bare gather of the
  same table entries (:func:`parasat.bench.gather.gather_rows`).
* ``cycles``: per Cycles scene, the Cycles series (samples, timed runs, errors against
  the same screen-space truth), the equal-error comparison with every parasat row and
  the speed-ups at :data:`EQUAL_ERROR_LEVELS`; ``setup`` says how Cycles was set up.
* ``scaling``: the four sweeps of :mod:`parasat.bench.scaling` with fitted exponents.
* ``machine``, ``config``, ``command``, ``started``/``finished`` (UTC), ``seconds``.
"""
from __future__ import annotations

import dataclasses
import os
import sys
import tempfile
import time
from typing import Callable, Dict, Optional

import numpy as np

from ..render import render
from ..scene import Scene
from ..scenes import builtin
from ..texture import Texture
from . import oiio as oiio_mod
from .cycles import CyclesError, CyclesSettings, cycles_python_available, render_cycles_series
from .footprints import footprint_extent_texels, pixel_footprints
from .gather import gather_rows
from .metrics import equal_error, extrapolate_cost, image_errors, pareto_front
from .oiio import OIIOError, oiio_filter_footprints
from .scaling import (FOOTPRINT_SWEEP_METHODS, sweep_footprint_size, sweep_pixels, sweep_sub,
                      sweep_texture_size)
from .suite import DEFAULT_LABEL, DEFAULT_RULE_TAG, EXACT, PER_PIXEL, BenchConfig, Setting, per_pixel
from .timing import machine_info, peak_memory, time_runs
from .truth import TruthLevels, edge_mask, over_world, screen_truth, seen_mask

SCHEMA = "parasat-bench/2"

#: One point-sampled render per pixel (warm-ups, OIIO's shading factor): the per-pixel path.
POINT = per_pixel("point", "point")


class Progress:
    """Progress over a known number of steps: a tqdm bar on stderr when tqdm is
    installed, else one line per step; silent when disabled."""

    def __init__(self, total: int, enabled: bool = True):
        self.total, self.done, self.enabled, self.bar = int(total), 0, enabled, None
        if enabled:
            try:
                from tqdm import tqdm  # lazy: an optional dependency (plain lines without it)
                self.bar = tqdm(total=self.total, desc="bench", file=sys.stderr, leave=True,
                                bar_format="{desc}: {bar} {n_fmt}/{total_fmt} [{elapsed}<{remaining}] {postfix}")
            except ImportError:
                self.bar = None

    def step(self, what: str = "", n: int = 1) -> None:
        """Count *n* finished steps; *what* names the step just finished."""
        self.done += n
        if not self.enabled:
            return
        if self.bar is not None:
            self.bar.set_postfix_str(what[:48], refresh=False)
            self.bar.update(n)
        else:
            sys.stderr.write(f"bench [{self.done}/{self.total}] {what}\n")
            sys.stderr.flush()

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def fresh_scene(scene: Scene) -> Scene:
    """A copy of *scene* whose textures are new :class:`Texture` objects (no cached tables),
    so a timed render builds every table it needs, as a user's first render does."""
    materials = []
    for mat in scene.materials:
        if mat.image is not None:
            tex = mat.image.texture
            new_tex = Texture(tex.stored_pixels, wrap=tex.wrap, name=tex.name)
            mat = dataclasses.replace(mat, image=dataclasses.replace(mat.image, texture=new_tex))
        materials.append(mat)
    return dataclasses.replace(scene, materials=materials)


def white_scene(scene: Scene) -> Scene:
    """*scene* with every texture replaced by constant 1.0 (same size, channels and wrap):
    its render is the per-pixel shading factor (emission strength, or irradiance / pi)."""
    materials = []
    for mat in scene.materials:
        if mat.image is not None:
            tex = mat.image.texture
            white = Texture(np.ones(tex.pixels.shape), wrap=tex.wrap, name=tex.name + "-white")
            mat = dataclasses.replace(mat, image=dataclasses.replace(mat.image, texture=white))
        materials.append(mat)
    return dataclasses.replace(scene, materials=materials)


def bench_scene(name: str, resolution) -> Scene:
    """Built-in scene *name* at *resolution* with a transparent film (alpha = coverage)."""
    scene = builtin(name, tuple(resolution))
    scene.film_transparent = True
    return scene


def render_image(scene: Scene, setting: Setting, **extra) -> np.ndarray:
    """``render(scene, setting.method, magnification="filter", **setting.options)`` as float64 RGBA."""
    res = render(scene, setting.method, magnification="filter", **dict(setting.options, **extra))
    return res.image.astype(np.float64)


def supersampled(scene: Scene, factor: int, setting: Setting, **extra) -> np.ndarray:
    """Render at ``factor`` x the resolution and box-downsample to the scene's resolution."""
    cam = scene.camera
    w, h = cam.resolution_x, cam.resolution_y
    big = dataclasses.replace(scene, camera=dataclasses.replace(cam, resolution_x=w * factor,
                                                                resolution_y=h * factor))
    img = render_image(big, setting, **extra)
    return img.reshape(h, factor, w, factor, 4).mean(axis=(1, 3))


def _crop(img: np.ndarray, crop) -> np.ndarray:
    h, w = img.shape[:2]
    x0, y0, x1, y1 = crop
    return img[int(y0 * h):int(y1 * h), int(x0 * w):int(x1 * w)].copy()


def _rgb(img):
    return img[..., :3]


def _finite(d: dict) -> dict:
    """JSON-safe copy: NaN and inf become None."""
    out = {}
    for k, v in d.items():
        if isinstance(v, float) and not np.isfinite(v):
            out[k] = None
        else:
            out[k] = v
    return out


def _seen_errors(img, truth_rgb, world, seen, far, edges) -> dict:
    """Errors of what the viewer sees (*img* premultiplied RGBA composited over *world*)
    against the screen-space truth *truth_rgb*, over *seen*; plus ``edge_rmse`` over the
    partially covered pixels and ``interior_rmse`` over the rest."""
    rgb = over_world(img, world)
    out = image_errors(rgb, truth_rgb, seen, far)
    for key, region in (("edge", seen & edges), ("interior", seen & ~edges)):
        out[f"{key}_pixels"] = int(region.sum())
        out[f"{key}_rmse"] = image_errors(rgb, truth_rgb, region)["rmse"] if region.any() else float("nan")
    return _finite(out)


def run_scene(bs, config: BenchConfig, progress: Progress, workdir: str, oiio_modes=()) -> tuple:
    """Measure every setting on one scene; returns ``(scene_results, images)`` where
    *images* maps labels to crops (for the plots) and keeps what the Cycles section needs
    (the screen-space truth and the masks) under keys starting with ``_``."""
    scene = bench_scene(bs.name, config.resolution)
    fp = pixel_footprints(scene)
    mask = fp.mask()
    if not mask.any():
        raise RuntimeError(f"bench scene {bs.name!r} covers no pixel at {config.resolution}")
    extent = footprint_extent_texels(fp, scene)
    far = fp.scatter(extent >= bs.far_texels, False).astype(bool)
    covered = int(mask.sum())
    render_image(fresh_scene(scene), POINT)  # warm-up of the process for this scene
    # the parallelogram truth is exact's own output: exact is timed first and its first run is the truth
    exact_timing = time_runs(lambda sc: render_image(sc, EXACT), setup=lambda: fresh_scene(scene),
                             repeats=config.repeats, warmup=0, long_seconds=config.long_render_seconds)
    truth_par = exact_timing["result"]
    par_seconds = exact_timing["times"][0]
    progress.step(f"{bs.name}: parallelogram truth")
    levels = TruthLevels(base=config.screen_truth_base, refine=config.screen_truth_refine,
                         edge_refine=config.screen_truth_edge_refine, threshold=config.screen_truth_threshold)
    truth = screen_truth(fresh_scene(scene), levels, one_sample=truth_par)
    progress.step(f"{bs.name}: screen-space truth")
    world = scene.world_color
    truth_rgb = over_world(truth.image, world)
    seen = seen_mask(truth.image[..., 3])
    edges = edge_mask(truth.image[..., 3])
    residual = _seen_errors(truth.image, over_world(truth.next_level, world), world, seen, far, edges)
    tex = next(m.image.texture for m in scene.materials if m.image is not None)
    result = {
        "name": bs.name, "resolution": list(config.resolution), "pixels": int(config.resolution[0] * config.resolution[1]),
        "pixels_covered": covered, "pixels_seen": int(seen.sum()), "pixels_edge": int((seen & edges).sum()),
        "far_texels": bs.far_texels, "far_pixels": int((mask & far).sum()),
        "world_color": [float(c) for c in world],
        "texture": {"name": tex.name, "shape": list(tex.shape), "wrap": tex.wrap},
        "footprint_texels": {q: float(np.percentile(extent, p)) for q, p in
                             (("p10", 10), ("median", 50), ("p90", 90), ("p99", 99), ("max", 100))},
        "truth": {"parallelogram_seconds": par_seconds,
                  "screen": dict(truth.info, seconds=truth.seconds, residual=residual)},
        "runs": [],
    }
    images = {"truth (screen)": _crop(truth_rgb, bs.crop), "_truth": truth_rgb, "_seen": seen, "_far": far,
              "_edges": edges}
    truths = _Truths(rgb=truth_rgb, parallelogram=truth_par, mask=mask, far=far, seen=seen, edges=edges)
    result["runs"] = _parasat_rows(scene, config, truths, exact_timing, bs, images, progress)
    if oiio_modes:
        try:
            result["runs"].extend(_oiio_rows(scene, fp, oiio_modes, truths, bs, images, workdir, progress))
        except OIIOError as exc:  # recorded in the results and the report; the parasat rows stand
            result["oiio_error"] = str(exc)
    wanted = ("sat", "msat (8,4,0.25)", "msat (16,8,0.5)" + DEFAULT_RULE_TAG, "msat bounded tau=0.06")
    result["gather"] = gather_rows(fresh_scene(scene), fp, [st for st in config.settings if st.label in wanted],
                                   repeats=config.repeats)
    progress.step(f"{bs.name}: gather bound")
    parasat_rows = [r for r in result["runs"] if r["kind"] == "parasat"]
    front = pareto_front([r["ms_per_mpx"] for r in parasat_rows], [r["vs_screen"]["rmse"] for r in parasat_rows])
    result["pareto"] = [parasat_rows[i]["label"] for i in front]
    return result, images


def _parasat_rows(scene, config: BenchConfig, truths: "_Truths", exact_timing: dict, bs, images: dict,
                  progress: Progress) -> list:
    """One timed row per setting of *config* and ``exact`` (whose timing, already run
    for the parallelogram truth, is *exact_timing*), compared with *truths*; each
    render's crop goes into *images* under the setting's label."""
    world, megapixels = scene.world_color, int(truths.mask.sum()) / 1e6
    rows = []
    for setting in list(config.settings) + [EXACT]:
        if setting is EXACT:
            timing = exact_timing
        else:
            timing = time_runs(lambda sc: render_image(sc, setting), setup=lambda: fresh_scene(scene),
                               repeats=config.repeats, warmup=0, long_seconds=config.long_render_seconds)
        img = timing["result"]
        peak = (peak_memory(lambda sc: render_image(sc, setting), setup=lambda: fresh_scene(scene))
                if config.peak_memory else None)
        rows.append(dict(setting.to_dict(), kind="parasat", times=timing["times"], seconds=timing["median"],
                         ms_per_mpx=timing["median"] * 1e3 / megapixels, peak_mib=peak,
                         vs_screen=_seen_errors(img, truths.rgb, world, truths.seen, truths.far, truths.edges),
                         vs_parallelogram=_finite(image_errors(_rgb(img), _rgb(truths.parallelogram), truths.mask,
                                                               truths.far))))
        images[setting.label] = _crop(over_world(img, world), bs.crop)
        progress.step(f"{bs.name}: {setting.label}")
    return rows


@dataclasses.dataclass(frozen=True)
class _Truths:
    """One bench scene's references and pixel masks, as the extra rows compare against them.

    Attributes
    ----------
    rgb : ndarray (H, W, 3)
        The screen-space truth over the world colour.
    parallelogram : ndarray (H, W, 4)
        The parallelogram truth (``exact``'s render).
    mask : ndarray (H, W) bool
        Pixels the footprints cover.
    far : ndarray (H, W) bool
        Pixels whose footprint spans at least the scene's ``far_texels``.
    seen, edges : ndarray (H, W) bool
        Pixels where a surface is seen, and the silhouette pixels (:func:`_seen_errors`).
    """

    rgb: np.ndarray
    parallelogram: np.ndarray
    mask: np.ndarray
    far: np.ndarray
    seen: np.ndarray
    edges: np.ndarray


def _oiio_rows(scene, fp, modes, truths: _Truths, bs, images, workdir, progress):
    """OpenImageIO TextureSystem on the renderer's own footprints, shaded like the render."""
    truth_rgb, truth_par, mask, far = truths.rgb, truths.parallelogram, truths.mask, truths.far
    seen, edges = truths.seen, truths.edges
    megapixels = int(mask.sum()) / 1e6
    rows = []
    shade = render_image(white_scene(scene), POINT)[..., :3]  # one sample per pixel, as OIIO's rows
    for mode in modes:
        img = np.zeros(truth_par.shape)
        info_all = []
        t_total = 0.0
        for m, mat in enumerate(scene.materials):
            sel = fp.material == m
            if mat.image is None or not sel.any():
                continue
            sub = fp.select(sel)
            values, info = oiio_filter_footprints(mat.image.texture, sub.uv, sub.jacobian, workdir=workdir, mode=mode)
            values = np.asarray(values, dtype=np.float64) * mat.image.texture.integer_scale
            rgb = np.repeat(values[:, :1], 3, axis=1) if values.shape[1] < 3 else values[:, :3]
            img[sub.rows, sub.cols, :3] = rgb * shade[sub.rows, sub.cols]
            img[sub.rows, sub.cols, 3] = 1.0
            t_total += float(info["seconds"])
            info_all.append(info)
        label = f"oiio ({mode})"
        rows.append({"label": label, "method": "oiio", "options": {"mode": mode}, "kind": "oiio",
                     "times": [t_total], "seconds": t_total, "ms_per_mpx": t_total * 1e3 / megapixels,
                     "peak_mib": None, "info": info_all,
                     "vs_screen": _seen_errors(img, truth_rgb, scene.world_color, seen, far, edges),
                     "vs_parallelogram": _finite(image_errors(_rgb(img), _rgb(truth_par), mask, far))})
        images[label] = _crop(over_world(img, scene.world_color), bs.crop)
        progress.step(f"{bs.name}: {label}")
    return rows


# ---------------------------------------------------------------------------- Cycles
#: How Cycles is set up (blender_scripts/bench_cycles.py), quoted in the report.
CYCLES_SETUP = ("CPU, box pixel filter of width 1, no denoising, no adaptive sampling, fixed seed; image textures "
                "with Closest interpolation (parasat renders the bench with magnification=\"filter\": the box "
                "average of the piecewise-constant texture); EMISSION materials as an Emission shader; DIFFUSE "
                "materials as a Diffuse BSDF (Lambert) lit by the scene's lights (sun angle 0, point and spot "
                "radius 0, the same power, colour and spot cone), casting shadows, and by the world colour, with "
                "all bounces 0, because parasat simulates shadows and uniform world light but not indirect light; "
                "transparent film, composited over the world colour for "
                "the comparison, as parasat's images are")
#: RMSE levels (against the screen-space truth) of the equal-error speed-up table.
EQUAL_ERROR_LEVELS = (4e-3, 1e-3, 5e-4)


def run_cycles(config: BenchConfig, bs, scene_result: dict, scene_images: dict, progress: Progress, *,
               script: str, python: str, workdir: str) -> dict:
    """The Cycles series on scene *bs* against its screen-space truth, and the equal-error comparison."""
    # 8 parameters: the call signature the bench's callers use, kept as it is
    scene = bench_scene(bs.name, config.resolution)
    series = _cycles_series(scene, bs, config, progress, dict(script=script, python=python, workdir=workdir))
    truth_rgb, seen = scene_images["_truth"], scene_images["_seen"]
    far, edges = scene_images["_far"], scene_images["_edges"]
    world = scene.world_color
    megapixels = scene_result["pixels_covered"] / 1e6
    rows = []
    for i, n in enumerate(series["samples"]):
        times = [float(t) for t in series["times"][i]]
        img = series["images"][n]
        rows.append({"samples": int(n), "times": times, "seconds": float(np.median(times)),
                     "ms_per_mpx": float(np.median(times)) * 1e3 / megapixels,
                     "vs_screen": _seen_errors(img, truth_rgb, world, seen, far, edges)})
    top = series["images"][max(series["images"])]
    scene_images["cycles (%d spp)" % max(series["images"])] = _crop(over_world(top, world), bs.crop)
    cyc_err = [r["vs_screen"]["rmse"] for r in rows]
    cyc_samples = [r["samples"] for r in rows]
    cyc_seconds = [r["seconds"] for r in rows]
    parasat = [_equal_error_row(run["label"], run["seconds"], run["times"], run["vs_screen"], cyc_err, cyc_samples,
                                cyc_seconds) for run in scene_result["runs"] if run["kind"] == "parasat"]
    # supersampled msat: what a user gets by raising the resolution (render()'s default row)
    setting = default_setting(config)
    for factor in (config.supersample_factors if setting is not None else ()):
        t = time_runs(lambda sc: supersampled(sc, factor, setting), setup=lambda: fresh_scene(scene),
                      repeats=min(3, config.repeats))
        err = _seen_errors(t["result"], truth_rgb, world, seen, far, edges)
        parasat.append(_equal_error_row(f"{setting.label}, {factor}x{factor} supersampled", t["median"], t["times"],
                                        err, cyc_err, cyc_samples, cyc_seconds))
        progress.step(f"{bs.name}: supersampled {factor}x{factor}")
    residual = scene_result["truth"]["screen"]["residual"]["rmse"]
    levels = [equal_error_level(level, parasat, cyc_err, cyc_seconds, residual) for level in EQUAL_ERROR_LEVELS]
    return {"scene": bs.name, "resolution": list(config.resolution),
            "blender_version": series.get("blender_version"), "threads": series.get("threads"),
            "device": series.get("device"), "command": series.get("command"),
            "pixels_compared": int(seen.sum()), "series": rows, "parasat": parasat, "levels": levels}


def _cycles_series(scene, bs, config: BenchConfig, progress: Progress, runner: dict) -> dict:
    """:func:`~parasat.bench.cycles.render_cycles_series` of *scene* at the sample counts
    of *bs*: the short ones with ``cycles_repeats`` timed renders, the long ones with
    ``cycles_long_repeats``, merged into one series; *runner* holds the script, python
    and workdir keywords."""
    state = {"last": 0}

    def cb(done, total):
        progress.step(f"cycles {bs.name} {done}/{total}", n=max(0, done - state["last"]))
        state["last"] = done

    samples = config.cycles_samples_for(bs.name)
    short = [n for n in samples if n < config.cycles_long_samples]
    long_ = [n for n in samples if n >= config.cycles_long_samples]
    series = None
    for samples, repeats in ((short, config.cycles_repeats), (long_, config.cycles_long_repeats)):
        if not samples:
            continue
        state["last"] = 0
        part = render_cycles_series(scene, samples, settings=CyclesSettings(repeats=repeats), progress=cb, **runner)
        if series is None:
            series = part
        else:
            series["samples"] = list(series["samples"]) + list(part["samples"])
            series["times"] = list(series["times"]) + list(part["times"])
            series["images"].update(part["images"])
    return series


def default_setting(config: BenchConfig) -> Optional[Setting]:
    """The row of render()'s defaults (label :data:`~parasat.bench.suite.DEFAULT_LABEL`),
    or None when the run has none."""
    return next((st for st in config.settings if st.label == DEFAULT_LABEL), None)


def _equal_error_row(label, seconds, times, err, cyc_err, cyc_samples, cyc_seconds):
    by_samples = equal_error(cyc_err, cyc_samples, err["rmse"])
    by_seconds = equal_error(cyc_err, cyc_seconds, err["rmse"])
    speedup = by_seconds["cost"] / seconds if by_seconds["cost"] is not None else None
    return {"label": label, "seconds": seconds, "times": [float(t) for t in times], "vs_screen": err,
            "cycles_samples_equal_error": by_samples["cost"], "cycles_seconds_equal_error": by_seconds["cost"],
            "equal_error_status": by_seconds["status"], "speedup": speedup}


def equal_error_level(level: float, parasat_rows, cyc_err, cyc_seconds, truth_residual: float) -> dict:
    """The speed-up at one error *level*: the fastest parasat row whose RMSE against the
    screen-space truth is at most *level*, against the Cycles time at *level*
    (:func:`parasat.bench.metrics.equal_error`, log-log; beyond the last sample count
    extrapolated along the last segment, :func:`parasat.bench.metrics.extrapolate_cost`).

    Returns a dict: ``level``, ``parasat_label`` / ``parasat_seconds`` (None when no row
    reaches it), ``cycles_seconds``, ``cycles_status`` ("interpolated", "below-first",
    "extrapolated", "not-reached"), ``speedup`` (None unless both exist) and
    ``resolved`` (False when the level is under twice the truth's residual RMSE: the
    comparison there measures the truth, not the renderers).
    """
    ok = [r for r in parasat_rows if r["vs_screen"]["rmse"] is not None and r["vs_screen"]["rmse"] <= level]
    best = min(ok, key=lambda r: r["seconds"]) if ok else None
    cyc = equal_error(cyc_err, cyc_seconds, level)
    if cyc["status"] == "not-reached":
        cyc = extrapolate_cost(cyc_err, cyc_seconds, level)
    speedup = cyc["cost"] / best["seconds"] if best is not None and cyc["cost"] is not None else None
    return {"level": level, "parasat_label": best["label"] if best else None,
            "parasat_seconds": best["seconds"] if best else None,
            "parasat_rmse": best["vs_screen"]["rmse"] if best else None,
            "cycles_seconds": cyc["cost"], "cycles_status": cyc["status"], "speedup": speedup,
            "resolved": bool(truth_residual is not None and level >= 2.0 * truth_residual)}


# ---------------------------------------------------------------------------- all
def cycles_renders(config: BenchConfig, scene: Optional[str] = None) -> int:
    """Cycles renders of the series on *scene* (None: without a per-scene cap), timed ones
    plus one warm-up per subprocess."""
    samples = config.cycles_samples if scene is None else config.cycles_samples_for(scene)
    short = [n for n in samples if n < config.cycles_long_samples]
    long_ = [n for n in samples if n >= config.cycles_long_samples]
    return (len(short) * config.cycles_repeats + (1 if short else 0)
            + len(long_) * config.cycles_long_repeats + (1 if long_ else 0))


def cycles_benched(config: BenchConfig) -> list:
    """The bench scenes of this run that Cycles renders (``config.cycles_scenes`` with a
    sample count left under their cap, in scene order)."""
    names = tuple(config.cycles_scenes or ())
    return [bs for bs in config.scenes if bs.name in names and config.cycles_samples_for(bs.name)]


def count_steps(config: BenchConfig, oiio_modes, cycles: bool, scaling: bool) -> int:
    """Progress steps of a run (for the bar's total)."""
    n = len(config.scenes) * (2 + len(config.settings) + 1 + len(oiio_modes) + 1)
    if cycles:
        supersampled_steps = len(config.supersample_factors) if default_setting(config) is not None else 0
        n += sum(cycles_renders(config, bs.name) + supersampled_steps for bs in cycles_benched(config))
    if scaling:
        n += 2 * len(config.pixel_sizes) + len(config.texture_sizes) + len(config.sub_values)
        n += len(FOOTPRINT_SWEEP_METHODS) * len(config.footprint_sizes)
    return n


def _cycles_skip_reason(config: BenchConfig, use_cycles: bool, cycles_script, python: str):
    """Why the Cycles section cannot run, or None when it can."""
    if not use_cycles:
        return "switched off (--no-cycles)"
    if not cycles_benched(config):
        return "no Cycles scene among the scenes of this run"
    if not cycles_script or not os.path.isfile(cycles_script):
        return f"Cycles runner script not found ({cycles_script!r}); pass --cycles-script"
    ok, info = cycles_python_available(python)
    return None if ok else f"no bpy in {python}: {info}"


@dataclasses.dataclass(frozen=True)
class BenchSections:
    """Which optional sections :func:`run_bench` runs.

    Attributes
    ----------
    cycles, oiio, scaling : bool
        Run the Cycles, OpenImageIO and scaling sections (False switches one off; a
        section that cannot run is skipped with the reason recorded either way).
    """

    cycles: bool = True
    oiio: bool = True
    scaling: bool = True


def run_bench(config: BenchConfig, *, cycles_script: Optional[str] = None, cycles_python: Optional[str] = None,
              sections: Optional[BenchSections] = None, progress: bool = True,
              log: Callable[[str], None] = lambda msg: print(msg, file=sys.stderr), argv=None) -> tuple:
    """Run the whole benchmark; returns ``(results, images)``.

    Parameters
    ----------
    config : BenchConfig
    cycles_script : path of ``blender_scripts/bench_cycles.py`` (Cycles is skipped, with
        the reason recorded, when None, missing, or its Python has no ``bpy``).
    cycles_python : the Python with ``bpy`` (or a ``blender`` binary); default this interpreter.
    sections : BenchSections or None, switch sections off (None: all on).
    progress : show a progress bar on stderr.
    log : where one-line notes (skipped sections) go.

    Returns
    -------
    results : dict, JSON-ready (see the module docstring).
    images : dict, per scene label -> crop arrays (for the plots).
    """
    sections = sections or BenchSections()
    use_cycles, use_oiio, use_scaling = sections.cycles, sections.oiio, sections.scaling
    started = time.time()
    python = cycles_python or sys.executable
    cycles_reason = _cycles_skip_reason(config, use_cycles, cycles_script, python)
    oiio_version, oiio_modes, oiio_reason = _oiio_availability(config, use_oiio)
    for reason, what in ((cycles_reason, "Cycles"), (oiio_reason, "OpenImageIO")):
        if reason:
            log(f"parasat bench: {what} skipped: {reason}")
    bar = Progress(count_steps(config, oiio_modes, cycles_reason is None, use_scaling), enabled=progress)
    results = {"schema": SCHEMA, "command": list(argv) if argv is not None else None,
               "started": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime(started)),
               "machine": machine_info(), "config": config.to_dict(), "scenes": []}
    images: Dict[str, dict] = {}
    warm_up(config)
    try:
        with tempfile.TemporaryDirectory(prefix="parasat-bench-") as workdir:
            for bs in config.scenes:
                res, imgs = run_scene(bs, config, bar, workdir, oiio_modes)
                if res.get("oiio_error"):
                    log(f"parasat bench: OpenImageIO failed on {bs.name}: {res['oiio_error']}")
                results["scenes"].append(res)
                images[bs.name] = imgs
            results["oiio"] = {"available": bool(oiio_version), "version": oiio_version, "reason": oiio_reason,
                               "modes": list(oiio_modes)}
            if cycles_reason is None:
                runner = dict(script=cycles_script, python=python, workdir=workdir)
                results["cycles"] = _cycles_section(config, results["scenes"], images, bar, runner, log)
            else:
                results["cycles"] = {"available": False, "reason": cycles_reason}
            results["scaling"] = run_scaling(config, bar) if use_scaling else None
    finally:
        bar.close()
    for imgs in images.values():  # full images were only needed for the Cycles section
        _drop_private(imgs)
    results["finished"] = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())
    results["seconds"] = time.time() - started
    return results, images


def _oiio_availability(config: BenchConfig, use_oiio: bool) -> tuple:
    """``(version, modes, reason)`` of the OpenImageIO section: the installed version
    (None when switched off or missing), the lookup modes to run, and why it is skipped."""
    version = oiio_mod.oiio_version() if use_oiio else None
    modes = tuple(config.oiio_modes) if version else ()
    reason = None if version else ("switched off (--no-oiio)" if not use_oiio else
                                   "OpenImageIO not importable (pip install openimageio)")
    return version, modes, reason


def _drop_private(images: dict) -> None:
    """Remove the entries whose key starts with ``_`` from *images*, in place."""
    for key in [k for k in images if k.startswith("_")]:
        images.pop(key)


def _cycles_section(config: BenchConfig, scene_results: list, images: dict, bar: Progress, runner: dict,
                    log: Callable[[str], None]) -> dict:
    """The ``"cycles"`` entry of the results: :func:`run_cycles` on every Cycles scene
    (*runner*: its script, python and workdir keywords), or, if a Cycles run fails, why
    (logged; the rest of the bench stands on its own)."""
    try:
        per_scene = []
        for bs in cycles_benched(config):
            sr = next(r for r in scene_results if r["name"] == bs.name)
            per_scene.append(run_cycles(config, bs, sr, images[bs.name], bar, **runner))
        first = per_scene[0]
        return {"available": True, "blender_version": first["blender_version"], "threads": first["threads"],
                "device": first["device"], "setup": CYCLES_SETUP, "scenes": per_scene}
    except CyclesError as exc:
        log(f"parasat bench: Cycles failed, section skipped: {exc}")
        return {"available": False, "reason": f"the Cycles run failed: {exc}"}


def warm_up(config: BenchConfig) -> None:
    """Render a 16 x 16 checker once with every setting (untimed): imports every filter
    module and exercises numpy's first-call paths before anything is timed."""
    tiny = bench_scene("checker-plane", (16, 16))
    for setting in list(config.settings) + [EXACT]:
        render_image(fresh_scene(tiny), setting)


def run_scaling(config: BenchConfig, bar: Progress) -> dict:
    """The four sweeps of :mod:`parasat.bench.scaling`."""
    # the filter's cost against pixel count: msat's default rule on the per-pixel path, as sat
    default = next((s for s in config.settings if s.label.endswith(DEFAULT_RULE_TAG)), per_pixel("msat", "msat"))

    def checker_at(size):
        return bench_scene("checker-plane", (size, size))

    def render_scene(scene, method, options):
        return render_image(scene, Setting(method, method, options))

    def tick(what):
        return lambda: bar.step(what)

    series = [("sat", "sat", dict(PER_PIXEL)), (default.label, "msat", dict(default.options))]
    out = {"pixels": sweep_pixels(config.pixel_sizes, checker_at, render_scene, series,
                                          config.sweep_repeats, tick("scaling: pixels"))}
    out["texture_size"] = sweep_texture_size(config.texture_sizes, config.sweep_footprints,
                                                     config.sweep_repeats, tick("scaling: texture size"))
    out["sub"] = sweep_sub(config.sub_values, config.sweep_footprints, config.sweep_repeats,
                                   tick=tick("scaling: Sub"))
    out["footprint_size"] = sweep_footprint_size(config.footprint_sizes, config.sweep_footprints,
                                                         config.sweep_repeats, tick=tick("scaling: footprint"))
    return out
