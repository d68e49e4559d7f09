"""parasat bench: the metrics on known inputs, and a --quick smoke run end to end.

The smoke run goes through the user's entry point (``parasat bench``, in-process via
``parasat.cli.main``) on tiny scenes and checks the JSON schema, that every method
produced finite figures, and that the report and plots were written. No timing
assertions: times are only checked to be finite and positive.
"""
from __future__ import annotations

import importlib.util
import json
import math
import os

import numpy as np
import pytest

from parasat.bench import metrics
from parasat.bench.footprints import footprint_extent_texels, pixel_footprints
from parasat.bench.run import fresh_scene, white_scene
from parasat.cli import main
from parasat.render import render
from parasat.scenes import builtin

HAVE_BPY = importlib.util.find_spec("bpy") is not None
HAVE_OIIO = importlib.util.find_spec("OpenImageIO") is not None
HAVE_MPL = importlib.util.find_spec("matplotlib") is not None


# ----------------------------------------------------------------------------- metrics
def test_image_errors_known_values():
    truth = np.zeros((2, 2, 3))
    img = truth.copy()
    img[0, 0] = 0.1  # one pixel off by 0.1 in all three channels
    mask = np.ones((2, 2), bool)
    far = np.zeros((2, 2), bool)
    far[0, 0] = True
    e = metrics.image_errors(img, truth, mask, far)
    assert e["rmse"] == pytest.approx(math.sqrt(0.01 * 3 / 12))
    assert e["max_error"] == pytest.approx(0.1)
    assert e["psnr_db"] == pytest.approx(-10 * math.log10(0.01 * 3 / 12))
    assert e["far_rmse"] == pytest.approx(0.1) and e["far_pixels"] == 1
    assert metrics.image_errors(truth, truth, mask)["psnr_db"] == math.inf
    mask[:] = False
    with pytest.raises(ValueError, match="no pixel"):
        metrics.image_errors(img, truth, mask)
    with pytest.raises(ValueError, match="agree"):
        metrics.image_errors(img[:1], truth, np.ones((2, 2), bool))


def test_pareto_front_drops_dominated_points():
    cost = [1.0, 2.0, 3.0, 2.5, 10.0]
    err = [0.5, 0.2, 0.1, 0.3, 0.1]
    assert metrics.pareto_front(cost, err).tolist() == [0, 1, 2]
    assert metrics.pareto_front([1.0, 1.0], [0.2, 0.1]).tolist() == [1]


def test_fit_power_law_recovers_exponent():
    x = np.array([1.0, 2.0, 4.0, 8.0])
    fit = metrics.fit_power_law(x, 3.0 * x ** 1.5)
    assert fit["exponent"] == pytest.approx(1.5) and fit["coefficient"] == pytest.approx(3.0)
    assert fit["r2"] == pytest.approx(1.0)
    assert math.isnan(metrics.fit_power_law([1.0], [2.0])["exponent"])


def test_equal_error_interpolates_on_log_axes():
    # error halves per 4x samples: reaching 0.25 from (1, 1.0), (16, 0.25) exactly at 16
    r = metrics.equal_error([1.0, 0.5, 0.25], [1, 4, 16], 0.25)
    assert r["status"] == "interpolated" and r["cost"] == pytest.approx(16.0)
    r = metrics.equal_error([1.0, 0.5, 0.25], [1, 4, 16], math.sqrt(0.5))  # halfway in log error
    assert r["cost"] == pytest.approx(2.0)
    assert metrics.equal_error([1.0, 0.5], [1, 4], 0.1) == {"cost": None, "status": "not-reached"}
    assert metrics.equal_error([1.0, 0.5], [1, 4], 2.0)["status"] == "below-first"


