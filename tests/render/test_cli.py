"""End-to-end tests of the ``parasat render`` command."""
import os
import shutil
import subprocess
import sys

import numpy as np
import pytest

from parasat import cli
from parasat.camera import pixel_rays
from parasat.imageio import read_image, write_png
from parasat.scenes import builtin

from render_helpers import need

RES = ("128", "96")


def far_region_mask(w, h):
    """Pixels of the checker-plane image whose ground point is 30-110 m away."""
    scene = builtin("checker-plane", (w, h))
    ys, xs = np.mgrid[0:h, 0:w] + 0.5
    o, d = pixel_rays(scene.camera, xs, ys)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = -o[..., 2] / d[..., 2]
    p = o + t[..., None] * d
    far = (t > 0) & (p[..., 1] > 30) & (p[..., 1] < 110) & (np.abs(p[..., 0]) < 40)
    # without the pixels the plane's far edge (120 m) crosses: their coverage is exact, not 0 or 1
    from parasat import features

    cross = features.mark_pixels(features.feature_segments(scene), w, h)
    return far & (features.pixel_reasons(cross, w, h) == 0)


def run(*args):
    return cli.main(list(args))


def test_end_to_end_msat_is_grey_far_away_where_point_aliases(tmp_path, capsys):
    need("msat", "point")
    far = far_region_mask(128, 96)
    assert far.sum() > 300
    out = {}
    for method in ("msat", "point"):
        exr, png = tmp_path / f"{method}.exr", tmp_path / f"{method}.png"
        assert run("render", "--scene", "checker-plane", "--filter", method, "--res", *RES, "--out", str(exr),
                   "--png", str(png)) == 0
        text = capsys.readouterr()
        assert "Render plan" in text.out and "pixels in" in text.out and method in text.out
        img = read_image(exr)
        assert img.shape == (96, 128, 4)
        out[method] = img[:, :, 0][far]
        prev = read_image(png)
        assert prev.shape == (96, 128, 4)
    msat, point = out["msat"], out["point"]
    assert abs(msat.mean() - 0.5) < 0.03
    assert msat.std() < 0.12  # grey: the squares are smaller than a pixel there
    assert point.std() > 0.4  # point sampling: black or white at random (aliasing)
    assert set(np.unique(point)) <= {0.0, 1.0}
    assert sorted(os.listdir(tmp_path)) == ["msat.exr", "msat.png", "point.exr", "point.png"]


def test_plan_prints_and_writes_nothing(tmp_path, capsys):
    need("msat")
    assert run("render", "--scene", "wood-cylinder", "--plan", "--res", "64", "48", "--sub", "2", "4", "--k",
               "0.5", "--out", str(tmp_path / "x.exr")) == 0
    text = capsys.readouterr().out
    assert "Render plan for scene 'wood-cylinder'" in text and "lighting     DIFFUSE" in text and "shadows" in text
    assert "subdivisions=(2, 4)" in text and "k=0.5" in text
    assert os.listdir(tmp_path) == []


@pytest.mark.parametrize("args, message", [
    (["--filter", "nope"], "invalid choice"),
    (["--filter", "point", "--sub", "2", "4"], "applies only"),
    (["--k", "3"], "k must be"),
    (["--res", "0", "10"], "--res"),
    (["--tile", "0"], "--tile"),
    (["--jacobian", "central", "--central-step", "-1"], "central_step"),
    (["--half", "--out", "P"], "--half"),
    (["SCENE", "--scene", "checker-plane"], "not both"),
    (["MISSING.npz"], "not found"),
    (["CORRUPT.npz"], "cannot read scene"),
    (["--texture", "MISSING.png"], "cannot read texture"),
    (["--out", "OUT.tiff"], "extension"),
    (["--out", "NODIR/x.exr"], "does not exist"),
    ([], "needs --out"),
])
def test_bad_arguments_exit_2_and_leave_nothing(tmp_path, capsys, args, message):
    need("point", "msat")
    corrupt = tmp_path / "in" / "corrupt.npz"
    corrupt.parent.mkdir()
    corrupt.write_bytes(b"PK\x03\x04 nonsense")
    scene = tmp_path / "in" / "scene.npz"
    builtin("checker-plane", (8, 6)).save(scene)
    subs = {"SCENE": str(scene), "MISSING.npz": str(tmp_path / "in" / "missing.npz"), "CORRUPT.npz": str(corrupt),
            "MISSING.png": str(tmp_path / "in" / "missing.png"), "OUT.tiff": str(tmp_path / "o" / "x.tiff"),
            "NODIR/x.exr": str(tmp_path / "nodir" / "x.exr"), "P": str(tmp_path / "o" / "p.png")}
    args = [subs.get(a, a) for a in args]
    out_dir = tmp_path / "o"
    out_dir.mkdir()
    if "--out" not in args and "--plan" not in args and message != "needs --out":
        args += ["--out", str(out_dir / "x.exr")]
    code = run("render", *args)
    err = capsys.readouterr().err
    assert code == 2
    assert message in err
    assert os.listdir(out_dir) == []
    assert sorted(os.listdir(tmp_path / "in")) == ["corrupt.npz", "scene.npz"]


