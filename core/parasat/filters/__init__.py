"""The filter family behind one vectorised signature.

Every method lives in its own module ``parasat.filters.<method>`` and exposes

``filter_texels(texture, center, jacobian, **options) -> ndarray (N, C) float64``

where ``center`` is ``(N, 2)`` in *texel units* (x = u W, y = v H) and ``jacobian``
is ``(N, 2, 2)`` in texel units per pixel, both already validated, finite and (for
``repeat``/``mirror``) reduced to the first period by :func:`filter_footprints`. The
module also defines ``TABLES`` (names of the :class:`~parasat.texture.Texture` tables
it reads), ``OPTIONS`` (its options, declared once as
:class:`~parasat.filters.options.Option` s: names, defaults, ranges) and
``table_reads(jacobian_texels, **options) -> ndarray (N,) float64`` (the number of table
entries it reads per footprint, for the benchmark's gather bound). Every entry point
validates options through :func:`validate_options`, so a bad value raises
:class:`OptionValueError` and an option the filter does not take
:class:`UnknownOptionError`, wherever it was given.
"""
from __future__ import annotations

import importlib

import numpy as np

from ..limits import check_uv_range
from ..texture import Texture
from ..wrap import reduce_to_period
from .options import Option, OptionError, OptionValueError, UnknownOptionError, check_options

METHODS = ("point", "bilinear", "mipmap", "sat", "msat", "ewa", "exact")

#: Largest footprint extent accepted, in UV units (texture periods) per pixel. Larger
#: or non-finite Jacobian entries (edge-on triangles, the horizon) are clamped to this
#: with their sign kept (NaN becomes +MAX): the limit of the average over an ever
#: larger footprint, which is the texture mean under repeat and mirror.
MAX_FOOTPRINT_PERIODS = 1e12

#: Footprints are filtered in chunks of this many, to bound temporary memory.
DEFAULT_CHUNK = 1 << 16


def filter_module(method: str):
    """Return the module implementing *method* (raises ValueError if unknown)."""
    if method not in METHODS:
        raise ValueError(f"unknown filter method {method!r}; expected one of {METHODS}")
    return importlib.import_module(f"{__name__}.{method}")


def option_specs(method: str) -> tuple:
    """The :class:`~parasat.filters.options.Option` s filter *method* declares (its ``OPTIONS``)."""
    return tuple(filter_module(method).OPTIONS)


def validate_options(method: str, options) -> dict:
    """Check filter options for *method* and fill in the defaults.

    Parameters
    ----------
    method : str
        One of :data:`METHODS`.
    options : mapping
        Option name -> value; a value of None means "not given" (the default).

    Returns
    -------
    dict
        Every option *method* declares, by name: the given value normalised (e.g.
        ``subdivisions`` as a tuple of two ints) or its default.

    Raises
    ------
    ValueError
        If *method* is unknown.
    UnknownOptionError
        If an option is not one *method* takes (the message names the filters that
        take it); a :class:`ValueError` and a :class:`TypeError`.
    OptionValueError
        If a value has the wrong type or is out of the option's range.
    """
    declared = option_specs(method)
    given = {name: value for name, value in dict(options or {}).items() if value is not None}
    return check_options(method, declared, given, owners=_option_owners())


def _option_owners() -> dict:
    """Option name -> the filters that declare it."""
    owners = {}
    for m in METHODS:
        try:
            declared = filter_module(m).OPTIONS
        except ImportError:  # a filter module that is not installed declares nothing
            continue
        for opt in declared:
            owners.setdefault(opt.name, []).append(m)
    return owners


def tables_needed(method: str) -> tuple:
    """Names of the texture tables *method* reads (empty for point and bilinear)."""
    return tuple(filter_module(method).TABLES)


def _as_texture(texture) -> Texture:
    if isinstance(texture, Texture):
        return texture
    return Texture(texture)


