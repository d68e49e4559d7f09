"""OpenImageIO's TextureSystem as an external reference filter for the benchmark.

The benchmark filters the same pixel footprints that parasat filters with the
texture engine of OpenImageIO (OIIO), a production renderer component: a tiled,
MIP-mapped float texture file written by ``ImageBufAlgo.make_texture`` and looked
up with ``TextureSystem.texture`` (OIIO's own anisotropic filter). This module
only converts conventions and drives OIIO; it implements no filter itself.

OpenImageIO is optional: it is imported inside the functions, so ``parasat`` and
``parasat.bench`` import without it, and every function that needs it raises
:class:`OIIOError` (``pip install openimageio``) when it is missing.

Conventions
-----------
* parasat texture row 0 is v = 0 at the *bottom*; OIIO scanline 0 is t = 0 at the
  *top*. The rows are flipped when the file is written, and a footprint maps as
  ``s = u``, ``t = 1 - v``, ``ds/dx = du/dx``, ``dt/dx = -dv/dx``,
  ``ds/dy = du/dy``, ``dt/dy = -dv/dy``. Both libraries put texel ``j`` of a row
  at ``[j/W, (j+1)/W)`` with its centre at ``(j + 0.5)/W``, so no half-texel shift
  is needed.
* OIIO takes full pixel-to-pixel derivatives, the same spans as parasat's
  Jacobian columns (the pixel square maps to ``uv + J @ [s, t]``, s, t in
  [-1/2, 1/2]).
* Wrap modes: ``repeat`` -> ``periodic``, ``extend`` -> ``clamp``,
  ``clip`` -> ``black``, ``mirror`` -> ``mirror`` (both period 2, reflected on
  every odd period).
* Values: the file stores ``texture.pixels`` as float32, the values parasat's
  filters average and return. Integer textures are *not* rescaled (a uint8 texel
  of 255 is stored and returned as 255.0, like
  :func:`parasat.filters.filter_footprints`; renders multiply by
  :attr:`parasat.texture.Texture.integer_scale` afterwards). 8/16-bit integers are exact in
  float32; float64 textures are rounded to float32, the precision OIIO filters in.
  No colour conversion is applied.

What OIIO computes is *not* parasat's estimand (the box average of the
piecewise-constant texture over the pixel parallelogram): its anisotropic filter
picks the MIP level whose texels match the footprint's minor axis, interpolates
within levels (bilinear or bicubic) and blends two levels, and takes up to
``2 * anisotropic - 1`` Gaussian-weighted probes along the major axis of the
ellipse fitted to the derivatives. Its difference from parasat's ``"exact"``
filter is therefore an error of a different filter, which is what the benchmark
reports beside parasat's own errors.

Behaviour of OIIO 3.0 worth knowing when reading its errors (measured):

* An isotropic footprint gets a *single* probe at the MIP level (or blend of two)
  whose texel matches the footprint: MIP-mapping, not an area average.
* OIIO's bicubic interpolation is the uniform cubic B-spline, which approximates
  rather than interpolates: with the default ``SmartBicubic`` a magnified lookup
  at a texel centre returns a blur of its 3x3 neighbours (a lone texel of 1
  among zeros gives 4/9). Bilinear and closest return the texel itself.
* ``Closest`` rounds a probe lying exactly on a texel edge to the lower texel, so
  a footprint centred on the border of a ``black``-wrapped texture reads the
  outside (0).
* ``"default"`` and ``"box"`` agree to about 1e-3 once the footprint's
  minor axis exceeds about 3 texels and its anisotropy is at most 32
  (SmartBicubic is bilinear off the finest MIP level); they differ on magnified
  and finest-level lookups and beyond 32:1. ``conservative_filter`` only affects
  OIIO's trilinear mode.

Timing: OIIO's Python binding makes one lookup per call, so the lookups run in a
Python loop (the only one in parasat's numeric code, forced by the binding). The
measured time per lookup includes the Python loop (about 0.2 us) and the binding's
per-call argument conversion, and is not comparable with parasat's vectorised
numpy filters; it is an upper bound on OIIO's C++ cost per lookup.
"""
from __future__ import annotations