def test_failed_render_keeps_existing_output(tmp_path, capsys, monkeypatch):
    need("point")
    exr = tmp_path / "out.exr"
    assert run("render", "--filter", "point", "--res", "16", "12", "--out", str(exr), "-q") == 0
    before = exr.read_bytes()
    def interrupted(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr("parasat.batch.render", interrupted)  # the CLI renders through batch.render_scene
    assert run("render", "--filter", "point", "--res", "32", "24", "--out", str(exr), "-q") == 130
    assert exr.read_bytes() == before
    assert os.listdir(tmp_path) == ["out.exr"]
    assert "nothing was written" in capsys.readouterr().err


def test_texture_option_replaces_the_scene_texture(tmp_path, capsys):
    need("msat")
    grey = np.full((8, 8, 3), 0.25)
    tex = tmp_path / "grey.png"
    write_png(tex, grey)  # sRGB-encoded 8-bit file of linear 0.25
    scene = tmp_path / "s.npz"
    builtin("checker-plane", (32, 24)).save(scene)
    out = tmp_path / "o.exr"
    assert run("render", str(scene), "--texture", str(tex), "--out", str(out), "-q") == 0
    img = read_image(out)
    far = far_region_mask(32, 24)
    ground = far | (np.arange(24)[:, None] < 8)
    np.testing.assert_allclose(img[:, :, :3][ground], 0.25, atol=0.003)  # decoded to linear (auto = sRGB)
    assert run("render", str(scene), "--texture", str(tex), "--colorspace", "linear", "--out", str(out), "-q") == 0
    img = read_image(out)
    assert abs(img[:, :, 0][ground].mean() - 137 / 255) < 0.003  # the encoded value, left as is


def test_console_script_help_and_exit_codes(tmp_path):
    exe = shutil.which("parasat", path=os.path.dirname(sys.executable))
    cmd = [exe] if exe else [sys.executable, "-m", "parasat.cli"]
    res = subprocess.run(cmd + ["render", "--help"], capture_output=True, text=True, timeout=120)
    assert res.returncode == 0 and "--filter" in res.stdout and "--jacobian" in res.stdout
    res = subprocess.run(cmd + ["render", "--filter", "point", "--out", str(tmp_path / "nope" / "x.exr")],
                         capture_output=True, text=True, timeout=120)
    assert res.returncode == 2 and "does not exist" in res.stderr
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert res.returncode == 2


def test_plain_progress_bar_without_tqdm(monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "tqdm", None)  # import tqdm -> ImportError
    bar = cli._Progress(True)
    assert bar.bar is None
    for f in (0.25, 0.5, 1.0):
        bar(f)
    bar.close()
    err = capsys.readouterr().err
    assert "render [#####" in err and "100%" in err
    quiet = cli._Progress(False)
    quiet(0.5)
    quiet.close()
    assert capsys.readouterr().err == ""


def test_processes_option(tmp_path):
    # a fresh process (this one may not fork): the progress bar starts no thread, so the
    # render is shared among 2 processes and the image is that of one process
    exe = shutil.which("parasat", path=os.path.dirname(sys.executable))
    cmd = [exe] if exe else [sys.executable, "-m", "parasat.cli"]
    outs = {}
    for n in ("1", "2"):
        outs[n] = tmp_path / f"p{n}.png"
        res = subprocess.run(cmd + ["render", "--scene", "wood-cylinder", "--res", "96", "72", "--tile", "16",
                                    "--processes", n, "--png", str(outs[n])], capture_output=True, text=True,
                             timeout=300)
        assert res.returncode == 0, res.stderr
        assert ("on 2 processes" in res.stdout) == (n == "2")
        assert "Traceback" not in res.stderr and "Terminated" not in res.stderr  # workers end quietly
    np.testing.assert_array_equal(read_image(outs["1"]), read_image(outs["2"]))
    assert run("render", "--processes", "0", "--png", str(tmp_path / "x.png")) == 2
    assert not (tmp_path / "x.png").exists()