def test_time_runs_and_peak_memory():
    from parasat.bench.timing import machine_info, peak_memory, time_runs

    calls = []
    t = time_runs(lambda a: calls.append(a) or a, setup=lambda: len(calls), repeats=4, warmup=2)
    assert calls == [0, 1, 2, 3, 4, 5] and t["result"] == 5  # fresh setup value before every call
    assert len(time_runs(lambda a: None, repeats=4, warmup=0, long_seconds=0.0)["times"]) == 1  # a long run: once
    assert len(time_runs(lambda a: None, repeats=4, warmup=0, long_seconds=60.0)["times"]) == 4
    assert len(t["times"]) == 4 and t["min"] <= t["median"] and all(x >= 0 for x in t["times"])
    with pytest.raises(ValueError):
        time_runs(lambda a: None, repeats=0)
    mib = peak_memory(lambda a: np.ones(2 * 1024 * 1024))  # 16 MiB of float64
    assert 15.5 < mib < 40
    info = machine_info()
    assert info["cores"] >= 1 and info["numpy"] == np.__version__ and info["cpu"]


def test_scaling_footprints_have_the_requested_size():
    from parasat.bench.scaling import random_footprints

    uv, jac = random_footprints(500, 256, 32.0, anisotropy=2.0)
    jt = jac * 256
    major = np.hypot(jt[:, 0, 0], jt[:, 1, 0])
    minor = np.hypot(jt[:, 0, 1], jt[:, 1, 1])
    assert np.allclose(major, 32.0) and np.allclose(minor, 16.0)
    assert np.all((uv >= 0) & (uv < 1))


def test_extrapolate_cost_and_equal_error_levels():
    from parasat.bench.run import equal_error_level

    # error 1/sqrt(cost): from (1, 1.0), (4, 0.5) the curve reaches 0.25 at cost 16
    r = metrics.extrapolate_cost([1.0, 0.5], [1.0, 4.0], 0.25)
    assert r["status"] == "extrapolated" and r["cost"] == pytest.approx(16.0)
    assert metrics.extrapolate_cost([1.0, 0.5], [1.0, 4.0], 0.7)["status"] == "interpolated"
    assert metrics.extrapolate_cost([0.5, 0.5], [1.0, 4.0], 0.1) == {"cost": None, "status": "not-reached"}
    rows = [{"label": "slow", "seconds": 2.0, "vs_screen": {"rmse": 1e-4}},
            {"label": "fast", "seconds": 0.5, "vs_screen": {"rmse": 9e-4}},
            {"label": "rough", "seconds": 0.1, "vs_screen": {"rmse": 5e-3}}]
    lv = equal_error_level(1e-3, rows, [4e-3, 2e-3], [1.0, 4.0], truth_residual=1e-4)
    assert lv["parasat_label"] == "fast" and lv["cycles_status"] == "extrapolated"
    assert lv["cycles_seconds"] == pytest.approx(16.0) and lv["speedup"] == pytest.approx(32.0) and lv["resolved"]
    lv = equal_error_level(5e-5, rows, [1e-2, 2e-3], [1.0, 4.0], truth_residual=1e-4)
    assert lv["parasat_label"] is None and lv["speedup"] is None and not lv["resolved"]


# ----------------------------------------------------------------------------- suite rows and presets
def test_suite_rows_have_the_intended_options():
    from parasat.bench.run import default_setting
    from parasat.bench.suite import (DEFAULT_LABEL, EXACT, PER_PIXEL, PREVIOUS_LABEL, VIEWER_TOLERANCES,
                                     full_config, quick_config)
    from parasat.filters import validate_options

    for config in (full_config(), quick_config()):
        filt = [s for s in config.settings if s.group == "filter"] + [EXACT]
        assert {"point", "bilinear", "mipmap", "ewa", "sat", "exact"} <= {s.label for s in filt}
        for s in filt:  # the filter-tuning rows: one coverage sample and one footprint per pixel
            assert s.options["edges"] is False and s.options["split"] is False, s.label
            assert ("staircase_tolerance" in s.options) == s.label.startswith("msat bounded"), s.label
            assert "tolerance" not in s.options, s.label
            assert not s.label.endswith("default"), s.label
            validate_options(s.method, s.filter_options())  # what gather_rows passes to the filter
        labels = [s.label for s in config.settings]
        assert len(set(labels)) == len(labels)
        default = default_setting(config)
        assert default is not None and labels.count(DEFAULT_LABEL) == 1
        # the new default is render() as called: no option at all, so every render() default applies
        assert default.method == "msat" and default.options == {} and default.group == "viewer"
        prev = next(s for s in config.settings if s.label == PREVIOUS_LABEL)
        assert prev.method == "msat" and prev.options == {"tolerance": None, "edges": False, "split": False}
        assert "msat (16,8,0.5) default rule" in labels
    assert next(s for s in full_config().settings if s.label == "exact + edges + split").options == {}
    tol_rows = [s for s in full_config().settings if s.label.startswith(DEFAULT_LABEL + " tolerance=")]
    # the knob and msat's staircase bound at the same value: the rows' meaning from before the two were split
    assert [s.options for s in tol_rows] == [{"tolerance": t, "staircase_tolerance": t} for t in VIEWER_TOLERANCES]
    assert PER_PIXEL == {"edges": False, "split": False}
    d = EXACT.to_dict()
    assert d["group"] == "filter" and d["options"] == {"edges": False, "split": False}