import os
import shutil
import tempfile
import time
from contextlib import contextmanager
from typing import Callable, Optional, Tuple

import numpy as np

from ..errors import ParasatError
from ..filters import to_texel_units
from ..texture import Texture

#: parasat wrap mode -> OIIO wrap mode name (``OpenImageIO.Wrap`` member and the
#: ``wrapmodes`` file metadata word).
WRAP_TO_OIIO = {"repeat": "periodic", "extend": "clamp", "clip": "black", "mirror": "mirror"}

_WRAP_MEMBER = {"periodic": "Periodic", "clamp": "Clamp", "black": "Black", "mirror": "Mirror"}

#: The lookup modes and the ``TextureOpt`` fields each sets on top of OIIO's
#: defaults (besides ``swrap``/``twrap``, which every mode sets from the texture's
#: wrap mode). Enum values are given by member name.
#:
#: ``"default"``
#:     OIIO's default ``TextureOpt`` untouched: ``mipmode = Default`` (anisotropic
#:     MIP-mapping for a 2D texture), ``interpmode = SmartBicubic`` (bicubic on the
#:     finest level and when magnifying, bilinear otherwise), ``anisotropic = 32``
#:     (at most 63 probes along the major axis), ``conservative_filter = True``,
#:     ``swidth = twidth = 1``, no blur. What a renderer using OIIO gets by default.
#: ``"box"``
#:     The best-effort box-like setting: ``mipmode = Aniso`` (explicitly),
#:     ``interpmode = Bilinear`` (bilinear reconstruction within a level, the
#:     closest OIIO has to the box of the piecewise-constant texture that still
#:     filters, whereas ``Closest`` point-samples the MIP levels and aliases) and
#:     ``anisotropic = 64`` (up to 127 probes, so footprints up to 64:1 keep their
#:     minor axis sharp instead of being widened). The name states the intent:
#:     OIIO still weights its probes by a Gaussian along the major axis, it has
#:     no box filter. Measured closest to parasat's ``"exact"`` of the three.
#: ``"closest"``
#:     As ``"box"`` but ``interpmode = Closest``: each probe returns the
#:     nearest texel of its MIP level (the piecewise-constant reconstruction
#:     parasat integrates, but point-sampled). Magnified lookups at texel centres
#:     return the texel exactly, which the tests use to check orientation.
MODES = {
    "default": {},
    "box": {"mipmode": "Aniso", "interpmode": "Bilinear", "anisotropic": 64},
    "closest": {"mipmode": "Aniso", "interpmode": "Closest", "anisotropic": 64},
}

#: How often ``progress(done, total)`` is called, in lookups.
PROGRESS_EVERY = 4096


class OIIOError(ParasatError, RuntimeError):
    """OpenImageIO is missing, or writing the texture file or a lookup failed.

    A :class:`~parasat.errors.ParasatError` (and a :class:`RuntimeError`); the
    message says what failed and, when OIIO is not installed, how to install it.
    """


def _import_oiio():
    """Import OpenImageIO or raise :class:`OIIOError` saying how to install it."""
    try:
        import OpenImageIO as oiio  # noqa: N813  (lazy: an optional dependency)
    except ImportError as exc:  # pragma: no cover - exercised through monkeypatching
        raise OIIOError(
            "the OpenImageIO comparison needs the OpenImageIO Python module, which is not "
            f"importable ({exc}); install it with: pip install openimageio \"numpy<2\"") from exc
    return oiio


def oiio_version() -> Optional[str]:
    """The installed OpenImageIO version.

    Returns
    -------
    str or None
        ``OpenImageIO.VERSION_STRING`` (e.g. ``"3.0.21.0"``), or None when the
        ``OpenImageIO`` module is not importable.
    """
    try:
        oiio = _import_oiio()
    except OIIOError:
        return None
    return str(getattr(oiio, "VERSION_STRING", None) or getattr(oiio, "__version__", "unknown"))


def _as_texture(texture) -> Texture:
    return texture if isinstance(texture, Texture) else Texture(texture)


