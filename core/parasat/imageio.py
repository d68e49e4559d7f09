"""Image files: EXR and PNG output, texture input, sRGB transfer functions.

Orientation: every array here has row 0 at the *bottom* (Blender's pixel order);
image files store the top row first, so rows are flipped on write and on read.

Writes are atomic (:mod:`parasat.commit`): the data goes to a temporary file in the
destination directory which then replaces the destination. A failed write leaves no
temporary file and does not touch an existing file; an unwritable destination raises
:class:`~parasat.errors.OutputError` naming the path and the OS error. Pass
``outputs=`` (an :class:`~parasat.commit.OutputSet`) to commit several files of one
run together.

Reading is defensive: only regular files are opened (a FIFO, device or directory is
refused before opening, so nothing blocks); the declared image size is checked
against a pixel limit (:data:`parasat.limits.MAX_TEXTURE_PIXELS` by default,
``max_pixels=``) before any decompression; truncated or malformed files raise
:class:`ValueError` naming the file.

Colour: :func:`read_image` returns linear values. ``colorspace="srgb"`` decodes the
colour channels with the sRGB transfer function (alpha is never decoded);
``"linear"`` leaves the data as is (normal maps, masks: Blender's Non-Color);
``"auto"`` decodes 8- and 16-bit integer images and leaves float images (EXR, float
TIFF) as they are.
"""
from __future__ import annotations

import os
import stat
import struct
import sys
import tempfile
import zlib

import numpy as np

from . import commit as _commit
from . import limits as _limits
from .errors import OutputError  # noqa: F401  (documented in the writers' Raises sections)

COLORSPACES = ("auto", "srgb", "linear")
#: Largest finite half float; ``write_exr(half=True)`` refuses larger values (they would be Inf).
HALF_MAX = 65504.0


# ------------------------------------------------------------------ colour
def srgb_to_linear(values):
    """Decode sRGB-encoded values in [0, 1] to linear light (IEC 61966-2-1).

    ``c / 12.92`` for ``c <= 0.04045``, else ``((c + 0.055) / 1.055) ** 2.4``.
    Works elementwise on any array; returns float64.
    """
    c = np.asarray(values, dtype=np.float64)
    return np.where(c <= 0.04045, c / 12.92, ((np.maximum(c, 0.04045) + 0.055) / 1.055) ** 2.4)


def linear_to_srgb(values):
    """Encode linear values with the sRGB transfer function (inverse of
    :func:`srgb_to_linear`); input is clipped to [0, 1] first. Returns float64."""
    c = np.clip(np.asarray(values, dtype=np.float64), 0.0, 1.0)
    out = np.where(c <= 0.0031308, c * 12.92, 1.055 * np.power(np.maximum(c, 0.0031308), 1.0 / 2.4) - 0.055)
    return np.clip(out, 0.0, 1.0)


# ------------------------------------------------------------ atomic writes
file_mode = _commit.file_mode  # kept here for callers that import it from imageio


def _write(path, write_fn, outputs):
    """Write through *outputs* (an OutputSet) if given, else as one atomic file."""
    if outputs is not None:
        outputs.add(path, write_fn)
    else:
        _commit.write_atomic(path, write_fn)


def _as_rgba(rgba, what):
    a = np.asarray(rgba)
    if a.ndim == 2:
        a = a[:, :, None]
    if a.ndim != 3 or a.shape[2] not in (1, 2, 3, 4) or a.shape[0] < 1 or a.shape[1] < 1:
        raise ValueError(f"{what}: image must have shape (H, W, C) with C in 1..4, got {a.shape}")
    a = a.astype(np.float64)
    h, w, c = a.shape
    out = np.ones((h, w, 4))
    if c in (1, 2):
        out[:, :, :3] = a[:, :, :1]
        if c == 2:
            out[:, :, 3] = a[:, :, 1]
    else:
        out[:, :, :c] = a
    return out


