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
    img = render(scene, "point").image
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
        assert {"sat", "msat (16,8,0.5) default"} <= set(gather)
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
