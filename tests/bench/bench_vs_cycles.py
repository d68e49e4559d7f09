"""parasat against Cycles with more samples, side by side in one run (pip ``bpy`` 4.5, in-process).

Run::

    .venv/bin/python tests/bench/bench_vs_cycles.py [--scene checker|wood] [--res W H]
        [--samples 1 4 16 64 256 1024] [--ref-samples 16384] [--point-super S] [--shifts K]
        [--quad-super Q] [--far-texels T] [--repeats R] [--quick] [--json PATH]

The claim under test: *a user whose alternative is Cycles with more samples gets the same
error from parasat several times faster.* Everything is measured in this one process, on
this machine, at the same resolution, on the same texture:

* **Scene.** ``checker`` (default): the demo scene of ``blender_scripts/make_demo_scene.py``
  (the paper's figure 4: a black/white checkerboard plane receding to the horizon; a
  128-texel image with 16 texels per square, repeat), built in ``bpy`` with that script's
  builder. ``wood``: the core's ``wood-cylinder`` geometry, camera and procedural wood
  texture (a curved surface, float texture) copied into ``bpy``. Both use an Emission
  shader fed by an Image Texture node with *Closest* interpolation, a black world and film
  transparent (alpha = coverage). Default 160 x 120 pixels.
* **Estimand.** With a box pixel filter of width 1, a pixel converges to the average over
  the pixel square of the (piecewise-constant) texture seen through the camera.
* **Cycles** (CPU, threads AUTO = all cores): box filter width 1, no denoising, no adaptive
  sampling, no bounces, Standard view transform, seed 0, default sampling pattern; each
  render is timed around ``bpy.ops.render.render()`` (scene sync + render, as a user sees
  it; the float EXR readback is not timed), after one untimed 1-sample warm-up render.
* **Reference.** Cycles at ``--ref-samples`` in two independent halves A, B (seeds 1 and 2);
  reference = their mean. Its own noise variance, ``mean((A - B)^2) / 4``, is subtracted
  from every squared RMSE (the RMSE columns are errors against the converged image; raw
  figures are in ``--json``). The halves also give Cycles at half the reference samples
  free of reference noise, ``RMSE = sqrt(mean((A - B)^2) / 2)``: the last point of the
  Cycles curve.
* **Cross-checks** of the reference, parasat side (no Cycles code), on the exported scene:
  (1) ``point`` sampling at ``--point-super`` x the resolution (an S x S lattice of
  sub-pixel samples per pixel), box-downsampled, for ``--shifts`` random lattice offsets
  (lens shift): unbiased for the estimand, its standard error from the spread of the
  shifts, so its distance to the Cycles reference should match the two noises; (2) ``exact``
  with ``jacobian="quad"`` at ``--quad-super`` x the resolution, box-downsampled:
  deterministic, with the texture-space weighting confined to sub-pixels, so its distance
  to the Cycles reference shrinks as the sub-pixels do (measured 160 x 120 checker, 8192
  reference samples: 8.2e-3, 3.1e-3, 1.1e-3, 4.2e-4 for 1, 2, 4, 8 sub-pixels per side).
* **parasat** (one process, numpy single-threaded: the BLAS/OpenMP thread variables are set
  to 1 unless already set): the scene exported by the add-on (``addon.extract.build_scene``),
  rendered with ``parasat.render.render`` for point, bilinear, mipmap, ewa, sat, msat at
  several (I, J) (k = 0.5) including the default, exact, and exact with ``jacobian="quad"``;
  plus msat rendered at 2x / 4x the resolution and box-downsampled ("supersampled": what a
  user gets by raising the resolution; not an add-on option). Each is timed from the
  extraction (so every run builds its own tables) to the finished image.
* **Timing.** All timed renders run in ``--repeats`` rounds (default 3; each round every
  Cycles sample count, then every parasat setting) and the fastest round is kept per
  setting, for both renderers alike; renders of 10 s or more are timed once. CPU seconds (process time, all threads) are
  listed next to wall seconds.
* **Metrics** over the pixels fully covered in Cycles, both cross-checks and every parasat
  render (parasat does not anti-alias silhouettes): RMSE over the RGB values and max abs
  error; the *far* region is the pixels whose footprint's longer side spans at least
  ``--far-texels`` texels (default 16: one checker square), where point sampling aliases.
* **Equal error.** For each parasat row the Cycles error-vs-samples and error-vs-seconds
  curves are interpolated on log-log axes at parasat's RMSE (``~``: extrapolated beyond
  the last point; ``<1``: parasat's error is above Cycles at 1 sample); speed-up = Cycles
  seconds at equal RMSE / parasat seconds.

What each side computes: Cycles estimates the screen-space box average (uniform over the
pixel square) by Monte Carlo, so its error is noise that falls with samples. parasat
averages the texture uniformly over the *linearised* footprint (the parallelogram of the
Jacobian at the pixel centre; ``quad``: the exact preimage quad, still uniform in texture
space rather than screen space), so under perspective it carries a bias floor that more
subdivisions do not remove (``exact`` shows it); sat/msat/mipmap/ewa add their own
approximation error on top.

The bench is not part of ``make test``; ``make bench`` runs it (``BENCH_CYCLES_ARGS`` passes
options). ``--quick`` is a smoke run (48 x 36, few sample counts and rows), not a
measurement. The table is printed to stdout (markdown), progress to stderr.
"""
from __future__ import annotations

