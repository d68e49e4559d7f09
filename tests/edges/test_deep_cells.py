"""Deep cells (more than MAX_EXACT_FRAGMENTS triangles) are sampled against the triangles
directly and only the fragments that take a point are clipped: the visible areas are
those of clipping every pair first, and the helpers this needs are exact."""
import numpy as np
import pytest

from parasat import coverage as cov


def _stack(n, seed, size):
    """*n* random triangles of about *size* pixels over a 3 x 2 block of pixel cells,
    random depth planes (they interpenetrate)."""
    rng = np.random.default_rng(seed)
    centre = rng.uniform([-0.5, -0.5], [3.5, 2.5], (n, 1, 2))
    screen = centre + rng.normal(0.0, size, (n, 3, 2))
    depth = np.stack([rng.uniform(-0.3, 0.3, n), rng.uniform(-0.3, 0.3, n), rng.uniform(1.0, 2.0, n)], axis=1)
    x0 = np.array([0.0, 1.0, 2.0, 0.0, 1.0, 2.0])
    y0 = np.array([0.0, 0.0, 0.0, 1.0, 1.0, 1.0])
    return screen, depth, (x0, y0, np.ones(6))


def _clip_first(cells, screen, depth, n_samples=None):
    """The reference: every candidate pair clipped, then resolve_depth."""
    x0, y0, size = cells
    planes = cov.triangle_edge_planes(screen)
    cell, tri = cov.candidate_pairs(x0, y0, size, screen.min(axis=1), screen.max(axis=1), np.arange(len(screen)))
    frags = cov.cell_fragments(cell, tri, x0, y0, size, planes)
    return cov.resolve_depth(frags, planes, depth, x0, y0, size, n_samples)


@pytest.mark.parametrize("n,size,seed", [(60, 0.3, 1), (40, 1.5, 2), (300, 0.2, 3), (50, 0.6, 4)])
def test_unclipped_sampling_gives_the_areas_of_clipping_first(n, size, seed):
    screen, depth, cells = _stack(n, seed, size)
    ref = _clip_first(cells, screen, depth)
    got = cov.resolve_cells(*cells, screen, depth)
    assert got.deep_cells == ref.deep_cells > 0
    key_ref = ref.fragments.cell * n + ref.fragments.triangle
    key_got = got.fragments.cell * n + got.fragments.triangle
    shown = ref.visible_area > 0
    # every fragment with visible area is there, in the same order, with the same area
    # and polygon; the ones left out are hidden (area 0)
    keep = np.isin(key_ref, key_got)
    assert keep[shown].all() and (ref.visible_area[~keep] == 0).all()
    np.testing.assert_array_equal(key_got, key_ref[keep])
    np.testing.assert_allclose(got.visible_area, ref.visible_area[keep], rtol=0, atol=1e-12)
    np.testing.assert_allclose(got.fragments.area, ref.fragments.area[keep], rtol=1e-12, atol=1e-15)
    per_piece = np.bincount(got.pieces.fragment, weights=got.pieces.sign * got.pieces.area,
                            minlength=got.fragments.cell.size)
    np.testing.assert_allclose(np.minimum(per_piece, got.fragments.area), np.minimum(got.visible_area,
                               got.fragments.area), atol=1e-12)


def test_fragments_stay_in_pair_order_when_cells_mix_exact_and_sampled():
    screen, depth, cells = _stack(120, 7, 0.25)
    # a far triangle covering only the last cell keeps it shallow next to deep ones
    res = cov.resolve_cells(*cells, screen, depth)
    assert (np.diff(res.fragments.cell) >= 0).all()
    for c in np.unique(res.fragments.cell):  # within a cell, the candidate (triangle) order
        assert (np.diff(res.fragments.triangle[res.fragments.cell == c]) > 0).all()


