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
"""
from __future__ import annotations

import numpy as np

#: Largest number of sub-pixels per side.
MAX_SPLIT = 8

#: The split rule is ``n = ceil(sqrt(SPLIT_SCALE * nonlinearity / tolerance))`` with
#: the renderer's tolerance in msat's units (a worst-case staircase bound, about 50
#: times the typical error it gives): chosen by measurement on the checker plane
#: (tests/bench/bench_edges.py), 7.5 = 0.15 x 50.
SPLIT_SCALE = 7.5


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


def subpixel_offsets(n: int) -> np.ndarray:
    """Centres of the n x n sub-pixels relative to the pixel centre: (n*n, 2), in
    pixels, row by row from the bottom-left."""
    g = (np.arange(n) + 0.5) / n - 0.5
    gx, gy = np.meshgrid(g, g, indexing="xy")
    return np.stack([gx.ravel(), gy.ravel()], axis=1)


def split_values(geom, lookup, tri, x, y, tolerance, max_footprint, max_split: int = MAX_SPLIT):
    """Filter pixels whose projective map is too non-linear as n x n sub-pixels.

    Parameters
    ----------
    geom : parasat.raster.Geometry (perspective)
    lookup : callable(uv (k, 2), jacobian (k, 2, 2)) -> values (k, C), the texel step
        (the renderer passes :func:`parasat.texel.surface_rgba` of the material).
    tri : ndarray (m,) int, the triangle at each pixel centre.
    x, y : ndarray (m,), pixel centres.
    tolerance : float, see :func:`split_counts`.
    max_footprint : float, Jacobian clamp (UV units per pixel).

    Returns
    -------
    index : ndarray (k,) int, positions (into tri) of the pixels that split.
    values : ndarray (k, C), their averages over the sub-pixels' footprints.
    counts : ndarray (k,) int, sub-pixels per side.
    """
    from .geometry import Q_W
    from .samples import surface_samples

    n = split_counts(nonlinearity(geom.coef[tri, Q_W], x, y), tolerance, max_split)
    index = np.nonzero(n > 1)[0]
    values = None
    for m in np.unique(n[index]):
        loc = np.nonzero(n[index] == m)[0]
        p = index[loc]
        off = subpixel_offsets(int(m))
        xs = (x[p, None] + off[None, :, 0]).ravel()
        ys = (y[p, None] + off[None, :, 1]).ravel()
        ts = np.repeat(tri[p], off.shape[0])
        smp = surface_samples(geom, ts, xs, ys, jacobian="analytic", max_footprint=max_footprint * m)
        v = np.asarray(lookup(smp.uv, smp.jacobian / m), dtype=np.float64)
        if values is None:
            values = np.zeros((index.size, v.shape[1]))
        values[loc] = v.reshape(p.size, off.shape[0], -1).mean(axis=1)
    if values is None:
        values = np.zeros((0, 4))
    return index, values, n[index]