def make_oiio_texture(texture, path) -> str:
    """Write a parasat texture as a tiled, MIP-mapped float texture file for OIIO.

    Parameters
    ----------
    texture : parasat.texture.Texture or array_like
        The texture (an array is wrapped as ``Texture(pixels, wrap="repeat")``).
        ``texture.pixels`` (float64, (H, W, C), row 0 = v = 0 = bottom, integer
        textures unscaled) is what is written.
    path : str or os.PathLike
        Output file. The format follows the extension (``.tx``/``.tif``: TIFF,
        ``.exr``: OpenEXR); use ``.tx``. Written with
        ``ImageBufAlgo.make_texture(MakeTxTexture, ...)`` and OIIO's default
        MIP-map resampling (each level halves the size, rounding down, down to
        1x1; exact 2x2 averages for even sizes, bilinear resampling otherwise).
        Any size works (no power-of-two resize).

    Returns
    -------
    str
        The path written.

    Notes
    -----
    The rows are flipped (OIIO scanline 0 is the top, t = 0), the pixels are
    stored as float32 with no colour conversion, the file's ``wrapmodes``
    metadata is the texture's wrap mode (see :data:`WRAP_TO_OIIO`). After writing,
    MIP level 0 is read back and compared with ``float32(texture.pixels)``; any
    difference raises.

    Raises
    ------
    OIIOError
        If OpenImageIO is missing, ``make_texture`` fails (OIIO's message is
        included) or level 0 read back differs from the input.
    """
    oiio = _import_oiio()
    texture = _as_texture(texture)
    path = os.fspath(path)
    h, w, c = texture.shape
    pixels = np.ascontiguousarray(texture.pixels[::-1].astype(np.float32))
    buf = oiio.ImageBuf(oiio.ImageSpec(w, h, c, "float"))
    if not buf.set_pixels(oiio.ROI(0, w, 0, h, 0, 1, 0, c), pixels):
        raise OIIOError(f"OpenImageIO could not take the {w}x{h}x{c} texture pixels: {buf.geterror()}")
    wrap = WRAP_TO_OIIO[texture.wrap]
    config = oiio.ImageSpec()
    config.attribute("wrapmodes", f"{wrap},{wrap}")
    config.attribute("compression", "zip")
    if not oiio.ImageBufAlgo.make_texture(oiio.MakeTxTexture, buf, path, config):
        raise OIIOError(f"OpenImageIO make_texture could not write {path!r}: {oiio.geterror()}")
    level0 = _read_level0(oiio, path, (h, w, c))
    if level0 is None or not np.array_equal(level0, pixels):
        raise OIIOError(f"texture file {path!r}: MIP level 0 read back differs from the input pixels "
                        "(OpenImageIO converted or resampled them); cannot compare")
    return path


def _read_level0(oiio, path: str, shape):
    """MIP level 0 of the texture file *path* as float32 *shape* ``(H, W, C)``, or None
    if OIIO returns no pixels; an :class:`OIIOError` if the file cannot be opened."""
    inp = oiio.ImageInput.open(path)
    if inp is None:
        raise OIIOError(f"OpenImageIO cannot read back the texture file {path!r}: {oiio.geterror()}")
    try:
        level0 = inp.read_image(0, 0, 0, shape[2], "float")
    finally:
        inp.close()
    return None if level0 is None else np.asarray(level0).reshape(shape)


def _texture_opt(oiio, mode: str, wrap: str):
    """The ``TextureOpt`` for *mode* and the dict of the fields set (by name)."""
    if mode not in MODES:
        raise ValueError(f"unknown OIIO lookup mode {mode!r}; expected one of {tuple(MODES)}")
    opt = oiio.TextureOpt()
    member = _WRAP_MEMBER[WRAP_TO_OIIO[wrap]]
    opt.swrap = getattr(oiio.Wrap, member)
    opt.twrap = getattr(oiio.Wrap, member)
    for field, value in MODES[mode].items():
        if field == "mipmode":
            value = getattr(oiio.MipMode, value)
        elif field == "interpmode":
            value = getattr(oiio.InterpMode, value)
        setattr(opt, field, value)
    options = {}
    for field in ("swrap", "twrap", "mipmode", "interpmode", "anisotropic", "conservative_filter",
                  "swidth", "twidth", "sblur", "tblur", "fill"):
        value = getattr(opt, field)
        options[field] = getattr(value, "name", value)
    return opt, options


