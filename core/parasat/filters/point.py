"""Point sampling: the value of the texel that contains the footprint centre.

No area filtering at all; the aliasing baseline. Also provides the wrap-aware
integer texel fetch (:func:`wrap_index`, :func:`fetch`) that bilinear, mip-map and
EWA use on every pyramid level.

Conventions: texel units (x = u W, y = v H). Texel ``(i, j)`` covers
``[j, j+1) x [i, i+1)``; the texel containing ``(x, y)`` is
``(floor(y), floor(x))``. Wrap modes (Blender names):

* ``repeat``: index modulo the size;
* ``mirror``: period ``2 n``, the second half reflected (``n .. 2n-1 -> n-1 .. 0``);
* ``extend``: index clamped to ``[0, n-1]``;
* ``clip``: texels outside the texture are 0.
"""
from __future__ import annotations

import numpy as np

TABLES = ()

#: Largest magnitude of a texel coordinate handed to the integer conversion; beyond
#: this (only reachable under extend/clip with clamped, enormous footprints) the
#: answer no longer depends on the exact position.
_COORD_LIMIT = 4.0e18


def wrap_index(idx, n: int, wrap: str):
    """Map integer texel indices along one axis into ``[0, n)``.

    Parameters
    ----------
    idx : ndarray of int64
        Unwrapped texel indices (any integers).
    n : int
        Number of texels along the axis.
    wrap : {"repeat", "mirror", "extend", "clip"}

    Returns
    -------
    index : ndarray of int64
        Indices in ``[0, n)`` (for ``clip``, out-of-range indices are clamped and
        flagged in *valid*).
    valid : ndarray of bool or None
        For ``clip``: False where the original index lay outside the texture.
        None for the other modes (every index is valid).
    """
    idx = np.asarray(idx, dtype=np.int64)
    if wrap == "repeat":
        return np.mod(idx, n), None
    if wrap == "mirror":
        r = np.mod(idx, 2 * n)
        return np.where(r < n, r, 2 * n - 1 - r), None
    if wrap == "extend":
        return np.clip(idx, 0, n - 1), None
    if wrap == "clip":
        valid = (idx >= 0) & (idx < n)
        return np.clip(idx, 0, n - 1), valid
    raise ValueError(f"unknown wrap mode {wrap!r}")


def floor_index(x) -> np.ndarray:
    """``floor(x)`` as int64, with *x* first clipped to +-4e18 (no overflow)."""
    return np.floor(np.clip(x, -_COORD_LIMIT, _COORD_LIMIT)).astype(np.int64)


def fetch(pixels: np.ndarray, wrap: str, rows, cols) -> np.ndarray:
    """Wrap-aware texel fetch.

    Parameters
    ----------
    pixels : ndarray (H, W, C)
        A texture level (float64).
    wrap : str
        Wrap mode.
    rows, cols : ndarray of int64, same shape S
        Unwrapped texel indices (row i along v, column j along u).

    Returns
    -------
    ndarray, shape S + (C,)
        The texel values; zeros for texels outside the texture under ``clip``.
    """
    h, w = pixels.shape[:2]
    i, vi = wrap_index(rows, h, wrap)
    j, vj = wrap_index(cols, w, wrap)
    out = pixels[i, j]
    if wrap == "clip":
        out = np.where((vi & vj)[..., None], out, 0.0)
    return out


def sample_nearest(pixels: np.ndarray, wrap: str, x, y) -> np.ndarray:
    """Value of the texel containing each point (texel units of *pixels*).

    Parameters
    ----------
    pixels : ndarray (H, W, C)
    wrap : str
    x, y : ndarray (N,)
        Positions in texel units of this level (x along the width).

    Returns
    -------
    ndarray (N, C) float64
    """
    return fetch(pixels, wrap, floor_index(y), floor_index(x))


def filter_texels(texture, center, jacobian, **options) -> np.ndarray:
    """Point-sample the texture at each footprint centre (the Jacobian is ignored).

    Parameters
    ----------
    texture : parasat.texture.Texture
    center : ndarray (N, 2)
        Footprint centres in texel units (x = u W, y = v H).
    jacobian : ndarray (N, 2, 2)
        Texel units per pixel; unused.
    **options
        None accepted.

    Returns
    -------
    ndarray (N, C) float64
        The texel containing the centre, under the texture's wrap mode.
    """
    if options:
        raise TypeError(f"point filter takes no options, got {sorted(options)}")
    center = np.asarray(center, dtype=np.float64)
    return sample_nearest(texture.pixels, texture.wrap, center[:, 0], center[:, 1])


def table_reads(jacobian_texels, **options) -> np.ndarray:
    """One texel read per footprint."""
    return np.ones(np.asarray(jacobian_texels).shape[0], dtype=np.int64)