import argparse
import contextlib
import dataclasses
import json
import math
import os
import shlex
import sys
import tempfile
import time

# parasat is measured single-threaded: keep numpy's BLAS/OpenMP pools to one thread (set before numpy
# loads; Cycles has its own thread pool and still uses every core). Explicit settings are respected.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np  # noqa: E402

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
for _p in (REPO, os.path.join(REPO, "blender_scripts"), os.path.join(REPO, "tests", "addon")):
    if _p not in sys.path:
        sys.path.insert(0, _p)

try:
    import bpy
except ImportError as exc:  # pragma: no cover
    sys.exit(f"bench_vs_cycles: cannot import bpy ({exc}); run `make bench` (it installs pip bpy 4.5) "
             f"or use the project's .venv/bin/python")

from addon_helpers import emission_material, setup_cycles_box_filter  # noqa: E402  (tests/addon)

ADDON_MODULE = "addon"
DEFAULT_SAMPLES = (1, 4, 16, 64, 256, 1024)
#: (label, method, render options) of the parasat rows.
PARASAT_RUNS = (
    ("point", "point", {}, 1),
    ("bilinear", "bilinear", {}, 1),
    ("mipmap", "mipmap", {}, 1),
    ("ewa", "ewa", {}, 1),
    ("sat", "sat", {}, 1),
    ("msat (2,2)", "msat", {"subdivisions": (2, 2), "k": 0.5}, 1),
    ("msat (4,2)", "msat", {"subdivisions": (4, 2), "k": 0.5}, 1),
    ("msat (8,4)", "msat", {"subdivisions": (8, 4), "k": 0.5}, 1),
    ("msat (16,8) default", "msat", {}, 1),
    ("msat (32,16)", "msat", {"subdivisions": (32, 16), "k": 0.5}, 1),
    ("exact", "exact", {}, 1),
    ("exact, quad", "exact", {"jacobian": "quad"}, 1),
    ("msat (4,2), 2x2 supersampled", "msat", {"subdivisions": (4, 2), "k": 0.5}, 2),
    ("msat (16,8), 2x2 supersampled", "msat", {}, 2),
    ("msat (16,8), 4x4 supersampled", "msat", {}, 4),
)
QUICK_RUNS = ("point", "sat", "msat (4,2)", "msat (16,8) default", "exact", "exact, quad",
              "msat (16,8), 2x2 supersampled")


# ------------------------------------------------------------------ scenes in bpy
def build_checker(resolution):
    """The demo scene of ``make_demo_scene.py`` (Emission, Closest checker); returns the plane object."""
    from make_demo_scene import build_demo_scene

    _scene, plane, _camera = build_demo_scene(resolution, pack=False)
    return plane


def build_from_core(core_scene, resolution):
    """Copy a core scene's first mesh, its texture and the camera into an empty ``bpy`` file.

    The mesh keeps its triangles and per-corner UVs; the material becomes Emission with a
    Closest Image Texture (float image, linear); the world is black. Returns the object.
    """
    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    scene.render.resolution_x, scene.render.resolution_y = int(resolution[0]), int(resolution[1])
    scene.render.resolution_percentage = 100
    world = bpy.data.worlds.new("black")
    world.use_nodes = True
    bg = world.node_tree.nodes.get("Background")
    if bg is not None:
        bg.inputs["Color"].default_value = (0.0, 0.0, 0.0, 1.0)
    world.color = (0.0, 0.0, 0.0)
    scene.world = world

    src = core_scene.meshes[0]
    tex = core_scene.materials[int(src.material_index[0])].image.texture
    px = np.asarray(tex.pixels, dtype=np.float64)
    if px.ndim == 2:
        px = px[:, :, None]
    rgba = np.ones(px.shape[:2] + (4,), dtype=np.float32)
    rgba[..., :3] = px[..., :3] if px.shape[2] >= 3 else px[..., :1]
    image = bpy.data.images.new("bench_texture", px.shape[1], px.shape[0], alpha=True, float_buffer=True)
    image.pixels.foreach_set(rgba.reshape(-1))
    image.update()

    mesh = bpy.data.meshes.new(src.name)
    mesh.from_pydata([tuple(p) for p in np.asarray(src.positions, dtype=np.float64)], [],
                     [tuple(int(i) for i in t) for t in np.asarray(src.triangles)])
    mesh.update()
    uv = mesh.uv_layers.new(name="UVMap")
    # from_pydata keeps the polygon order and each polygon's corner order: loop 3 t + c is corner c of triangle t.
    uv.data.foreach_set("uv", np.asarray(src.uvs, dtype=np.float32).reshape(-1))
    mesh.materials.append(emission_material("bench_emission", image, interpolation="Closest", extension="REPEAT"))
    obj = bpy.data.objects.new(src.name, mesh)
    scene.collection.objects.link(obj)

    cc = core_scene.camera
    cam_data = bpy.data.cameras.new("Camera")
    cam_data.type = cc.type
    cam_data.lens = cc.lens
    cam_data.sensor_width, cam_data.sensor_height = cc.sensor_width, cc.sensor_height
    cam_data.sensor_fit = cc.sensor_fit
    cam_data.shift_x, cam_data.shift_y = cc.shift_x, cc.shift_y
    cam_data.clip_start, cam_data.clip_end = cc.clip_start, cc.clip_end
    cam = bpy.data.objects.new("Camera", cam_data)
    scene.collection.objects.link(cam)
    from mathutils import Matrix

    cam.matrix_world = Matrix([list(r) for r in np.asarray(cc.matrix_world, dtype=np.float64)])
    scene.camera = cam
    bpy.context.view_layer.objects.active = obj
    return obj


