"""What a render counted: the typed stats record of ``RenderResult.stats`` and the tally
the per-tile work counts into.

:class:`RenderStats` names every entry (a ``TypedDict``: the stats stay a plain,
JSON-serialisable dict for the CLI, the add-on and the bench, and a type checker sees
each key's type); :class:`EdgeStats` the entries added when the render has an edge
list (:mod:`parasat.fragments`). :class:`Tally` is what the tiles count into, and
what :mod:`parasat.forked` sends back from its workers and adds up.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Dict, List, Optional, TypedDict

from .features import EDGE_REASONS, count_edge_reasons

#: The stages a render can run, in order (``RenderStats.stages_run`` lists those that ran).
STAGES = ("geometry", "rasterise", "linearise", "filter", "constant", "lighting", "alpha", "holdout", "edges",
          "world")


class RenderStats(TypedDict, total=False):
    """What a render ran and counted (``RenderResult.stats``). Pixel counts are whole pixels.

    Keys
    ----
    pixels, pixels_covered, pixels_world, pixels_holdout : int
        All pixels; those a surface covers at the centre (edge pixels with a surface
        at their centre included); those showing the world; those a holdout mesh
        makes a hole (RGBA 0).
    pixels_filtered, pixels_magnified, pixels_bilinear : int
        Footprints sent to the filter (or the quad integrator); footprints within one
        texel; magnified pixels given bilinear interpolation.
    pixels_clamped, pixels_jacobian_fallback : int
        Jacobians clamped to ``max_footprint``; Jacobians from the fallback rule.
    pixels_lit, pixels_alpha, pixels_constant : int
        Lit pixels; pixels with alpha below 1; untextured pixels.
    pixels_split, subpixels : int
        Interior pixels split under perspective and the sub-pixels filtered
        (:mod:`parasat.subpixel`).
    pixels_udim_split : int
        Footprints split at a UDIM tile border (only when it happened).
    jacobian_evaluations : str or None, "per-pixel" or "per-triangle".
    per_pixel_linearisation : bool
    tiles, triangle_tile_pairs : int
    shadow_rays, world_rays : int, rays traced by this render (:mod:`parasat.lighting`).
    tables_built, tables_existing : list of str, ``"texture:table"`` built during this
        render / present before it (reused if the method needs them).
    stages_run : list of str, from :data:`STAGES`.
    seconds_by_stage : dict str -> float, seconds per stage (summed over processes).
    """

    pixels: int
    pixels_covered: int
    pixels_world: int
    pixels_holdout: int
    pixels_filtered: int
    pixels_magnified: int
    pixels_bilinear: int
    pixels_clamped: int
    pixels_jacobian_fallback: int
    pixels_lit: int
    pixels_alpha: int
    pixels_constant: int
    pixels_split: int
    subpixels: int
    pixels_udim_split: int
    jacobian_evaluations: Optional[str]
    per_pixel_linearisation: bool
    tiles: int
    triangle_tile_pairs: int
    shadow_rays: int
    world_rays: int
    tables_built: List[str]
    tables_existing: List[str]
    stages_run: List[str]
    seconds_by_stage: Dict[str, float]


class EdgeStats(TypedDict):
    """The entries a render with an edge list adds to its :class:`RenderStats`.

    Keys
    ----
    edge_pixels : int, pixels resolved exactly.
    edge_pixels_by_reason : dict, per :data:`parasat.features.EDGE_REASONS` entry
        (silhouette: the world shows in the pixel; occlusion: an outline in front of
        another surface; near-clip, material, seam, crease, fold).
    edge_cells, edge_fragments, edge_pieces : int, cells resolved (pixels and their
        sub-cells), visible fragments, polygons integrated exactly.
    edge_fragments_cheap, edge_fragments_boxed, edge_fragments_moment : int, fragments
        given a filter value under a bound (:mod:`parasat.fragments`).
    edge_fragments_shaded, edge_units : int, visible units coloured (each at one point:
        a fragment, or from :data:`parasat.plan.MERGE_TOLERANCE` on the fragments of one
        smooth surface in a cell), and units made.
    edge_occluded_pairs, edge_deep_cells : int, candidate pairs found hidden, and cells
        resolved by point sampling (whole-pixel and sub-cell passes).
    pixels_split_edge, subpixels_edge : int, edge pixels split under perspective and
        their sub-cells.
    """

    edge_pixels: int
    edge_pixels_by_reason: Dict[str, int]
    edge_cells: int
    edge_fragments: int
    edge_pieces: int
    edge_fragments_cheap: int
    edge_fragments_boxed: int
    edge_fragments_moment: int
    edge_fragments_shaded: int
    edge_units: int
    edge_occluded_pairs: int
    edge_deep_cells: int
    pixels_split_edge: int
    subpixels_edge: int


def new_stats(pixels: int, edges: bool) -> RenderStats:
    """The counters of a render of *pixels* pixels at zero (with the edge entries when
    the render has an edge list)."""
    stats = RenderStats(pixels=pixels, pixels_covered=0, pixels_filtered=0, pixels_magnified=0, pixels_bilinear=0,
                        pixels_clamped=0, pixels_jacobian_fallback=0, pixels_lit=0, pixels_alpha=0,
                        pixels_constant=0, jacobian_evaluations=None, per_pixel_linearisation=False, tiles=0,
                        triangle_tile_pairs=0, pixels_holdout=0, pixels_split=0, subpixels=0)
    if edges:
        stats.update(EdgeStats(edge_pixels=0, edge_pixels_by_reason={k: 0 for k in EDGE_REASONS}, edge_cells=0,
                               edge_fragments=0, edge_pieces=0, edge_fragments_cheap=0, edge_fragments_boxed=0,
                               edge_fragments_moment=0, edge_fragments_shaded=0, edge_units=0,
                               edge_occluded_pairs=0, edge_deep_cells=0, pixels_split_edge=0, subpixels_edge=0))
    return stats


@dataclass
class Tally:
    """What ran and how much: the render's stats, the stages that ran and stage timings
    (seconds)."""

    stats: RenderStats
    ran: set = field(default_factory=lambda: {"geometry"})
    timing: dict = field(default_factory=lambda: {"rasterise": 0.0, "linearise": 0.0, "filter": 0.0, "shade": 0.0})

    @classmethod
    def for_render(cls, pixels: int, edges: bool) -> "Tally":
        """A tally at zero for a render of *pixels* pixels (with or without an edge list)."""
        tally = cls(new_stats(pixels, edges))
        if edges:
            tally.timing["edges"] = 0.0
        return tally

    def count(self, key: str, n) -> None:
        """Add *n* to the stat *key*."""
        self.stats[key] += int(n)

    def count_edge_pixels(self, reasons) -> None:
        """Add a tile's edge pixels, given their reason masks (n,) uint8
        (:func:`parasat.features.count_edge_reasons`)."""
        self.stats["edge_pixels"] += int(reasons.size)
        by = self.stats["edge_pixels_by_reason"]
        for name, n in count_edge_reasons(reasons).items():
            by[name] += n

    def finish(self, textures: dict, built_before: dict, existing: list) -> RenderStats:
        """The render's stats with the world pixels, the tables built, the stages run and
        the stage timings added (*textures* and *built_before* are keyed by ``id`` of each
        visible texture, UDIM tiles included; *existing*: the tables they had before)."""
        stats = self.stats
        stats["pixels_world"] = stats["pixels"] - stats["pixels_covered"] - stats["pixels_holdout"]
        if stats["pixels_world"]:
            self.ran.add("world")
        tables_built = []
        for key, tex in textures.items():
            tables_built.extend(f"{tex.name}:{n}" for n in tex.tables_built[built_before[key]:])
        stats["tables_built"] = tables_built
        stats["tables_existing"] = existing
        stats["stages_run"] = [s for s in STAGES if s in self.ran]
        stats["seconds_by_stage"] = {k: round(v, 6) for k, v in self.timing.items()}
        return stats