def test_default_row_renders_as_render_defaults_and_previous_row_as_before():
    from parasat.bench.run import bench_scene, render_image
    from parasat.bench.suite import DEFAULT_LABEL, PREVIOUS_LABEL, viewer_settings

    scene = bench_scene("wood-cylinder", (24, 18))
    rows = {s.label: s for s in viewer_settings()}
    got = render_image(scene, rows[DEFAULT_LABEL])
    want = render(scene, "msat", magnification="filter").image
    np.testing.assert_array_equal(got, want)
    prev = render(scene, "msat", magnification="filter", tolerance=None, edges=False, split=False)
    np.testing.assert_array_equal(render_image(scene, rows[PREVIOUS_LABEL]), prev.image)
    assert render(scene, "msat", magnification="filter").stats.get("edge_pixels", 0) > 0
    assert not prev.stats.get("edge_pixels")


def test_viewer_preset_config():
    from parasat.bench import viewer_config
    from parasat.bench.run import EXACT, cycles_renders, default_setting
    from parasat.bench.suite import DEFAULT_LABEL, PREVIOUS_LABEL

    c = viewer_config()
    assert [s.name for s in c.scenes] == ["checker-plane", "wood-cylinder", "rock-terrain"]
    for s in c.scenes:  # the built-in scenes' own resolution
        cam = builtin(s.name).camera
        assert c.resolution == (cam.resolution_x, cam.resolution_y) == (512, 384)
    labels = [s.label for s in c.settings]
    assert labels == [DEFAULT_LABEL, DEFAULT_LABEL + " tolerance=0.03", DEFAULT_LABEL + " tolerance=0.12",
                      PREVIOUS_LABEL]
    assert {s.group for s in c.settings} == {"viewer"} and EXACT.label not in labels  # exact: added by the driver
    assert default_setting(c).label == DEFAULT_LABEL
    assert c.repeats == 3 and c.long_render_seconds == 30.0 and c.viewer and not c.quick and not c.peak_memory
    assert c.cycles_scenes == tuple(s.name for s in c.scenes) and c.cycles_samples == (4, 16, 64, 256, 1024)
    assert c.cycles_samples_for("checker-plane") == (4, 16, 64, 256, 1024)
    assert c.cycles_samples_for("wood-cylinder") == c.cycles_samples_for("rock-terrain") == (4, 16, 64, 256)
    assert cycles_renders(c, "checker-plane") == 3 * 2 + 1 + 2 * 1 + 1
    assert cycles_renders(c, "rock-terrain") == 3 * 2 + 1 + 1 + 1
    assert c.oiio_modes == () and c.pixel_sizes == () and c.supersample_factors == ()
    assert (c.screen_truth_base, c.screen_truth_refine, c.screen_truth_edge_refine) == (2, 4, 16)


