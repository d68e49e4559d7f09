"""Limits and input validation shared by every entry point (CLI, ``render()``, the
Blender add-on and the headless ``blender_scripts/render.py``).

One place decides what parasat accepts, so the same input is refused the same way
everywhere, before any large allocation:

* Render size: width and height integers in [1, :data:`MAX_RENDER_DIMENSION`] and
  at most :data:`MAX_RENDER_PIXELS` pixels (8192 x 8192 = 67.1 Mpx) unless the caller
  raises the limit (``parasat render --max-pixels N``, ``render(..., max_pixels=N)``);
  above the limit, and whenever the estimated memory
  (:func:`render_memory_bytes`) exceeds the memory available to the process, the
  error states how much memory the render would need.
* Texture files: at most :data:`MAX_TEXTURE_PIXELS` declared pixels (checked from
  the file header, before decompression; ``--max-texture-pixels`` raises it), and no
  more estimated memory (:func:`texture_memory_bytes`: the decoded texels and the
  filter tables built from them) than the process has available, also checked from
  the header.
* Texel alpha: where a material uses its texture's alpha channel (``texture_alpha``
  TRANSPARENCY or ASSOCIATED), the alpha of a float texture must be within [0, 1];
  outside it the texture is refused (:func:`check_texture_alpha`), not clamped.
* Process counts: ``parasat render --processes`` and ``parasat render-batch
  --workers`` at most :data:`PROCESSES_PER_CORE` per usable CPU core and no more
  than the available memory holds at :data:`WORKER_PROCESS_BYTES` each
  (:func:`check_process_count`).
* Dask scheduler addresses (``render-batch --scheduler``): parsed before any
  connection (:func:`check_scheduler_address`).
* Numeric ranges: texel magnitudes at most :data:`MAX_TEXEL_MAGNITUDE`, quad
  corners and mesh UVs at most :data:`MAX_UV_MAGNITUDE` (footprint centres: any
  finite value), camera shift at most :data:`MAX_CAMERA_SHIFT`
  (:func:`parasat.camera.check_camera_values`); camera,
  light, material and world values finite, light directions defined. Inside these
  ranges every filter returns finite values; outside them parasat refuses with a
  :class:`LimitError` (a :class:`~parasat.errors.SceneError`, so also a
  :class:`ValueError`) naming the field, instead of returning NaN or Inf.
"""
from __future__ import annotations

import math
import numbers
import os
from urllib.parse import urlsplit

import numpy as np

from .errors import SceneError

#: Largest render accepted by default, in pixels: 8192 x 8192 (67.1 Mpx).
MAX_RENDER_PIXELS = 8192 * 8192
#: Largest render width or height (Blender's own resolution limit).
MAX_RENDER_DIMENSION = 65536
#: Largest tile side in pixels.
MAX_TILE_SIZE = 65536
#: Estimated peak memory per rendered pixel, bytes: the float32 RGBA image (16), the
#: EXR writer's per-channel copies (16) and tile/encoder temporaries. Measured 47 B/px
#: (peak RSS of ``parasat render --scene checker-plane --res N N --out x.exr --png
#: x.png``, 2048^2 minus 512^2).
RENDER_BYTES_PER_PIXEL = 48
#: Fixed overhead of a render (interpreter, numpy, scene), bytes (measured 53 MB).
RENDER_BASE_BYTES = 64 * 2 ** 20
#: Largest texture file accepted by default, in declared pixels (width x height).
MAX_TEXTURE_PIXELS = 8192 * 8192
#: Estimated peak memory per texel and channel of a texture, bytes: the decoded
#: float64 texels, the decoder's temporaries and the filter tables (SAT, pyramid, row
#: integrals) built from them. Measured 47-48 B (peak RSS of ``parasat render --scene
#: checker-plane --res 64 48 --texture T.png --filter F`` with an 8-bit RGBA PNG of
#: 2048^2 minus 1024^2 texels, every filter: point, bilinear, mipmap, sat, msat, ewa,
#: exact).
TEXTURE_BYTES_PER_TEXEL_CHANNEL = 48
#: Worker processes accepted per usable CPU core (more only share the same cores:
#: 24 render processes on 2 cores were 7x slower than 2 and took 3.4 GB).
PROCESSES_PER_CORE = 2
#: Estimated memory of one worker process (a forked render worker or a Dask worker),
#: bytes: a Dask worker that imported parasat holds 72 MiB (RSS, measured); forked
#: render workers took 140 MiB each in the measurement above.
WORKER_PROCESS_BYTES = 128 * 2 ** 20
#: Dask scheduler address schemes accepted by ``render-batch --scheduler``.
SCHEDULER_SCHEMES = ("tcp", "tls", "ws", "wss", "ucx")
#: Largest texel magnitude (float textures). Table sums over the largest texture
#: and the float32 output stay finite far inside this range.
MAX_TEXEL_MAGNITUDE = 1e30
#: Largest UV coordinate magnitude of quad corners and mesh UVs (the exact quad
#: integrator squares coordinates: beyond ~1e154 they overflow). Footprint centres may
#: be any finite value (repeat/mirror reduce them to the first period, extend/clip move
#: far-out footprints in exactly), though beyond ~1e9 float64 no longer places a
#: footprint within 1/1000 texel of an 8192-texel texture.
MAX_UV_MAGNITUDE = 1e150
#: Largest camera lens shift magnitude (units of the larger image side).
MAX_CAMERA_SHIFT = 1e6
#: Largest magnitude of colours, light powers and emission strengths.
MAX_VALUE_MAGNITUDE = 1e30