def build_scene(name, resolution):
    """Build scene *name* ("checker" or "wood") in the current bpy file; return the mesh object."""
    if name == "checker":
        obj = build_checker(resolution)
    elif name == "wood":
        from parasat.scenes import builtin

        obj = build_from_core(builtin("wood-cylinder", resolution), resolution)
    else:
        raise ValueError(f"unknown scene {name!r}; expected checker or wood")
    bpy.context.view_layer.objects.active = obj
    bpy.context.scene.render.film_transparent = True
    return obj


# ------------------------------------------------------------------ Cycles
def setup_cycles(scene):
    """Cycles settings that compute the box-filtered pixel average (see the module docstring):
    the Cycles agreement test's settings, plus a fixed seed pattern and all threads."""
    setup_cycles_box_filter(scene)
    scene.cycles.use_animated_seed = False
    scene.render.threads_mode = "AUTO"


@contextlib.contextmanager
def _quiet_stdout():
    """Send file descriptor 1 to /dev/null for the duration (the table goes to stdout)."""
    sys.stdout.flush()
    saved = os.dup(1)
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 1)
        yield
    finally:
        os.dup2(saved, 1)
        os.close(saved)
        os.close(devnull)


def render_cycles(scene, samples, seed, tmpdir):
    """One Cycles render.

    Returns
    -------
    (rgba, wall, cpu)
        rgba float64 (H, W, 4), row 0 bottom, linear (float EXR readback, not timed);
        wall seconds of ``bpy.ops.render.render()`` (scene sync + render); process CPU
        seconds over the same interval (all Cycles threads).
    """
    scene.cycles.samples = int(samples)
    scene.cycles.seed = int(seed)
    with _quiet_stdout():  # Cycles prints a progress line per tile to the C stdout
        c0, t0 = time.process_time(), time.perf_counter()
        bpy.ops.render.render(write_still=False)
        seconds, cpu = time.perf_counter() - t0, time.process_time() - c0
    path = os.path.join(tmpdir, f"cycles_{samples}_{seed}.exr")
    bpy.data.images["Render Result"].save_render(path, scene=scene)
    img = bpy.data.images.load(path)
    w, h = img.size
    px = np.empty(w * h * 4, dtype=np.float32)
    img.pixels.foreach_get(px)
    bpy.data.images.remove(img)
    os.remove(path)
    return px.reshape(h, w, 4).astype(np.float64), seconds, cpu


# ------------------------------------------------------------------ parasat
def extract_scene(obj):
    """The core scene the add-on exports for *obj* (its extraction code, unchanged)."""
    from addon import extract

    return extract.build_scene(bpy.context, bpy.context.scene.parasat, obj=obj).scene


def timed_parasat(obj, method, options, factor=1):
    """Extraction + ``parasat.render.render``, timed.

    Parameters
    ----------
    obj : bpy object to render.
    method : str, parasat filter method.
    options : dict, keyword arguments of :func:`parasat.render.render`.
    factor : int
        Supersampling: render at ``factor`` x the resolution and box-downsample (1 = none).

    Returns
    -------
    (rgba float64 (H, W, 4), wall seconds, process CPU seconds, render seconds)
    """
    from parasat.render import render

    c0, t0 = time.process_time(), time.perf_counter()
    core = extract_scene(obj)
    cam = core.camera
    w, h = cam.resolution_x, cam.resolution_y
    if factor > 1:
        core = dataclasses.replace(core, camera=dataclasses.replace(cam, resolution_x=w * factor,
                                                                    resolution_y=h * factor))
    result = render(core, method, **options)
    img = result.image.astype(np.float64)
    if factor > 1:
        img = img.reshape(h, factor, w, factor, 4).mean(axis=(1, 3))
    seconds, cpu = time.perf_counter() - t0, time.process_time() - c0
    return img, seconds, cpu, result.seconds