def test_cli_viewer_preset_runs_without_oiio_and_sweeps(tmp_path, monkeypatch):
    import parasat.bench

    seen = {}

    def fake_run_bench(config, *, sections, **kw):
        seen.update(config=config, sections=sections)
        return _synthetic_results(), {}

    monkeypatch.setattr(parasat.bench, "run_bench", fake_run_bench)
    out = tmp_path / "viewer"
    assert main(["bench", "--viewer", "--out", str(out), "--quiet"]) == 0
    assert seen["config"].viewer and seen["config"].resolution == (512, 384)
    assert seen["sections"].cycles and not seen["sections"].oiio and not seen["sections"].scaling
    assert "## What the viewer sees" in (out / "REPORT.md").read_text(encoding="utf-8")
    assert main(["bench", "--viewer", "--res", "64", "48", "--no-cycles", "--out", str(out), "--quiet"]) == 0
    assert seen["config"].resolution == (64, 48) and not seen["sections"].cycles
    assert main(["bench", "--viewer", "--quick", "--out", str(tmp_path / "o")]) == 2


# ----------------------------------------------------------------------------- the viewer section
def _row(label, method, options, group, seconds, rmse, edge):
    errs = {"rmse": rmse, "psnr_db": -20 * math.log10(rmse), "max_error": 10 * rmse, "mean_error": rmse / 2,
            "far_rmse": rmse, "far_pixels": 10, "edge_rmse": edge, "edge_pixels": 5, "interior_rmse": rmse / 2,
            "interior_pixels": 95}
    return {"label": label, "method": method, "group": group, "options": options, "kind": "parasat",
            "times": [seconds] * 3, "seconds": seconds, "ms_per_mpx": seconds * 1e4, "peak_mib": None,
            "vs_screen": errs, "vs_parallelogram": dict(errs, rmse=rmse / 10)}


def _synthetic_results():
    """A small results dict in the shape run_bench returns: one scene, the previous and the
    new default, exact, and a Cycles series (errors halving per 4x samples)."""
    from parasat.bench.run import EQUAL_ERROR_LEVELS, SCHEMA, _equal_error_row, equal_error_level
    from parasat.bench.suite import viewer_config

    runs = [_row("msat default", "msat", {}, "viewer", 2.5, 9e-4, 4e-3),
            _row("msat previous default", "msat", {"tolerance": None, "edges": False, "split": False}, "viewer",
                 1.0, 7e-3, 3e-2),
            _row("exact", "exact", {"edges": False, "split": False}, "filter", 3.0, 6.9e-3, 3e-2)]
    series = [{"samples": n, "times": [t], "seconds": t, "ms_per_mpx": t * 1e4,
               "vs_screen": {"rmse": e, "edge_rmse": e, "far_rmse": e}}
              for n, t, e in ((4, 1.0, 2e-2), (16, 4.0, 1e-2), (64, 16.0, 5e-3), (256, 64.0, 2.5e-3))]
    cyc_err = [r["vs_screen"]["rmse"] for r in series]
    cyc_n, cyc_s = [r["samples"] for r in series], [r["seconds"] for r in series]
    parasat = [_equal_error_row(r["label"], r["seconds"], r["times"], r["vs_screen"], cyc_err, cyc_n, cyc_s)
               for r in runs]
    levels = [equal_error_level(lv, parasat, cyc_err, cyc_s, 2e-4) for lv in EQUAL_ERROR_LEVELS]
    scene = {"name": "checker-plane", "resolution": [512, 384], "pixels": 196608, "pixels_covered": 100,
             "pixels_seen": 100, "pixels_edge": 5, "far_texels": 8.0, "far_pixels": 10, "world_color": [0.05] * 3,
             "texture": {"name": "checker", "shape": [64, 64, 3], "wrap": "repeat"},
             "footprint_texels": {"p10": 0.5, "median": 1.0, "p90": 5.0, "p99": 20.0, "max": 50.0},
             "truth": {"parallelogram_seconds": 3.0,
                       "screen": {"seconds": 40.0, "pixels_by_factor": {"2": 90, "16": 10}, "subpixels": 3000,
                                  "residual": {"rmse": 2e-4, "edge_rmse": 1e-3, "max_error": 1e-2}}},
             "runs": runs, "pareto": ["msat previous default", "msat default"], "gather": []}
    machine = {"cpu": "test cpu", "cores": 2, "memory_gib": 8, "platform": "linux", "python": "3", "numpy": "1",
               "parasat": "0"}
    return {"schema": SCHEMA, "command": ["parasat", "bench", "--viewer"], "started": "2026-01-01T00:00:00Z",
            "finished": "2026-01-01T00:30:00Z", "seconds": 1800.0, "machine": machine,
            "config": viewer_config().to_dict(), "scenes": [scene], "oiio": {"available": False, "reason": "off"},
            "cycles": {"available": True, "blender_version": "4.5.4", "threads": 2, "device": "CPU", "setup": "test",
                       "scenes": [{"scene": "checker-plane", "resolution": [512, 384], "pixels_compared": 100,
                                   "series": series, "parasat": parasat, "levels": levels}]},
            "scaling": None}