class LimitError(SceneError):
    """An input is outside what parasat accepts (the message names it and the limit)."""


def _fmt_bytes(n: float) -> str:
    for unit, size in (("TiB", 2 ** 40), ("GiB", 2 ** 30), ("MiB", 2 ** 20)):
        if n >= size:
            return f"{n / size:.1f} {unit}"
    return f"{n / 1024:.0f} KiB"


def check_int(name: str, value, lo: int, hi: int) -> int:
    """*value* as an int in [lo, hi], checked before any conversion to a C integer.

    Accepts Python and numpy integers, integral finite floats and decimal strings
    (any size: the range is checked on the exact value).

    Raises
    ------
    LimitError
        Naming *name*, if *value* is not an integer or is out of range.
    """
    v = value
    if isinstance(v, str):
        try:
            v = int(v.strip(), 10)
        except ValueError:
            raise LimitError(f"{name} must be an integer in [{lo}, {hi}], got {value!r}") from None
    elif isinstance(v, (bool, np.bool_)):
        raise LimitError(f"{name} must be an integer in [{lo}, {hi}], got {value!r}")
    elif isinstance(v, numbers.Integral):
        v = int(v)
    elif isinstance(v, numbers.Real):
        f = float(v)
        if not math.isfinite(f) or f != math.floor(f):
            raise LimitError(f"{name} must be an integer in [{lo}, {hi}], got {value!r}")
        v = int(f)
    else:
        raise LimitError(f"{name} must be an integer in [{lo}, {hi}], got {value!r}")
    if not lo <= v <= hi:
        shown = str(v) if len(str(v)) <= 24 else f"{str(v)[:12]}...({len(str(v))} digits)"
        raise LimitError(f"{name} must be an integer in [{lo}, {hi}], got {shown}")
    return v


def available_memory_bytes():
    """Memory this process may still use, bytes: the smaller of the address-space
    limit (``ulimit -v``) minus what is mapped now and the system's MemAvailable;
    None if neither is known."""
    limits = []
    try:
        import resource  # lazy: a Unix-only module (ImportError elsewhere, caught below)

        soft, _hard = resource.getrlimit(resource.RLIMIT_AS)
        if soft not in (resource.RLIM_INFINITY, -1):
            used = 0
            try:
                with open("/proc/self/statm") as fh:
                    used = int(fh.read().split()[0]) * os.sysconf("SC_PAGE_SIZE")
            except (OSError, ValueError):
                pass
            limits.append(max(0, soft - used))
    except (ImportError, ValueError, OSError):
        pass
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    limits.append(int(line.split()[1]) * 1024)
                    break
    except (OSError, ValueError):
        pass
    return min(limits) if limits else None


def _check_pixels_and_memory(pixels: int, limit: int, need: int, over_limit: str, over_memory) -> None:
    """Raise :class:`LimitError` with *over_limit* if *pixels* exceeds *limit*, or with
    ``over_memory(available bytes)`` if *need* bytes exceed :func:`available_memory_bytes`."""
    if pixels > limit:
        raise LimitError(over_limit)
    avail = available_memory_bytes()
    if avail is not None and need > avail:
        raise LimitError(over_memory(avail))