# --------------------------------------------------------------------- EXR
def write_exr(path, rgba, half: bool = False, outputs=None) -> None:
    """Write an RGBA image as an OpenEXR file, atomically.

    Parameters
    ----------
    path : str or PathLike
    rgba : array_like (H, W, C), C in 1..4, linear values, row 0 = bottom.
        1 or 2 channels are written as grey (R = G = B) plus alpha; missing alpha is 1.
    half : bool
        Store 16-bit half floats instead of 32-bit floats.
    outputs : parasat.commit.OutputSet or None
        Add the file to this set (committed with the run's other outputs) instead
        of writing it on its own.

    Raises
    ------
    OutputError
        If the file cannot be written, with the OS error (e.g. "File too large",
        "No space left on device"); no partial file is left behind.
    ValueError
        With ``half=True``, if a value is beyond +-:data:`HALF_MAX`.
    ImportError
        If the ``OpenEXR`` package (3.x) is not installed.
    """
    try:
        import OpenEXR  # lazy: an optional dependency (parasat[exr])
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise ImportError("writing EXR needs the OpenEXR package: pip install 'parasat[exr]'") from exc
    arr = np.asarray(rgba)
    if not (arr.ndim == 3 and arr.shape[2] == 4):
        arr = _as_rgba(arr, "write_exr")
    elif arr.shape[0] < 1 or arr.shape[1] < 1:
        raise ValueError(f"write_exr: image must be non-empty, got {arr.shape}")
    dtype = np.float16 if half else np.float32
    if half:
        over = int(np.count_nonzero(np.abs(arr) > HALF_MAX))
        if over:  # half would store them as Inf: refuse instead of writing Inf
            raise ValueError(f"write_exr: {over} value(s) beyond the half-float range +-{HALF_MAX:g}; write "
                             f"32-bit floats instead (no --half)")
    # one channel at a time (bounded memory at 4096 x 4096), top row first
    channels = {name: np.ascontiguousarray(arr[::-1, :, i], dtype=dtype) for i, name in enumerate("RGBA")}
    header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}

    def write(tmp):
        try:
            with OpenEXR.File(header, channels) as f:
                f.write(tmp)
        except RuntimeError as exc:  # OpenEXR hides the errno: find the OS error by writing on
            raise _probe_write_error(tmp, exc) from None

    _write(path, write, outputs)


def _probe_write_error(tmp, exc) -> OSError:
    """The OSError behind a failed library write to *tmp*: try appending 1 MiB where
    the library stopped (disk full, file size limit, quota fail the same way)."""
    try:
        with open(tmp, "ab") as fh:
            fh.write(b"\0" * (1 << 20))
            fh.flush()
            os.fsync(fh.fileno())
    except OSError as os_exc:
        return os_exc
    return OSError(f"the EXR library failed: {exc}")


class _BadFile(ValueError):
    """A malformed file detected by parasat's own header checks (message names the file)."""


class _quiet_stderr:
    """Send file descriptors 1 and 2 to a temporary file while a C library reads
    (OpenEXR prints its own warnings there); ``text`` holds what it printed."""

    def __enter__(self):
        self.text = ""
        self._saved = []
        for stream in (sys.stdout, sys.stderr):
            try:
                stream.flush()
            except (AttributeError, ValueError, OSError):
                pass
        try:
            self._tmp = tempfile.TemporaryFile()
            for fd in (1, 2):
                self._saved.append((fd, os.dup(fd)))
                os.dup2(self._tmp.fileno(), fd)
        except OSError:  # pragma: no cover - no such descriptors
            self._restore()
        return self

    def _restore(self):
        for fd, saved in self._saved:
            os.dup2(saved, fd)
            os.close(saved)
        self._saved = []

    def __exit__(self, *exc):
        if self._saved:
            self._restore()
            self._tmp.seek(0)
            self.text = self._tmp.read().decode("utf-8", "replace").strip()
            self._tmp.close()
        return False


