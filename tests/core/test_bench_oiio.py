"""OpenImageIO TextureSystem comparison (parasat.bench.oiio).

Tolerances were measured with OpenImageIO 3.0.21 (the figures are in each test);
they bound OIIO's own filter (Gaussian-weighted probes along the major axis of an
ellipse, bilinear within MIP levels), not a box.
"""
from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest

oiio = pytest.importorskip("OpenImageIO")

from parasat.errors import ParasatError  # noqa: E402
from parasat.filters import filter_footprints  # noqa: E402
from parasat.texture import Texture  # noqa: E402
from parasat.bench import oiio as bo  # noqa: E402

TINY = 1e-6  # UV per pixel: a magnified (point-like) lookup


def texel_centres(h, w):
    """All texel centres in parasat UV, and their (row, column)."""
    i, j = np.meshgrid(np.arange(h), np.arange(w), indexing="ij")
    i, j = i.ravel(), j.ravel()
    return np.stack([(j + 0.5) / w, (i + 0.5) / h], axis=1), i, j


def tiny_jacobians(n):
    return np.tile(np.eye(2) * TINY, (n, 1, 1))


def random_footprints(n, size, lo, hi, amax, seed):
    """Random centres, major axis log-uniform in [lo, hi] texels, anisotropy up to amax,
    random rotation and shear (so the Jacobian is not symmetric), in UV per pixel."""
    rng = np.random.default_rng(seed)
    uv = rng.random((n, 2))
    major = np.exp(rng.uniform(np.log(lo), np.log(hi), n))
    aniso = np.exp(rng.uniform(0.0, np.log(amax), n))
    th = rng.uniform(0.0, np.pi, n)
    shear = rng.uniform(-0.5, 0.5, n)
    c, s = np.cos(th), np.sin(th)
    a = np.stack([c, s], 1) * major[:, None]
    b = (np.stack([-s, c], 1) + shear[:, None] * np.stack([c, s], 1)) * (major / aniso)[:, None]
    return uv, np.stack([a, b], axis=2) / np.asarray(size, dtype=float)[None, :, None]


def test_version_is_the_installed_one():
    assert bo.oiio_version() == oiio.VERSION_STRING


def test_texture_file_level0_is_the_input_flipped(tmp_path):
    rng = np.random.default_rng(0)
    px = rng.random((37, 53, 4)) * np.array([1.0, 1.0, 1.0, 0.5])  # non-square, odd, alpha < 1
    tex = Texture(px, "mirror")
    path = bo.make_oiio_texture(tex, tmp_path / "t.tx")
    inp = oiio.ImageInput.open(path)
    try:
        spec = inp.spec()
        assert (spec.width, spec.height, spec.nchannels) == (53, 37, 4)
        assert spec.tile_width > 0 and spec.get_string_attribute("wrapmodes") == "mirror,mirror"
        level0 = np.asarray(inp.read_image(0, 0, 0, 4, "float"))
        levels = 1
        while inp.seek_subimage(0, levels):
            levels += 1
    finally:
        inp.close()
    # scanline 0 of the file is the top row (parasat row H-1)
    np.testing.assert_array_equal(level0, px[::-1].astype(np.float32))
    assert levels == 6  # 53x37, 26x18, 13x9, 6x4, 3x2, 1x1


@pytest.mark.parametrize("dtype,top", [(np.uint8, 256), (np.uint16, 65536)])
def test_integer_textures_are_stored_unscaled(tmp_path, dtype, top):
    px = np.random.default_rng(1).integers(0, top, (6, 9, 3)).astype(dtype)
    tex = Texture(px, "repeat")
    uv, i, j = texel_centres(6, 9)
    vals, _ = bo.oiio_filter_footprints(tex, uv, tiny_jacobians(len(i)), mode="closest", workdir=tmp_path)
    np.testing.assert_array_equal(vals, px[i, j].astype(np.float64))


@pytest.mark.parametrize("channels", [1, 2, 3, 4, 5])
def test_closest_lookups_at_texel_centres_return_the_texel(channels):
    rng = np.random.default_rng(channels)
    px = rng.random((13, 21, channels))
    tex = Texture(px, "repeat")
    uv, i, j = texel_centres(13, 21)
    vals, info = bo.oiio_filter_footprints(tex, uv, tiny_jacobians(len(i)), mode="closest")
    assert vals.shape == (13 * 21, channels) and vals.dtype == np.float64
    np.testing.assert_array_equal(vals, px[i, j].astype(np.float32))
    assert info["lookups"] == 13 * 21


