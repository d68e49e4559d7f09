"""What the benchmark runs: scenes, methods and settings, sweep sizes, for the full, the
``--quick`` and the ``--viewer`` runs.

Every parasat render of the bench uses ``magnification="filter"`` (magnified pixels get
the box average of the piecewise-constant texture as well, so every method is measured on
the same estimand everywhere) and a transparent film (alpha = coverage), and compares RGB
over the covered pixels.

Two groups of rows (:attr:`Setting.group`):

* ``"filter"``: the filter-tuning rows (the base methods, msat's (I, J, k) grid, its
  error-bounded rows, ``exact``) render on the **per-pixel path**: one coverage sample
  and one footprint per pixel (``edges=False, split=False``, :data:`PER_PIXEL`;
  msat's staircase bound ``staircase_tolerance`` only where the row sets it). They measure the
  texture filter as the bench always did, whatever :func:`parasat.render.render`'s
  defaults are; ``exact`` on this path is the parallelogram truth.
* ``"viewer"``: what a user gets: ``msat default`` (render()'s own defaults: exact edge
  coverage and the perspective split at the default tolerance), the same at other
  tolerances (``tolerance`` and msat's ``staircase_tolerance`` both set to it: the rows
  mean what they meant when an explicit tolerance also set the staircase bound),
  ``msat previous default`` (the renderer before edges
  and split: ``tolerance=None, edges=False, split=False``) and ``exact + edges + split``
  (exact's render() defaults, the floor of the edge and split path).
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Dict, List, Optional, Tuple

from ..filters.msat import DEFAULT_K, DEFAULT_SUBDIVISIONS
from ..settings import BY_NAME

#: Render options of the per-pixel path: one coverage sample and one footprint per pixel.
PER_PIXEL = {"edges": False, "split": False}
#: Options of :func:`parasat.render.render` that are not filter options (dropped where the
#: bench calls a filter directly, :func:`Setting.filter_options`).
RENDER_ONLY_OPTIONS = ("edges", "split")


@dataclass(frozen=True)
class Setting:
    """One method with its options, as a row of the report.

    Attributes
    ----------
    label : str, unique, e.g. ``"msat (16,8,0.5)"``.
    method : str, a :data:`parasat.filters.METHODS` name.
    options : dict, extra keyword arguments of :func:`parasat.render.render`
        (``subdivisions``, ``k``, ``staircase_tolerance``, ``tolerance``, ``edges``,
        ``split``: :mod:`parasat.settings`); an option left
        out takes render()'s default.
    group : ``"filter"`` (a filter-tuning row on the per-pixel path) or ``"viewer"``
        (render() as a user calls it; see the module docstring).
    """

    label: str
    method: str
    options: Dict[str, object] = field(default_factory=dict)
    group: str = "filter"

    def filter_options(self) -> Dict[str, object]:
        """The options the filter itself takes, by the filter's own keywords (render
        settings that are not filter options dropped; ``staircase_tolerance`` is msat's
        ``tolerance``)."""
        return {BY_NAME[k].filter_name: v for k, v in self.options.items()
                if k not in RENDER_ONLY_OPTIONS and BY_NAME[k].filter_name}

    def to_dict(self) -> dict:
        """JSON-ready form (tuples become lists)."""
        return {"label": self.label, "method": self.method, "group": self.group,
                "options": {k: list(v) if isinstance(v, tuple) else v for k, v in self.options.items()}}


def per_pixel(label: str, method: str, **options) -> Setting:
    """A filter-tuning row: *method* with *options* on the per-pixel path (:data:`PER_PIXEL`)."""
    return Setting(label, method, dict(options, **PER_PIXEL))


#: Label suffix of msat's own default two-level rule (I, J, k) in the grid (a filter row,
#: not render()'s default: that is :data:`DEFAULT_LABEL`).
DEFAULT_RULE_TAG = " default rule"


def msat_setting(i: int, j: int, k: float = DEFAULT_K) -> Setting:
    """The msat row with the paper's two-level rule (Sub = I where S/T <= k, else J), one
    coverage sample and one footprint per pixel."""
    tag = DEFAULT_RULE_TAG if (i, j) == tuple(DEFAULT_SUBDIVISIONS) and k == DEFAULT_K else ""
    return per_pixel(f"msat ({i},{j},{k:g}){tag}", "msat", subdivisions=(i, j), k=float(k))


#: The base methods, one coverage sample and one footprint per pixel.
BASE_SETTINGS = (per_pixel("point", "point"), per_pixel("bilinear", "bilinear"), per_pixel("mipmap", "mipmap"),
                 per_pixel("ewa", "ewa"), per_pixel("sat", "sat"))

#: The exact filter on the per-pixel path: the parallelogram truth; always the last row.
EXACT = per_pixel("exact", "exact")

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
    """The msat row with the error-bounded rule (Sub per footprint for staircase error <=
    tolerance), one coverage sample and one footprint per pixel."""
    return per_pixel(f"msat bounded tau={tolerance:g}", "msat", subdivisions=(cap, 1),
                     staircase_tolerance=float(tolerance))


#: Label of render()'s default row (exact edges + perspective split at the default
#: tolerance): the row of the supersampled comparison and of "What the viewer sees".
DEFAULT_LABEL = "msat default"
#: Label of the renderer's previous default (one coverage sample, one footprint, msat's two-level rule).
PREVIOUS_LABEL = "msat previous default"
#: Tolerances of the viewer rows besides the default one (the new default's knob turned
#: both ways, with msat's staircase bound set to the same value, as an explicit tolerance
#: did before the two were separate settings).
VIEWER_TOLERANCES = (0.03, 0.12)
VIEWER_TOLERANCES_QUICK = ()


def viewer_settings(tolerances=VIEWER_TOLERANCES, exact_edges: bool = True) -> List[Setting]:
    """The viewer rows: ``msat default`` (render()'s defaults), the new default at each
    of *tolerances* (``tolerance`` and ``staircase_tolerance``), ``msat previous default`` and, with *exact_edges*,
    ``exact + edges + split`` (exact with render()'s defaults)."""
    rows = [Setting(DEFAULT_LABEL, "msat", {}, group="viewer")]
    rows += [Setting(f"{DEFAULT_LABEL} tolerance={t:g}", "msat",
                     {"tolerance": float(t), "staircase_tolerance": float(t)}, group="viewer") for t in tolerances]
    rows.append(Setting(PREVIOUS_LABEL, "msat", {"tolerance": None, "edges": False, "split": False},
                        group="viewer"))
    if exact_edges:
        rows.append(Setting("exact + edges + split", "exact", {}, group="viewer"))
    return rows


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
    quick : the ``--quick`` smoke preset.
    supersample_factors : factors F of the supersampled comparison in the Cycles section
        (the :data:`DEFAULT_LABEL` row rendered at F x the resolution and box-downsampled);
        empty: none.
    peak_memory : measure each row's peak memory (one more render per row); False: not measured.
    long_render_seconds : a parasat row whose first timed render takes longer than this
        many seconds is timed once (None: every row gets ``repeats`` timed renders).
    cycles_max_samples : ``((scene name, n), ...)``: on that scene, the Cycles sample
        counts above n are left out (their cost; the equal-error levels beyond the last
        count are extrapolated). Applies to ``--cycles-samples`` too.
    viewer : the ``--viewer`` preset (:func:`viewer_config`).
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
    supersample_factors: Tuple[int, ...] = (2,)
    peak_memory: bool = True
    long_render_seconds: Optional[float] = None
    cycles_max_samples: Tuple[Tuple[str, int], ...] = ()
    viewer: bool = False

    def cycles_samples_for(self, scene: str) -> Tuple[int, ...]:
        """The Cycles sample counts of *scene* (``cycles_samples`` under its cap, if any)."""
        cap = dict(self.cycles_max_samples).get(scene)
        return tuple(n for n in self.cycles_samples if cap is None or n <= cap)

    def to_dict(self) -> dict:
        """JSON-ready form."""
        d = dataclasses.asdict(self)
        d["scenes"] = [dataclasses.asdict(s) for s in self.scenes]
        d["settings"] = [s.to_dict() for s in self.settings]
        return d


def full_config(resolution: Tuple[int, int] = (512, 512)) -> BenchConfig:
    """The full run (``make bench``): 3 scenes at 512 x 512, 5 base methods, 14 msat
    two-level settings, 4 error-bounded ones and exact (all one coverage sample and one
    footprint per pixel), the viewer rows (:func:`viewer_settings`), 5 timed runs each; the
    screen-space truth at 2 x 2 sub-pixels, 4 x 4 where that is not converged to 1e-3,
    16 x 16 around silhouettes; Cycles on every scene at 1..1024 samples (3 timed runs
    each, 1 from 256 samples on); all sweeps."""
    return BenchConfig(scenes=list(SCENES), resolution=tuple(resolution),
                       settings=list(BASE_SETTINGS) + [msat_setting(*g) for g in MSAT_GRID]
                       + [bounded_setting(t) for t in BOUNDED_TOLERANCES] + viewer_settings(),
                       repeats=5, cycles_scenes=tuple(s.name for s in SCENES),
                       cycles_samples=(1, 4, 16, 64, 256, 1024), cycles_repeats=3, cycles_long_samples=256,
                       cycles_long_repeats=1, screen_truth_base=2, screen_truth_refine=4,
                       screen_truth_edge_refine=16, screen_truth_threshold=1e-3, oiio_modes=("default", "box"),
                       pixel_sizes=(512, 724, 1024, 1448, 2048), texture_sizes=(256, 512, 1024, 2048, 4096, 8192),
                       sub_values=(1, 2, 4, 8, 16, 32, 64), footprint_sizes=(1, 4, 16, 64, 256, 1024),
                       sweep_footprints=1 << 17, sweep_repeats=3)


def quick_config(resolution: Tuple[int, int] = (128, 128)) -> BenchConfig:
    """The ``--quick`` subset (a smoke run, not a measurement): the same scenes at
    128 x 128, 3 msat settings, one error-bounded one, the viewer rows at the default
    tolerance only (no exact + edges + split), 3 timed runs, Cycles at 1..64 samples,
    small sweeps."""
    return BenchConfig(scenes=list(SCENES), resolution=tuple(resolution),
                       settings=list(BASE_SETTINGS) + [msat_setting(*g) for g in MSAT_GRID_QUICK]
                       + [bounded_setting(t) for t in BOUNDED_TOLERANCES_QUICK]
                       + viewer_settings(VIEWER_TOLERANCES_QUICK, exact_edges=False),
                       repeats=3, cycles_scenes=tuple(s.name for s in SCENES), cycles_samples=(1, 4, 16, 64),
                       cycles_repeats=2,
                       cycles_long_samples=1 << 30, cycles_long_repeats=1,
                       screen_truth_base=2, screen_truth_refine=4, screen_truth_edge_refine=4,
                       screen_truth_threshold=1e-2,
                       oiio_modes=("default",),
                       pixel_sizes=(64, 128, 256), texture_sizes=(256, 512, 1024), sub_values=(1, 4, 16),
                       footprint_sizes=(1, 16, 256), sweep_footprints=1 << 12, sweep_repeats=2, quick=True)


#: The built-in scenes' own resolution (``parasat.scenes.builtin(name).camera``), the viewer preset's.
VIEWER_RESOLUTION = (512, 384)
#: Cycles sample counts of the viewer preset: to 1024 on checker-plane (where Cycles' curve
#: crosses 1e-3), capped at 256 on the two other scenes (:data:`VIEWER_CYCLES_MAX`).
VIEWER_CYCLES_SAMPLES = (4, 16, 64, 256, 1024)
VIEWER_CYCLES_MAX = (("wood-cylinder", 256), ("rock-terrain", 256))
#: Rows of the viewer preset whose first timed render takes longer are timed once.
VIEWER_LONG_RENDER_SECONDS = 30.0


def viewer_config(resolution: Tuple[int, int] = VIEWER_RESOLUTION) -> BenchConfig:
    """The ``--viewer`` run (``make bench-viewer``), issue 10's "done when" measurement side
    by side: the 3 built-in scenes at 512 x 384; only the viewer rows
    (:func:`viewer_settings` without ``exact + edges + split``, 132 s a render on
    rock-terrain against exact's 67 s and the new default's 28 s: render()'s new
    default at the default tolerance and at
    :data:`VIEWER_TOLERANCES`, the previous default) and ``exact`` (added by the driver);
    3 timed runs each, 1 for a row whose first run takes over 30 s; no peak-memory
    render; the screen-space truth at the full run's levels; Cycles on every scene at
    :data:`VIEWER_CYCLES_SAMPLES` (1024 on checker-plane only; 2 timed runs below 256
    samples, 1 from there on); no OpenImageIO, no scaling sweeps, no supersampled row
    (the CLI switches the first two off). Expected about 45 minutes on the 2-core
    machine (estimated from single renders there, shared with another job): the
    screen-space truths 42 s, 122 s and 17 min (rock-terrain), Cycles about 6, 2.5 and
    8 min, the parasat rows about 3, 2 and 4 min."""
    return BenchConfig(scenes=list(SCENES), resolution=tuple(resolution), settings=viewer_settings(exact_edges=False),
                       repeats=3, cycles_scenes=tuple(s.name for s in SCENES), cycles_samples=VIEWER_CYCLES_SAMPLES,
                       cycles_repeats=2, cycles_long_samples=256, cycles_long_repeats=1,
                       screen_truth_base=2, screen_truth_refine=4, screen_truth_edge_refine=16,
                       screen_truth_threshold=1e-3, oiio_modes=(), pixel_sizes=(), texture_sizes=(), sub_values=(),
                       footprint_sizes=(), sweep_footprints=0, sweep_repeats=0,
                       supersample_factors=(), peak_memory=False, long_render_seconds=VIEWER_LONG_RENDER_SECONDS,
                       cycles_max_samples=VIEWER_CYCLES_MAX, viewer=True)