def test_viewer_section_from_synthetic_results(tmp_path):
    from parasat.bench.report import _viewer_section, write_report

    res = _synthetic_results()
    text = "\n".join(_viewer_section(res))
    assert text.startswith("## What the viewer sees")
    # previous default against the new default: time, RMSE seen, edge RMSE, cost ratio new / old
    assert "| checker-plane | msat previous default | 1.00 | x1.00 | 7.00e-03 | 3.00e-02 |" in text
    assert "| checker-plane | **msat default** | 2.50 | x2.50 | 9.00e-04 | 4.00e-03 |" in text
    assert "exact |" not in text  # exact (a filter row) is not a viewer row
    # Cycles: 5e-3 at 16 s, 2.5e-3 at 64 s (RMSE ~ 1 / sqrt(time)): 4e-3 at 25 s, 1e-3 at 400 s (extrapolated)
    assert "| checker-plane | 2.50 | 9.00e-04 | 4e-03 | 25.00 | **10.0** |" in text
    assert "| 1e-03 | 400.0 (extrapolated) | **160.0** |" in text
    assert "| 5e-04 | - | not reached (RMSE 9.00e-04) |" in text
    assert "beyond Cycles' largest count, > 25.6x" in text  # its own RMSE, 9e-4: beyond 256 samples (64 s)
    report = tmp_path / "out"
    write_report(res, {}, str(report))
    md = (report / "REPORT.md").read_text(encoding="utf-8")
    assert md.index("## What the viewer sees") < md.index("## What is measured") < md.index("## Scene `checker")
    assert "one coverage sample" in md and "render() defaults: edges + split" in md
    assert "Viewer run (`--viewer`" in md
    # --replot of results without the viewer rows (an older run): the section says so
    old = dict(res, cycles={"available": False, "reason": "off"})
    old["scenes"] = [dict(res["scenes"][0], runs=[dict(r, label="msat (16,8,0.5) default") for r in
                                                   res["scenes"][0]["runs"][:1]])]
    assert "no `msat default` row" in "\n".join(_viewer_section(old))
    res["scenes"][0]["runs"] = res["scenes"][0]["runs"][:2]
    assert "not measured in this run (off)" in "\n".join(_viewer_section(dict(res, cycles=old["cycles"])))


# ----------------------------------------------------------------------------- screen-space truth
def test_window_camera_reproduces_the_pixel_grid():
    import dataclasses

    from parasat.bench.truth import window_camera
    from parasat.camera import camera_to_pixel_affine, project_points

    for cam_kw in ({}, {"sensor_fit": "VERTICAL", "shift_x": 0.1, "pixel_aspect_x": 1.5},
                   {"type": "ORTHO", "ortho_scale": 7.0, "shift_y": -0.2}):
        scene = builtin("wood-cylinder", (30, 40))
        cam = dataclasses.replace(scene.camera, **cam_kw)
        win = window_camera(cam, 5, 7, 20, 31, 4)
        assert (win.resolution_x, win.resolution_y) == (60, 96)
        pts = scene.meshes[0].positions[:50]
        a, b = project_points(cam, pts), project_points(win, pts)
        np.testing.assert_allclose(b[:, :2], 4 * (a[:, :2] - [5, 7]), atol=1e-9)
        assert np.allclose(camera_to_pixel_affine(window_camera(cam, 0, 0, 30, 40, 1)), camera_to_pixel_affine(cam))
    with pytest.raises(ValueError, match="not inside"):
        window_camera(cam, 0, 0, 31, 40, 2)