def test_orientation_with_an_asymmetric_texture():
    # one bright texel at row 1 (near the bottom, v ~ 1.5/8) and column 5 (u ~ 5.5/12)
    px = np.zeros((8, 12))
    px[1, 5] = 1.0
    tex = Texture(px, "clip")
    uv = np.array([[5.5 / 12, 1.5 / 8], [5.5 / 12, 6.5 / 8], [6.5 / 12, 1.5 / 8]])
    for mode in ("closest", "box"):
        vals, _ = bo.oiio_filter_footprints(tex, uv, tiny_jacobians(3), mode=mode)
        np.testing.assert_allclose(vals[:, 0], [1.0, 0.0, 0.0], atol=1e-5)


def test_default_mode_magnifies_with_a_bspline():
    # documented OIIO behaviour: SmartBicubic is the (approximating) uniform cubic
    # B-spline, weights (1/6, 4/6, 1/6) per axis at a texel centre
    px = np.zeros((16, 16))
    px[5, 7] = 1.0
    tex = Texture(px, "repeat")
    uv = np.array([[7.5, 5.5], [8.5, 5.5], [7.5, 6.5], [8.5, 6.5]]) / 16
    vals, _ = bo.oiio_filter_footprints(tex, uv, tiny_jacobians(4), mode="default")
    np.testing.assert_allclose(vals[:, 0], [16 / 36, 4 / 36, 4 / 36, 1 / 36], atol=1e-6)


def test_wrap_modes_outside_the_unit_square():
    # magnified lookups at texel centres outside [0, 1)^2 (centres, not texel edges:
    # OIIO's closest interpolation rounds a tie at a texel edge to the lower texel)
    rng = np.random.default_rng(2)
    h, w = 10, 16
    px = rng.random((h, w, 3)) + 0.5  # no zero texels
    cu = lambda j: (j + 0.5) / w  # noqa: E731
    cv = lambda i: (i + 0.5) / h  # noqa: E731
    uv = np.array([[1 + cu(4), cv(5)],       # right of the texture
                   [cu(8), -1 + cv(7)],      # below it (v < 0)
                   [-3 + cu(1), cv(5)],      # three periods to the left
                   [1000 + cu(4), cv(5)]])   # far away (reduced before the float32 lookup)
    expected = {
        "repeat": [px[5, 4], px[7, 8], px[5, 1], px[5, 4]],
        "extend": [px[5, w - 1], px[0, 8], px[5, 0], px[5, w - 1]],
        "clip": [np.zeros(3)] * 4,
        # mirror: period 2, odd periods reflected: u = 1 + a -> 1 - a (column w-1-j),
        # v = -1 + b -> 1 - b (row h-1-i), u = -3 + a = -1 + a (mod 2) -> 1 - a
        "mirror": [px[5, w - 1 - 4], px[h - 1 - 7, 8], px[5, w - 1 - 1], px[5, 4]],
    }
    for wrap, exp in expected.items():
        tex = Texture(px, wrap)
        vals, info = bo.oiio_filter_footprints(tex, uv, tiny_jacobians(4), mode="closest")
        np.testing.assert_array_equal(vals, np.array(exp, dtype=np.float32), err_msg=wrap)
        assert info["options"]["swrap"] == info["options"]["twrap"] == bo._WRAP_MEMBER[bo.WRAP_TO_OIIO[wrap]]
        # parasat's own point filter agrees on every wrap mode
        np.testing.assert_array_equal(filter_footprints(tex, uv, tiny_jacobians(4), "point"), np.array(exp), err_msg=wrap)


