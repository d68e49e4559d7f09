"""Wrap modes: the one home of the texel-index and period rules every filter and table uses.

Conventions: texel units (x = u W, y = v H), origin at the bottom-left corner of texel
(0, 0); texel ``(i, j)`` (row i along y, column j along x) covers ``[j, j+1) x [i, i+1)``,
so the texel containing ``(x, y)`` is ``(floor(y), floor(x))``. Wrap modes (Blender
names) continue the texture beyond its ``n`` texels along an axis:

* ``repeat``: index modulo ``n`` (period ``n``);
* ``mirror``: period ``2 n``, the second half reflected (``n .. 2n-1 -> n-1 .. 0``);
* ``extend``: index clamped to ``[0, n-1]`` (edge texels continue);
* ``clip``: texels outside the texture are 0.
"""
from __future__ import annotations

import numpy as np

#: The wrap modes, in Blender's names and the order of its Image Texture node's
#: Extension menu; :class:`parasat.texture.Texture` and the add-on check against this.
WRAP_MODES = ("repeat", "extend", "clip", "mirror")

#: Largest magnitude of a texel coordinate handed to the integer conversion; beyond
#: this (only reachable under extend/clip with clamped, enormous footprints) the
#: answer no longer depends on the exact position.
COORD_LIMIT = 4.0e18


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

    Raises
    ------
    ValueError
        On an unknown wrap mode.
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
    raise ValueError(f"unknown wrap mode {wrap!r}; expected one of {WRAP_MODES}")


def floor_index(x) -> np.ndarray:
    """``floor(x)`` as int64, with *x* first clipped to +-:data:`COORD_LIMIT` (no overflow)."""
    return np.floor(np.clip(x, -COORD_LIMIT, COORD_LIMIT)).astype(np.int64)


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


def period(n, wrap: str):
    """Period of the wrapped texture along an axis of *n* texels (``n`` repeat, ``2 n``
    mirror), or None for the non-periodic modes (extend, clip)."""
    if wrap == "repeat":
        return n
    if wrap == "mirror":
        return 2 * n
    return None


def period_shift(x, n, wrap: str):
    """Whole-period shift that moves *x* into the first period ``[0, period)``.

    Parameters
    ----------
    x : array_like float64
        Coordinates along an axis of *n* units (texels, or 1 for UV units).
    n : float or array_like
        The texture's size along the axis, in the units of *x*.
    wrap : str

    Returns
    -------
    ndarray
        ``-period floor(x / period)`` under repeat and mirror (adding it to a
        coordinate leaves the wrapped texture unchanged), 0 under extend and clip.
    """
    x = np.asarray(x, dtype=np.float64)
    p = period(n, wrap)
    if p is None:
        return np.zeros(x.shape)
    return -np.floor(x / p) * p


def reduce_to_period(x, n, wrap: str):
    """*x* moved into the first period (see :func:`period_shift`); unchanged under
    extend and clip."""
    x = np.asarray(x, dtype=np.float64)
    if period(n, wrap) is None:
        return x
    return x + period_shift(x, n, wrap)