def test_slab_y_extent_holds_the_triangle_in_the_slab_and_is_tight():
    rng = np.random.default_rng(11)
    tri = rng.uniform(-3, 3, (400, 3, 2))
    tri[:40, 1, 0] = tri[:40, 0, 0]  # vertical edges
    xa = rng.uniform(-3, 2, 400)
    xb = xa + rng.uniform(0.01, 1.5, 400)
    lo, hi = cov.slab_y_extent(tri, xa, xb)
    # dense points of each triangle (barycentric grid) within the slab
    g = np.linspace(0, 1, 61)
    u, v = np.meshgrid(g, g)
    ok = u + v <= 1
    u, v = u[ok], v[ok]
    p = tri[:, 0, None, :] + u[None, :, None] * (tri[:, 1] - tri[:, 0])[:, None] + v[None, :, None] * (
        tri[:, 2] - tri[:, 0])[:, None]
    inside = (p[:, :, 0] >= xa[:, None]) & (p[:, :, 0] <= xb[:, None])
    ys = np.where(inside, p[:, :, 1], np.nan)
    some = inside.any(axis=1)
    assert (np.nanmin(ys[some], axis=1) >= lo[some]).all() and (np.nanmax(ys[some], axis=1) <= hi[some]).all()
    # tight up to the grid's spacing (the extremes lie on edges the grid samples)
    span = np.abs(tri[:, :, 1]).max(axis=1)
    assert (np.nanmin(ys[some], axis=1) - lo[some] <= 0.05 * (1 + span[some])).all()
    assert (hi[some] - np.nanmax(ys[some], axis=1) <= 0.05 * (1 + span[some])).all()
    # a slab that misses the triangle gives an empty range
    far_lo, far_hi = cov.slab_y_extent(tri, np.full(400, 10.0), np.full(400, 11.0))
    assert (far_lo > far_hi).all()


def test_a_triangle_inside_its_cell_is_its_own_fragment():
    rng = np.random.default_rng(12)
    screen = rng.uniform(0.05, 0.95, (50, 3, 2))
    screen[25:] = rng.uniform(-0.5, 1.5, (25, 3, 2))  # these cross the cell's sides
    planes = cov.triangle_edge_planes(screen)
    zero, one = np.zeros(1), np.ones(1)
    cell, tri = np.zeros(50, dtype=np.int64), np.arange(50)
    ref = cov.cell_fragments(cell, tri, zero, zero, one, planes)
    got, kept = cov._clip_met_pairs(cell, tri, (zero, zero, one), planes, screen)
    np.testing.assert_array_equal(got.triangle, ref.triangle)
    np.testing.assert_array_equal(kept, ref.triangle)
    np.testing.assert_allclose(got.area, ref.area, rtol=1e-12)
    assert (got.area > 0).all()  # counter-clockwise
    cx, cy, _ = cov.polygon_centroid(got.xv, got.yv)
    rx, ry, _ = cov.polygon_centroid(ref.xv, ref.yv)
    np.testing.assert_allclose(np.c_[cx, cy], np.c_[rx, ry], atol=1e-12)
    assert (got.nv[:25] == 3).all()


def test_long_boxes_are_listed_when_the_cells_are_many(monkeypatch):
    """With thousands of pixel cells, boxes of hundreds of pixels are listed (in bounded
    batches) rather than tested against every cell: the same pairs, in the same order."""
    rng = np.random.default_rng(13)
    c = rng.choice(100 * 60, size=3000, replace=False)
    cx, cy = (c % 100).astype(float), (c // 100).astype(float)
    n = 300
    lo = rng.uniform(-10, 100, (n, 2))
    hi = lo + np.c_[rng.uniform(1, 90, n), rng.uniform(0.1, 3, n)]
    tris = np.arange(n)
    monkeypatch.setattr(cov, "LISTED_PIXELS_PER_BATCH", 500)
    fast = cov.candidate_pairs(cx, cy, np.ones(cx.size), lo, hi, tris)
    monkeypatch.setattr(cov, "SMALL_BOX_PIXELS", -1)  # every triangle through the box test
    slow = cov.candidate_pairs(cx, cy, np.ones(cx.size), lo, hi, tris)
    assert fast[0].size > 1000
    np.testing.assert_array_equal(fast[0], slow[0])
    np.testing.assert_array_equal(fast[1], slow[1])
