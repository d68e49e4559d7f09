"""The Cycles side of the benchmark: ``blender_scripts/bench_cycles.py`` run as a subprocess through
:func:`parasat.bench.cycles.render_cycles_series` (pip bpy from this venv; the real ``blender``
binary too when it is on PATH).

Reference for the image checks: parasat's ``exact`` render with ``jacobian="quad"`` (the texture
averaged over each pixel's exact preimage) of the same core scene. Cycles converges to the
screen-space box average; on this small checker view the two differ by far less than Cycles'
noise at 16 samples (measured RMSE over the fully covered pixels, seed 0: 0.39 at 1 sample,
0.08 at 16; Cycles is deterministic for a fixed seed).
"""
import dataclasses
import os
import shutil
import subprocess
import sys

import numpy as np
import pytest
from addon_helpers import interior

from parasat.bench.cycles import (CyclesError, CyclesSettings, cycles_python_available, default_script,
                                  render_cycles_series)
from parasat.errors import ParasatError
from parasat.render import render
from parasat.scenes import builtin

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
SCRIPT = os.path.join(REPO, "blender_scripts", "bench_cycles.py")
RESOLUTION = (32, 24)
SAMPLES = (1, 16)
REPEATS = 2


def small_scene(resolution=RESOLUTION):
    return builtin("checker-plane", resolution)


def reference(scene):
    """parasat exact/quad render with transparent film (alpha = coverage), float64."""
    return render(dataclasses.replace(scene, film_transparent=True), "exact", jacobian="quad").image.astype(np.float64)


@pytest.fixture(scope="module")
def series(tmp_path_factory):
    workdir = tmp_path_factory.mktemp("cycles")
    calls = []
    res = render_cycles_series(small_scene(), SAMPLES, script=SCRIPT, python=sys.executable,
                               settings=CyclesSettings(repeats=REPEATS, seed=0), workdir=str(workdir),
                               progress=lambda d, t: calls.append((d, t)))
    return res, calls, workdir


def rmse_covered(img, ref):
    m = (img[..., 3] == 1.0) & (ref[..., 3] == 1.0)
    assert m.sum() > 100
    return float(np.sqrt(np.mean((img[m, :3] - ref[m, :3]) ** 2)))


def test_series_schema(series):
    res, calls, workdir = series
    w, h = RESOLUTION
    assert res["samples"] == list(SAMPLES)
    assert len(res["times"]) == len(SAMPLES) and all(len(row) == REPEATS for row in res["times"])
    assert all(np.isfinite(t) and t > 0 for row in res["times"] for t in row)
    assert sorted(res["images"]) == list(SAMPLES)
    for img in res["images"].values():
        assert img.shape == (h, w, 4) and img.dtype == np.float64 and np.isfinite(img).all()
    import bpy

    assert res["blender_version"] == bpy.app.version_string
    assert res["device"] == "CPU"
    assert isinstance(res["threads"], int) and res["threads"] >= 1
    assert res["command"][:2] == [sys.executable, SCRIPT]
    assert calls == [(k, 1 + len(SAMPLES) * REPEATS) for k in range(1, 2 + len(SAMPLES) * REPEATS)]
    assert os.listdir(workdir) == []  # the temporary scene and result are removed


def test_coverage_alpha(series):
    res = series[0]
    ref = reference(small_scene())
    ground = interior(ref[..., 3] == 1.0)
    sky = interior(ref[..., 3] == 0.0)
    assert ground.sum() > 100 and sky.sum() > 10
    for img in res["images"].values():
        assert (img[ground, 3] == 1.0).all()
        assert (img[sky] == 0.0).all()
        assert (img[..., :3] <= img[..., 3:] + 1e-6).all()  # premultiplied, white at most


def test_converges_to_box_filtered_texture(series):
    res = series[0]
    ref = reference(small_scene())
    e1, e16 = rmse_covered(res["images"][1], ref), rmse_covered(res["images"][16], ref)
    # Monte Carlo noise falls as 1/sqrt(samples): about 4x from 1 to 16. A texture row flip or a
    # half-texel UV shift would leave e16 near e1.
    assert e16 < 0.5 * e1
    assert e16 < 0.15


def test_threads_fixed(tmp_path):
    res = render_cycles_series(small_scene((8, 6)), [1], script=SCRIPT, settings=CyclesSettings(repeats=1, threads=1),
                               workdir=str(tmp_path))
    assert res["threads"] == 1
    assert res["images"][1].shape == (6, 8, 4)


def test_available():
    import bpy

    assert cycles_python_available(sys.executable) == (True, bpy.app.version_string)
    ok, reason = cycles_python_available("/nonexistent/python3")
    assert not ok and "/nonexistent/python3" in reason