def footprint_texels(core_scene):
    """Longer side of each pixel's footprint parallelogram in texels, (H, W); 0 where uncovered.

    Uses the renderer's own rasteriser and analytic Jacobian (``parasat.raster``).
    """
    from parasat.plan import make_plan
    from parasat.raster import bin_triangles, make_tiles, rasterize_tile, surface_samples

    cam = core_scene.camera
    w, h = cam.resolution_x, cam.resolution_y
    tile_size = 64
    plan = make_plan(core_scene, "point", tile_size=tile_size)
    geom = plan.geometry
    tex = core_scene.materials[0].image.texture
    scale = np.array([tex.width, tex.height], dtype=np.float64)[None, :, None]
    out = np.zeros((h, w))
    bins = bin_triangles(geom, tile_size)
    for tile in make_tiles(w, h, tile_size):
        tris = bins[tile.index]
        if not tris.size:
            continue
        tri_map, _ = rasterize_tile(geom, tile, tris)
        jj, ii = np.nonzero(tri_map >= 0)
        if not jj.size:
            continue
        smp = surface_samples(geom, tri_map[jj, ii], tile.x0 + ii + 0.5, tile.y0 + jj + 0.5)
        jt = smp.jacobian * scale
        out[tile.y0 + jj, tile.x0 + ii] = np.maximum(np.linalg.norm(jt[:, :, 0], axis=1),
                                                     np.linalg.norm(jt[:, :, 1], axis=1))
    return out


def supersampled_point(core_scene, factor, shifts, seed):
    """Independent reference: point sampling at ``factor`` x resolution, box-downsampled.

    Each of the ``shifts`` renders moves the whole sub-pixel lattice by one random offset,
    uniform over a sub-pixel (via lens shift), so every render is an unbiased estimate of
    the pixel-square average; returns ``(mean rgba (H, W, 4), standard error (H, W, 4),
    wall seconds)``.
    """
    from parasat.camera import project_points
    from parasat.render import render

    cam = core_scene.camera
    w, h = cam.resolution_x, cam.resolution_y
    hi = dataclasses.replace(cam, resolution_x=w * factor, resolution_y=h * factor)
    unit = 1.0 / max(hi.resolution_x * hi.pixel_aspect_x, hi.resolution_y * hi.pixel_aspect_y)
    rng = np.random.default_rng(seed)
    probe = np.asarray(cam.matrix_world, dtype=np.float64)[:3, 3] + 10.0 * (
        -np.asarray(cam.matrix_world, dtype=np.float64)[:3, 2])
    base = project_points(hi, probe[None, :])[0, :2]
    estimates = []
    t0 = time.perf_counter()
    for _ in range(shifts):
        off = rng.uniform(-0.5, 0.5, size=2)  # in high-resolution pixels
        shifted = dataclasses.replace(hi, shift_x=hi.shift_x + off[0] * unit, shift_y=hi.shift_y + off[1] * unit)
        moved = project_points(shifted, probe[None, :])[0, :2] - base
        if not np.allclose(np.abs(moved), np.abs(off), atol=1e-6):
            raise RuntimeError(f"lens shift moved the image by {moved} pixels, expected +-{off}: the shift "
                               f"convention assumed by this bench is wrong")
        img = render(dataclasses.replace(core_scene, camera=shifted), "point").image.astype(np.float64)
        estimates.append(img.reshape(h, factor, w, factor, 4).mean(axis=(1, 3)))
    seconds = time.perf_counter() - t0
    est = np.stack(estimates)
    stderr = est.std(axis=0, ddof=1) / math.sqrt(shifts) if shifts > 1 else np.full(est.shape[1:], np.nan)
    return est.mean(axis=0), stderr, seconds


# ------------------------------------------------------------------ metrics
def errors(img, ref, mask):
    """``(mean squared error, max abs error)`` over the RGB values of the pixels in *mask*."""
    d = (img[..., :3] - ref[..., :3])[mask]
    if d.size == 0:
        return float("nan"), float("nan")
    return float(np.mean(d * d)), float(np.max(np.abs(d)))


def corrected_rmse(mse, noise_var):
    """RMSE against the converged image: sqrt(max(MSE - reference noise variance, 0))."""
    return math.sqrt(max(mse - noise_var, 0.0))


