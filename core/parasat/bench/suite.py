"""What the benchmark runs: scenes, methods and settings, sweep sizes, for the full and
the ``--quick`` runs.

Every parasat render of the bench uses ``magnification="filter"`` (magnified pixels get
the box average of the piecewise-constant texture as well, so every method is measured on
the same estimand everywhere) and a transparent film (alpha = coverage), and compares RGB
over the covered pixels.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Dict, List, Optional, Tuple

from ..filters.msat import DEFAULT_K, DEFAULT_SUBDIVISIONS


@dataclass(frozen=True)
class Setting:
    """One method with its options, as a row of the report.

    Attributes
    ----------
    label : str, unique, e.g. ``"msat (16,8,0.5)"``.
    method : str, a :data:`parasat.filters.METHODS` name.
    options : dict, extra keyword arguments of :func:`parasat.render.render`
        (``subdivisions``, ``k``).
    """

    label: str
    method: str
    options: Dict[str, object] = field(default_factory=dict)

    def to_dict(self) -> dict:
        """JSON-ready form (tuples become lists)."""
        return {"label": self.label, "method": self.method,
                "options": {k: list(v) if isinstance(v, tuple) else v for k, v in self.options.items()}}


def msat_setting(i: int, j: int, k: float = DEFAULT_K) -> Setting:
    """The msat row with the paper's two-level rule: Sub = I where S/T <= k, else J."""
    tag = " default" if (i, j) == tuple(DEFAULT_SUBDIVISIONS) and k == DEFAULT_K else ""
    return Setting(f"msat ({i},{j},{k:g}){tag}", "msat", {"subdivisions": (i, j), "k": float(k)})


BASE_SETTINGS = (Setting("point", "point"), Setting("bilinear", "bilinear"), Setting("mipmap", "mipmap"),
                 Setting("ewa", "ewa"), Setting("sat", "sat"))

#: The (I, J, k) grid of the full run: Sub from 1 to 32, J = I and J = I / 2 at k = 0.5,
#: and k = 0.25 / 0.75 around the three most used settings.
MSAT_GRID = ((1, 1, 0.5), (2, 2, 0.5), (4, 2, 0.5), (4, 4, 0.5), (8, 4, 0.25), (8, 4, 0.5), (8, 4, 0.75),
             (8, 8, 0.5), (16, 8, 0.25), (16, 8, 0.5), (16, 8, 0.75), (16, 16, 0.5), (32, 16, 0.5),
             (32, 32, 0.5))
MSAT_GRID_QUICK = ((2, 2, 0.5), (8, 4, 0.5), (16, 8, 0.5))

#: Tolerances of msat's error-bounded rule (Sub per footprint, cap 64), the rule added beyond the paper.
BOUNDED_TOLERANCES = (0.12, 0.06, 0.03, 0.015)
BOUNDED_TOLERANCES_QUICK = (0.06,)
BOUNDED_CAP = 64


def bounded_setting(tolerance: float, cap: int = BOUNDED_CAP) -> Setting:
    """The msat row with the error-bounded rule: Sub per footprint for staircase error <= tolerance."""
    return Setting(f"msat bounded tau={tolerance:g}", "msat", {"subdivisions": (cap, 1), "tolerance": float(tolerance)})


@dataclass(frozen=True)
class BenchScene:
    """A scene of the bench.

    Attributes
    ----------
    name : str, a :data:`parasat.scenes.NAMES` entry.
    far_texels : float
        Pixels whose footprint's longer side spans at least this many texels form the
        *far* region (where point sampling aliases); ``far_rmse`` is measured there.
    crop : (x0, y0, x1, y1) fractions of the image, the region shown in the crop plot.
    """

    name: str
    far_texels: float = 8.0
    crop: Tuple[float, float, float, float] = (0.25, 0.45, 0.75, 0.7)


SCENES = (BenchScene("checker-plane", far_texels=8.0, crop=(0.3, 0.48, 0.7, 0.645)),
          BenchScene("wood-cylinder", far_texels=8.0, crop=(0.25, 0.5, 0.5, 0.72)),
          BenchScene("rock-terrain", far_texels=8.0, crop=(0.3, 0.55, 0.7, 0.78)))