def test_screen_truth_levels_and_residual():
    from parasat.bench.run import bench_scene
    from parasat.bench.truth import TruthLevels, coverage_boundary, screen_truth

    scene = bench_scene("checker-plane", (24, 24))
    one = render(scene, "exact", magnification="filter").image.astype(np.float64)
    st = screen_truth(scene, TruthLevels(base=2, refine=4, edge_refine=8, threshold=1e-3, block=8, edge_block=4),
                      one_sample=one)
    assert set(st.info["pixels_by_factor"]) <= {"2", "4", "8"} and st.info["pixels_by_factor"].get("8", 0) > 0
    assert np.array_equal(np.unique(st.factor), sorted(int(k) for k in st.info["pixels_by_factor"]))
    # the silhouette (sky against plane) is refined to 8 x 8; its coverage is fractional there
    boundary = coverage_boundary(st.image[..., 3])
    assert boundary.any() and np.all(st.factor[boundary] == 8)
    # where refined, next_level is the level below; elsewhere the 1-sample render
    base_only = st.factor == 2
    np.testing.assert_array_equal(st.next_level[base_only], one[base_only])
    # refined values are a 8 x 8 box average of exact sub-pixel renders: coverage in multiples of 1/64
    a = st.image[st.factor == 8][:, 3]
    np.testing.assert_allclose(a * 64, np.round(a * 64), atol=1e-9)
    # a full-frame orthographic view of a plane is affine: every level equals the 1-sample exact render
    from parasat.scene import Camera, ImageTexture, Material, Mesh, Scene
    from parasat.texture import Texture

    corners = np.array([[-3, -3, 0], [3, -3, 0], [3, 3, 0], [-3, 3, 0]], dtype=float)
    tris = np.array([[0, 1, 2], [0, 2, 3]])
    plane = Mesh("plane", corners, tris, ((corners[:, :2] + 3) / 6 * 5)[tris])
    m = np.eye(4)
    m[2, 3] = 5.0  # camera 5 above the plane, looking down -Z
    cam = Camera(matrix_world=m, type="ORTHO", ortho_scale=4.0, resolution_x=16, resolution_y=16)
    tex = Texture(np.indices((8, 8)).sum(0) % 2 * 1.0, wrap="repeat", name="checker")
    ortho = Scene(camera=cam, meshes=[plane], materials=[Material(image=ImageTexture(tex))])
    ortho.film_transparent = True
    st = screen_truth(ortho, TruthLevels(base=2, refine=4, edge_refine=4))
    ref = render(ortho, "exact", magnification="filter").image
    assert np.abs(st.image - ref).max() < 1e-6 and st.info["pixels_by_factor"] == {"2": 256}
    with pytest.raises(ValueError, match="even base"):
        screen_truth(ortho, TruthLevels(base=3))


# ----------------------------------------------------------------------------- footprints
def test_pixel_footprints_match_render_coverage():
    scene = builtin("checker-plane", (40, 30))
    scene.film_transparent = True
    fp = pixel_footprints(scene)
    img = render(scene, "point", edges=False, split=False).image  # the per-pixel path: one coverage sample
    assert np.array_equal(fp.mask(), img[..., 3] > 0)
    ext = footprint_extent_texels(fp, scene)
    assert ext.shape == fp.rows.shape and np.all(ext > 0)
    # far rows (near the horizon, higher y) have larger footprints than the bottom row
    assert ext[fp.rows == fp.rows.max()].mean() > 10 * ext[fp.rows == 0].mean()


def test_fresh_and_white_scenes():
    scene = builtin("wood-cylinder", (24, 18))
    render(scene, "sat")
    tex = scene.materials[0].image.texture
    assert "sat" in tex.tables_built
    fresh = fresh_scene(scene).materials[0].image.texture
    assert fresh.tables_built == [] and np.array_equal(fresh.pixels, tex.pixels)
    white = white_scene(scene).materials[0].image.texture
    assert np.all(white.pixels == 1.0) and white.shape == tex.shape


