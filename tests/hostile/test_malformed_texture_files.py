"""Issue 13, causes 6, 7 and 8: hostile texture files.

Cause 6: a PNG cut inside its header raised ``struct.error``; width 0 a raw ValueError.
Cause 7: a 1.2 MB PNG declaring 20000 x 20000 raised a raw MemoryError (the own PNG
decoder had no size check; Pillow's bomb check never ran).
Cause 8: a named pipe as ``--texture`` blocked forever.
Now: only regular files are opened; the declared size is checked against a pixel
limit (67.1 Mpx, ``--max-texture-pixels``/``max_pixels=``) before decompression, and
decompression stops at the size the header implies; truncated or malformed files are
a ValueError naming the file; the CLI exits 2 with one line.
"""
import os
import struct
import tracemalloc
import zlib

import numpy as np
import pytest

from parasat.imageio import encode_png, read_image, write_exr
from parasat.limits import MAX_TEXTURE_PIXELS, LimitError

from hostile_helpers import SMALL, assert_clean_error, run_cli, run_cli_process


def chunk(kind, data):
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)


def png_declaring(w, h, idat, ctype=2):
    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, ctype, 0, 0, 0))
            + chunk(b"IDAT", idat) + chunk(b"IEND", b""))


@pytest.fixture
def good_png(tmp_path):
    data = encode_png(np.random.default_rng(1).random((48, 64, 4)))
    return data


@pytest.mark.parametrize("cut", [12, 20, 29, 33, 45])
def test_png_cut_inside_or_after_the_header_is_a_clear_error(tmp_path, good_png, cut):
    """Cause 6: truncated anywhere in the header or the first chunk -> ValueError naming the file."""
    path = tmp_path / "cut.png"
    path.write_bytes(good_png[:cut])
    with pytest.raises(ValueError, match="cut.png: (truncated|corrupt)"):
        read_image(path)


def test_png_cut_inside_the_image_data_is_a_clear_error(tmp_path, good_png):
    path = tmp_path / "cut.png"
    path.write_bytes(good_png[:len(good_png) // 2])
    with pytest.raises(ValueError, match="truncated PNG"):
        read_image(path)


@pytest.mark.parametrize("w, h", [(0, 48), (64, 0)])
def test_png_of_width_or_height_zero_is_exit_2(tmp_path, capsys, w, h):
    """Cause 6: width 0 (or height 0) -> exit 2 naming the file and the size, via the CLI."""
    path = tmp_path / "zero.png"
    path.write_bytes(png_declaring(w, h, zlib.compress(b"")))
    code, out, err = run_cli(capsys, *SMALL, "--texture", path, "--out", tmp_path / "o.exr")
    assert_clean_error(code, err, "zero.png", f"declared size {w} x {h}")
    assert not (tmp_path / "o.exr").exists()


def test_truncated_exr_is_a_clear_error(tmp_path):
    path = tmp_path / "t.exr"
    write_exr(path, np.random.default_rng(2).random((48, 64, 4)))
    data = path.read_bytes()
    for cut in (6, 40, len(data) // 2):
        path.write_bytes(data[:cut])
        with pytest.raises(ValueError, match="t.exr: .*(truncated|invalid)"):
            read_image(path)


def test_decompression_bomb_is_refused_from_the_header(tmp_path, capsys):
    """Cause 7: a small file declaring 20000 x 20000 -> refused before decompression (peak
    memory stays far below the 1.2 GB the pixels would take), exit 2 naming the limit."""
    row = b"\0" * (20000 * 3 + 1)
    idat = zlib.compress(row * 50, 9)
    path = tmp_path / "bomb.png"
    path.write_bytes(png_declaring(20000, 20000, idat))
    tracemalloc.start()
    try:
        with pytest.raises(LimitError, match="declares 20000 x 20000 = 400.0 Mpx, over the texture limit"):
            read_image(path)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 50e6, peak
    code, out, err = run_cli(capsys, *SMALL, "--texture", path, "--out", tmp_path / "o.exr")
    assert_clean_error(code, err, "bomb.png", "--max-texture-pixels")


def test_texture_pixel_limit_is_configurable_and_decompression_is_bounded(tmp_path, capsys):
    """Cause 7: a 4000 x 4000 declaration is refused under a lower limit (CLI flag and API);
    a file whose data inflates far beyond its declared 8 x 8 is decoded to 8 x 8 only."""
    path = tmp_path / "big.png"
    row = b"\0" * (4000 * 3 + 1)
    path.write_bytes(png_declaring(4000, 4000, zlib.compress(row * 100, 9)))
    with pytest.raises(LimitError, match="limit of 1.0 Mpx"):
        read_image(path, max_pixels=10 ** 6)
    code, out, err = run_cli(capsys, *SMALL, "--texture", path, "--max-texture-pixels", 10 ** 6,
                             "--out", tmp_path / "o.exr")
    assert_clean_error(code, err, "4000 x 4000")
    assert MAX_TEXTURE_PIXELS == 8192 * 8192
    small = tmp_path / "small.png"
    small.write_bytes(png_declaring(8, 8, zlib.compress(b"\0" * (8 * 3 + 1) * 8 + b"\0" * 20_000_000, 1)))
    tracemalloc.start()
    try:
        img = read_image(small)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert img.shape == (8, 8, 3) and peak < 10e6, peak


def test_pillow_formats_are_checked_for_bombs_too(tmp_path):
    from PIL import Image

    path = tmp_path / "t.jpg"
    Image.fromarray(np.zeros((40, 50, 3), dtype=np.uint8)).save(path)
    assert read_image(path).shape == (40, 50, 3)
    with pytest.raises(LimitError, match="t.jpg: declares 50 x 40"):
        read_image(path, max_pixels=1999)


def test_fifo_as_texture_is_refused_at_once(tmp_path):
    """Cause 8: a named pipe as --texture: exit 2 at once (a hang would hit the timeout)."""
    fifo = tmp_path / "pipe.png"
    os.mkfifo(fifo)
    proc = run_cli_process(*SMALL, "--texture", fifo, "--out", tmp_path / "o.exr", timeout=30)
    assert_clean_error(proc.returncode, proc.stderr, "pipe.png", "named pipe (FIFO)")


@pytest.mark.parametrize("target, kind", [("/dev/zero", "a device"), (".", "a directory")])
def test_devices_and_directories_are_refused(tmp_path, target, kind):
    with pytest.raises(ValueError, match=f"is {kind}; parasat reads images only from regular files"):
        read_image(tmp_path if target == "." else target)


def test_fifo_as_scene_file_is_refused(tmp_path, capsys):
    from parasat.scene import load_scene

    fifo = tmp_path / "scene.npz"
    os.mkfifo(fifo)
    with pytest.raises(ValueError, match="not a regular file"):
        load_scene(fifo)
    code, out, err = run_cli(capsys, "render", fifo, "--out", tmp_path / "o.exr")
    assert_clean_error(code, err, "not a regular file")