def _run_lookups(ts, filename: str, opt, st: np.ndarray, derivs: np.ndarray, nchannels: int,
                 progress: Optional[Callable[[int, int], None]] = None) -> Tuple[np.ndarray, float]:
    """Look up every footprint (the per-call loop the OIIO binding forces).

    Parameters
    ----------
    ts : OpenImageIO.TextureSystem
    filename : str
        Texture file.
    opt : OpenImageIO.TextureOpt
    st : ndarray (N, 2)
        OIIO ``(s, t)`` (t = 0 at the top).
    derivs : ndarray (N, 4)
        ``(ds/dx, dt/dx, ds/dy, dt/dy)`` per footprint.
    nchannels : int
    progress : callable, optional
        ``progress(done, total)`` every :data:`PROGRESS_EVERY` lookups and at the end.

    Returns
    -------
    values : ndarray (N, nchannels) float64
    seconds : float
        Wall time of the loop.

    Raises
    ------
    OIIOError
        If the TextureSystem reports an error (``ts.geterror()`` is quoted).
    """
    n = st.shape[0]
    ts.geterror()  # clear anything pending
    rows = np.concatenate([st, derivs], axis=1).tolist()
    out = []
    lookup = ts.texture
    t0 = time.perf_counter()
    for start in range(0, n, PROGRESS_EVERY):
        for s, t, a, b, c, d in rows[start:start + PROGRESS_EVERY]:
            out.append(lookup(filename, opt, s, t, a, b, c, d, nchannels))
        if ts.has_error():
            raise OIIOError(f"OpenImageIO texture lookup failed on {filename!r}: {ts.geterror()}")
        if progress is not None:
            progress(min(n, start + PROGRESS_EVERY), n)
    seconds = time.perf_counter() - t0
    if n == 0 and progress is not None:
        progress(0, 0)
    values = np.array(out, dtype=np.float64).reshape(n, nchannels)
    return values, seconds


def _oiio_coordinates(texture, uv, jacobian):
    """Footprints as OIIO's ``(s, t)`` (N, 2) and derivatives ``(dsdx, dtdx, dsdy, dtdy)``
    (N, 4), after the same validation, clamp and period reduction as the filters."""
    center, jac = to_texel_units(texture, uv, jacobian)
    scale = np.array([texture.width, texture.height], dtype=np.float64)
    uvr = center / scale
    jac = jac / scale[None, :, None]
    st = np.stack([uvr[:, 0], 1.0 - uvr[:, 1]], axis=1)
    derivs = np.stack([jac[:, 0, 0], -jac[:, 1, 0], jac[:, 0, 1], -jac[:, 1, 1]], axis=1)
    return st, derivs


def _mip_levels(oiio, filename) -> int:
    """Number of MIP levels in an OIIO texture file (0 if it cannot be opened)."""
    levels = 0
    inp = oiio.ImageInput.open(filename)
    if inp is not None:
        while inp.seek_subimage(0, levels):
            levels += 1
        inp.close()
    return levels


@contextmanager
def _texture_directory(workdir):
    """The directory for the texture file: *workdir* (created if needed, kept), or a
    temporary directory removed afterwards when *workdir* is None."""
    if workdir is not None:
        directory = os.fspath(workdir)
        os.makedirs(directory, exist_ok=True)
        yield directory
        return
    tmpdir = tempfile.mkdtemp(prefix="parasat-oiio-")
    try:
        yield tmpdir
    finally:
        shutil.rmtree(tmpdir, ignore_errors=True)


def _write_texture_file(texture: Texture, directory: str) -> Tuple[str, float]:
    """:func:`make_oiio_texture` into a new ``.tx`` file in *directory*; returns the
    file name and the seconds writing and checking it took."""
    fd, filename = tempfile.mkstemp(prefix="parasat-", suffix=".tx", dir=directory)
    os.close(fd)
    t0 = time.perf_counter()
    make_oiio_texture(texture, filename)
    return filename, time.perf_counter() - t0