def _exr_declared_size(head: bytes, path):
    """``(width, height, channels)`` from an OpenEXR header (first part's dataWindow)."""
    pos = 8
    window = None
    nchan = 4
    while True:
        end = head.find(b"\0", pos)
        if end < 0:
            raise _BadFile(f"{path}: truncated or invalid EXR header")
        name = head[pos:end]
        if not name:
            break
        tend = head.find(b"\0", end + 1)
        if tend < 0 or tend + 5 > len(head):
            raise _BadFile(f"{path}: truncated or invalid EXR header")
        kind = head[end + 1:tend]
        (size,) = struct.unpack("<i", head[tend + 1:tend + 5])
        body = head[tend + 5:tend + 5 + size]
        if size < 0 or len(body) != size:
            raise _BadFile(f"{path}: truncated or invalid EXR header (attribute {name!r})")
        if name == b"dataWindow" and kind == b"box2i" and size == 16:
            window = struct.unpack("<iiii", body)
        elif name == b"channels" and kind == b"chlist":
            nchan = max(1, body.count(b"\0") // 2)
        pos = tend + 5 + size
    if window is None:
        raise _BadFile(f"{path}: invalid EXR header (no dataWindow)")
    xmin, ymin, xmax, ymax = window
    return xmax - xmin + 1, ymax - ymin + 1, nchan


def _read_exr(path, max_pixels=None):
    import OpenEXR  # lazy: an optional dependency (parasat[exr])

    with _open_regular(path) as fh:
        head = fh.read(1 << 20)
    w, h, nchan = _exr_declared_size(head, path)
    _limits.check_texture_size(w, h, nchan, max_pixels, source=str(path))
    quiet = _quiet_stderr()
    try:
        with quiet:
            return _decode_exr(OpenEXR, path)
    except Exception as exc:
        lines = [ln for ln in quiet.text.splitlines() if "EXR_ERR" in ln] or quiet.text.splitlines()
        detail = lines[-1].strip() if lines else f"{type(exc).__name__}: {exc}"
        raise _BadFile(f"{path}: cannot read EXR file, truncated or corrupt ({detail})") from None


def _decode_exr(OpenEXR, path):
    with OpenEXR.File(os.fspath(path), separate_channels=True) as f:
        chans = f.channels()
        names = list(chans.keys())
        order = [n for n in ("R", "G", "B", "A") if n in chans]
        if not order:
            order = sorted(names)
        if set(order) == {"Y"} or order == ["Y"]:
            order = ["Y"] + (["A"] if "A" in chans else [])
        arr = np.stack([np.asarray(chans[n].pixels, dtype=np.float64) for n in order], axis=-1)
    return arr[::-1].copy()


# --------------------------------------------------------------------- PNG
def _png_chunk(kind: bytes, data: bytes) -> bytes:
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)