def test_periodic_and_black_differ_at_the_border():
    # constant texture, 8x8-texel footprints centred on the left edge, a corner and
    # the top edge: repeat keeps the constant, clip (OIIO black) loses the part
    # outside, as the exact box filter does (1/2, 1/4, 1/2 of the value 2). OIIO
    # takes one probe for an isotropic footprint, at the MIP level whose texel matches
    # the footprint; with bilinear (or B-spline) weights half (a quarter) of that
    # probe falls outside, giving exactly 1.0 / 0.5 / 1.0 (measured). Closest
    # interpolation is left out: its single probe sits on a texel edge and rounds to
    # the outside texel (0.0).
    tex_r = Texture(np.full((32, 32), 2.0), "repeat")
    tex_c = Texture(np.full((32, 32), 2.0), "clip")
    uv = np.array([[0.0, 0.5], [0.0, 0.0], [0.5, 1.0]])
    J = np.tile(np.eye(2) * 8 / 32, (3, 1, 1))
    for mode in ("default", "box"):
        vr, _ = bo.oiio_filter_footprints(tex_r, uv, J, mode=mode)
        vc, _ = bo.oiio_filter_footprints(tex_c, uv, J, mode=mode)
        np.testing.assert_allclose(vr[:, 0], 2.0, atol=1e-5)
        np.testing.assert_allclose(vc[:, 0], [1.0, 0.5, 1.0], atol=1e-5, err_msg=mode)
    exact = filter_footprints(tex_c, uv, J, "exact")[:, 0]
    np.testing.assert_allclose(exact, [1.0, 0.5, 1.0], atol=1e-12)


@pytest.mark.parametrize("wrap", ["repeat", "extend", "mirror"])
def test_constant_texture_under_big_anisotropic_footprints(wrap):
    tex = Texture(np.full((24, 40, 3), [0.25, 0.5, 3.0]), wrap)
    uv, J = random_footprints(300, (40, 24), lo=20, hi=400, amax=60, seed=3)
    for mode in bo.MODES:
        vals, _ = bo.oiio_filter_footprints(tex, uv * 3 - 1, J, mode=mode)  # centres also outside [0,1)
        np.testing.assert_allclose(vals, np.broadcast_to([0.25, 0.5, 3.0], vals.shape), rtol=2e-6, err_msg=mode)