def oiio_filter_footprints(texture, uv, jacobian, *, workdir=None, mode: str = "default",
                           progress: Optional[Callable[[int, int], None]] = None):
    """Filter parasat footprints with OpenImageIO's TextureSystem.

    Parameters
    ----------
    texture : parasat.texture.Texture or array_like
        The texture (an array is wrapped as ``Texture(pixels, wrap="repeat")``).
    uv : array_like (N, 2)
        Footprint centres in parasat UV (origin at the bottom-left, v up).
    jacobian : array_like (N, 2, 2)
        ``[[du/dx, du/dy], [dv/dx, dv/dy]]`` in UV units per pixel. Validated,
        clamped and (repeat/mirror) reduced to the first period exactly as
        :func:`parasat.filters.filter_footprints` does (see
        :func:`parasat.filters.to_texel_units`), then mapped to OIIO as
        ``s = u, t = 1 - v, dsdx = du/dx, dtdx = -dv/dx, dsdy = du/dy,
        dtdy = -dv/dy``.
    workdir : str or os.PathLike, optional
        Directory for the texture file (kept there). Default: a temporary
        directory removed afterwards.
    mode : {"default", "box", "closest"}
        The ``TextureOpt`` settings; see :data:`MODES` for exactly what each sets.
    progress : callable, optional
        ``progress(done, total)`` every 4096 lookups and once at the end.

    Returns
    -------
    values : ndarray (N, C) float64
        OIIO's filtered values, in the units of ``texture.pixels`` (integer
        textures not rescaled), like ``filter_footprints``.
    info : dict
        ``"oiio_version"`` (str), ``"mode"`` (str), ``"options"`` (dict of the
        ``TextureOpt`` fields in effect: swrap, twrap, mipmode, interpmode,
        anisotropic, conservative_filter, swidth, twidth, sblur, tblur, fill;
        enums by name), ``"lookups"`` (N), ``"seconds"`` (wall time of the lookup
        loop only), ``"us_per_lookup"`` (seconds / N in microseconds, 0.0 for
        N = 0), ``"texture_file_seconds"`` (writing and checking the MIP-mapped
        file), ``"mip_levels"`` (number of MIP levels in the file).

    Notes
    -----
    OIIO's Python binding makes one lookup per call, so the lookups run in a
    Python loop; ``us_per_lookup`` includes that call overhead and is not
    comparable with parasat's vectorised numpy filters. A private
    ``TextureSystem`` is created for the call and destroyed afterwards, so no
    cached tiles of an earlier file are reused.

    Raises
    ------
    OIIOError
        If OpenImageIO is missing, the texture file cannot be written or a lookup
        fails.
    ValueError
        On an unknown mode, wrong shapes or non-finite centres.
    """
    oiio = _import_oiio()
    texture = _as_texture(texture)
    if mode not in MODES:
        raise ValueError(f"unknown OIIO lookup mode {mode!r}; expected one of {tuple(MODES)}")
    # 60+ lines: the docstring documents every field of the info dict; the body is short
    st, derivs = _oiio_coordinates(texture, uv, jacobian)
    with _texture_directory(workdir) as directory:
        filename, texture_file_seconds = _write_texture_file(texture, directory)
        ts = oiio.TextureSystem(False)
        try:
            opt, options = _texture_opt(oiio, mode, texture.wrap)
            spec_levels = _mip_levels(oiio, filename)
            values, seconds = _run_lookups(ts, filename, opt, st, derivs, texture.channels, progress)
        finally:
            ts.close_all()
    n = st.shape[0]
    info = {"oiio_version": oiio_version(), "mode": mode, "options": options, "lookups": int(n),
            "seconds": float(seconds), "us_per_lookup": float(seconds / n * 1e6) if n else 0.0,
            "texture_file_seconds": float(texture_file_seconds), "mip_levels": int(spec_levels)}
    return values, info
