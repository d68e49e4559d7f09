"""Edge fragments of one smooth surface coloured as one unit (fragments.surface_units),
from tolerance MERGE_TOLERANCE on."""
import os
import sys
from types import SimpleNamespace

import numpy as np
import pytest

from parasat import coverage as cov
from parasat import fragments as F
from parasat import render as R
from parasat.scenes import builtin

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
from test_edge_render import perspective_plane_scene, plane_mesh  # noqa: E402

# screen triangles (pixel coordinates) over two cells, cell 0 = [0, 1]^2, cell 1 = [5, 6] x [0, 1]
A = [(-1, -1), (2.2, -1), (-1, 2.2)]  # x + y <= 1.2: 0.68 of cell 0
B = [(2.2, -1), (3, 3), (-1, 2.2)]  # the rest of cell 0, across A's long edge
C = [(-3, -3), (4, -3), (0.5, 4)]  # behind A and B: hidden
E = [(5.5, -2), (5.5, 3), (2, 0.5)]  # left half of cell 1
Fr = [(5.5, -2), (9, 0.5), (5.5, 3)]  # right half, across a seam (not a smooth pair)
G = [(5.05, 0.1), (5.3, 0.1), (5.05, 0.9)]  # in front of E, not adjacent to it
NEAR = [1.0, 1.0, 0.5, 1.0, 1.0, 2.0]


def _resolution():
    screen = np.array([A, B, C, E, Fr, G], dtype=np.float64)
    nearness = np.array([[0.0, 0.0, z] for z in NEAR])
    return cov.resolve_cells(np.array([0.0, 5.0]), np.array([0.0, 0.0]), np.ones(2), screen, nearness)


def _setup(pairs):
    n = 6
    keys = np.unique([min(a, b) * n + max(a, b) for a, b in pairs]).astype(np.int64)
    return SimpleNamespace(surface_id=np.arange(n), smooth_keys=keys, n_surfaces=n)


def _live(res):
    return res.visible_area > 1e-12


def test_fragments_across_a_smooth_edge_in_one_cell_form_one_unit():
    res = _resolution()
    live = _live(res)
    # A-B smooth; A-E smooth too, but they never share a cell; E-F is a seam; G is a layer in front
    u = F.surface_units(_setup([(0, 1), (0, 3)]), res, live, np.ones(live.size, dtype=bool))
    assert sorted(zip(u.cell.tolist(), u.members.tolist())) == [(0, 2), (1, 1), (1, 1), (1, 1)]
    whole = np.nonzero(u.cell == 0)[0][0]
    assert u.triangle[whole] == 0  # the larger fragment (A: 0.68 of the cell) serves the unit
    assert u.area[whole] == pytest.approx(1.0, abs=1e-12)
    # its map is linearised at the joint visible centroid (the whole cell's centre) ...
    assert (u.cx[whole], u.cy[whole]) == pytest.approx((0.5, 0.5), abs=1e-12)
    # ... and it is shaded inside A (A's polygon centroid)
    a = res.fragments.triangle == 0
    ax, ay, _ = cov.polygon_centroid(res.fragments.xv[a], res.fragments.yv[a])
    assert (u.shade_x[whole], u.shade_y[whole]) == pytest.approx((ax[0], ay[0]))
    assert ax[0] + ay[0] < 1.2
    # every visible fragment is in exactly one unit; areas add up
    assert np.all((u.of_fragment >= 0) == live)
    assert u.area.sum() == pytest.approx(res.visible_area[live].sum(), abs=1e-12)
    # the hidden triangle C is in no unit
    assert np.all(u.of_fragment[res.fragments.triangle == 2] == -1)


def test_without_joining_every_visible_fragment_is_its_own_unit():
    res = _resolution()
    live = _live(res)
    u = F.surface_units(_setup([(0, 1)]), res, live, None)
    assert u.triangle.size == int(live.sum()) == 5
    assert np.all(u.members == 1)
    assert np.array_equal(u.triangle, res.fragments.triangle[live])
    # not joinable (e.g. a holdout fragment): not merged either
    joinable = res.fragments.triangle != 1
    u2 = F.surface_units(_setup([(0, 1)]), res, live, joinable)
    assert u2.triangle.size == 5


