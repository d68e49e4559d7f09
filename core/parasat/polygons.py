"""Small vectorised polygon rules shared by the filters: parallelogram corners,
half-plane and box clipping, signed area.

Polygons are ``(N, K, 2)`` arrays of vertices in order (either orientation); a polygon
with fewer than K vertices repeats a vertex (zero-length edges add nothing to an area
or to a Green's-theorem integral).
"""
from __future__ import annotations

import numpy as np

#: Corner signs ``(s, t)`` of the parallelogram ``c + s p + t q``, in the order
#: (-1, -1), (1, -1), (1, 1), (-1, 1): counter-clockwise when ``p x q > 0``.
CORNER_S = np.array([-1.0, 1.0, 1.0, -1.0])
CORNER_T = np.array([-1.0, -1.0, 1.0, 1.0])


def parallelogram_corners(p, q):
    """Corners ``s p + t q`` (relative to the centre) of parallelograms, in
    :data:`CORNER_S`, :data:`CORNER_T` order.

    Parameters
    ----------
    p, q : ndarray (N, 2), half-edge vectors.

    Returns
    -------
    xv, yv : ndarray (N, 4)
    """
    xv = CORNER_S[None, :] * p[:, 0:1] + CORNER_T[None, :] * q[:, 0:1]
    yv = CORNER_S[None, :] * p[:, 1:2] + CORNER_T[None, :] * q[:, 1:2]
    return xv, yv


def clip_half_plane(poly, axis: int, bound, keep_below: bool = True):
    """Clip convex polygons (N, K, 2) to ``coordinate[axis] <= bound`` (or ``>=`` when
    *keep_below* is False), *bound* (N,).

    Returns
    -------
    ndarray (N, 2K, 2)
        The clipped polygons; dropped slots repeat the previous kept vertex (zero
        area); all zeros for polygons entirely outside.
    """
    n, k, _ = poly.shape
    e = np.roll(poly, -1, axis=1)
    b = bound[:, None]
    if keep_below:
        ds = b - poly[..., axis]
        de = b - e[..., axis]
    else:
        ds = poly[..., axis] - b
        de = e[..., axis] - b
    s_in = ds >= 0
    e_in = de >= 0
    cross = s_in != e_in
    t = np.where(cross, ds / np.where(cross, ds - de, 1.0), 0.0)
    inter = poly + t[..., None] * (e - poly)
    inter[..., axis] = np.broadcast_to(b, inter.shape[:2])
    out = np.stack([inter, e], axis=2).reshape(n, 2 * k, 2)
    keep = np.stack([cross, e_in], axis=2).reshape(n, 2 * k)
    idx = np.maximum.accumulate(np.where(keep, np.arange(2 * k)[None, :], -1), axis=1)
    idx = np.where(idx < 0, idx[:, -1:], idx)
    out = np.take_along_axis(out, np.maximum(idx, 0)[..., None].repeat(2, axis=2), axis=1)
    out[idx[:, -1] < 0] = 0.0
    return out


def _compact(poly):
    """Drop repeated consecutive vertices, padding each polygon with its last vertex
    to the largest remaining count (at least 1)."""
    n, k, _ = poly.shape
    new = np.any(poly != np.roll(poly, 1, axis=1), axis=2)
    new[:, 0] |= ~new.any(axis=1)  # a polygon collapsed to one point keeps it
    order = np.argsort(~new, axis=1, kind="stable")
    cnt = new.sum(axis=1)
    m = max(1, int(cnt.max(initial=1)))
    out = np.take_along_axis(poly, order[:, :m, None].repeat(2, axis=2), axis=1)
    last = np.take_along_axis(out, np.maximum(cnt - 1, 0)[:, None, None].repeat(2, axis=2), axis=1)
    pad = np.arange(m)[None, :] >= cnt[:, None]
    return np.where(pad[..., None], last, out)


def clip_to_boxes(xv, yv, box):
    """Clip convex polygons to axis-aligned boxes.

    Parameters
    ----------
    xv, yv : ndarray (N, V), vertices in order.
    box : (xlo, xhi, ylo, yhi), each ndarray (N,), the box of each polygon.

    Returns
    -------
    xv, yv : ndarray (N, V')
        The clipped polygons, padded by repeating the last vertex; all zeros for
        polygons entirely outside.
    """
    xlo, xhi, ylo, yhi = box
    poly = np.stack([xv, yv], axis=2)
    for axis, bound, below in ((0, xlo, False), (0, xhi, True), (1, ylo, False), (1, yhi, True)):
        poly = _compact(clip_half_plane(poly, axis, bound, keep_below=below))
    return poly[..., 0], poly[..., 1]


def signed_area(xv, yv):
    """Signed area of polygons (N, V) (positive counter-clockwise, y up), taken
    relative to each polygon's first vertex (no cancellation against its offset)."""
    x = xv - xv[:, :1]
    y = yv - yv[:, :1]
    return 0.5 * (x * np.roll(y, -1, axis=1) - np.roll(x, -1, axis=1) * y).sum(axis=1)