def render_memory_bytes(width: int, height: int) -> int:
    """Estimated peak memory of rendering and writing a ``width x height`` image, bytes."""
    return RENDER_BASE_BYTES + RENDER_BYTES_PER_PIXEL * int(width) * int(height)


def check_render_size(width, height, max_pixels=None, *, what="render resolution",
                      hint="lower the resolution or raise the limit (parasat render --max-pixels N, "
                           "render(..., max_pixels=N))") -> tuple:
    """Check a render size before anything is allocated; return ``(width, height)`` as ints.

    Parameters
    ----------
    width, height : int-like (see :func:`check_int`)
    max_pixels : int or None
        Pixel limit; None: :data:`MAX_RENDER_PIXELS`.
    what : str, how the size is named in the message.
    hint : str, what the user can do (ends the over-the-limit message).

    Raises
    ------
    LimitError
        If a side is not an integer in [1, :data:`MAX_RENDER_DIMENSION`], the pixel
        count exceeds *max_pixels*, or the estimated memory exceeds what is
        available; the message gives the memory the render would need.
    """
    limit = MAX_RENDER_PIXELS if max_pixels is None else check_int("max_pixels", max_pixels, 1, 2 ** 62)
    w = check_int(f"{what} width", width, 1, MAX_RENDER_DIMENSION)
    h = check_int(f"{what} height", height, 1, MAX_RENDER_DIMENSION)
    need = render_memory_bytes(w, h)
    _check_pixels_and_memory(
        w * h, limit, need,
        f"{what} {w} x {h} ({w * h / 1e6:.1f} Mpx) exceeds parasat's memory limit of {limit / 1e6:.1f} Mpx "
        f"({limit} pixels); it would need about {_fmt_bytes(need)} of memory; {hint}",
        lambda avail: f"{what} {w} x {h} ({w * h / 1e6:.1f} Mpx) would need about {_fmt_bytes(need)} of "
                      f"memory but only {_fmt_bytes(avail)} is available; lower the resolution")
    return w, h


def texture_memory_bytes(width: int, height: int, channels: int) -> int:
    """Estimated peak memory of decoding a ``width x height`` texture of *channels*
    channels and building its filter tables, bytes
    (:data:`TEXTURE_BYTES_PER_TEXEL_CHANNEL` per texel and channel)."""
    return TEXTURE_BYTES_PER_TEXEL_CHANNEL * int(width) * int(height) * max(1, int(channels))


def check_texture_size(width, height, channels, max_pixels=None, *, source="texture") -> None:
    """Check a texture's declared size (from its file header) before decoding it.

    Parameters
    ----------
    width, height, channels : int
        As the file header declares them.
    max_pixels : int or None
        Pixel limit; None: :data:`MAX_TEXTURE_PIXELS`.
    source : str, the file, for messages.

    Raises
    ------
    LimitError
        If a side is < 1, ``width x height`` exceeds *max_pixels*, or the estimated
        memory (:func:`texture_memory_bytes`) exceeds what the process has available
        (:func:`available_memory_bytes`); the message gives the memory needed.
    """
    limit = MAX_TEXTURE_PIXELS if max_pixels is None else int(max_pixels)
    w, h = int(width), int(height)
    if w < 1 or h < 1:
        raise LimitError(f"{source}: declares an empty image ({w} x {h} pixels)")
    need = texture_memory_bytes(w, h, channels)
    _check_pixels_and_memory(
        w * h, limit, need,
        f"{source}: declares {w} x {h} = {w * h / 1e6:.1f} Mpx, over the texture limit of {limit / 1e6:.1f} Mpx "
        f"({limit} pixels); decoding and filtering it would need about {_fmt_bytes(need)} (raise the limit "
        f"with --max-texture-pixels if it is genuine)",
        lambda avail: f"{source}: declares {w} x {h} pixels x {max(1, int(channels))} channels; decoding it and "
                      f"building its filter tables would need about {_fmt_bytes(need)} of memory but only "
                      f"{_fmt_bytes(avail)} is available; use a smaller texture (or free memory)")


