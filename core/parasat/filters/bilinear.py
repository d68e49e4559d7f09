"""Bilinear interpolation between texel centres (the footprint size is ignored).

Texel ``(i, j)`` has its centre at ``(j + 0.5, i + 0.5)`` in texel units; a point
is interpolated from the four surrounding centres, each fetched under the wrap
mode (see :mod:`parasat.wrap`): ``repeat`` and ``mirror`` interpolate
across the seam with the wrapped neighbour, ``extend`` clamps to the edge texel
(so within half a texel of the border the value is the edge texel's),
``clip`` uses 0 for neighbours outside the texture (the value fades to 0 over the
half texel around the border).

Used on its own, as the magnification fallback of
:func:`parasat.filters.filter_footprints` (``magnification="bilinear"``), and on
every pyramid level by the mip-map and EWA filters.
"""
from __future__ import annotations

import numpy as np

from ..wrap import fetch, floor_index
from .options import check_options

TABLES = ()
OPTIONS = ()


def bilinear_sample(pixels: np.ndarray, wrap: str, x, y) -> np.ndarray:
    """Bilinearly interpolate *pixels* at points given in its texel units.

    Parameters
    ----------
    pixels : ndarray (H, W, C) float64
        A texture level.
    wrap : {"repeat", "mirror", "extend", "clip"}
    x, y : ndarray (N,)
        Positions in texel units of this level (x = u W, y = v H).

    Returns
    -------
    ndarray (N, C) float64
        Interpolated values; convex combinations of texels (and of 0 under
        ``clip``), so always within the texels' range.
    """
    x = np.asarray(x, dtype=np.float64) - 0.5
    y = np.asarray(y, dtype=np.float64) - 0.5
    j0 = floor_index(x)
    i0 = floor_index(y)
    fx = np.clip(x - j0, 0.0, 1.0)[:, None]
    fy = np.clip(y - i0, 0.0, 1.0)[:, None]
    v00 = fetch(pixels, wrap, i0, j0)
    v01 = fetch(pixels, wrap, i0, j0 + 1)
    v10 = fetch(pixels, wrap, i0 + 1, j0)
    v11 = fetch(pixels, wrap, i0 + 1, j0 + 1)
    bottom = v00 + (v01 - v00) * fx
    top = v10 + (v11 - v10) * fx
    return bottom + (top - bottom) * fy


def filter_texels(texture, center, jacobian, **options) -> np.ndarray:
    """Bilinear interpolation at each footprint centre (the Jacobian is ignored).

    Parameters
    ----------
    texture, center, jacobian : Texture, ndarray (N, 2), ndarray (N, 2, 2)
        Centres in texel units; the four texels around each are read, the Jacobian is
        unused.
        (The signature of every filter: see :mod:`parasat.filters`.)
    **options
        None accepted.

    Returns
    -------
    ndarray (N, C) float64
    """
    check_options("bilinear", OPTIONS, options)
    center = np.asarray(center, dtype=np.float64)
    return bilinear_sample(texture.pixels, texture.wrap, center[:, 0], center[:, 1])


def table_reads(jacobian_texels, **options) -> np.ndarray:
    """Four texel reads per footprint (float64 (N,))."""
    check_options("bilinear", OPTIONS, options)
    return np.full(np.asarray(jacobian_texels).shape[0], 4.0)