def test_available_without_bpy():
    plain = shutil.which("python3", path="/usr/bin:/bin")
    if plain is None or subprocess.run([plain, "-c", "import bpy"], capture_output=True).returncode == 0:
        pytest.skip("no system python3 without bpy")
    ok, reason = cycles_python_available(plain)
    assert not ok and "bpy" in reason


def test_default_script():
    assert os.path.samefile(default_script(), SCRIPT)


def run_script(*args):
    return subprocess.run([sys.executable, SCRIPT, *map(str, args)], capture_output=True, text=True, timeout=120)


def test_script_missing_scene(tmp_path):
    out = tmp_path / "r.npz"
    proc = run_script("--scene", tmp_path / "missing.npz", "--out", out)
    assert proc.returncode == 1
    assert "bench_cycles: error:" in proc.stderr and str(tmp_path / "missing.npz") in proc.stderr
    assert not out.exists() and os.listdir(tmp_path) == []


@pytest.mark.parametrize("args, message", [
    (("--samples", "0", "4"), "--samples must be integers"),
    (("--samples", "4", "4"), "must not repeat"),
    (("--repeats", "0"), "--repeats must be >= 1"),
    (("--threads", "-1"), "--threads must be"),
])
def test_script_bad_arguments(tmp_path, args, message):
    scene = tmp_path / "s.npz"
    small_scene((8, 6)).save(scene)
    out = tmp_path / "r.npz"
    proc = run_script("--scene", scene, "--out", out, *args)
    assert proc.returncode == 1 and message in proc.stderr
    assert sorted(os.listdir(tmp_path)) == ["s.npz"]


def test_script_unwritable_out(tmp_path):
    scene = tmp_path / "s.npz"
    small_scene((8, 6)).save(scene)
    proc = run_script("--scene", scene, "--out", tmp_path / "no" / "r.npz")
    assert proc.returncode == 1 and "does not exist" in proc.stderr and str(tmp_path / "no") in proc.stderr
    proc = run_script("--scene", scene, "--out", tmp_path)
    assert proc.returncode == 1 and "is a directory" in proc.stderr


def test_script_not_a_scene(tmp_path):
    bad = tmp_path / "bad.npz"
    np.savez(bad, x=np.zeros(3))
    proc = run_script("--scene", bad, "--out", tmp_path / "r.npz")
    assert proc.returncode == 1 and "cannot read scene" in proc.stderr and str(bad) in proc.stderr
    assert not (tmp_path / "r.npz").exists()


def test_scene_without_texture(tmp_path):
    scene = small_scene((8, 6))
    scene.materials[0].image = None
    with pytest.raises(CyclesError, match="no image texture") as info:
        render_cycles_series(scene, [1], script=SCRIPT, settings=CyclesSettings(repeats=1), workdir=str(tmp_path))
    assert isinstance(info.value, ParasatError)
    assert os.listdir(tmp_path) == []


def test_missing_script_and_python(tmp_path):
    with pytest.raises(CyclesError, match="nope.py"):
        render_cycles_series(small_scene((8, 6)), [1], script=str(tmp_path / "nope.py"))
    with pytest.raises(CyclesError, match="cannot start"):
        render_cycles_series(small_scene((8, 6)), [1], script=SCRIPT, python=str(tmp_path / "python-missing"))


@pytest.mark.parametrize("kwargs", [{"samples": []}, {"samples": [0]}, {"samples": [2, 2]}, {"samples": [1.5]},
                                    {"repeats": 0}, {"seed": -1}, {"threads": -2}, {"timeout": 0}])
def test_bad_arguments(kwargs):
    kw = {"samples": [1], **kwargs}
    samples = kw.pop("samples")
    with pytest.raises(ValueError):
        settings = CyclesSettings(**{k: kw.pop(k) for k in ("repeats", "seed", "threads") if k in kw})
        render_cycles_series(small_scene((8, 6)), samples, script=SCRIPT, settings=settings, **kw)


def fake_script(tmp_path, body):
    """A stand-in for bench_cycles.py that writes its pid to pid.txt first."""
    path = tmp_path / "fake.py"
    path.write_text("import os, sys, time\n"
                    f"open({str(tmp_path / 'pid.txt')!r}, 'w').write(str(os.getpid()))\n" + body)
    return str(path)


def assert_dead(tmp_path):
    pid = int((tmp_path / "pid.txt").read_text())
    with pytest.raises(ProcessLookupError):
        os.kill(pid, 0)


def test_failure_quotes_output(tmp_path):
    script = fake_script(tmp_path, "print('some detail', file=sys.stderr)\n"
                                   "print('bench_cycles: error: it broke', file=sys.stderr)\nsys.exit(3)\n")
    with pytest.raises(CyclesError) as info:
        render_cycles_series(small_scene((8, 6)), [1], script=script, workdir=str(tmp_path))
    msg = str(info.value)
    assert "bench_cycles: error: it broke" in msg and "some detail" in msg and "exit status 3" in msg