@dataclass
class BenchConfig:
    """Everything a bench run does; :func:`full_config` and :func:`quick_config` give the two presets.

    Attributes
    ----------
    scenes : list of BenchScene.
    resolution : (width, height) in pixels of the per-scene renders.
    settings : list of Setting (``exact`` is always added last).
    repeats : timed runs per setting (median quoted), after one warm-up.
    cycles_scenes : names of the scenes rendered with Cycles (empty: no Cycles).
    cycles_samples : sample counts of the Cycles series.
    cycles_repeats : timed Cycles renders per sample count below ``cycles_long_samples``.
    cycles_long_samples, cycles_long_repeats : sample counts from this one on (renders of
        10 s and more at 512 x 512) get ``cycles_long_repeats`` timed renders.
    screen_truth_base, screen_truth_refine, screen_truth_edge_refine, screen_truth_threshold :
        the screen-space truth's levels (:func:`parasat.bench.truth.screen_truth`): the
        whole frame at base x base exactly filtered sub-pixels, refined to refine x refine
        where the base level and the level below differ by more than the threshold, and
        to edge_refine x edge_refine around partially covered pixels.
    oiio_modes : OpenImageIO TextureOpt presets (see :mod:`parasat.bench.oiio`).
    pixel_sizes : square resolutions (pixels per side) of the time-against-pixels sweep.
    texture_sizes : texture sizes (texels per side) of the SAT build/query sweep.
    sub_values : Sub values of the time-against-Sub sweep.
    footprint_sizes : footprint sizes (longer side, texels) of the time-against-footprint sweep.
    sweep_footprints : footprints per point of the texture/Sub/footprint sweeps.
    sweep_repeats : timed runs per point of the sweeps.
    """

    scenes: List[BenchScene]
    resolution: Tuple[int, int]
    settings: List[Setting]
    repeats: int
    cycles_scenes: Tuple[str, ...]
    cycles_samples: Tuple[int, ...]
    cycles_repeats: int
    cycles_long_samples: int
    cycles_long_repeats: int
    screen_truth_base: int
    screen_truth_refine: int
    screen_truth_edge_refine: int
    screen_truth_threshold: float
    oiio_modes: Tuple[str, ...]
    pixel_sizes: Tuple[int, ...]
    texture_sizes: Tuple[int, ...]
    sub_values: Tuple[int, ...]
    footprint_sizes: Tuple[float, ...]
    sweep_footprints: int
    sweep_repeats: int
    quick: bool = False

    def to_dict(self) -> dict:
        """JSON-ready form."""
        d = dataclasses.asdict(self)
        d["scenes"] = [dataclasses.asdict(s) for s in self.scenes]
        d["settings"] = [s.to_dict() for s in self.settings]
        return d


def full_config(resolution: Tuple[int, int] = (512, 512)) -> BenchConfig:
    """The full run (``make bench``): 3 scenes at 512 x 512, 5 base methods, 14 msat
    two-level settings, 4 error-bounded ones and exact, 5 timed runs each; the screen-space
    truth at 2 x 2 sub-pixels, 4 x 4 where that is not converged to 1e-3, 16 x 16 around
    silhouettes; Cycles on
    every scene at 1..1024 samples (3 timed runs each, 1 from 256 samples on); all sweeps."""
    return BenchConfig(scenes=list(SCENES), resolution=tuple(resolution),
                       settings=list(BASE_SETTINGS) + [msat_setting(*g) for g in MSAT_GRID]
                       + [bounded_setting(t) for t in BOUNDED_TOLERANCES],
                       repeats=5, cycles_scenes=tuple(s.name for s in SCENES),
                       cycles_samples=(1, 4, 16, 64, 256, 1024), cycles_repeats=3, cycles_long_samples=256,
                       cycles_long_repeats=1, screen_truth_base=2, screen_truth_refine=4,
                       screen_truth_edge_refine=16, screen_truth_threshold=1e-3, oiio_modes=("default", "box"),
                       pixel_sizes=(512, 724, 1024, 1448, 2048), texture_sizes=(256, 512, 1024, 2048, 4096, 8192),
                       sub_values=(1, 2, 4, 8, 16, 32, 64), footprint_sizes=(1, 4, 16, 64, 256, 1024),
                       sweep_footprints=1 << 17, sweep_repeats=3)


def quick_config(resolution: Tuple[int, int] = (128, 128)) -> BenchConfig:
    """The ``--quick`` subset (under 2 minutes; a smoke run, not a measurement): the same
    scenes at 128 x 128, 3 msat settings, 3 timed runs, Cycles at 1..64 samples, small sweeps."""
    return BenchConfig(scenes=list(SCENES), resolution=tuple(resolution),
                       settings=list(BASE_SETTINGS) + [msat_setting(*g) for g in MSAT_GRID_QUICK]
                       + [bounded_setting(t) for t in BOUNDED_TOLERANCES_QUICK],
                       repeats=3, cycles_scenes=tuple(s.name for s in SCENES), cycles_samples=(1, 4, 16, 64),
                       cycles_repeats=2,
                       cycles_long_samples=1 << 30, cycles_long_repeats=1,
                       screen_truth_base=2, screen_truth_refine=4, screen_truth_edge_refine=4,
                       screen_truth_threshold=1e-2,
                       oiio_modes=("default",),
                       pixel_sizes=(64, 128, 256), texture_sizes=(256, 512, 1024), sub_values=(1, 4, 16),
                       footprint_sizes=(1, 16, 256), sweep_footprints=1 << 12, sweep_repeats=2, quick=True)
