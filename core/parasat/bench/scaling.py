"""How cost grows with the work: time against pixel count, texture size, Sub and
footprint size, each with a fitted power-law exponent (``time ~ x^b``).

* **pixels**: full renders of the checker plane at square resolutions (sat and the
  default msat); expected b ~ 1.
* **texture size**: a random RGB texture of n x n texels; the SAT build (b ~ 2 in n: it
  touches every texel) and, separately, the query time of a fixed set of footprints
  (fixed size in texels, random centres) with sat and msat; constant-time queries give
  b ~ 0 (what remains is cache misses growing with the table).
* **Sub**: msat with ``subdivisions=(Sub, Sub)`` on fixed footprints; reads grow as
  ``32 Sub + 48``, so b -> 1 for large Sub.
* **footprint size**: footprints with a longer side of L texels (anisotropy 2, random
  rotation) on a 1024^2 texture, per method; SAT-family queries and mipmap do not
  depend on L (b ~ 0), exact integrates over every texel row it crosses (b > 0).

Filter-level sweeps call :func:`parasat.filters.filter_footprints` on footprints in UV
units; tables are built before timing (the build is measured on its own). Each point is
the median of ``repeats`` timed calls (one warm-up call before the first point of each series).
"""
from __future__ import annotations

from typing import Callable, Dict, List, Optional, Sequence

import numpy as np

from ..filters import filter_footprints
from ..filters.msat import table_reads
from ..tables.sat import sat_for
from ..texture import Texture
from .metrics import fit_power_law
from .timing import time_runs

#: Footprint size (longer side, texels) of the texture-size and Sub sweeps.
SWEEP_FOOTPRINT_TEXELS = 16.0


def random_texture(size: int, channels: int = 3, seed: int = 0) -> np.ndarray:
    """Uniform random texels in [0, 1), float64 (size, size, channels)."""
    return np.random.default_rng(seed).random((size, size, channels))


def random_footprints(n: int, texture_size: int, longer_texels: float, anisotropy: float = 2.0, seed: int = 1):
    """*n* footprints of a fixed size: uv (n, 2) and Jacobian (n, 2, 2) in UV per pixel.

    Each footprint is a rectangle of ``longer_texels`` x ``longer_texels / anisotropy``
    texels, rotated by a random angle and sheared by nothing; centres are uniform in
    [0, 1)^2 and sorted into 32 x 32-texel tiles (the coherent order a renderer's
    screen tiles give).
    """
    rng = np.random.default_rng(seed)
    uv = rng.random((n, 2))
    theta = rng.uniform(0.0, np.pi, n)
    c, s = np.cos(theta), np.sin(theta)
    major, minor = float(longer_texels), float(longer_texels) / anisotropy
    jt = np.empty((n, 2, 2))
    jt[:, 0, 0], jt[:, 1, 0] = major * c, major * s
    jt[:, 0, 1], jt[:, 1, 1] = -minor * s, minor * c
    tile = np.floor(uv[:, 1] * texture_size / 32) * 1e6 + np.floor(uv[:, 0] * texture_size / 32)
    order = np.argsort(tile, kind="stable")
    return uv[order], jt[order] / float(texture_size)


def _point(x, timing, **extra) -> Dict[str, object]:
    return dict({"x": x, "seconds": timing["median"], "times": timing["times"]}, **extra)


def _fit(points: List[dict], key: str = "seconds") -> dict:
    return fit_power_law([p["x"] for p in points], [p[key] for p in points])


def sweep_pixels(sizes: Sequence[int], make_scene: Callable[[int], object],
                 render_fn: Callable[[object, str, dict], object], settings: Sequence[tuple],
                 repeats: int, tick: Optional[Callable[[], None]] = None) -> dict:
    """Time full renders at ``size x size`` pixels for each ``(label, method, options)``.

    *make_scene(size)* builds a fresh scene (untimed, before every run, so every render
    builds its own tables); *render_fn(scene, method, options)* renders it once (timed).
    Returns ``{label: {"points": [{x: megapixels, seconds, times}], "fit": {...}}}``.
    """
    out = {}
    for label, method, options in settings:
        points = []
        for i, size in enumerate(sizes):
            t = time_runs(lambda sc: render_fn(sc, method, options), setup=lambda: make_scene(size),
                          repeats=repeats, warmup=1 if i == 0 else 0)
            points.append(_point(size * size / 1e6, t, pixels=size * size))
            if tick:
                tick()
        out[label] = {"points": points, "fit": _fit(points)}
    return out


