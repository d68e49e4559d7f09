"""``parasat bench``: what accuracy costs in time, measured.

Renders a fixed set of scenes (:mod:`parasat.bench.suite`) with every method and setting,
against two exact ground truths, OpenImageIO's TextureSystem and Cycles (through a
subprocess running ``blender_scripts/bench_cycles.py``; this package never imports
``bpy``), sweeps how cost grows with pixels, texture size, Sub and footprint size, and
writes ``results.json`` (every timed run), ``REPORT.md`` and PNG plots.

Modules: :mod:`~parasat.bench.suite` (what runs), :mod:`~parasat.bench.run` (the driver),
:mod:`~parasat.bench.footprints` (per-pixel footprints from the rasteriser),
:mod:`~parasat.bench.metrics` (errors, Pareto front, fits), :mod:`~parasat.bench.timing`,
:mod:`~parasat.bench.scaling`, :mod:`~parasat.bench.oiio`, :mod:`~parasat.bench.cycles`,
:mod:`~parasat.bench.report`.
"""
from .run import SCHEMA, BenchSections, run_bench
from .suite import BenchConfig, full_config, quick_config, viewer_config

__all__ = ["SCHEMA", "BenchConfig", "BenchSections", "full_config", "quick_config", "run_bench", "viewer_config"]
