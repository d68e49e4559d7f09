"""Texture files in every format the CLI reads: TIFF (8-bit RGB, 16-bit grey), EXR, and
the sRGB/linear decision (``colorspace="auto"``) for each."""
import numpy as np
import pytest

from parasat.imageio import read_image, srgb_to_linear, write_exr

PIL = pytest.importorskip("PIL.Image")


def test_tiff_8bit_rgb_is_exact_and_row_0_is_the_bottom(tmp_path):
    rng = np.random.default_rng(7)
    a = (rng.random((9, 13, 3)) * 255).astype(np.uint8)
    PIL.fromarray(a).save(tmp_path / "t.tif")
    lin = read_image(tmp_path / "t.tif", colorspace="linear")
    assert lin.shape == (9, 13, 3)
    np.testing.assert_array_equal(lin[::-1] * 255.0, a)  # file rows are top first
    auto = read_image(tmp_path / "t.tif")  # 8-bit: auto means sRGB-encoded
    np.testing.assert_allclose(auto, srgb_to_linear(lin), atol=1e-15)


def test_tiff_16bit_grey_keeps_16_bits(tmp_path):
    rng = np.random.default_rng(8)
    g = (rng.random((6, 11)) * 65535).astype(np.uint16)
    PIL.fromarray(g).save(tmp_path / "g.tif")
    back = read_image(tmp_path / "g.tif", colorspace="linear")
    assert back.shape == (6, 11, 1)
    np.testing.assert_allclose(back[::-1, :, 0], g / 65535.0, atol=1e-15)


def test_exr_is_linear_under_auto(tmp_path):
    pytest.importorskip("OpenEXR")
    rng = np.random.default_rng(9)
    rgba = rng.random((5, 7, 4)).astype(np.float32) * 4.0  # HDR values above 1 survive
    write_exr(tmp_path / "t.exr", rgba)
    back = read_image(tmp_path / "t.exr")
    assert back.shape[:2] == (5, 7) and back.shape[2] >= 3
    np.testing.assert_array_equal(back[..., :3], rgba[..., :3].astype(np.float64))
