"""Error figures, the Pareto front, power-law fits and equal-error interpolation.

All functions are array-in / figures-out and know nothing about renderers. Images are
float arrays (H, W, C) (any C; the bench passes RGB), row 0 = bottom; masks are (H, W)
bool, True where a pixel counts. Values are linear light; PSNR uses a peak of 1.0 (a
white texel seen as emission), so it is ``-10 log10(MSE)``.
"""
from __future__ import annotations

import math
from typing import Dict, Optional, Sequence

import numpy as np

#: PSNR peak value (linear light): a white emission texel.
PSNR_PEAK = 1.0


def image_errors(image, truth, mask, far_mask=None) -> Dict[str, float]:
    """Error figures of *image* against *truth* over the pixels of *mask*.

    Parameters
    ----------
    image, truth : array_like (H, W, C)
        Same shape; compared channel by channel (every channel of every masked pixel is one value).
    mask : array_like (H, W) bool
        Pixels that count (for example, covered in both images).
    far_mask : array_like (H, W) bool, optional
        The aliasing region (strongly minified pixels); ``far_rmse`` is the RMSE over
        ``mask & far_mask`` (NaN when that region is empty).

    Returns
    -------
    dict
        ``rmse``, ``max_error`` (largest absolute difference), ``mean_error`` (mean
        absolute difference), ``psnr_db`` (``10 log10(PSNR_PEAK^2 / MSE)``, ``inf`` for a
        perfect match), ``far_rmse``, ``pixels`` and ``far_pixels`` (counts).

    Raises
    ------
    ValueError
        On shape mismatch or an empty mask.
    """
    a = np.asarray(image, dtype=np.float64)
    b = np.asarray(truth, dtype=np.float64)
    m = np.asarray(mask, dtype=bool)
    if a.shape != b.shape or a.shape[:2] != m.shape:
        raise ValueError(f"image {a.shape}, truth {b.shape} and mask {m.shape} must agree")
    if not m.any():
        raise ValueError("the error mask selects no pixel")
    d = (a - b)[m]
    mse = float(np.mean(d * d))
    out = {"rmse": math.sqrt(mse), "max_error": float(np.max(np.abs(d))), "mean_error": float(np.mean(np.abs(d))),
           "psnr_db": psnr(mse), "pixels": int(m.sum()), "far_rmse": float("nan"), "far_pixels": 0}
    if far_mask is not None:
        fm = m & np.asarray(far_mask, dtype=bool)
        out["far_pixels"] = int(fm.sum())
        if fm.any():
            df = (a - b)[fm]
            out["far_rmse"] = math.sqrt(float(np.mean(df * df)))
    return out


def psnr(mse: float, peak: float = PSNR_PEAK) -> float:
    """Peak signal-to-noise ratio in dB of a mean squared error (``inf`` when MSE = 0)."""
    if mse <= 0.0:
        return float("inf")
    return 10.0 * math.log10(peak * peak / mse)


def pareto_front(cost: Sequence[float], error: Sequence[float]) -> np.ndarray:
    """Indices of the points no other point beats in both cost and error.

    A point is on the front when no other point has cost <= and error <= with one of
    them strictly smaller. Returned in increasing cost (so decreasing error).

    Parameters
    ----------
    cost, error : sequences of float, same length (e.g. seconds and RMSE).
    """
    c = np.asarray(cost, dtype=np.float64)
    e = np.asarray(error, dtype=np.float64)
    order = np.lexsort((e, c))
    front = []
    best = math.inf
    for i in order:
        if np.isfinite(e[i]) and np.isfinite(c[i]) and e[i] < best:
            front.append(int(i))
            best = e[i]
    return np.array(front, dtype=np.int64)


def fit_power_law(x: Sequence[float], y: Sequence[float]) -> Dict[str, float]:
    """Least-squares fit of ``y = a x^b`` on log-log axes.

    Returns
    -------
    dict
        ``exponent`` b, ``coefficient`` a and ``r2`` (coefficient of determination in
        log space; 1.0 for an exact power law). NaN figures when fewer than two
        positive points.
    """
    xs = np.asarray(x, dtype=np.float64)
    ys = np.asarray(y, dtype=np.float64)
    ok = (xs > 0) & (ys > 0) & np.isfinite(xs) & np.isfinite(ys)
    if ok.sum() < 2:
        return {"exponent": float("nan"), "coefficient": float("nan"), "r2": float("nan")}
    lx, ly = np.log(xs[ok]), np.log(ys[ok])
    b, la = np.polyfit(lx, ly, 1)
    resid = ly - (la + b * lx)
    total = float(np.sum((ly - ly.mean()) ** 2))
    r2 = 1.0 - float(np.sum(resid ** 2)) / total if total > 0 else 1.0
    return {"exponent": float(b), "coefficient": float(math.exp(la)), "r2": r2}


def equal_error(errors: Sequence[float], costs: Sequence[float], target: float) -> Dict[str, Optional[float]]:
    """Cost at which a decreasing error curve reaches *target* (log-log interpolation).

    Parameters
    ----------
    errors : error of each point of the curve (e.g. Cycles RMSE per sample count),
        in the order of increasing cost.
    costs : the cost of each point (samples or seconds), increasing.
    target : the error to reach.

    Returns
    -------
    dict
        ``cost``: the interpolated cost (None when the curve never gets down to
        *target*); ``status``: ``"interpolated"``, ``"below-first"`` (the first point
        is already at or under *target*: ``cost`` is that point's), or
        ``"not-reached"`` (every point is above *target*; ``cost`` is None).
    """
    e = np.asarray(errors, dtype=np.float64)
    c = np.asarray(costs, dtype=np.float64)
    if e.size == 0:
        return {"cost": None, "status": "not-reached"}
    if e[0] <= target:
        return {"cost": float(c[0]), "status": "below-first"}
    for i in range(1, e.size):
        if e[i] <= target:
            le0, le1 = math.log(e[i - 1]), math.log(e[i])
            lc0, lc1 = math.log(c[i - 1]), math.log(c[i])
            f = 0.0 if le1 == le0 else (math.log(target) - le0) / (le1 - le0)
            return {"cost": float(math.exp(lc0 + f * (lc1 - lc0))), "status": "interpolated"}
    return {"cost": None, "status": "not-reached"}


def extrapolate_cost(errors: Sequence[float], costs: Sequence[float], target: float) -> Dict[str, Optional[float]]:
    """Cost at which a decreasing error curve would reach *target* beyond its last point:
    the last segment continued on log-log axes (for Monte Carlo noise the slope is about
    -1/2 against samples or seconds).

    Returns
    -------
    dict
        ``cost`` and ``status``: ``"extrapolated"`` (with the cost), or ``"not-reached"``
        (cost None) when the curve has fewer than two points or its last segment does
        not decrease; when the curve already reaches *target* the result of
        :func:`equal_error`.
    """
    reached = equal_error(errors, costs, target)
    if reached["status"] != "not-reached":
        return reached
    e = np.asarray(errors, dtype=np.float64)
    c = np.asarray(costs, dtype=np.float64)
    if e.size < 2 or not (e[-1] < e[-2]) or e[-1] <= 0 or c[-1] <= c[-2]:
        return {"cost": None, "status": "not-reached"}
    slope = (math.log(e[-1]) - math.log(e[-2])) / (math.log(c[-1]) - math.log(c[-2]))
    return {"cost": float(math.exp(math.log(c[-1]) + (math.log(target) - math.log(e[-1])) / slope)),
            "status": "extrapolated"}
