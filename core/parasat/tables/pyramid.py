"""Box-filtered mip pyramid for any texture size (not only powers of two).

Level 0 is the texture itself (float64). Level ``l + 1`` has
``max(1, n // 2)`` texels along each axis of length ``n`` at level ``l`` (an axis
that reached 1 stays 1), down to 1 x 1. Every texel of the new level is the
**exact area average** of the piecewise-constant level below over the interval it
covers: with ``n`` texels going to ``n' = n // 2``, new texel ``k`` covers old texel
units ``[k n / n', (k + 1) n / n')``, width ``n / n'``. For even ``n`` that is the
usual 2-tap box; for odd ``n`` it is a width ``2 + 1/n'`` box, i.e. a 3-tap
weighted box ``(1, 1, 1/n')``-style with fractional end weights given by the
overlap lengths. The filter never reaches outside the level, so the pyramid does
not depend on the wrap mode, the UV extent of every level is exactly [0, 1)^2
(texel ``(i, j)`` of level l covers u in ``[j/W_l, (j+1)/W_l)``, the same
convention as level 0), and the per-channel mean is preserved exactly (up to
rounding) at every level.
"""
from __future__ import annotations

from typing import List

import numpy as np


def _downsample_axis(level: np.ndarray, axis: int) -> np.ndarray:
    """Exact box average of *level* to ``max(1, n // 2)`` texels along *axis*."""
    n = level.shape[axis]
    m = max(1, n // 2)
    if m == n:
        return level
    if n == 2 * m:
        a = np.take(level, np.arange(0, n, 2), axis=axis)
        b = np.take(level, np.arange(1, n, 2), axis=axis)
        return 0.5 * (a + b)
    # General (odd n): new texel k covers [k n/m, (k+1) n/m); at most
    # ceil(n/m) + 1 old texels overlap it.
    k = np.arange(m, dtype=np.float64)
    lo = k * n / m
    hi = (k + 1) * n / m
    ntaps = int(np.ceil(n / m)) + 1
    first = np.floor(lo).astype(np.int64)
    width = n / m
    out = None
    for t in range(ntaps):  # a handful of taps (2..4), not a per-texel loop
        idx = first + t
        overlap = np.clip(np.minimum(hi, idx + 1) - np.maximum(lo, idx), 0.0, None) / width
        idx = np.clip(idx, 0, n - 1)
        shape = [1] * level.ndim
        shape[axis] = m
        contrib = np.take(level, idx, axis=axis) * overlap.reshape(shape)
        out = contrib if out is None else out + contrib
    return out


def build_pyramid(texture) -> List[np.ndarray]:
    """Build the mip pyramid of a texture (use :func:`pyramid_for` to cache it).

    Parameters
    ----------
    texture : parasat.texture.Texture

    Returns
    -------
    list of ndarray (H_l, W_l, C) float64
        Levels from the full-resolution texture (level 0) down to 1 x 1. Level
        sizes follow ``n -> max(1, n // 2)`` per axis; see the module docstring
        for the exact box weights on odd sizes.
    """
    level = np.array(texture.pixels, dtype=np.float64)
    levels = [level]
    while level.shape[0] > 1 or level.shape[1] > 1:
        level = _downsample_axis(_downsample_axis(level, 0), 1)
        levels.append(np.ascontiguousarray(level))
    for lv in levels:
        lv.setflags(write=False)
    return levels


def pyramid_for(texture) -> List[np.ndarray]:
    """The texture's pyramid, built once and cached as table ``"pyramid"``."""
    return texture.table("pyramid", build_pyramid)


def level_scales(levels) -> np.ndarray:
    """Per-level size ratios ``(W_l / W_0, H_l / H_0)`` as an (L, 2) float64 array.

    Multiply level-0 texel coordinates by row l to get level-l texel coordinates.
    """
    h0, w0 = levels[0].shape[:2]
    return np.array([[lv.shape[1] / w0, lv.shape[0] / h0] for lv in levels], dtype=np.float64)
