"""Brute-force ground truth for box filters: clip the polygon against every texel.

Independent of parasat's implementation (own wrap mapping, own clipping), slow by
design (Python loops over texels), for tests only. Any test may import it::

    from oracle import polygon_average, parallelogram_average
"""
from __future__ import annotations

import math

import numpy as np


def texel_value(pixels: np.ndarray, wrap: str, i: int, j: int) -> np.ndarray:
    """Value of unwrapped texel (row i, column j) under *wrap* (pixels (H, W, C))."""
    h, w = pixels.shape[:2]

    def one(k, n):
        if wrap == "repeat":
            return k % n
        if wrap == "mirror":
            r = k % (2 * n)
            return r if r < n else 2 * n - 1 - r
        if wrap == "extend":
            return min(max(k, 0), n - 1)
        if wrap == "clip":
            return k if 0 <= k < n else None
        raise ValueError(wrap)

    ii, jj = one(i, h), one(j, w)
    if ii is None or jj is None:
        return np.zeros(pixels.shape[2])
    return pixels[ii, jj].astype(np.float64)


def wrap_cells(k, n, wrap):
    """Vectorised texel lookup along one axis: unwrapped indices *k* of an axis of *n*
    texels -> (stored index, inside) arrays; ``inside`` is False only under clip."""
    k = np.asarray(k, dtype=np.int64)
    if wrap == "repeat":
        return np.mod(k, n), np.ones(k.shape, bool)
    if wrap == "mirror":
        m = np.mod(k, 2 * n)
        return np.where(m < n, m, 2 * n - 1 - m), np.ones(k.shape, bool)
    if wrap == "extend":
        return np.clip(k, 0, n - 1), np.ones(k.shape, bool)
    if wrap == "clip":
        return np.clip(k, 0, n - 1), (k >= 0) & (k < n)
    raise ValueError(wrap)


def _clip(poly, axis, bound, keep_greater):
    """Sutherland-Hodgman against the half-plane coordinate[axis] >= / <= bound."""
    out = []
    n = len(poly)
    for k in range(n):
        a, b = poly[k], poly[(k + 1) % n]
        ina = (a[axis] >= bound) if keep_greater else (a[axis] <= bound)
        inb = (b[axis] >= bound) if keep_greater else (b[axis] <= bound)
        if ina:
            out.append(a)
        if ina != inb:
            t = (bound - a[axis]) / (b[axis] - a[axis])
            out.append((a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])))
    return out


def _area(poly):
    """Shoelace area about the first vertex (less cancellation)."""
    x0, y0 = poly[0]
    s = 0.0
    for k in range(1, len(poly) - 1):
        ax, ay = poly[k][0] - x0, poly[k][1] - y0
        bx, by = poly[k + 1][0] - x0, poly[k + 1][1] - y0
        s += ax * by - bx * ay
    return 0.5 * s


def polygon_integral(pixels, wrap, poly):
    """Integral (signed by orientation) of the piecewise-constant texture over a
    convex polygon given as a list of (x, y) in texel units."""
    pixels = np.asarray(pixels, dtype=np.float64)
    if pixels.ndim == 2:
        pixels = pixels[:, :, None]
    # Work relative to an integer point near the polygon: texel boundaries stay
    # exact integers and coordinates stay small.
    ox = math.floor(sum(p[0] for p in poly) / len(poly))
    oy = math.floor(sum(p[1] for p in poly) / len(poly))
    poly = [(p[0] - ox, p[1] - oy) for p in poly]
    xs = [p[0] for p in poly]
    ys = [p[1] for p in poly]
    total = np.zeros(pixels.shape[2])
    for j in range(math.floor(min(xs)), math.ceil(max(xs))):
        strip = _clip(_clip(list(poly), 0, float(j), True), 0, float(j + 1), False)
        if len(strip) < 3:
            continue
        sy = [p[1] for p in strip]
        for i in range(math.floor(min(sy)), math.ceil(max(sy))):
            cell = _clip(_clip(strip, 1, float(i), True), 1, float(i + 1), False)
            if len(cell) < 3:
                continue
            a = _area(cell)
            if a != 0.0:
                total += a * texel_value(pixels, wrap, i + oy, j + ox)
    return total


def polygon_average(pixels, wrap, poly):
    """Average over a convex polygon (texel units); requires non-zero area."""
    a = _area(poly)
    if a == 0.0:
        raise ValueError("zero-area polygon")
    return polygon_integral(pixels, wrap, poly) / a


def parallelogram_average(pixels, wrap, center, jac):
    """Average over the pixel parallelogram ``center + J @ [s, t]``, s, t in
    [-1/2, 1/2] (texel units)."""
    c = np.asarray(center, dtype=np.float64)
    J = np.asarray(jac, dtype=np.float64)
    p, q = J[:, 0] / 2, J[:, 1] / 2
    poly = [tuple(c - p - q), tuple(c + p - q), tuple(c + p + q), tuple(c - p + q)]
    return polygon_average(pixels, wrap, poly)


def polygon_average_rational(pixels, wrap, poly):
    """Like :func:`polygon_average` but in exact rational arithmetic
    (``fractions.Fraction``) from the float inputs: the true answer for those
    inputs, rounded once at the end. Very slow; for a handful of small polygons."""
    from fractions import Fraction

    pixels = np.asarray(pixels, dtype=np.float64)
    if pixels.ndim == 2:
        pixels = pixels[:, :, None]
    poly = [(Fraction(float(p[0])), Fraction(float(p[1]))) for p in poly]
    xs = [p[0] for p in poly]
    ys = [p[1] for p in poly]
    total = [Fraction(0)] * pixels.shape[2]
    for j in range(math.floor(min(xs)), math.ceil(max(xs))):
        strip = _clip(_clip(list(poly), 0, Fraction(j), True), 0, Fraction(j + 1), False)
        if len(strip) < 3:
            continue
        sy = [p[1] for p in strip]
        for i in range(math.floor(min(sy)), math.ceil(max(sy))):
            cell = _clip(_clip(strip, 1, Fraction(i), True), 1, Fraction(i + 1), False)
            if len(cell) < 3:
                continue
            a = _area(cell)
            v = texel_value(pixels, wrap, i, j)
            total = [t + a * Fraction(float(x)) for t, x in zip(total, v)]
    area = _area(poly)
    return np.array([float(t / area) for t in total])