def encode_png(rgba, srgb: bool = True, bit_depth: int = 8) -> bytes:
    """Encode an image as PNG bytes (RGBA, no Pillow needed).

    Parameters
    ----------
    rgba : array_like (H, W, C), values in [0, 1] (clipped), row 0 = bottom.
    srgb : bool, apply :func:`linear_to_srgb` to the colour channels first.
    bit_depth : 8 or 16.
    """
    if bit_depth not in (8, 16):
        raise ValueError(f"bit_depth must be 8 or 16, got {bit_depth}")
    arr = np.asarray(rgba)
    if not (arr.ndim == 3 and arr.shape[2] == 4):
        arr = _as_rgba(arr, "encode_png")
    h, w, _ = arr.shape
    if h < 1 or w < 1:
        raise ValueError(f"encode_png: image must be non-empty, got {arr.shape}")
    top = (1 << bit_depth) - 1
    comp = zlib.compressobj(6)
    parts = []
    rows_per_block = max(1, (1 << 20) // max(w, 1))
    for start in range(0, h, rows_per_block):  # blocks of rows bound the float64 temporaries
        block = np.array(arr[::-1][start:start + rows_per_block], dtype=np.float64)
        block = np.nan_to_num(block, nan=0.0, posinf=1.0, neginf=0.0)
        if srgb:
            block[:, :, :3] = linear_to_srgb(block[:, :, :3])
        q = np.round(np.clip(block, 0.0, 1.0) * top).astype(">u2" if bit_depth == 16 else np.uint8)
        rows = q.reshape(q.shape[0], -1).view(np.uint8).reshape(q.shape[0], -1)
        raw = np.concatenate([np.zeros((rows.shape[0], 1), dtype=np.uint8), rows], axis=1).tobytes()
        parts.append(comp.compress(raw))
    parts.append(comp.flush())
    ihdr = struct.pack(">IIBBBBB", w, h, bit_depth, 6, 0, 0, 0)
    return (b"\x89PNG\r\n\x1a\n" + _png_chunk(b"IHDR", ihdr) + _png_chunk(b"IDAT", b"".join(parts))
            + _png_chunk(b"IEND", b""))


def write_png(path, rgba, bit_depth: int = 8, outputs=None) -> None:
    """Write an 8-bit (or 16-bit) sRGB PNG preview of a linear RGBA image, atomically.

    Parameters
    ----------
    path : str or PathLike
    rgba : array_like (H, W, C), linear values (clipped to [0, 1] after sRGB
        encoding of the colour channels), row 0 = bottom.
    bit_depth : 8 or 16.
    outputs : parasat.commit.OutputSet or None
        Add the file to this set instead of writing it on its own.

    Raises
    ------
    OutputError
        If the file cannot be written, with the OS error (no partial file is left
        behind).
    """
    data = encode_png(rgba, srgb=True, bit_depth=bit_depth)
    if outputs is not None:
        outputs.write_bytes(path, data)
    else:
        with _commit.OutputSet() as one:
            one.write_bytes(path, data)


def _unfilter_png(raw: np.ndarray, h: int, stride: int, bpp: int) -> np.ndarray:
    """Undo PNG row filters (all five types) for byte-aligned pixels.

    The recurrence depends on the left, upper and upper-left pixels, so it is
    solved along anti-diagonals of the pixel grid: W + H - 1 vectorised steps.
    """
    data = raw.reshape(h, stride + 1)
    ftype = data[:, 0].astype(np.int64)
    if ftype.max(initial=0) > 4:
        raise ValueError(f"corrupt PNG: unknown row filter type {int(ftype.max())}")
    w = stride // bpp
    filt = data[:, 1:].reshape(h, w, bpp).astype(np.int32)
    rec = np.zeros((h + 1, w + 1, bpp), dtype=np.int32)  # padded: row 0 and column 0 are zero
    if np.all(ftype <= 2):  # None / Sub / Up only: fully vectorised by row
        for r in range(h):  # rows depend on the previous row (Up)
            if ftype[r] == 0:
                rec[r + 1, 1:] = filt[r]
            elif ftype[r] == 1:
                rec[r + 1, 1:] = np.cumsum(filt[r], axis=0) & 0xFF
            else:
                rec[r + 1, 1:] = (filt[r] + rec[r, 1:]) & 0xFF
        return rec[1:, 1:].astype(np.uint8)
    for d in range(h + w - 1):
        r = np.arange(max(0, d - w + 1), min(h - 1, d) + 1)
        c = d - r
        x = filt[r, c]
        a = rec[r + 1, c]      # left
        b = rec[r, c + 1]      # up
        cc = rec[r, c]         # up-left
        t = ftype[r][:, None]
        p = a + b - cc
        pa, pb, pc = np.abs(p - a), np.abs(p - b), np.abs(p - cc)
        paeth = np.where((pa <= pb) & (pa <= pc), a, np.where(pb <= pc, b, cc))
        pred = np.select([t == 0, t == 1, t == 2, t == 3], [0, a, b, (a + b) >> 1], paeth)
        rec[r + 1, c + 1] = (x + pred) & 0xFF
    return rec[1:, 1:].astype(np.uint8)


def _png_header(blob: bytes, path):
    """Parse the PNG chunks of *blob*: returns (IHDR tuple, list of IDAT bodies).

    Raises ValueError on a truncated or malformed file (chunk running past the end,
    missing or short IHDR, zero width or height)."""
    if blob[:8] != b"\x89PNG\r\n\x1a\n":
        raise ValueError(f"{path}: not a PNG file")
    pos = 8
    idat = []
    ihdr = None
    ended = False
    while pos + 8 <= len(blob):
        length, kind = struct.unpack(">I4s", blob[pos:pos + 8])
        if pos + 12 + length > len(blob):
            raise ValueError(f"{path}: truncated PNG (chunk {kind!r} at byte {pos} runs past the end of the file)")
        body = blob[pos + 8:pos + 8 + length]
        if kind == b"IHDR":
            if length != 13:
                raise ValueError(f"{path}: corrupt PNG (IHDR chunk has {length} bytes, not 13)")
            ihdr = struct.unpack(">IIBBBBB", body)
        elif kind == b"IDAT":
            idat.append(body)
        elif kind == b"IEND":
            ended = True
            break
        pos += 12 + length
    if ihdr is None:
        raise ValueError(f"{path}: truncated or corrupt PNG (no IHDR chunk)")
    if ihdr[0] == 0 or ihdr[1] == 0 or ihdr[0] >= 2 ** 31 or ihdr[1] >= 2 ** 31:
        raise ValueError(f"{path}: corrupt PNG (declared size {ihdr[0]} x {ihdr[1]} pixels)")
    if not idat:
        raise ValueError(f"{path}: truncated PNG (no image data)" + ("" if ended else ", file ends early"))
    return ihdr, idat


def _read_png_native(path, max_pixels=None):
    """Decode a non-interlaced 8/16-bit PNG (grey, grey+alpha, RGB, RGBA) without Pillow.

    The declared size is checked (:func:`parasat.limits.check_texture_size`) before
    any decompression, and decompression stops at the size the header implies.

    Returns (array (H, W, C) uint8/uint16 with row 0 at the top) or None if the
    file uses a feature left to Pillow (palette, sub-byte depth, interlacing).
    """
    with _open_regular(path) as fh:
        blob = fh.read()
    ihdr, idat = _png_header(blob, path)
    w, h, depth, ctype, _comp, _filt, interlace = ihdr
    channels = {0: 1, 2: 3, 3: 1, 4: 2, 6: 4}.get(ctype)
    if channels is None:
        raise ValueError(f"{path}: corrupt PNG (unknown colour type {ctype})")
    _limits.check_texture_size(w, h, channels, max_pixels, source=str(path))
    if ctype == 3 or depth not in (8, 16) or interlace:
        return None
    bps = depth // 8
    bpp = channels * bps
    expected = h * (w * bpp + 1)
    try:
        raw = zlib.decompressobj().decompress(b"".join(idat), expected)  # bounded: no decompression bomb
    except zlib.error as exc:
        raise ValueError(f"{path}: corrupt PNG data ({exc})") from exc
    raw = np.frombuffer(raw, dtype=np.uint8)
    if raw.size < expected:
        raise ValueError(f"{path}: truncated PNG data ({raw.size} of {expected} bytes)")
    rec = _unfilter_png(raw[:expected], h, w * bpp, bpp)
    if depth == 16:
        return rec.reshape(h, w * bpp).view(">u2").astype(np.uint16).reshape(h, w, channels)
    return rec.reshape(h, w, channels)


def _read_pillow(path, max_pixels=None):
    try:
        from PIL import Image  # lazy: an optional dependency (parasat[images])
    except ImportError as exc:
        raise ImportError(f"reading {path} needs Pillow: pip install 'parasat[images]' (or convert it to "
                          f"PNG or EXR)") from exc
    limit = _limits.MAX_TEXTURE_PIXELS if max_pixels is None else int(max_pixels)
    with _open_regular(path) as fh, Image.open(fh) as im:  # reads the header only
        _limits.check_texture_size(im.size[0], im.size[1], len(im.getbands()), limit, source=str(path))
        saved = Image.MAX_IMAGE_PIXELS  # our limit replaces Pillow's bomb check (which warns below 2x)
        Image.MAX_IMAGE_PIXELS = None
        try:
            im.load()
        finally:
            Image.MAX_IMAGE_PIXELS = saved
        mode = im.mode
        if mode in ("P", "PA", "1", "CMYK", "YCbCr", "LAB", "HSV"):
            im = im.convert("RGBA" if ("A" in mode or "transparency" in im.info) else "RGB")
            mode = im.mode
        if mode in ("I;16", "I;16B", "I;16L"):
            arr = np.asarray(im).astype(np.uint16)
        elif mode == "I":
            arr = np.asarray(im)
            arr = arr.astype(np.uint16) if arr.min() >= 0 and arr.max() <= 65535 else arr.astype(np.float64)
        else:
            arr = np.asarray(im)
    if arr.ndim == 2:
        arr = arr[:, :, None]
    return arr


def _open_regular(path):
    """Open *path* for reading only if it is a regular file (never blocks on a FIFO).

    Raises
    ------
    FileNotFoundError
        If it does not exist.
    ValueError
        If it is a FIFO, device, socket or directory.
    """
    path = os.fspath(path)
    try:
        st = os.stat(path)
    except FileNotFoundError:
        raise FileNotFoundError(f"image file not found: {path}") from None
    if not stat.S_ISREG(st.st_mode):
        kind = ("a directory" if stat.S_ISDIR(st.st_mode) else "a named pipe (FIFO)" if stat.S_ISFIFO(st.st_mode)
                else "a device" if stat.S_ISCHR(st.st_mode) or stat.S_ISBLK(st.st_mode)
                else "a socket" if stat.S_ISSOCK(st.st_mode) else "not a regular file")
        raise ValueError(f"{path}: is {kind}; parasat reads images only from regular files")
    fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))  # a FIFO swapped in meanwhile cannot block
    try:
        if not stat.S_ISREG(os.fstat(fd).st_mode):
            raise ValueError(f"{path}: is not a regular file; parasat reads images only from regular files")
        return os.fdopen(fd, "rb")
    except BaseException:
        os.close(fd)
        raise