def to_texel_units(texture: Texture, uv, jacobian):
    """Validate footprints and convert them to texel units.

    Parameters
    ----------
    texture : Texture
    uv : array_like (N, 2)
        Footprint centres in UV units (origin bottom-left, u along the width).
    jacobian : array_like (N, 2, 2)
        ``[[du/dx, du/dy], [dv/dx, dv/dy]]`` in UV units per pixel.

    Returns
    -------
    center : ndarray (N, 2) float64
        ``(u W, v H)``, reduced into [0, W) x [0, H) under ``repeat`` and into
        [0, 2W) x [0, 2H) under ``mirror`` so large offsets lose no precision later;
        under ``extend``/``clip`` within a few footprint sizes of the texture.
    jac : ndarray (N, 2, 2) float64
        Jacobian in texel units per pixel, entries clamped to
        +-MAX_FOOTPRINT_PERIODS periods (NaN -> +max).

    Raises
    ------
    ValueError
        On wrong shapes or non-finite centres. Any finite centre is accepted: under
        ``extend`` and ``clip`` a footprint wholly outside the texture is moved in
        (:func:`pull_in_far_centres`), which changes no result.
    """
    uv = np.asarray(uv, dtype=np.float64)
    jac = np.asarray(jacobian, dtype=np.float64)
    if uv.ndim != 2 or uv.shape[1] != 2:
        raise ValueError(f"uv must have shape (N, 2), got {uv.shape}")
    if jac.shape != (uv.shape[0], 2, 2):
        raise ValueError(f"jacobian must have shape (N, 2, 2) = ({uv.shape[0]}, 2, 2), got {jac.shape}")
    bad = ~np.isfinite(uv)
    if bad.any():
        raise ValueError(f"uv has {int(bad.any(axis=1).sum())} non-finite footprint centre(s); centres must be finite")
    jac = np.nan_to_num(jac, nan=MAX_FOOTPRINT_PERIODS, posinf=MAX_FOOTPRINT_PERIODS, neginf=-MAX_FOOTPRINT_PERIODS)
    jac = np.clip(jac, -MAX_FOOTPRINT_PERIODS, MAX_FOOTPRINT_PERIODS)
    uv = reduce_to_period(uv, 1.0, texture.wrap)
    scale = np.array([texture.width, texture.height], dtype=np.float64)
    center = uv * scale
    jac = jac * scale[None, :, None]
    if texture.wrap in ("extend", "clip"):
        center = pull_in_far_centres(center, jac, scale)
    return center, jac


def pull_in_far_centres(center, jac, size):
    """Move footprints that lie wholly outside an extend/clip texture to a nearby spot
    where they still lie wholly outside the same side(s), exactly preserving what every
    filter returns (the edge texels under extend, 0 under clip) while keeping the
    footprint's own extent resolvable in float64 (a centre at 1e15 UV has a spacing of
    0.1 UV: a small footprint there would collapse to zero size).

    Parameters
    ----------
    center : (N, 2) texel units; jac : (N, 2, 2) texel units per pixel; size : (W, H).

    Returns
    -------
    ndarray (N, 2)
        Per axis, a centre beyond ``[-m, size + m]`` (``m = 8 (|J_i0| + |J_i1|) + 8``
        texels, beyond any filter's support, EWA's included) moved towards the texture
        by a whole multiple of ``P = 2^(ceil(log2 max(W, H)) + 1)`` texels, ending
        within P of that band and still outside it; P is a multiple of every pyramid
        level's texel, so even EWA's sample weights are unchanged. Other centres are
        returned as they are.
    """
    margin = 8.0 * np.abs(jac).sum(axis=2) + 8.0
    lo, hi = -margin, size[None, :] + margin
    period = 2.0 ** (np.ceil(np.log2(max(float(size.max()), 1.0))) + 1.0)
    out = np.array(center, dtype=np.float64, copy=True)
    right = out > hi
    if right.any():
        c, h = out[right], hi[right]
        c = c - np.floor((c - h) / period) * period  # exact (Sterbenz): both terms of one magnitude
        c = c + np.ceil(np.maximum(h - c, 0.0) / period) * period  # rounding may land inside: step back out
        out[right] = c
    left = out < lo
    if left.any():
        c, l_ = out[left], lo[left]
        c = c + np.floor((l_ - c) / period) * period
        c = c - np.ceil(np.maximum(c - l_, 0.0) / period) * period
        out[left] = c
    return out