def test_take_renumbers_the_fragments_units():
    res = _resolution()
    live = _live(res)
    u = F.surface_units(_setup([(0, 1)]), res, live, np.ones(live.size, dtype=bool))
    rows = np.nonzero(u.cell == 1)[0]
    sub = u.take(rows)
    assert sub.triangle.size == rows.size
    inside = sub.of_fragment >= 0
    assert np.array_equal(np.sort(np.unique(sub.of_fragment[inside])), np.arange(rows.size))
    assert np.all(res.fragments.cell[inside] == 1)


def test_merging_is_decided_by_the_tolerance_and_printed_by_the_plan():
    scene = builtin("wood-cylinder", (96, 72))
    loose = R.render(scene, "msat", tolerance=0.3)
    tight = R.render(scene, "msat", tolerance=F.MERGE_TOLERANCE * 0.9)
    assert loose.plan.coverage["merge_surfaces"] and not tight.plan.coverage["merge_surfaces"]
    assert "coloured as one" in str(loose.plan)
    assert "own region" in str(tight.plan)
    # a cylinder's silhouette pixels hold several facets each: far fewer units than fragments
    assert loose.stats["edge_pixels"] == tight.stats["edge_pixels"]
    assert loose.stats["edge_units"] < 0.6 * tight.stats["edge_units"]
    assert tight.stats["edge_units"] == tight.stats["edge_fragments_shaded"]


def test_merged_edge_pixels_stay_close_to_per_fragment_ones(monkeypatch):
    scene = builtin("wood-cylinder", (128, 96))
    merged = R.render(scene, "msat", tolerance=0.3)
    one_process = R.render(scene, "msat", tolerance=0.3, processes=1)
    assert np.array_equal(merged.image, one_process.image)  # deterministic, any process count
    # the same render with merging switched off in the plan's decision
    monkeypatch.setattr("parasat.plan.MERGE_TOLERANCE", 10.0)
    apart = R.render(scene, "msat", tolerance=0.3)
    assert not apart.plan.coverage["merge_surfaces"]
    diff = np.abs(merged.image.astype(np.float64) - apart.image.astype(np.float64)).max(axis=2)
    edge = diff > 0
    assert edge.sum() > 20  # the edge pixels changed ...
    assert diff.mean() < 5e-4 and np.sqrt((diff[edge] ** 2).mean()) < 0.02  # ... by little
    # without edges at all the silhouette is far worse: the test can fail
    none = R.render(scene, "msat", tolerance=0.3, edges=False)
    worse = np.abs(none.image.astype(np.float64) - apart.image.astype(np.float64)).max(axis=2)
    assert worse.mean() > 3 * diff.mean()


def test_shuffled_triangles_render_like_the_two_triangle_plane_when_merged():
    two = R.render(perspective_plane_scene(plane_mesh(0)), "msat", tolerance=0.3)
    many = R.render(perspective_plane_scene(plane_mesh(40, seed=2)), "msat", tolerance=0.3)
    assert many.plan.coverage["merge_surfaces"]
    diff = np.abs(many.image.astype(np.float64) - two.image.astype(np.float64))
    assert diff.mean() <= 1e-4, diff.mean()
    # thousands of triangles, yet about one unit per edge cell, as for two triangles
    assert many.stats["edge_units"] <= 1.05 * two.stats["edge_units"]
    assert many.stats["edge_fragments"] > 2 * two.stats["edge_fragments"]


def test_deep_cells_are_sampled_coarser_from_the_merge_tolerance_on(monkeypatch):
    seen = []
    original = cov._sample_cells

    def spy(*args, **kwargs):
        seen.append(args[-1] if len(args) > 7 else kwargs.get("n"))
        return original(*args, **kwargs)

    monkeypatch.setattr(cov, "_sample_cells", spy)
    scene = builtin("wood-cylinder", (128, 96))
    R.render(scene, "msat", tolerance=0.3, processes=1)
    loose, seen[:] = list(seen), []
    R.render(scene, "msat", processes=1)
    assert loose and seen  # the cylinder's silhouette stacks facets: deep cells exist
    assert set(loose) == {F.DEEP_SAMPLES_COARSE} and set(seen) <= {None, cov.DEEP_SAMPLES}