def equal_error(curve, target):
    """Cycles samples and seconds at RMSE *target*, log-log interpolation of *curve*.

    Parameters
    ----------
    curve : list of (samples, seconds, rmse), sorted by samples.
    target : float, RMSE to match.

    Returns
    -------
    (samples, seconds, flag)
        flag ``""`` inside the measured range, ``"~"`` extrapolated beyond the last point,
        ``"<1"`` when *target* is above the 1-sample error (samples/seconds of 1 sample).
    """
    pts = [(n, t, e) for n, t, e in curve if e > 0 and t > 0]
    if target <= 0 or len(pts) < 2:
        return float("nan"), float("nan"), "n/a"
    if target >= pts[0][2]:
        return pts[0][0], pts[0][1], "<1"
    for (n0, t0, e0), (n1, t1, e1) in zip(pts, pts[1:]):
        if e0 >= target >= e1 and e0 > e1:
            f = (math.log(e0) - math.log(target)) / (math.log(e0) - math.log(e1))
            return (math.exp(math.log(n0) + f * (math.log(n1) - math.log(n0))),
                    math.exp(math.log(t0) + f * (math.log(t1) - math.log(t0))), "")
    (n0, t0, e0), (n1, t1, e1) = pts[-2], pts[-1]
    if not e0 > e1:
        return float("nan"), float("nan"), "n/a"
    f = (math.log(e0) - math.log(target)) / (math.log(e0) - math.log(e1))
    return (math.exp(math.log(n0) + f * (math.log(n1) - math.log(n0))),
            math.exp(math.log(t0) + f * (math.log(t1) - math.log(t0))), "~")


def _fmt_e(x):
    return "n/a" if x is None or not math.isfinite(x) else f"{x:.2e}"


def _fmt_n(n, flag):
    if not math.isfinite(n):
        return "n/a"
    if flag == "<1":
        return "<1"
    return f"{flag}{n:.0f}" if n >= 10 else f"{flag}{n:.1f}"


def _fmt_speed(cyc_t, flag, t):
    if not math.isfinite(cyc_t):
        return "n/a"
    s = cyc_t / t
    if flag == "<1":
        return f"<{s:.2g}"
    return f"{flag}{s:.2g}" if s < 10 else f"{flag}{s:.0f}"


# ------------------------------------------------------------------ main
def parse_args(argv):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--scene", choices=("checker", "wood"), default="checker")
    p.add_argument("--res", nargs=2, type=int, metavar=("W", "H"), default=None,
                   help="resolution (default 160 120; 48 36 with --quick)")
    p.add_argument("--samples", nargs="+", type=int, default=None,
                   help=f"Cycles sample counts measured (default {' '.join(map(str, DEFAULT_SAMPLES))})")
    p.add_argument("--ref-samples", type=int, default=None,
                   help="Cycles samples of the reference, rendered as two halves (default 16384; 1024 quick)")
    p.add_argument("--point-super", type=int, default=None,
                   help="sub-pixel grid of cross-check 1, point sampling (default 16; 4 quick)")
    p.add_argument("--shifts", type=int, default=None,
                   help="random lattice shifts of cross-check 1 (default 4; 2 quick)")
    p.add_argument("--quad-super", type=int, default=None,
                   help="sub-pixel grid of cross-check 2, exact quad (default 8; 2 quick)")
    p.add_argument("--repeats", type=int, default=3,
                   help="timing rounds, fastest kept per setting (default 3)")
    p.add_argument("--far-texels", type=float, default=16.0,
                   help="far region: footprint longer side >= this many texels (default 16 = one checker square)")
    p.add_argument("--seed", type=int, default=0, help="seed of the cross-check's lattice shifts")
    p.add_argument("--quick", action="store_true", help="smoke run: tiny image, few samples, few parasat rows")
    p.add_argument("--json", metavar="PATH", help="also write all figures to this JSON file")
    a = p.parse_args(argv)
    q = a.quick
    a.res = tuple(a.res) if a.res else ((48, 36) if q else (160, 120))
    a.samples = sorted(set(a.samples)) if a.samples else ([1, 4, 16, 64] if q else list(DEFAULT_SAMPLES))
    a.ref_samples = a.ref_samples or (1024 if q else 16384)
    a.point_super = a.point_super or (4 if q else 16)
    a.quad_super = a.quad_super or (2 if q else 8)
    a.shifts = a.shifts or (2 if q else 4)
    if min(a.res) < 1 or min(a.samples) < 1 or a.ref_samples < 2 or min(a.point_super, a.quad_super, a.shifts, a.repeats) < 1:
        p.error("--res, --samples, --point-super, --quad-super, --shifts and --repeats must be >= 1 "
                "and --ref-samples >= 2")
    if a.ref_samples <= max(a.samples):
        p.error(f"--ref-samples ({a.ref_samples}) must exceed the largest --samples ({max(a.samples)})")
    return a


def enable_addon():
    import addon_utils

    for entry in list(bpy.context.preferences.addons):
        if entry.module.split(".")[-1] == "parasat_addon":
            addon_utils.disable(entry.module, default_set=False)
    errs = []
    mod = addon_utils.enable(ADDON_MODULE, default_set=False, handle_error=errs.append)
    if mod is None or errs:
        raise RuntimeError(f"cannot enable the parasat add-on from {os.path.join(REPO, 'addon')}: {errs}")
    return mod