def check_texture_alpha(texture, where="texture") -> None:
    """Refuse a float texture whose alpha channel (the last of 2 or 4) leaves [0, 1].

    Integer textures (8/16-bit) are always within it; NaN/Inf texels were already
    replaced when the :class:`~parasat.texture.Texture` was made.

    Raises
    ------
    LimitError
        Naming *where*, the range found and what to do.
    """
    if texture.integer_pixels is not None or texture.channels not in (2, 4):
        return
    alpha = texture.pixels[:, :, -1]
    lo, hi = float(alpha.min()), float(alpha.max())
    if lo < 0.0 or hi > 1.0:
        outside = int(np.count_nonzero((alpha < 0.0) | (alpha > 1.0)))
        raise LimitError(f"{where}: {outside} texel(s) have alpha outside [0, 1] (from {lo:.4g} to {hi:.4g}); alpha "
                         f"is an opacity: clamp the texture's alpha channel, or set the material's texture_alpha "
                         f"to STRAIGHT if that channel is not alpha")


def usable_cores() -> int:
    """CPU cores this process may run on (its affinity mask; else ``os.cpu_count()``)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


def check_process_count(name: str, value) -> int:
    """*value* as a number of worker processes this machine can hold; returns the int.

    At most :data:`PROCESSES_PER_CORE` x :func:`usable_cores` and at most the
    available memory (:func:`available_memory_bytes`) divided by
    :data:`WORKER_PROCESS_BYTES`, checked before any process starts.

    Raises
    ------
    LimitError
        Naming *name*, the bound and why (cores or memory).
    """
    cores = usable_cores()
    avail = available_memory_bytes()
    by_cores = PROCESSES_PER_CORE * cores
    by_memory = None if avail is None else max(1, int(avail // WORKER_PROCESS_BYTES))
    hi = by_cores if by_memory is None else min(by_cores, by_memory)
    why = (f"{cores} usable CPU core(s), {PROCESSES_PER_CORE} processes per core" if hi == by_cores else
           f"{_fmt_bytes(avail)} of memory available, about {_fmt_bytes(WORKER_PROCESS_BYTES)} per process")
    try:
        return check_int(name, value, 1, hi)
    except LimitError as exc:
        raise LimitError(f"{exc} (the most this machine holds: {why}; more processes only share the same cores "
                         f"and memory)") from None


def check_scheduler_address(address) -> str:
    """A Dask scheduler address, parsed before any connection; returns it stripped.

    Accepted: ``SCHEME://HOST:PORT`` with a scheme of :data:`SCHEDULER_SCHEMES` (or
    ``HOST:PORT``, which Dask reads as tcp), a port in [1, 65535] and a host
    (IPv6 in brackets).

    Raises
    ------
    LimitError
        If the address is empty or malformed (the message shows the expected form).
    """
    text = "" if address is None else str(address).strip()
    form = "expected SCHEME://HOST:PORT, e.g. tcp://127.0.0.1:8786"
    if not text:
        raise LimitError(f"--scheduler: the address is empty; {form}")
    url = text if "://" in text else "tcp://" + text
    try:
        parts = urlsplit(url)
        port = parts.port
    except ValueError as exc:
        raise LimitError(f"--scheduler {text!r}: {exc}; {form}") from None
    if parts.scheme not in SCHEDULER_SCHEMES:
        raise LimitError(f"--scheduler {text!r}: unknown scheme {parts.scheme!r} (one of "
                         f"{', '.join(SCHEDULER_SCHEMES)}); {form}")
    if not parts.hostname or port is None or port < 1 or parts.path not in ("", "/") or parts.query:
        raise LimitError(f"--scheduler {text!r}: not a scheduler address; {form}")
    return text


def check_texel_range(values, name="texture") -> None:
    """Raise :class:`LimitError` if a finite texel's magnitude exceeds :data:`MAX_TEXEL_MAGNITUDE`."""
    v = np.asarray(values)
    if v.size == 0 or not np.issubdtype(v.dtype, np.floating):
        return
    with np.errstate(invalid="ignore"):
        big = np.abs(v) > MAX_TEXEL_MAGNITUDE
        big &= np.isfinite(v)
    if big.any():
        worst = float(np.max(np.abs(v[big])))
        raise LimitError(f"texture {name!r}: {int(big.sum())} texel value(s) beyond +-{MAX_TEXEL_MAGNITUDE:g} "
                         f"(largest magnitude {worst:.3g}); parasat's filters are exact only inside that range: "
                         f"rescale the texture")