def sweep_texture_size(sizes: Sequence[int], n_footprints: int, repeats: int,
                       tick: Optional[Callable[[], None]] = None) -> dict:
    """SAT build time and query time (sat, default msat) against texture size.

    Returns ``{"build": {"points", "fit"}, "query_sat": ..., "query_msat": ...}`` with x
    = texels per side; build points also carry ``table_mib`` (the table's size).
    """
    build, q_sat, q_msat = [], [], []
    for i, size in enumerate(sizes):
        px = random_texture(size)
        # each timed build gets a fresh texture; the last one (table built) serves the queries
        tb = time_runs(lambda t: (sat_for(t), t)[1], setup=lambda: Texture(px, wrap="repeat"), repeats=repeats,
                       warmup=1 if i == 0 else 0)
        tex = tb["result"]
        build.append(_point(size, tb, table_mib=sat_for(tex).table.nbytes / 2 ** 20))
        uv, jac = random_footprints(n_footprints, size, SWEEP_FOOTPRINT_TEXELS)
        for method, store in (("sat", q_sat), ("msat", q_msat)):
            t = time_runs(lambda _a: filter_footprints(tex, uv, jac, method), repeats=repeats,
                          warmup=1 if i == 0 else 0)
            store.append(_point(size, t, footprints=n_footprints, us_per_footprint=t["median"] / n_footprints * 1e6))
        if tick:
            tick()
    return {"build": {"points": build, "fit": _fit(build)},
            "query_sat": {"points": q_sat, "fit": _fit(q_sat)},
            "query_msat": {"points": q_msat, "fit": _fit(q_msat)}}


def sweep_sub(values: Sequence[int], n_footprints: int, repeats: int, texture_size: int = 1024,
              tick: Optional[Callable[[], None]] = None) -> dict:
    """msat query time against Sub (``subdivisions=(Sub, Sub)``) on fixed footprints.

    Returns ``{"points": [{x: Sub, seconds, times, reads_per_footprint}], "fit": {...}}``;
    ``fit_large`` is the fit over Sub >= 4 (where the Sub-dependent reads dominate).
    """
    tex = Texture(random_texture(texture_size), wrap="repeat")
    sat_for(tex)
    uv, jac = random_footprints(n_footprints, texture_size, SWEEP_FOOTPRINT_TEXELS)
    jt = jac * texture_size
    points = []
    for i, sub in enumerate(values):
        opts = {"subdivisions": (int(sub), int(sub)), "k": 0.5}
        t = time_runs(lambda _a: filter_footprints(tex, uv, jac, "msat", **opts), repeats=repeats,
                      warmup=1 if i == 0 else 0)
        points.append(_point(int(sub), t, reads_per_footprint=float(np.mean(table_reads(jt, **opts))),
                             us_per_footprint=t["median"] / n_footprints * 1e6))
        if tick:
            tick()
    large = [p for p in points if p["x"] >= 4]
    return {"points": points, "fit": _fit(points), "fit_large": _fit(large) if len(large) >= 2 else _fit(points)}


#: Methods of the footprint-size sweep and the fraction of the footprints each gets
#: (exact's cost grows with the footprint, so it gets fewer; times are per footprint).
FOOTPRINT_SWEEP_METHODS = (("sat", 1.0), ("msat", 1.0), ("mipmap", 1.0), ("ewa", 0.25), ("exact", 1 / 64))


def sweep_footprint_size(sizes: Sequence[float], n_footprints: int, repeats: int, texture_size: int = 1024,
                         tick: Optional[Callable[[], None]] = None) -> dict:
    """Per-footprint query time against footprint size (longer side in texels), per method.

    Returns ``{method: {"points": [{x: texels, seconds, us_per_footprint, footprints}],
    "fit": fit of us_per_footprint}}``.
    """
    tex = Texture(random_texture(texture_size), wrap="repeat")
    out = {}
    for method, fraction in FOOTPRINT_SWEEP_METHODS:
        n = max(64, int(n_footprints * fraction))
        points = []
        for i, size in enumerate(sizes):
            uv, jac = random_footprints(n, texture_size, float(size))
            t = time_runs(lambda _a: filter_footprints(tex, uv, jac, method), repeats=repeats,
                          warmup=1 if i == 0 else 0)
            points.append(_point(float(size), t, footprints=n, us_per_footprint=t["median"] / n * 1e6))
            if tick:
                tick()
        out[method] = {"points": points, "fit": _fit(points, "us_per_footprint")}
    return out
