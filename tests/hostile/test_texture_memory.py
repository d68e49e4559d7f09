"""Issue 27, cause L: a 196 KB PNG declaring 8192 x 8192 RGB is within the pixel limit,
but decoding it and building its tables took 6.7 GB and 37 s, or a raw
``_ArrayMemoryError`` under a 3 GiB cap. Now the memory a texture needs (decoded texels
and filter tables, :func:`parasat.limits.texture_memory_bytes`) is estimated from the
file header and compared with what the process has available, before decoding: exit 2
with one line giving both.
"""
import resource
import struct
import zlib

import pytest

from parasat import imageio, limits

from hostile_helpers import assert_clean_error, run_cli_process, save_scene

#: The address-space cap of the issue's reproduction.
CAP = 3 * 2 ** 30
SIDE = 8192


def _chunk(kind, data):
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)


@pytest.fixture(scope="module")
def bomb(tmp_path_factory):
    """A valid 8-bit RGB PNG of 8192 x 8192 black texels, about 200 KB on disk."""
    comp = zlib.compressobj(9)
    block = b"\0" * (SIDE * 3 + 1) * 256  # 256 filtered rows
    data = b"".join(comp.compress(block) for _ in range(SIDE // 256)) + comp.flush()
    path = tmp_path_factory.mktemp("bomb") / "bomb8192.png"
    path.write_bytes(b"\x89PNG\r\n\x1a\n" + _chunk(b"IHDR", struct.pack(">IIBBBBB", SIDE, SIDE, 8, 2, 0, 0, 0))
                     + _chunk(b"IDAT", data) + _chunk(b"IEND", b""))
    assert path.stat().st_size < 300_000
    return path


def _capped():
    resource.setrlimit(resource.RLIMIT_AS, (CAP, CAP))


def test_the_bomb_is_refused_from_its_header_under_a_3_gib_cap(bomb, tmp_path):
    need = limits.texture_memory_bytes(SIDE, SIDE, 3)
    proc = run_cli_process("render", "--scene", "checker-plane", "--res", 64, 48, "-q", "--texture", bomb,
                           "--out", tmp_path / "o.exr", preexec_fn=_capped)
    assert_clean_error(proc.returncode, proc.stderr, f"cannot read texture {bomb}", "8192 x 8192 pixels x 3 channels",
                       f"would need about {need / 2 ** 30:.1f} GiB of memory but only", "is available")
    assert list(tmp_path.iterdir()) == []


def test_render_batch_refuses_the_bomb_before_any_task(bomb, tmp_path):
    scene = save_scene(tmp_path, lambda s: None)
    proc = run_cli_process("render-batch", scene, "--out-dir", tmp_path / "out", "-q", "--texture", bomb,
                           preexec_fn=_capped)
    assert_clean_error(proc.returncode, proc.stderr, "8192 x 8192 pixels x 3 channels", "is available")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["scene.npz"]


def test_the_check_comes_before_any_decompression(bomb, monkeypatch):
    """With 1 GiB available the header alone decides: zlib is never asked to inflate."""
    monkeypatch.setattr(limits, "available_memory_bytes", lambda: 2 ** 30)

    def no_inflate(*args, **kwargs):
        raise AssertionError("the texture was decompressed before its memory was checked")

    monkeypatch.setattr(imageio.zlib, "decompressobj", no_inflate)
    with pytest.raises(limits.LimitError, match=r"about 9\.0 GiB of memory but only 1\.0 GiB is available"):
        imageio.read_image(bomb)


def test_the_estimate_covers_texels_and_tables():
    """48 B per texel and channel (measured peak: decoded float64 texels, decoder
    temporaries and the SAT / pyramid / row-integral tables), so 9 GiB for the bomb."""
    assert limits.texture_memory_bytes(SIDE, SIDE, 3) == 48 * SIDE * SIDE * 3
    assert limits.texture_memory_bytes(10, 10, 0) == 48 * 100  # grey counts as one channel
    limits.check_texture_size(64, 64, 4)  # small textures pass wherever the tests run