# ----------------------------------------------------------------------------- CLI errors
def test_bench_bad_arguments(tmp_path, capsys):
    a_file = tmp_path / "file.txt"
    a_file.write_text("x")
    assert main(["bench", "--quick", "--out", str(a_file)]) == 2
    assert "not a directory" in capsys.readouterr().err
    assert main(["bench", "--quick", "--res", "2", "2", "--out", str(tmp_path / "o")]) == 2
    assert "--res" in capsys.readouterr().err
    assert main(["bench", "--quick", "--scenes", "nope", "--out", str(tmp_path / "o")]) == 2
    assert "unknown bench scene" in capsys.readouterr().err
    assert main(["bench", "--quick", "--repeats", "0", "--out", str(tmp_path / "o")]) == 2
    assert main(["bench", "--quick", "--cycles-script", str(tmp_path / "missing.py"),
                 "--out", str(tmp_path / "o")]) == 2
    assert "file not found" in capsys.readouterr().err
    assert not (tmp_path / "o" / "results.json").exists()


# ----------------------------------------------------------------------------- smoke run
def _finite_number(x):
    return isinstance(x, (int, float)) and math.isfinite(x)


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("bench")
    argv = ["bench", "--quick", "--res", "32", "32", "--out", str(out), "--quiet", "--cycles-samples", "1", "16"]
    assert main(argv) == 0
    with open(out / "results.json", encoding="utf-8") as fh:
        return out, json.load(fh)


def test_quick_run_schema_and_finite_figures(quick_run):
    out, res = quick_run
    assert res["schema"] == "parasat-bench/2"
    for key in ("machine", "config", "scenes", "cycles", "oiio", "scaling", "started", "finished", "seconds"):
        assert key in res
    assert res["config"]["quick"] is True
    assert {s["name"] for s in res["scenes"]} == {"checker-plane", "wood-cylinder", "rock-terrain"}
    for sc in res["scenes"]:
        methods = {r["method"] for r in sc["runs"]}
        assert {"point", "bilinear", "mipmap", "ewa", "sat", "msat", "exact"} <= methods
        if HAVE_OIIO:
            assert "oiio" in methods
        assert sc["pixels_covered"] > 0 and sc["pixels_seen"] >= sc["pixels_covered"]
        st = sc["truth"]["screen"]
        assert _finite_number(st["residual"]["rmse"]) and st["seconds"] > 0
        assert sum(st["pixels_by_factor"].values()) == sc["pixels"]
        for r in sc["runs"]:
            assert len(r["times"]) >= 1 and all(_finite_number(t) and t > 0 for t in r["times"])
            assert _finite_number(r["seconds"]) and _finite_number(r["ms_per_mpx"])
            for truth in ("vs_screen", "vs_parallelogram"):
                for k in ("rmse", "max_error", "mean_error"):
                    assert _finite_number(r[truth][k]), (sc["name"], r["label"], truth, k)
            if r["kind"] == "parasat":
                assert len(r["times"]) == res["config"]["repeats"] and r["peak_mib"] > 0
        exact = next(r for r in sc["runs"] if r["label"] == "exact")
        assert exact["vs_parallelogram"]["rmse"] < 1e-6  # exact *is* the parallelogram truth
        point = next(r for r in sc["runs"] if r["label"] == "point")
        assert point["vs_screen"]["rmse"] > exact["vs_screen"]["rmse"]
        assert _finite_number(exact["vs_screen"]["interior_rmse"])
        assert sc["pareto"] and "exact" in {r["label"] for r in sc["runs"]}
        gather = {g["label"]: g for g in sc["gather"]}
        assert {"sat", "msat (16,8,0.5) default rule"} <= set(gather)
        for g in gather.values():
            assert g["bound_seconds"] > 0 and g["filter_seconds"] > 0 and g["entries"] > 0
            # every table entry read goes through the instrumented gather: at least table_reads of them
            # (period-boundary margin reads come on top)
            assert g["entries"] >= 0.99 * g["reads"]


