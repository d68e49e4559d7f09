"""Error-bounded pixel subdivision for perspective views.

A triangle's screen-to-UV map is projective, ``h = N(x, y) / D(x, y)`` with N and D
affine (``D = 1/depth``). Its second derivatives are analytic:
``d2h / dx_i dx_j = -(J_i d_j + J_j d_i)`` with ``J_i = dh/dx_i`` and ``d = grad D / D``.
Expanded around the pixel centre, the deviation from the linearised map at offset
``delta`` is ``-(J delta)(d . delta)``: in the footprint's own coordinates the
pixel is stretched by the factor ``1 - d . delta``. Its largest relative size over a
pixel of side s is

``nonlinearity = s (|D_x| + |D_y|) / (2 D)``

(zero for orthographic cameras, where D is constant), independent of the texture
and of the footprint. A box average filtered over the linearised footprint then
differs from the screen-space box average by at most about ``nonlinearity`` times
the texture's value range (measured on the checker plane at 512 x 384 against a
16 x 16 exact supersampling: ratio <= 0.75), and splitting the pixel into n x n
sub-pixels, each filtered at its own footprint, divides the error by about n^2
(measured ratios 0.33 at n = 2, 0.11 at n = 4). So the renderer splits a pixel into

``n = ceil(sqrt(SPLIT_SCALE * nonlinearity / tolerance))`` (capped at :data:`MAX_SPLIT`)

sub-pixels per side; pixels within the bound (n = 1) and orthographic views never
split. Sub-pixel (a, b) of pixel (i, j) is the square of side 1/n with centre
``(i + (a + 1/2)/n, j + (b + 1/2)/n)``; its footprint is the analytic Jacobian at
that centre divided by n (UV units per pixel of the sub-pixel's own size).

The deviation is along ``d``, the direction in which depth changes: a pixel need
only be cut across it. So a pixel the bound gives n is split into nx x ny
rectangular sub-pixels (:func:`split_shape`) whose largest stretch
``|D_x| / (2 D nx) + |D_y| / (2 D ny)`` is at most ``nonlinearity / n`` with the
fewest sub-pixels: on a ground plane seen by a level camera (``D_x = 0``) that is
1 x n, measured as accurate as n x n on the checker plane (RMSE 2.66e-3 against
2.65e-3 at n = 2, 7.7e-4 against 7.5e-4 at n = 4) at 1/n of the lookups.
"""
from __future__ import annotations

import numpy as np

from .geometry import Q_W
from .samples import clamp_jacobian, surface_samples

#: Largest number of sub-pixels per side.
MAX_SPLIT = 8

#: The split rule is ``n = ceil(sqrt(SPLIT_SCALE * nonlinearity / tolerance))`` with
#: the renderer's tolerance in msat's units (a worst-case staircase bound, about 50
#: times the typical error it gives): chosen by measurement on the checker plane
#: (tests/bench/bench_edges.py), 7.5 = 0.15 x 50.
SPLIT_SCALE = 7.5

#: Relative slack of :func:`split_shape`'s stretch bound.
SHAPE_SLACK = 0.05


def nonlinearity(coef_w, x, y, size=1.0) -> np.ndarray:
    """Relative deviation of the projective map from its linearisation in a cell.

    Parameters
    ----------
    coef_w : ndarray (n, 3), affine coefficients (x, y, 1) of ``D = 1/depth`` (the
        ``Q_W`` row of :attr:`parasat.raster.Geometry.coef`).
    x, y : ndarray (n,), cell centres in pixel coordinates.
    size : float or ndarray (n,), cell side in pixels.

    Returns
    -------
    ndarray (n,) float64, ``size (|D_x| + |D_y|) / (2 D)``; ``inf`` where ``D <= 0``.
    """
    coef_w = np.asarray(coef_w, dtype=np.float64)
    d = coef_w[:, 0] * x + coef_w[:, 1] * y + coef_w[:, 2]
    g = np.abs(coef_w[:, 0]) + np.abs(coef_w[:, 1])
    with np.errstate(divide="ignore", invalid="ignore"):
        out = np.where(d > 0, 0.5 * size * g / np.where(d > 0, d, 1.0), np.inf)
    return np.where(g == 0, 0.0, out)


def split_counts(nonlin, tolerance, max_split: int = MAX_SPLIT) -> np.ndarray:
    """Sub-pixels per side for each pixel: ``ceil(sqrt(nonlinearity / tolerance))``.

    Parameters
    ----------
    nonlin : ndarray (n,), from :func:`nonlinearity` (``inf`` gives ``max_split``).
    tolerance : float > 0, the accepted error as a fraction of the value range.
    max_split : int >= 1.

    Returns
    -------
    ndarray (n,) int64 in [1, max_split].
    """
    nonlin = np.asarray(nonlin, dtype=np.float64)
    with np.errstate(invalid="ignore", over="ignore"):
        n = np.ceil(np.sqrt(SPLIT_SCALE * np.minimum(nonlin, 1e12) / float(tolerance)) - 1e-9)
    return np.clip(np.nan_to_num(n, nan=1.0), 1, max_split).astype(np.int64)


