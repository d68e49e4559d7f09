"""Williams (1983) trilinear mip-mapping on the box pyramid of :mod:`parasat.pyramid`.

Level of detail: ``lambda = log2(rho)`` with ``rho`` the larger of the lengths of
the two Jacobian columns in level-0 texels per pixel (``|dX/dx|``, ``|dX/dy|``),
clamped to ``[0, L - 1]`` (L = number of levels). The result interpolates linearly
between bilinear samples of levels ``floor(lambda)`` and ``floor(lambda) + 1``.
Footprints smaller than a texel (``rho <= 1``, including zero and singular
Jacobians) get plain bilinear interpolation of level 0. Isotropic: a thin
anisotropic footprint is blurred to its longer side.

Under ``clip``, footprints whose filter square (side ``rho``) contains the whole texture
get the exact box average of that square in closed form, ``mean W H / rho^2`` (the 1 x 1
top level cannot represent the zeros outside; see :func:`_beyond_texture`). Under
``extend`` such footprints likewise get the exact box average of the extended texture
over the square: the texture's total, plus the edge rows and columns times how far the
square reaches past each edge, plus the corner texels times the corner areas (as the
square grows this tends to the mean of the four corner texels, not to the plain mean
the top level holds).

Level l of an ``n``-texel axis has ``max(1, n // 2^l)``-ish texels (exactly the
pyramid's sizes); a point at level-0 texel coordinate ``x`` is at
``x * W_l / W_0`` on level l, so every level spans the same UV square.
"""
from __future__ import annotations

import numpy as np

from ..tables.pyramid import level_scales, pyramid_for
from .bilinear import bilinear_sample
from .options import check_options

TABLES = ("pyramid",)
OPTIONS = ()


def level_of_detail(jacobian_texels) -> np.ndarray:
    """``log2`` of the longer Jacobian column (level-0 texels per pixel), unclamped.

    Zero Jacobians give ``-inf`` (pure magnification), never NaN.
    """
    j = np.asarray(jacobian_texels, dtype=np.float64)
    rho = np.maximum(np.hypot(j[:, 0, 0], j[:, 1, 0]), np.hypot(j[:, 0, 1], j[:, 1, 1]))
    with np.errstate(divide="ignore"):
        return np.log2(rho)


def _sample_level(levels, scales, wrap, level_index, x, y):
    """Bilinear samples, each point on its own level (vectorised by grouping)."""
    out = np.empty((x.shape[0], levels[0].shape[2]), dtype=np.float64)
    for lv in np.unique(level_index):  # at most L groups (~log2 of the size)
        sel = level_index == lv
        sx, sy = scales[lv]
        out[sel] = bilinear_sample(levels[lv], wrap, x[sel] * sx, y[sel] * sy)
    return out


def filter_texels(texture, center, jacobian, **options) -> np.ndarray:
    """Trilinear mip-map lookup.

    Parameters
    ----------
    texture, center, jacobian : Texture, ndarray (N, 2), ndarray (N, 2, 2)
        Level-0 texel units; the Jacobian picks the level of detail.
        (The signature of every filter: see :mod:`parasat.filters`.)
    **options
        None accepted.

    Returns
    -------
    ndarray (N, C) float64
        Convex combination of texel values (never outside their range except
        toward 0 at the border under ``clip``).
    """
    check_options("mipmap", OPTIONS, options)
    levels = pyramid_for(texture)
    scales = level_scales(levels)
    nlev = len(levels)
    center = np.asarray(center, dtype=np.float64)
    lam = np.clip(level_of_detail(jacobian), 0.0, nlev - 1)
    l0 = np.floor(lam).astype(np.int64)
    frac = (lam - l0)[:, None]
    l1 = np.minimum(l0 + 1, nlev - 1)
    x, y = center[:, 0], center[:, 1]
    a = _sample_level(levels, scales, texture.wrap, l0, x, y)
    need = frac[:, 0] > 0.0
    res = a.copy()
    if need.any():
        b = _sample_level(levels, scales, texture.wrap, l1[need], x[need], y[need])
        res[need] = a[need] + (b - a[need]) * frac[need]
    if texture.wrap in ("clip", "extend"):
        _beyond_texture(texture, levels[-1], center, jacobian, res)
    return res


def _beyond_texture(texture, top, center, jacobian, res):
    """Exact box average under ``clip`` or ``extend`` where the filter square contains the whole texture.

    Mip-mapping stands for a box filter of side ``rho`` (the LOD's footprint) around the
    centre. Once that square contains the whole texture, the pyramid's 1 x 1 top level
    can no longer represent the zeros outside (its bilinear lookup fades to 0 only
    within half a top-level texel of the border), so the box average is evaluated in
    closed form: ``mean W H / rho^2``, which tends to 0 like 1 / area. Under ``extend``
    the square reaches ``left``, ``right``, ``below``, ``above`` texels past the edges;
    the extended texture there is the edge column/row (strips) and the corner texel
    (corner rectangles), so the integral is ``W H mean + left * sum(column 0) + right *
    sum(column W-1) + below * sum(row 0) + above * sum(row H-1) + the four corner
    texels times their corner areas``, divided by the square's area. Updates ``res``
    in place.
    """
    j = np.asarray(jacobian, dtype=np.float64)
    rho = np.maximum(np.hypot(j[:, 0, 0], j[:, 1, 0]), np.hypot(j[:, 0, 1], j[:, 1, 1]))
    h, w = texture.height, texture.width
    half = 0.5 * rho
    cx, cy = center[:, 0], center[:, 1]
    left, right = half - cx, cx + half - w
    below, above = half - cy, cy + half - h
    cover = (left >= 0) & (right >= 0) & (below >= 0) & (above >= 0) & np.isfinite(rho)
    if cover.any():
        tot = top[0, 0] * (w * h)  # the top level is the exact mean
        lf, rt, bl, ab = (a[cover][:, None] for a in (left, right, below, above))
        area = (w + lf + rt) * (h + bl + ab)
        if texture.wrap == "clip":
            res[cover] = tot / area
        else:
            px = texture.pixels
            integral = (tot + lf * px[:, 0].sum(axis=0) + rt * px[:, -1].sum(axis=0)
                        + bl * px[0].sum(axis=0) + ab * px[-1].sum(axis=0)
                        + lf * bl * px[0, 0] + rt * bl * px[0, -1] + lf * ab * px[-1, 0] + rt * ab * px[-1, -1])
            res[cover] = integral / area


def table_reads(jacobian_texels, **options) -> np.ndarray:
    """4 texels on one level, 8 when two levels are blended (float64 (N,))."""
    check_options("mipmap", OPTIONS, options)
    n = np.asarray(jacobian_texels).shape[0]
    lam = level_of_detail(jacobian_texels)
    frac = lam - np.floor(np.clip(lam, 0.0, None))
    return np.where((lam > 0.0) & (frac > 0.0), 8.0, 4.0)[:n]