def test_quick_run_cycles_and_scaling_sections(quick_run):
    _, res = quick_run
    cy = res["cycles"]
    if HAVE_BPY:
        assert cy["available"], cy.get("reason")
        assert [c["scene"] for c in cy["scenes"]] == ["checker-plane", "wood-cylinder", "rock-terrain"]
        assert "casting shadows" in cy["setup"] and "world colour" in cy["setup"]
        for c in cy["scenes"]:
            assert [r["samples"] for r in c["series"]] == [1, 16]
            for r in c["series"]:
                assert all(_finite_number(t) and t > 0 for t in r["times"])
                assert _finite_number(r["vs_screen"]["rmse"])
            assert c["series"][1]["vs_screen"]["rmse"] < c["series"][0]["vs_screen"]["rmse"], c["scene"]
            assert c["parasat"] and all(_finite_number(r["vs_screen"]["rmse"]) for r in c["parasat"])
            assert [lv["level"] for lv in c["levels"]] == [4e-3, 1e-3, 5e-4]
    else:
        assert cy["available"] is False and cy["reason"]
    sc = res["scaling"]
    for sweep in (sc["pixels"]["sat"], sc["texture_size"]["build"], sc["texture_size"]["query_msat"], sc["sub"]):
        assert all(_finite_number(p["seconds"]) and p["seconds"] > 0 for p in sweep["points"])
        assert _finite_number(sweep["fit"]["exponent"])
    assert set(sc["footprint_size"]) >= {"sat", "msat", "exact"}


def test_quick_run_report_and_plots(quick_run):
    out, res = quick_run
    report = (out / "REPORT.md").read_text(encoding="utf-8")
    assert "Quick run" in report and "Recommended msat settings" in report
    for sc in res["scenes"]:
        assert f"Scene `{sc['name']}`" in report
        for r in sc["runs"]:
            assert f"| {r['label']} |" in report
    if HAVE_MPL:
        for name in ("error_vs_time.png", "scaling.png", "crops_checker-plane.png"):
            data = (out / name).read_bytes()
            assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 2000
    assert not [f for f in os.listdir(out) if f.startswith(".tmp-")]


def test_replot_redraws_from_saved_results(quick_run, tmp_path, capsys):
    out, res = quick_run
    assert (out / "crops.npz").exists()
    report = out / "REPORT.md"
    report.write_text("stale", encoding="utf-8")
    assert main(["bench", "--replot", "--out", str(out)]) == 0
    assert "Recommended msat settings" in report.read_text(encoding="utf-8")
    with open(out / "results.json", encoding="utf-8") as fh:
        assert json.load(fh) == res  # results untouched
    assert main(["bench", "--replot", "--out", str(tmp_path)]) == 2
    assert "not found" in capsys.readouterr().err
    (tmp_path / "results.json").write_text('{"schema": "other"}', encoding="utf-8")
    assert main(["bench", "--replot", "--out", str(tmp_path)]) == 2
    assert "not a parasat bench results file" in capsys.readouterr().err


def test_crops_round_trip(tmp_path):
    from parasat.bench.report import load_crops, save_crops

    crops = {"scene-a": {"truth (screen)": np.full((3, 4, 3), 0.5), "_truth": np.zeros(3)},
             "scene-b": {"x": np.zeros((2, 2, 3))}}
    save_crops(crops, str(tmp_path / "c.npz"))
    back = load_crops(str(tmp_path / "c.npz"))
    assert set(back) == {"scene-a", "scene-b"} and set(back["scene-a"]) == {"truth (screen)"}
    assert np.allclose(back["scene-a"]["truth (screen)"], 0.5)
    assert load_crops(str(tmp_path / "missing.npz")) == {}


def test_failed_cycles_run_is_recorded_not_fatal(tmp_path, capsys):
    if not HAVE_BPY:
        pytest.skip("needs a Python with bpy for the availability probe")
    bad = tmp_path / "broken_cycles.py"
    bad.write_text("import sys\nsys.stderr.write('bench_cycles: error: broken on purpose\\n')\nsys.exit(1)\n")
    out = tmp_path / "out"
    assert main(["bench", "--quick", "--res", "16", "16", "--scenes", "checker-plane", "--no-oiio", "--no-scaling",
                 "--quiet", "--cycles-script", str(bad), "--out", str(out)]) == 0
    res = json.loads((out / "results.json").read_text(encoding="utf-8"))
    assert res["cycles"]["available"] is False and "broken on purpose" in res["cycles"]["reason"]
    assert "Cycles failed" in capsys.readouterr().err
    assert "the Cycles run failed" in (out / "REPORT.md").read_text(encoding="utf-8")