def _region_errors(img, ref, regions, noise):
    out = {}
    for k, m in regions.items():
        mse, mx = errors(img, ref, m)
        out[f"rmse_{k}"], out[f"raw_rmse_{k}"], out[f"max_{k}"] = corrected_rmse(mse, noise[k]), math.sqrt(mse), mx
    return out


def run(args, log):
    """Render everything and compute the figures; returns a JSON-able dict."""
    import platform

    obj = build_scene(args.scene, args.res)  # resets the file (read_factory_settings disables add-ons)
    enable_addon()
    scene = bpy.context.scene
    setup_cycles(scene)
    res = {"args": dict(vars(args)), "cycles": [], "parasat": []}
    res["machine"] = {"cpus": os.cpu_count(), "platform": platform.platform(), "bpy": bpy.app.version_string,
                      "cycles_threads": scene.render.threads, "loadavg_start": os.getloadavg()}

    with tempfile.TemporaryDirectory(prefix="parasat_bench_") as tmp:
        render_cycles(scene, 1, 0, tmp)  # warm-up (kernel and scene initialisation), not timed
        log(f"reference: Cycles {args.ref_samples} samples as two halves ...")
        half = args.ref_samples // 2
        ref_a, t_a, c_a = render_cycles(scene, half, 1, tmp)
        ref_b, t_b, c_b = render_cycles(scene, args.ref_samples - half, 2, tmp)
        ref = 0.5 * (ref_a + ref_b)
        log(f"  {t_a + t_b:.1f} s")
        # Timed renders in rounds (every Cycles sample count, then every parasat setting, per round), the
        # fastest round kept per setting: a burst of other load on the machine hits both renderers alike.
        runs = [r for r in PARASAT_RUNS if not args.quick or r[0] in QUICK_RUNS]
        jobs = [("Cycles", f"{n:5d} samples", (lambda n=n: render_cycles(scene, n, 0, tmp))) for n in args.samples]
        jobs += [("parasat", label, (lambda m=method, o=options, f=factor: timed_parasat(obj, m, o, f)[:3]))
                 for label, method, options, factor in runs]
        best = [None] * len(jobs)
        for round_ in range(max(args.repeats, 1)):
            for i, (who, label, fn) in enumerate(jobs):
                if best[i] is not None and best[i][1] >= 10.0:
                    continue  # long renders are timed once
                got = fn()
                if best[i] is None or got[1] < best[i][1]:
                    best[i] = got
            log(f"round {round_ + 1}: " + ", ".join(f"{who} {label.strip()} {b[1]:.3f} s"
                                                   for (who, label, _), b in zip(jobs, best)))
        cycles = [(n, t, cpu, img) for n, (img, t, cpu) in zip(args.samples, best[:len(args.samples)])]
        ours = [(label, t, cpu, img) for (label, _, _, _), (img, t, cpu) in zip(runs, best[len(args.samples):])]

    core = extract_scene(obj)
    fp = footprint_texels(core)
    log(f"cross-check 1: parasat point at {args.point_super}x{args.point_super} sub-pixels x {args.shifts} "
        f"shifts ...")
    pref, pref_se, t_p = supersampled_point(core, args.point_super, args.shifts, args.seed)
    log(f"  {t_p:.1f} s")
    log(f"cross-check 2: parasat exact quad at {args.quad_super}x{args.quad_super} sub-pixels ...")
    qref, t_q, _, _ = timed_parasat(obj, "exact", {"jacobian": "quad"}, args.quad_super)
    log(f"  {t_q:.1f} s")

    full = (ref[..., 3] >= 1.0 - 1e-6) & (pref[..., 3] >= 1.0 - 1e-6) & (qref[..., 3] >= 1.0 - 1e-6)
    for _, _, _, img in ours:
        full &= img[..., 3] >= 1.0 - 1e-6
    far = full & (fp >= args.far_texels)
    regions = {"all": full, "far": far}
    if not far.any():
        log(f"warning: no pixel has a footprint of {args.far_texels:g} texels or more: far figures are n/a")
    # Reference noise variance per region: var((A + B) / 2) = E[(A - B)^2] / 4, mean over RGB values.
    d_ab = ref_a[..., :3] - ref_b[..., :3]
    noise = {k: float(np.mean(d_ab[m] ** 2) / 4.0) if m.any() else float("nan") for k, m in regions.items()}
    half_rmse = {k: math.sqrt(4.0 * v / 2.0) if math.isfinite(v) else float("nan") for k, v in noise.items()}
    res["reference"] = {"samples": args.ref_samples, "seconds": t_a + t_b, "half_seconds": [t_a, t_b],
                        "noise_rmse": {k: math.sqrt(v) for k, v in noise.items()},
                        "cycles_half_rmse": half_rmse,
                        "pixels": {k: int(m.sum()) for k, m in regions.items()}}
    cc = {"point": {"factor": args.point_super, "shifts": args.shifts, "seconds": t_p},
          "quad": {"factor": args.quad_super, "seconds": t_q}}
    for k, m in regions.items():
        mse, mx = errors(pref, ref, m)
        se = float(np.sqrt(np.mean(pref_se[..., :3][m] ** 2))) if m.any() else float("nan")
        cc["point"][k] = {"rmse_vs_ref": math.sqrt(mse), "max_vs_ref": mx, "own_stderr": se,
                          "expected_if_same_estimand": math.sqrt(noise[k] + se * se)}
        mse, mx = errors(qref, ref, m)
        cc["quad"][k] = {"rmse_vs_ref": math.sqrt(mse), "max_vs_ref": mx, "rmse_minus_ref_noise":
                         corrected_rmse(mse, noise[k])}
    res["cross_check"] = cc

    curves = {k: [] for k in regions}
    curves_cpu = {k: [] for k in regions}
    for n, t, cpu, img in cycles:
        r = {"renderer": "Cycles", "setting": f"{n} samples", "samples": n, "seconds": t, "cpu_seconds": cpu,
             **_region_errors(img, ref, regions, noise)}
        res["cycles"].append(r)
        for k in regions:
            curves[k].append((n, t, r[f"rmse_{k}"]))
            curves_cpu[k].append((n, cpu, r[f"rmse_{k}"]))
    for k in regions:  # one more point, free of reference noise: Cycles at ref/2 samples from the halves
        curves[k].append((half, 0.5 * (t_a + t_b), half_rmse[k]))
        curves_cpu[k].append((half, 0.5 * (c_a + c_b), half_rmse[k]))
    res["cycles_curve"] = curves
    res["cycles_curve_cpu"] = curves_cpu
    for label, t, cpu, img in ours:
        r = {"renderer": "parasat", "setting": label, "seconds": t, "cpu_seconds": cpu,
             **_region_errors(img, ref, regions, noise)}
        for k in regions:
            n_eq, t_eq, flag = equal_error(curves[k], r[f"rmse_{k}"])
            r[f"cycles_samples_{k}"], r[f"cycles_seconds_{k}"], r[f"flag_{k}"] = n_eq, t_eq, flag
            r[f"speedup_{k}"] = t_eq / t if math.isfinite(t_eq) else float("nan")
            _, c_eq, _ = equal_error(curves_cpu[k], r[f"rmse_{k}"])
            r[f"cycles_cpu_seconds_{k}"] = c_eq
            r[f"speedup_cpu_{k}"] = c_eq / cpu if math.isfinite(c_eq) and cpu > 0 else float("nan")
        res["parasat"].append(r)
    res["machine"]["loadavg_end"] = os.getloadavg()
    return res