def split_shape(coef_w, x, y, n, max_split: int = MAX_SPLIT):
    """Sub-pixels per axis (nx, ny) of the fewest rectangles whose stretch
    ``a / nx + b / ny`` (``a = |D_x| / (2 D)``, ``b = |D_y| / (2 D)``) is at most
    ``(1 + SHAPE_SLACK) (a + b) / n``, about the stretch of an n x n split (the slack
    lets a nearly one-dimensional map take 1 x n).

    Parameters
    ----------
    coef_w : ndarray (k, 3), the ``Q_W`` coefficients of ``D = 1/depth``.
    x, y : ndarray (k,), pixel centres; n : ndarray (k,) int, from :func:`split_counts`.
    max_split : int, cap per axis.

    Returns
    -------
    nx, ny : ndarray (k,) int64 in [1, max_split], ``nx * ny <= n * n`` (n x n when
    nothing smaller meets the bound within the cap).
    """
    coef_w = np.asarray(coef_w, dtype=np.float64)
    n = np.asarray(n, dtype=np.int64)
    d = coef_w[:, 0] * x + coef_w[:, 1] * y + coef_w[:, 2]
    a, b = np.abs(coef_w[:, 0]), np.abs(coef_w[:, 1])  # the common factor 1 / (2 D) cancels
    budget = (1.0 + SHAPE_SLACK) * (a + b) / np.maximum(n, 1)
    best_x, best_y = n.copy(), n.copy()
    best = n * n
    for sx, ax, bx in ((0, a, b), (1, b, a)):  # fix the count along one axis, solve the other
        for k in range(1, int(max_split) + 1):
            slack = budget - ax / k
            with np.errstate(divide="ignore", invalid="ignore"):
                other = np.where(bx > 0, np.ceil(bx / np.where(slack > 0, slack, 1.0) - 1e-9), 1.0)
            ok = (slack > -1e-15 * (a + b)) & (other <= max_split) & ((slack > 0) | (bx == 0))
            other = np.maximum(other, 1.0).astype(np.int64)
            better = ok & (k * other < best)
            if sx == 0:
                best_x, best_y = np.where(better, k, best_x), np.where(better, other, best_y)
            else:
                best_x, best_y = np.where(better, other, best_x), np.where(better, k, best_y)
            best = np.where(better, k * other, best)
    flat = (d <= 0) | (n <= 1)
    return np.where(flat, n, best_x), np.where(flat, n, best_y)


def _subpixel_average(geom, lookup, tri, x, y, nx: int, ny: int, max_footprint):
    """Average (k, C) of the values at the nx x ny sub-pixel footprints of pixels (x, y)."""
    gx = (np.arange(nx) + 0.5) / nx - 0.5
    gy = (np.arange(ny) + 0.5) / ny - 0.5
    ox, oy = (g.ravel() for g in np.meshgrid(gx, gy, indexing="xy"))
    xs = (x[:, None] + ox[None, :]).ravel()
    ys = (y[:, None] + oy[None, :]).ravel()
    ts = np.repeat(tri, ox.size)
    smp = surface_samples(geom, ts, xs, ys, jacobian="analytic", max_footprint=max_footprint * max(nx, ny))
    jac, _ = clamp_jacobian(smp.jacobian * np.array([1.0 / nx, 1.0 / ny])[None, None, :], max_footprint)
    v = np.asarray(lookup(smp.uv, jac), dtype=np.float64)
    return v.reshape(x.size, ox.size, -1).mean(axis=1)


def split_values(geom, lookup, tri, x, y, tolerance, max_footprint, max_split: int = MAX_SPLIT):
    """Filter pixels whose projective map is too non-linear as nx x ny sub-pixels.

    Parameters
    ----------
    geom : parasat.raster.Geometry (perspective)
    lookup : callable(uv (k, 2), jacobian (k, 2, 2)) -> values (k, C), the texel step
        (the renderer passes :func:`parasat.texel.surface_rgba` of the material).
    tri : ndarray (m,) int, the triangle at each pixel centre.
    x, y : ndarray (m,), pixel centres.
    tolerance : float, see :func:`split_counts`.
    max_footprint : float, Jacobian clamp (UV units per pixel).
    max_split : int, cap on sub-pixels per axis.

    Returns
    -------
    index : ndarray (k,) int, positions (into tri) of the pixels that split.
    values : ndarray (k, C), their averages over the sub-pixels' footprints.
    counts : ndarray (k, 2) int, sub-pixels along x and y (:func:`split_shape` of the
        bound's n).
    """
    coef_w = geom.coef[tri, Q_W]
    n = split_counts(nonlinearity(coef_w, x, y), tolerance, max_split)
    index = np.nonzero(n > 1)[0]
    nx, ny = split_shape(coef_w[index], x[index], y[index], n[index], max_split)
    values = None
    key = nx * (max_split + 1) + ny
    for kk in np.unique(key):  # one batch per sub-pixel shape
        sel = np.nonzero(key == kk)[0]
        p = index[sel]
        v = _subpixel_average(geom, lookup, tri[p], x[p], y[p], int(nx[sel[0]]), int(ny[sel[0]]), max_footprint)
        if values is None:
            values = np.zeros((index.size, v.shape[1]))
        values[sel] = v
    counts = np.stack([nx, ny], axis=1).astype(np.int64)
    if values is None:
        values = np.zeros((0, 4))
    return index, values, counts