def is_magnified(jacobian_texels) -> np.ndarray:
    """True where a footprint is smaller than a texel.

    A footprint is *magnified* when its parallelogram's bounding box is at most one
    texel wide and one texel tall (``|J00|+|J01| <= 1`` and ``|J10|+|J11| <= 1`` in
    texel units per pixel): the texture is then enlarged on screen.
    """
    j = np.abs(np.asarray(jacobian_texels, dtype=np.float64))
    return (j[:, 0, 0] + j[:, 0, 1] <= 1.0) & (j[:, 1, 0] + j[:, 1, 1] <= 1.0)


def filter_footprints(texture, uv, jacobian, method: str = "msat", *, magnification: str = "filter",
                      chunk_size: int = DEFAULT_CHUNK, **options) -> np.ndarray:
    """Average a texture over pixel footprints.

    Parameters
    ----------
    texture : Texture or array_like
        The texture (an array is wrapped in ``Texture(pixels, wrap="repeat")``).
    uv : array_like (N, 2)
        Footprint centres in UV units (u along the width, v up; origin at the
        bottom-left corner of texel (0, 0)).
    jacobian : array_like (N, 2, 2)
        ``J = [[du/dx, du/dy], [dv/dx, dv/dy]]`` in UV units per pixel (pixel side 1).
        The pixel square maps to the parallelogram ``uv + J @ [s, t]``, s, t in
        [-1/2, 1/2]. Non-finite or huge entries are clamped (see
        :data:`MAX_FOOTPRINT_PERIODS`).
    method : {"point", "bilinear", "mipmap", "sat", "msat", "ewa", "exact"}
        The filter; see each ``parasat.filters.<method>`` module.
    magnification : {"filter", "bilinear"}
        What magnified footprints (see :func:`is_magnified`) get. ``"filter"`` (the
        default) keeps the chosen method, so the box methods return the exact area
        average of the piecewise-constant texture even below a texel.
        ``"bilinear"`` switches magnified footprints to bilinear interpolation.
    chunk_size : int
        Footprints processed per chunk (bounds temporary memory).
    **options
        Passed to the method (e.g. ``subdivisions=(I, J)`` and ``k`` for msat).

    Returns
    -------
    ndarray (N, C) float64
        The filtered values, in the units of the texels (integer textures are not
        rescaled).
    """
    texture = _as_texture(texture)
    module = filter_module(method)
    if magnification not in ("filter", "bilinear"):
        raise ValueError(f"magnification must be 'filter' or 'bilinear', got {magnification!r}")
    if chunk_size < 1:
        raise ValueError(f"chunk_size must be >= 1, got {chunk_size}")
    center, jac = to_texel_units(texture, uv, jacobian)
    n = center.shape[0]
    out = np.empty((n, texture.channels), dtype=np.float64)
    bilinear = filter_module("bilinear") if magnification == "bilinear" else None
    for start in range(0, n, chunk_size):
        sl = slice(start, min(n, start + chunk_size))
        c, j = center[sl], jac[sl]
        if bilinear is not None:
            mag = is_magnified(j)
            res = np.empty((c.shape[0], texture.channels))
            if mag.any():
                res[mag] = bilinear.filter_texels(texture, c[mag], j[mag])
            if (~mag).any():
                res[~mag] = module.filter_texels(texture, c[~mag], j[~mag], **options)
            out[sl] = res
        else:
            out[sl] = module.filter_texels(texture, c, j, **options)
    return out


def filter_quads(texture, corners) -> np.ndarray:
    """Exact average of the piecewise-constant texture over convex quadrilaterals.

    Parameters
    ----------
    texture : Texture or array_like
    corners : array_like (N, 4, 2)
        Quad vertices in UV units, in order around the quad (either orientation).
        Degenerate quads (zero area) return the average along their longest
        diagonal / edge or the point sample, never NaN.

    Returns
    -------
    ndarray (N, C) float64
    """
    texture = _as_texture(texture)
    corners = np.asarray(corners, dtype=np.float64)
    if np.all(np.isfinite(corners)):  # non-finite corners get exact's own message
        check_uv_range(corners, "quad corners")
    return filter_module("exact").filter_quads_uv(texture, corners)
