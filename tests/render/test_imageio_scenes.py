"""Image I/O round trips, atomic writes, built-in scenes and scene files."""
import os

import numpy as np
import pytest

from parasat import imageio
from parasat.errors import OutputError
from parasat.imageio import linear_to_srgb, read_image, srgb_to_linear, write_exr, write_png
from parasat.render import render
from parasat.scene import Scene
from parasat.scenes import NAMES, builtin, checker_texture, wood_texture

from render_helpers import first_available


def leftovers(directory):
    return [n for n in os.listdir(directory) if n.startswith(".parasat-")]


def test_srgb_transfer_functions():
    x = np.linspace(0, 1, 1001)
    np.testing.assert_allclose(srgb_to_linear(linear_to_srgb(x)), x, atol=1e-12)
    assert srgb_to_linear(0.5) == pytest.approx(0.21404114, rel=1e-6)
    assert linear_to_srgb(0.0031308) == pytest.approx(0.04045, rel=1e-3)
    assert linear_to_srgb(2.0) == pytest.approx(1.0, abs=1e-15) and linear_to_srgb(-1.0) == 0.0


def test_exr_round_trip_float_and_half(tmp_path):
    rng = np.random.default_rng(0)
    img = (rng.random((13, 17, 4)) * 4 - 1).astype(np.float32)
    img[0, 0] = [5.0, -2.0, 0.0, 1.0]
    p = tmp_path / "a.exr"
    write_exr(p, img)
    back = read_image(p)  # auto: float stays linear
    assert back.shape == (13, 17, 4) and back.dtype == np.float64
    np.testing.assert_array_equal(back.astype(np.float32), img)  # row order kept (row 0 bottom)
    write_exr(p, img, half=True)
    back = read_image(p)
    np.testing.assert_allclose(back, img, rtol=1e-3, atol=1e-3)
    import OpenEXR
    with OpenEXR.File(str(p), separate_channels=True) as f:
        ch = f.channels()
        assert set(ch) == {"R", "G", "B", "A"}
        assert ch["R"].pixels.dtype == np.float16
        # EXR stores the top row first: our row 12 is the file's first row
        np.testing.assert_allclose(ch["R"].pixels[0], img[12, :, 0], rtol=1e-3, atol=1e-3)


def test_png_round_trip_8_and_16_bit(tmp_path):
    rng = np.random.default_rng(1)
    img = rng.random((9, 11, 4))
    p = tmp_path / "a.png"
    write_png(p, img)
    back = read_image(p)  # auto: sRGB decoded for 8-bit
    enc = linear_to_srgb(img[:, :, :3])
    np.testing.assert_allclose(linear_to_srgb(back[:, :, :3]), enc, atol=0.5 / 255 + 1e-9)
    np.testing.assert_allclose(back[:, :, 3], img[:, :, 3], atol=0.5 / 255 + 1e-9)  # alpha not decoded
    raw = read_image(p, colorspace="linear")
    np.testing.assert_allclose(raw[:, :, :3], enc, atol=0.5 / 255 + 1e-9)
    write_png(p, img, bit_depth=16)
    back = read_image(p)
    np.testing.assert_allclose(back, img, atol=1e-4)
    # the file is a valid PNG for other readers, top row first
    PIL = pytest.importorskip("PIL.Image")
    with PIL.open(p) as im:
        assert im.size == (11, 9)


def test_png_reader_handles_every_row_filter(tmp_path):
    PIL = pytest.importorskip("PIL.Image")
    rng = np.random.default_rng(2)
    a = (rng.random((31, 45, 3)) * 255).astype(np.uint8)
    a[:, :15] = np.linspace(0, 255, 15).astype(np.uint8)[None, :, None]  # smooth part: Sub/Up/Paeth rows
    PIL.fromarray(a).save(tmp_path / "p.png")
    np.testing.assert_array_equal(imageio._read_png_native(str(tmp_path / "p.png")), a)
    grey = (rng.random((20, 30)) * 65535).astype(np.uint16)
    PIL.fromarray(grey).save(tmp_path / "g.png")
    back = read_image(tmp_path / "g.png", colorspace="linear")
    np.testing.assert_allclose(back[::-1, :, 0], grey / 65535.0)
    PIL.fromarray(a).save(tmp_path / "p.jpg", quality=95)
    jpg = read_image(tmp_path / "p.jpg", colorspace="linear")
    assert jpg.shape == (31, 45, 3) and np.abs(jpg[::-1, :, :][:, 2:13] * 255 - a[:, 2:13]).mean() < 4  # smooth part


def test_read_image_errors(tmp_path):
    with pytest.raises(FileNotFoundError):
        read_image(tmp_path / "missing.png")
    bad = tmp_path / "bad.png"
    bad.write_bytes(b"not an image at all")
    with pytest.raises(ValueError, match="bad.png"):
        read_image(bad)
    with pytest.raises(ValueError, match="colorspace"):
        read_image(bad, colorspace="rec709")