def check_uv_range(uv, what="uv") -> None:
    """Raise :class:`LimitError` if a (finite) UV coordinate's magnitude exceeds :data:`MAX_UV_MAGNITUDE`."""
    a = np.asarray(uv, dtype=np.float64)
    if a.size == 0:
        return
    with np.errstate(invalid="ignore"):
        big = np.abs(a) > MAX_UV_MAGNITUDE
    if big.any():
        worst = float(np.max(np.abs(a[big])))
        raise LimitError(f"{what}: {int(big.sum())} coordinate(s) beyond +-{MAX_UV_MAGNITUDE:g} UV (largest "
                         f"magnitude {worst:.3g}); the exact integrals overflow float64 there: bring the UVs "
                         f"nearer the texture (under repeat/mirror, subtract whole periods)")


def _finite(what, value, lo=-MAX_VALUE_MAGNITUDE, hi=MAX_VALUE_MAGNITUDE):
    a = np.asarray(value, dtype=np.float64)
    if not np.all(np.isfinite(a)):
        raise LimitError(f"{what} must be finite, got {np.array2string(a.reshape(-1), precision=4)}")
    if a.size and (a.min() < lo or a.max() > hi):
        raise LimitError(f"{what} must be within [{lo:g}, {hi:g}], got {np.array2string(a.reshape(-1), precision=4)}")


def check_scene_values(scene) -> None:
    """Check every scene value that could otherwise turn into NaN or Inf pixels.

    Mesh UVs within +-:data:`MAX_UV_MAGNITUDE`, mesh normals finite; each light's colour and power
    finite (magnitudes at most :data:`MAX_VALUE_MAGNITUDE`), its matrix finite, its
    direction defined for SUN and SPOT (the local Z axis of ``matrix_world`` must not
    have zero length, e.g. an object scaled to 0), spot size in (0, pi] and blend in
    [0, 1]; material base colour, alpha and emission strength finite; the world
    colour finite. The camera's shift and view plane are checked by
    :func:`parasat.camera.check_camera_values` (with the camera code it needs).

    Raises
    ------
    LimitError
        Naming the object and field.
    """
    for mesh in scene.meshes:
        if np.all(np.isfinite(mesh.uvs)):
            check_uv_range(mesh.uvs, f"mesh {mesh.name!r} UVs")
        if getattr(mesh, "normals", None) is not None and not np.all(np.isfinite(mesh.normals)):
            raise LimitError(f"mesh {mesh.name!r}: normals contain NaN or Inf")
    for k, light in enumerate(scene.lights):
        label = f"light {k} ({light.type})"
        _finite(f"{label} colour", light.color)
        _finite(f"{label} power", light.power)
        m = np.asarray(light.matrix_world, dtype=np.float64)
        if not np.all(np.isfinite(m)):
            raise LimitError(f"{label}: matrix_world has non-finite entries")
        if light.type in ("SUN", "SPOT"):
            with np.errstate(all="ignore"):
                length = float(np.linalg.norm(m[:3, 2]))
            if not (math.isfinite(length) and length > 1e-300):
                raise LimitError(f"{label}: its direction is undefined: the Z axis of matrix_world has length "
                                 f"{length:g} (an object scaled to 0?); give the light a non-zero scale")
        if light.type == "SPOT":
            if not (math.isfinite(light.spot_size) and 0 < light.spot_size <= math.pi):
                raise LimitError(f"{label}: spot_size must be in (0, pi] radians, got {light.spot_size!r}")
            if not (math.isfinite(light.spot_blend) and 0 <= light.spot_blend <= 1):
                raise LimitError(f"{label}: spot_blend must be in [0, 1], got {light.spot_blend!r}")
    for mat in scene.materials:
        _finite(f"material {mat.name!r} base_color", mat.base_color)
        _finite(f"material {mat.name!r} alpha", mat.alpha)
        _finite(f"material {mat.name!r} emission_strength", mat.emission_strength)
        image = getattr(mat, "image", None)
        if image is not None and getattr(mat, "texture_alpha", "TRANSPARENCY") != "STRAIGHT":
            tiles = image.udim_tiles or {None: image}
            for number, tile in tiles.items():
                where = "" if number is None else f" tile {number}"
                check_texture_alpha(tile.texture, f"material {mat.name!r} texture {tile.texture.name!r}{where} "
                                                  f"(texture_alpha {mat.texture_alpha})")
    _finite("world colour", scene.world_color)