def _fmt_t(t):
    return "n/a" if not math.isfinite(t) else (f"{t:.3f}" if t < 1 else f"{t:.2f}" if t < 100 else f"{t:.0f}")


def report(res, argv):
    """The markdown table and notes (a string)."""
    a = res["args"]
    w, h = a["res"]
    ref = res["reference"]
    cc = res["cross_check"]
    m = res["machine"]
    cmd = " ".join([".venv/bin/python", "tests/bench/bench_vs_cycles.py"] + [shlex.quote(x) for x in argv])
    lines = [f"Command: `{cmd}`",
             f"Machine: {m['cpus']} CPUs ({m['platform']}), bpy {m['bpy']}, Cycles CPU with {m['cycles_threads']} "
             f"threads; load average {m['loadavg_start'][0]:.2f} at start, {m['loadavg_end'][0]:.2f} at end.",
             f"Scene: {a['scene']}, {w} x {h} pixels; {ref['pixels']['all']} fully covered pixels compared, "
             f"{ref['pixels']['far']} of them far (footprint >= {a['far_texels']:g} texels).",
             "",
             "| renderer | setting | seconds | CPU s | RMSE | RMSE far | max abs | max abs far | "
             "Cycles samples at equal RMSE | Cycles s at equal RMSE | speed-up | speed-up far | speed-up CPU |",
             "| --- | --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |"]
    for r in res["cycles"]:
        lines.append(f"| Cycles | {r['setting']} | {_fmt_t(r['seconds'])} | {_fmt_t(r['cpu_seconds'])} | "
                     f"{_fmt_e(r['rmse_all'])} | {_fmt_e(r['rmse_far'])} | {_fmt_e(r['max_all'])} | "
                     f"{_fmt_e(r['max_far'])} | | | | | |")
    for r in res["parasat"]:
        f = r["flag_all"]
        t_eq = r["cycles_seconds_all"]
        t_eq_s = f"<{_fmt_t(t_eq)}" if f == "<1" else f"{f}{_fmt_t(t_eq)}" if f != "n/a" else "n/a"
        lines.append(
            f"| parasat | {r['setting']} | {_fmt_t(r['seconds'])} | {_fmt_t(r['cpu_seconds'])} | "
            f"{_fmt_e(r['rmse_all'])} | {_fmt_e(r['rmse_far'])} | {_fmt_e(r['max_all'])} | {_fmt_e(r['max_far'])} | "
            f"{_fmt_n(r['cycles_samples_all'], f)} | {t_eq_s} | "
            f"{_fmt_speed(r['cycles_seconds_all'], f, r['seconds'])} | "
            f"{_fmt_speed(r['cycles_seconds_far'], r['flag_far'], r['seconds'])} | "
            f"{_fmt_speed(r['cycles_cpu_seconds_all'], f, r['cpu_seconds'])} |")
    pc, qc = cc["point"], cc["quad"]
    longest = max(res["cycles"], key=lambda r: r["seconds"])
    par = longest["cpu_seconds"] / longest["seconds"] if longest["seconds"] > 0 else float("nan")
    warn = "." if par >= 0.85 * m["cycles_threads"] else (
        ": the machine was busy, so Cycles' wall times (and the wall speed-ups) are inflated; the CPU speed-up "
        "is the fairer figure here.")
    lines += [
        "",
        f"- Reference: Cycles {ref['samples']} samples ({ref['seconds']:.1f} s) as two halves (seeds 1 and 2). "
        f"Its own noise (RMSE of the mean, from the halves): {ref['noise_rmse']['all']:.2e} overall, "
        f"{ref['noise_rmse']['far']:.2e} far; the RMSE columns have this variance subtracted (raw figures in "
        f"--json). The halves also give Cycles at {ref['samples'] // 2} samples without reference noise: RMSE "
        f"{ref['cycles_half_rmse']['all']:.2e} ({ref['cycles_half_rmse']['far']:.2e} far), the last point of the "
        f"equal-RMSE curve; '~' marks extrapolation beyond it, '<1' an error above Cycles at 1 sample.",
        f"- Cross-check 1 (no Cycles code): parasat point at {pc['factor']}x{pc['factor']} stratified sub-pixels x "
        f"{pc['shifts']} random lattice shifts ({pc['seconds']:.1f} s) differs from the Cycles reference by RMSE "
        f"{pc['all']['rmse_vs_ref']:.2e} ({pc['far']['rmse_vs_ref']:.2e} far); the two references' own noise "
        f"predict about {pc['all']['expected_if_same_estimand']:.2e} ({pc['far']['expected_if_same_estimand']:.2e} far; "
        f"the lattice offsets are shared by all pixels, so the realised difference scatters below or above this).",
        f"- Cross-check 2: parasat exact quad at {qc['factor']}x{qc['factor']} sub-pixels, box-downsampled "
        f"({qc['seconds']:.1f} s): RMSE vs the Cycles reference {qc['all']['rmse_vs_ref']:.2e} "
        f"({qc['far']['rmse_vs_ref']:.2e} far), {qc['all']['rmse_minus_ref_noise']:.2e} after removing the "
        f"reference noise: what is left is the texture-space weighting within each sub-pixel, which shrinks "
        f"with the sub-pixel size (the unsupersampled 'exact, quad' row shows it at pixel size).",
        "- Cycles computes the screen-space box average over the pixel square by Monte Carlo (CPU, all cores, box "
        "filter width 1, no denoising or adaptive sampling, no bounces, seed 0); seconds = wall time of "
        "bpy.ops.render.render() including scene sync. parasat runs in one process (numpy); seconds = add-on "
        "extraction + render, tables built in every run; it averages the texture uniformly over the linearised "
        "footprint (the parallelogram of the pixel-centre Jacobian; 'quad': the exact preimage quad, still "
        "uniform in texture space, not in screen space): under perspective that is a bias floor which more "
        "subdivisions do not remove. 'NxN supersampled' rows render at N x the resolution and box-downsample "
        "(a user can do this by raising the resolution; it is not an add-on option).",
        f"- Timings: fastest of {a['repeats']} interleaved rounds (renders of 10 s or more once); both renderers in this "
        f"one process, same resolution and texture. CPU s = process CPU time (Cycles uses all threads); "
        f"speed-up CPU = Cycles CPU seconds at equal RMSE / parasat CPU seconds (total compute, less sensitive to "
        f"other load on the machine than wall time). Cycles used {par:.2f} of {m['cycles_threads']} threads' worth "
        f"of CPU on its longest measured render (CPU s / wall s){warn}",
    ]
    return "\n".join(lines)


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    args = parse_args(argv)
    import addon_utils

    def log(msg):
        print(msg, file=sys.stderr, flush=True)

    try:
        res = run(args, log)
    finally:
        try:
            addon_utils.disable(ADDON_MODULE, default_set=False)
        except Exception as exc:  # pragma: no cover - best effort, the process must not hang
            print(f"warning: could not disable the add-on: {exc}", file=sys.stderr)
    text = report(res, argv)
    print(text, flush=True)
    if args.json:
        with open(args.json, "w") as f:
            json.dump(res, f, indent=1, default=lambda o: list(o) if isinstance(o, tuple) else str(o))
    return 0


if __name__ == "__main__":
    sys.exit(main())