def test_strongly_minified_checker_averages_one_half():
    # 3-texel squares (period 6) on a 96x90 texture (non power of two: odd MIP levels
    # are resampled bilinearly by OIIO), near-isotropic footprints 30-90 texels wide,
    # i.e. spanning 5-15 periods. Measured max |value - 0.5|: default and box
    # 0.012, closest 0.017; the exact box average itself deviates by up to
    # 0.023 (partial periods). Tolerance: max 0.03, mean 0.005 (a filter that did not
    # average would be off by 0.5).
    h, w = 90, 96
    y, x = np.mgrid[0:h, 0:w]
    tex = Texture((((x // 3) + (y // 3)) % 2).astype(float), "repeat")
    rng = np.random.default_rng(5)
    n = 500
    uv = rng.random((n, 2))
    th = rng.uniform(0, np.pi, n)
    size = rng.uniform(30, 90, n)
    c, s = np.cos(th), np.sin(th)
    J = np.stack([np.stack([c, s], 1), np.stack([-s, c], 1)], 2) * size[:, None, None] / np.array([w, h])[None, :, None]
    for mode in bo.MODES:
        vals, _ = bo.oiio_filter_footprints(tex, uv, J, mode=mode)
        dev = np.abs(vals[:, 0] - 0.5)
        assert dev.max() < 0.03, (mode, dev.max())
        assert dev.mean() < 0.005, (mode, dev.mean())


def test_error_against_exact_on_random_footprints():
    # 64x48 uniform noise, 2000 footprints 1-16 texels, anisotropy up to 8, rotated and
    # sheared. Measured RMSE against "exact" (2 textures x 3 footprint seeds): default
    # 0.062-0.065, box 0.046-0.047, closest 0.071-0.073; max error
    # 0.45 / 0.38 / 0.62. Bounds: RMSE < 0.1, max < 0.8. For scale: point sampling
    # gives RMSE 0.25 and the texture mean 0.12 on these footprints, so an unfiltered
    # lookup fails; footprints mirrored in v (dt with the wrong sign) measured
    # 0.069-0.074 with box, at least 1.45x the right sign (asserted: 1.2x).
    rng = np.random.default_rng(3)
    tex = Texture(rng.random((48, 64, 3)), "repeat")
    uv, J = random_footprints(2000, (64, 48), lo=1, hi=16, amax=8, seed=0)
    exact = filter_footprints(tex, uv, J, "exact")
    rmse = {}
    for mode in bo.MODES:
        vals, info = bo.oiio_filter_footprints(tex, uv, J, mode=mode)
        assert np.isfinite(vals).all()
        err = vals - exact
        rmse[mode] = float(np.sqrt(np.mean(err ** 2)))
        assert rmse[mode] < 0.1, (mode, rmse[mode])
        assert np.abs(err).max() < 0.8, mode
    # mirroring the footprints in v (the wrong sign for dt) must do worse than the right sign
    mirrored, _ = bo.oiio_filter_footprints(tex, uv, J * np.array([1.0, -1.0])[None, :, None], mode="box")
    assert np.sqrt(np.mean((mirrored - exact) ** 2)) > 1.2 * rmse["box"]


def test_info_schema_and_progress(tmp_path):
    tex = Texture(np.random.default_rng(4).random((16, 16, 3)), "extend")
    uv, J = random_footprints(10000, (16, 16), lo=0.5, hi=8, amax=4, seed=4)
    calls = []
    vals, info = bo.oiio_filter_footprints(tex, uv, J, workdir=tmp_path, mode="box",
                                           progress=lambda done, total: calls.append((done, total)))
    assert calls == [(4096, 10000), (8192, 10000), (10000, 10000)]
    assert set(info) >= {"oiio_version", "mode", "options", "lookups", "seconds", "us_per_lookup",
                         "texture_file_seconds"}
    assert info["mode"] == "box" and info["lookups"] == 10000
    assert info["options"]["interpmode"] == "Bilinear" and info["options"]["anisotropic"] == 64
    assert info["options"]["mipmode"] == "Aniso" and info["options"]["swrap"] == "Clamp"
    assert info["seconds"] > 0 and info["texture_file_seconds"] > 0
    assert info["us_per_lookup"] == pytest.approx(info["seconds"] / 10000 * 1e6)
    assert info["mip_levels"] == 5
    assert [p.suffix for p in tmp_path.iterdir()] == [".tx"]  # the file is kept in workdir
    default = bo.oiio_filter_footprints(tex, uv[:10], J[:10])[1]["options"]
    assert default["interpmode"] == "SmartBicubic" and default["anisotropic"] == oiio.TextureOpt().anisotropic
    empty, einfo = bo.oiio_filter_footprints(tex, np.zeros((0, 2)), np.zeros((0, 2, 2)))
    assert empty.shape == (0, 3) and einfo["us_per_lookup"] == 0.0


def test_bad_arguments():
    tex = Texture(np.ones((4, 4)), "repeat")
    with pytest.raises(ValueError, match="unknown OIIO lookup mode"):
        bo.oiio_filter_footprints(tex, np.zeros((1, 2)), np.zeros((1, 2, 2)), mode="ewa")
    with pytest.raises(ValueError, match="non-finite"):
        bo.oiio_filter_footprints(tex, np.full((1, 2), np.nan), np.zeros((1, 2, 2)))


def test_failed_lookup_raises(tmp_path):
    ts = oiio.TextureSystem(False)
    opt, _ = bo._texture_opt(oiio, "default", "repeat")
    with pytest.raises(bo.OIIOError, match="lookup failed") as err:
        bo._run_lookups(ts, str(tmp_path / "missing.tx"), opt, np.full((3, 2), 0.5), np.zeros((3, 4)), 3)
    assert isinstance(err.value, ParasatError)


def test_missing_openimageio_raises_a_clear_error(monkeypatch, tmp_path):
    monkeypatch.setitem(sys.modules, "OpenImageIO", None)  # makes `import OpenImageIO` fail
    assert bo.oiio_version() is None
    tex = Texture(np.ones((4, 4)), "repeat")
    with pytest.raises(bo.OIIOError, match="pip install openimageio") as err:
        bo.oiio_filter_footprints(tex, np.zeros((1, 2)), np.zeros((1, 2, 2)))
    assert isinstance(err.value, ParasatError)
    with pytest.raises(bo.OIIOError, match="pip install openimageio"):
        bo.make_oiio_texture(tex, tmp_path / "t.tx")


def test_module_imports_without_openimageio():
    code = ("import sys; sys.modules['OpenImageIO'] = None; "
            "import parasat, parasat.bench.oiio as m; assert m.oiio_version() is None; print('ok')")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120,
                         env={**os.environ, "PYTHONWARNINGS": "ignore"})
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "ok"