def _exr_pixels(path, max_pixels):
    """The pixels of EXR file *path* (row 0 at the bottom); decoder failures become a
    ValueError naming the file."""
    try:
        return _read_exr(path, max_pixels)
    except ImportError as exc:  # pragma: no cover
        raise ImportError(f"reading {path} needs the OpenEXR package: pip install 'parasat[exr]'") from exc
    except (_BadFile, _limits.LimitError, FileNotFoundError):
        raise
    except Exception as exc:
        raise ValueError(f"{path}: cannot read EXR file ({exc})") from exc


def _other_pixels(path, magic: bytes, max_pixels):
    """The pixels of a non-EXR image *path* as stored (row 0 at the top): PNG natively
    where it can, else Pillow; decoder failures become a ValueError naming the file."""
    arr = _read_png_native(path, max_pixels) if magic == b"\x89PNG\r\n\x1a\n" else None
    if arr is not None:
        return arr
    try:
        return _read_pillow(path, max_pixels)
    except (ImportError, FileNotFoundError, _BadFile, _limits.LimitError):
        raise
    except Exception as exc:
        raise ValueError(f"{path}: cannot read image ({type(exc).__name__}: {exc})") from exc


def read_image(path, colorspace: str = "auto", max_pixels=None) -> np.ndarray:
    """Read a texture image as linear float64, row 0 at the bottom.

    Parameters
    ----------
    path : str or PathLike
        PNG (8/16-bit, decoded natively; palette and interlaced PNGs through
        Pillow), JPEG, TIFF, BMP ... (Pillow) or OpenEXR (OpenEXR package).
    colorspace : {"auto", "srgb", "linear"}
        ``"srgb"`` decodes colour channels (not alpha) from sRGB, ``"linear"``
        leaves values as they are, ``"auto"`` is sRGB for 8/16-bit integer images
        and linear for float images.
    max_pixels : int or None
        Largest declared width x height accepted, checked from the header before
        decompression (None: :data:`parasat.limits.MAX_TEXTURE_PIXELS`, 67.1 Mpx).

    Returns
    -------
    ndarray (H, W, C) float64
        Integer images are scaled to [0, 1] (divided by 255 or 65535). C is 1 (grey),
        2 (grey + alpha), 3 (RGB) or 4 (RGBA).

    Raises
    ------
    FileNotFoundError
        If *path* does not exist.
    ValueError
        If the file is not a regular file (FIFO, device, directory), is truncated
        or not a readable image, declares more pixels than *max_pixels*
        (:class:`parasat.limits.LimitError`), or *colorspace* is unknown.
    ImportError
        If the file type needs an optional package that is missing.
    """
    if colorspace not in COLORSPACES:
        raise ValueError(f"colorspace must be one of {COLORSPACES}, got {colorspace!r}")
    path = os.fspath(path)
    with _open_regular(path) as fh:
        magic = fh.read(8)
    if len(magic) == 0:
        raise ValueError(f"{path}: empty file, not an image")
    if magic[:4] == b"\x76\x2f\x31\x01":
        arr, is_int = _exr_pixels(path, max_pixels), False
    else:
        arr = _other_pixels(path, magic, max_pixels)[::-1]
        is_int = np.issubdtype(arr.dtype, np.integer) or arr.dtype == bool
    if is_int:
        top = 1.0 if arr.dtype == bool else float(np.iinfo(arr.dtype).max)
        out = arr.astype(np.float64) / top
    else:
        out = np.array(arr, dtype=np.float64)
    decode = colorspace == "srgb" or (colorspace == "auto" and is_int)
    if decode:
        c = out.shape[2]
        ncol = 1 if c <= 2 else 3
        out[:, :, :ncol] = srgb_to_linear(out[:, :, :ncol])
    return np.ascontiguousarray(out)