def test_failed_write_leaves_existing_file_and_no_temp(tmp_path, monkeypatch):
    p = tmp_path / "keep.exr"
    write_exr(p, np.zeros((4, 4, 4)))
    before = p.read_bytes()
    import OpenEXR

    class Boom:
        def __init__(self, *a, **k):
            pass

        def __enter__(self):
            return self

        def __exit__(self, *a):
            return False

        def write(self, path):
            with open(path, "wb") as fh:
                fh.write(b"partial")
            raise RuntimeError("disk full")

    monkeypatch.setattr(OpenEXR, "File", Boom)
    from parasat.errors import OutputError

    with pytest.raises(OutputError, match="disk full"):  # the library's failure, as a clean output error
        write_exr(p, np.ones((4, 4, 4)))
    assert p.read_bytes() == before
    assert leftovers(tmp_path) == []
    monkeypatch.undo()
    q = tmp_path / "keep.png"
    write_png(q, np.zeros((3, 3, 4)))
    before = q.read_bytes()
    monkeypatch.setattr(imageio.os, "replace", lambda *a: (_ for _ in ()).throw(OSError(28, "No space left")))
    with pytest.raises(OutputError, match="keep.png"):
        write_png(q, np.ones((3, 3, 4)))
    assert q.read_bytes() == before and leftovers(tmp_path) == []


def test_written_files_get_normal_permissions(tmp_path):
    mask = os.umask(0o022)
    try:
        write_png(tmp_path / "a.png", np.zeros((2, 2, 4)))
        write_exr(tmp_path / "a.exr", np.zeros((2, 2, 4)))
        builtin("checker-plane", (4, 3)).save(tmp_path / "s.npz")
        for name in ("a.png", "a.exr", "s.npz"):
            assert (tmp_path / name).stat().st_mode & 0o777 == 0o644, name
        os.chmod(tmp_path / "a.png", 0o640)  # an existing file keeps its mode
        write_png(tmp_path / "a.png", np.ones((2, 2, 4)))
        assert (tmp_path / "a.png").stat().st_mode & 0o777 == 0o640
    finally:
        os.umask(mask)


def test_unwritable_destination_raises_output_error(tmp_path):
    missing = tmp_path / "no" / "such" / "dir" / "x.png"
    with pytest.raises(OutputError, match="x.png"):
        write_png(missing, np.zeros((2, 2, 4)))
    with pytest.raises(OutputError, match="directory"):
        write_exr(tmp_path, np.zeros((2, 2, 4)))
    if os.geteuid() != 0:  # root ignores permission bits
        ro = tmp_path / "ro"
        ro.mkdir()
        ro.chmod(0o500)
        with pytest.raises(OutputError, match="ro"):
            write_png(ro / "x.png", np.zeros((2, 2, 4)))
    assert isinstance(OutputError("x"), OSError)


def test_builtin_scenes_are_deterministic_and_sized():
    for name in NAMES:
        a, b = builtin(name), builtin(name, resolution=(40, 30))
        assert (a.camera.resolution_x, a.camera.resolution_y) == (512, 384)
        assert (b.camera.resolution_x, b.camera.resolution_y) == (40, 30)
        np.testing.assert_array_equal(a.materials[0].image.texture.pixels, b.materials[0].image.texture.pixels)
    with pytest.raises(ValueError, match="unknown built-in scene"):
        builtin("teapot")
    with pytest.raises(ValueError, match="resolution"):
        builtin("checker-plane", (0, 10))
    chk = checker_texture(2, 8)
    assert chk.shape == (16, 16) and chk.mean() == 0.5 and chk[0, 0] == 0 and chk[0, 8] == 1
    wood = wood_texture(64)
    assert wood.shape == (64, 64, 3) and 0 < wood.min() and wood.max() < 1
    assert np.array_equal(wood, wood_texture(64)) and not np.array_equal(wood, wood_texture(64, seed=8))
    # periodic: the wrap-around step is no larger than typical neighbour steps
    step = np.abs(np.diff(wood, axis=1)).mean()
    assert np.abs(wood[:, 0] - wood[:, -1]).mean() < 3 * step


def test_scene_file_round_trip_renders_identically(tmp_path):
    method = first_available("msat", "sat", "point")
    # the dense knot is the torus knot's mesh generator at 262k triangles: its round trip is
    # the same code, and rendering it takes a minute
    for name in [n for n in NAMES if n != "dense-knot"]:
        scene = builtin(name, resolution=(48, 36))
        p = tmp_path / f"{name}.npz"
        scene.save(p)
        loaded = Scene.load(p)
        assert loaded.film_transparent is False
        for m0, m1 in zip(scene.meshes, loaded.meshes):
            assert (m0.normals is None) == (m1.normals is None)
            if m0.normals is not None:
                np.testing.assert_array_equal(m0.normals, m1.normals)
        a = render(scene, method).image
        b = render(loaded, method).image
        np.testing.assert_array_equal(a, b)
    assert leftovers(tmp_path) == []
