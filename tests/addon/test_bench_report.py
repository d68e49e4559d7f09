"""`make bench`'s report (tests/bench/bench_viewer.py) end to end in its quick mode: parasat
rows, Cycles (plain and adaptive, pip bpy in a subprocess) and the screen-space truth on
the torus knot at 128 x 96, written as REPORT.md and report.json; and the Cycles bench
script's Principled materials and adaptive sampling, which the knot scenes need."""
import dataclasses
import json
import os
import sys

import numpy as np
import pytest

from parasat.bench.cycles import CyclesSettings, render_cycles_series
from parasat.render import render
from parasat.scenes import builtin

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
sys.path.insert(0, os.path.join(REPO, "tests", "bench"))
import bench_viewer  # noqa: E402

SCRIPT = os.path.join(REPO, "blender_scripts", "bench_cycles.py")


def test_quick_report_of_the_knot(tmp_path):
    result = bench_viewer.main(["--quick", "--out", str(tmp_path), "--cache", "", "--scenes", "torus-knot"])
    md = (tmp_path / "REPORT.md").read_text()
    saved = json.loads((tmp_path / "report.json").read_text())
    assert (tmp_path / "report-pareto.png").stat().st_size > 0
    assert "## torus-knot" in md and "Quick mode" in md and "adaptive" in md and "Peak resident memory" in md
    (sr,) = saved["scenes"]
    assert sr["resolution"] == [128, 96] and sr["triangles"] == 18432
    rows = {r["label"]: r for r in sr["parasat"]}
    assert set(rows) == {label for label, _ in bench_viewer.QUICK_SETTINGS}
    # exact edges make the default more accurate than one coverage sample per pixel
    assert rows["default"]["rmse"] < 0.6 * rows["previous default"]["rmse"]
    assert rows["default"]["edge_pixels"] > 0 and rows["default"]["seconds_by_stage"].get("edges", 0) > 0
    plain, adaptive = sr["cycles"], sr["cycles_adaptive"]
    assert plain["samples"] == bench_viewer.QUICK_SAMPLES and plain["rmse"][1] < plain["rmse"][0]
    assert adaptive["adaptive_threshold"] == bench_viewer.ADAPTIVE_THRESHOLD and len(adaptive["rmse"]) == 1
    assert [lv["level"] for lv in sr["levels"]] == list(bench_viewer.LEVELS)
    assert sr["peak_memory"]["parent_gb"] > 0.01
    assert result["scenes"][0]["truth_residual_rmse"] > 0


def test_model_floor():
    # e^2 = f^2 + v/s with f = 1e-3, v = 1e-3
    spp = [64, 256, 1024]
    err = [float(np.sqrt(1e-6 + 1e-3 / s)) for s in spp]
    assert bench_viewer.model_floor(spp, err) == pytest.approx(1e-3, rel=1e-9)
    assert bench_viewer.model_floor([16], [0.1]) is None
    assert bench_viewer.model_floor([16, 64], [0.1, 0.01]) == 0.0


def test_principled_and_adaptive_cycles(tmp_path):
    """A PRINCIPLED core material renders as a Principled BSDF (not as Emission): Cycles agrees
    with parasat on the torus knot (measured at 96 x 72, 64 spp: mean difference -3.6e-4 of a
    0.114 level over fully covered pixels); adaptive sampling renders the same image within its noise."""
    scene = builtin("torus-knot", (48, 36))
    ours = render(dataclasses.replace(scene, film_transparent=True), "msat").image
    plain = render_cycles_series(scene, [64], script=SCRIPT, settings=CyclesSettings(repeats=1), workdir=str(tmp_path))
    adaptive = render_cycles_series(scene, [64], script=SCRIPT, settings=CyclesSettings(repeats=1, adaptive_threshold=0.05),
                                    workdir=str(tmp_path))
    for img in (plain["images"][64], adaptive["images"][64]):
        full = (img[..., 3] >= 1 - 1e-6) & (ours[..., 3] == 1.0)
        assert full.sum() > 200
        d = (img[..., :3] - ours[..., :3])[full]
        level = ours[..., :3][full].mean()
        assert abs(d.mean()) < 0.03 * level and np.sqrt((d ** 2).mean()) < 0.25 * level


def test_bad_adaptive_threshold():
    with pytest.raises(ValueError, match="adaptive_threshold"):
        render_cycles_series(builtin("checker-plane", (8, 6)), [1], script=SCRIPT,
                             settings=CyclesSettings(repeats=1, adaptive_threshold=1.5))