def test_timeout_kills_child(tmp_path):
    script = fake_script(tmp_path, "print('PROGRESS 1 3', flush=True)\ntime.sleep(120)\n")
    calls = []
    with pytest.raises(CyclesError, match="did not finish within"):
        render_cycles_series(small_scene((8, 6)), [1], script=script, timeout=2, workdir=str(tmp_path),
                             progress=lambda d, t: calls.append((d, t)))
    assert calls in ([], [(1, 3)])  # relayed unless the machine was too busy to start the child in 2 s
    assert_dead(tmp_path)


def test_interrupt_kills_child(tmp_path):
    script = fake_script(tmp_path, "print('PROGRESS 1 3', flush=True)\ntime.sleep(120)\n")

    def interrupt(done, total):
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        render_cycles_series(small_scene((8, 6)), [1], script=script, workdir=str(tmp_path), progress=interrupt)
    assert_dead(tmp_path)


def test_success_without_result(tmp_path):
    script = fake_script(tmp_path, "")
    with pytest.raises(CyclesError, match="wrote no result"):
        render_cycles_series(small_scene((8, 6)), [1], script=script, workdir=str(tmp_path))


@pytest.mark.skipif(shutil.which("blender") is None, reason="the `blender` binary is not on PATH")
def test_blender_binary(tmp_path):
    """Debian's blender 3.4 has no pip parasat: the script finds REPO/core itself."""
    blender = shutil.which("blender")
    ok, version = cycles_python_available(blender)
    assert ok, version
    scene = small_scene()
    res = render_cycles_series(scene, SAMPLES, script=SCRIPT, python=blender, settings=CyclesSettings(repeats=1),
                               workdir=str(tmp_path))
    assert res["blender_version"] == version
    assert res["command"][:2] == [blender, "-b"]
    assert len(res["times"]) == 2 and all(len(r) == 1 and r[0] > 0 for r in res["times"])
    ref = reference(scene)
    e1, e16 = rmse_covered(res["images"][1], ref), rmse_covered(res["images"][16], ref)
    assert e16 < 0.5 * e1 and e16 < 0.15
    assert (res["images"][16][interior(ref[..., 3] == 0.0)] == 0.0).all()


@pytest.mark.parametrize("wrap", ["extend", "clip", "mirror"])
def test_wrap_modes(tmp_path, wrap):
    """The Image Texture node gets the texture's wrap mode: Cycles matches parasat with that mode, not repeat."""
    from parasat.texture import Texture

    scene = small_scene()
    image = scene.materials[0].image
    tex = image.texture
    image.texture = Texture(tex.pixels, wrap=wrap, name=tex.name)
    res = render_cycles_series(scene, [16], script=SCRIPT, settings=CyclesSettings(repeats=1), workdir=str(tmp_path))
    same = rmse_covered(res["images"][16], reference(scene))
    image.texture = tex
    other = rmse_covered(res["images"][16], reference(scene))
    assert same < 0.15 and same < 0.5 * other


@pytest.mark.parametrize("name", ["wood-cylinder", "rock-terrain"])
def test_diffuse_scenes_lit_like_parasat(tmp_path, name):
    """DIFFUSE materials under the scene's sun and world (smooth normals, shadows, world light,
    no bounces) render as parasat shades them (numbers below measured before world light and
    shadows were simulated; the bounds are unchanged). Measured at 64 x 64, 256 samples against the bench's
    screen-space truth: mean difference over fully covered pixels 1.9e-4 (wood-cylinder, mean level
    0.19) and -2.5e-5 (rock-terrain, level 0.13); here at 64 samples against ``exact``."""
    scene = builtin(name, (64, 64))
    res = render_cycles_series(scene, [64], script=SCRIPT, python=sys.executable, settings=CyclesSettings(repeats=1),
                               workdir=str(tmp_path))
    cyc = res["images"][64]
    ours = render(dataclasses.replace(scene, film_transparent=True), "exact", magnification="filter").image
    full = interior((cyc[..., 3] >= 1 - 1e-6) & (ours[..., 3] == 1.0))
    assert full.sum() > 100
    d = (cyc[..., :3] - ours[..., :3])[full]
    level = ours[..., :3][full].mean()
    print(f"\n{name}: mean difference {d.mean():.2e} (level {level:.3f}), RMSE {np.sqrt((d ** 2).mean()):.2e}")
    assert abs(d.mean()) < 0.02 * level and np.sqrt((d ** 2).mean()) < 0.1 * level
