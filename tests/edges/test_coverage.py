"""Unit tests of parasat.coverage: clipping, area sums, depth order."""
import numpy as np
import pytest

from parasat import coverage as cov


def _square_minus(tri):
    return cov.triangle_edge_planes(np.asarray(tri, dtype=np.float64)[None])


def test_polygon_area_and_centroid_of_square():
    xv, yv, nv = cov.square_polygons([2.0], [3.0], 0.5)
    assert cov.polygon_area(xv, yv)[0] == pytest.approx(0.25)
    cx, cy, a = cov.polygon_centroid(xv, yv)
    assert (cx[0], cy[0], a[0]) == pytest.approx((2.25, 3.25, 0.25))


def test_clip_halfplane_cuts_square_in_half_and_keeps_padding():
    xv, yv, nv = cov.square_polygons([0.0], [0.0], 1.0)
    # x + y - 1 >= 0: the upper-right triangle of the unit square
    ox, oy, onv = cov.clip_halfplane(xv, yv, nv, np.array([1.0]), np.array([1.0]), np.array([-1.0]))
    assert onv[0] == 3
    assert cov.polygon_area(ox, oy)[0] == pytest.approx(0.5, abs=1e-15)
    # nothing inside
    ox, oy, onv = cov.clip_halfplane(xv, yv, nv, np.array([1.0]), np.array([0.0]), np.array([-5.0]))
    assert onv[0] == 0 and cov.polygon_area(ox, oy)[0] == 0.0


def test_square_clipped_by_triangle_matches_monte_carlo():
    rng = np.random.default_rng(1)
    tri = rng.uniform(-0.5, 1.5, (200, 3, 2))
    planes = cov.triangle_edge_planes(tri)
    fr = cov.cell_fragments(np.zeros(200, int), np.arange(200), np.array([0.0]), np.array([0.0]), np.array([1.0]),
                            planes)
    area = np.zeros(200)
    area[fr.triangle] = fr.area
    # reference: exact area by a fine grid of points (error ~ perimeter / n)
    n = 300
    g = (np.arange(n) + 0.5) / n
    px, py = np.meshgrid(g, g)
    inside = np.ones((200, n * n), bool)
    for k in range(3):
        a, b, c = planes[:, k, 0, None], planes[:, k, 1, None], planes[:, k, 2, None]
        inside &= a * px.ravel() + b * py.ravel() + c >= 0
    ref = inside.mean(axis=1)
    assert np.abs(area - ref).max() < 1.2e-2


def test_shuffled_triangulation_covers_every_cell_exactly_once():
    # a jittered grid over [0, 8]^2, triangles shuffled and their corners rotated
    rng = np.random.default_rng(7)
    m = 12
    g = np.linspace(0, 8, m + 1)
    vx, vy = np.meshgrid(g, g)
    inner = (vx > 0) & (vx < 8) & (vy > 0) & (vy < 8)
    vx = vx + inner * rng.uniform(-0.1, 0.1, vx.shape)
    vy = vy + inner * rng.uniform(-0.1, 0.1, vy.shape)
    pts = np.stack([vx.ravel(), vy.ravel()], 1)
    tris = []
    for j in range(m):
        for i in range(m):
            a, b, c, d = j * (m + 1) + i, j * (m + 1) + i + 1, (j + 1) * (m + 1) + i + 1, (j + 1) * (m + 1) + i
            tris += [[a, b, c], [a, c, d]]
    tris = np.array(tris)[rng.permutation(2 * m * m)]
    tris = np.array([np.roll(t, rng.integers(3)) for t in tris])
    screen = pts[tris]
    # cells: the 64 pixels and a few odd sub-cells
    cx, cy = np.meshgrid(np.arange(8.0), np.arange(8.0))
    cx = np.concatenate([cx.ravel(), [0.3, 5.125]])
    cy = np.concatenate([cy.ravel(), [6.6, 1.0]])
    size = np.concatenate([np.ones(64), [0.25, 0.125]])
    inv_depth = np.tile([0.0, 0.0, 1.0], (screen.shape[0], 1))
    res = cov.resolve_cells(cx, cy, size, screen, inv_depth)
    total = np.bincount(res.fragments.cell, weights=res.visible_area, minlength=cx.size)
    assert np.abs(total - size ** 2).max() < 1e-12
    assert res.occluded_pairs == 0


def test_depth_order_nearer_triangle_hides_the_farther_one():
    # two big triangles covering the unit cell, one behind the other; a small front one
    screen = np.array([[[-5, -5], [5, -5], [0, 5]],       # far (inverse depth 1)
                       [[-4, -4], [6, -4], [1, 6]],       # near (inverse depth 2)
                       [[0.5, 0.0], [1.0, 0.0], [1.0, 1.0]]], dtype=float)  # nearest, area 0.25 in cell
    inv_depth = np.array([[0, 0, 1.0], [0, 0, 2.0], [0, 0, 3.0]])
    res = cov.resolve_cells([0.0], [0.0], [1.0], screen, inv_depth)
    vis = dict(zip(res.fragments.triangle.tolist(), res.visible_area.tolist()))
    assert vis[0] == pytest.approx(0.0, abs=1e-12)
    assert vis[1] == pytest.approx(0.75, abs=1e-12)
    assert vis[2] == pytest.approx(0.25, abs=1e-12)
    assert sum(vis.values()) == pytest.approx(1.0, abs=1e-12)


def test_depth_order_is_decided_per_overlap_for_a_fold():
    # a mesh folding back under itself at x = 0.5: the back-facing part (tri 1) lies
    # behind the front part (tri 0) where they overlap; depth planes cross at x = 0.5,
    # so the order must be read at the overlap, not at the cell centre
    screen = np.array([[[0.5, -3], [0.5, 4], [-3, 0.5]],     # front, left of x=0.5
                       [[0.5, -3], [0.5, 4], [0.2, 0.5]]],   # folded back, also left of x=0.5
                      dtype=float)
    # inverse depth: front surface nearer for x < 0.5 (larger), planes meet at x = 0.5
    inv_depth = np.array([[-1.0, 0, 1.5], [1.0, 0, 0.5]])
    res = cov.resolve_cells([0.0], [0.0], [1.0], screen, inv_depth)
    vis = dict(zip(res.fragments.triangle.tolist(), res.visible_area.tolist()))
    assert vis[1] == pytest.approx(0.0, abs=1e-12)
    assert vis[0] == pytest.approx(0.5, abs=1e-12)


def test_three_layers_inclusion_exclusion():
    # cell covered by a far layer; two overlapping nearer triangles
    screen = np.array([[[-5, -5], [5, -5], [0, 5]],
                       [[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]],
                       [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]]], dtype=float)
    inv_depth = np.array([[0, 0, 1.0], [0, 0, 2.0], [0, 0, 3.0]])
    res = cov.resolve_cells([0.0], [0.0], [1.0], screen, inv_depth)
    vis = dict(zip(res.fragments.triangle.tolist(), res.visible_area.tolist()))
    # tri 2 (nearest) 0.5; tri 1 visible: its half minus the overlap with tri 2 (0.25) = 0.25
    assert vis[2] == pytest.approx(0.5, abs=1e-12)
    assert vis[1] == pytest.approx(0.25, abs=1e-12)
    assert vis[0] == pytest.approx(0.25, abs=1e-12)


def _grid_visible_areas(screen, inv_depth, n):
    """Reference visible area of each triangle in the unit cell [0, 1]^2: an n x n grid
    of point centres, each given to the nearest triangle containing it (larger
    ``inv_depth`` plane value is nearer); points no triangle contains count for none."""
    g = (np.arange(n) + 0.5) / n
    px, py = (a.ravel() for a in np.meshgrid(g, g))
    planes = cov.triangle_edge_planes(screen)
    inside = np.ones((len(screen), px.size), bool)
    for k in range(3):
        inside &= planes[:, k, 0, None] * px + planes[:, k, 1, None] * py + planes[:, k, 2, None] >= 0
    near = np.where(inside, inv_depth[:, 0, None] * px + inv_depth[:, 1, None] * py + inv_depth[:, 2, None], -np.inf)
    win = np.argmax(near, axis=0)
    hit = np.isfinite(near.max(axis=0))
    return np.bincount(win[hit], minlength=len(screen)) / px.size


def test_deep_cells_are_resolved_by_sampling_close_to_the_exact_answer(monkeypatch):
    # twelve stacked layers, each a triangle covering part of the cell, tilted depth planes
    rng = np.random.default_rng(4)
    tris = rng.uniform(-0.6, 1.6, (12, 3, 2))
    inv_depth = np.stack([rng.uniform(-0.2, 0.2, 12), rng.uniform(-0.2, 0.2, 12), 1.0 + np.arange(12.0)], axis=1)
    monkeypatch.setattr(cov, "MAX_EXACT_FRAGMENTS", 4)
    res = cov.resolve_cells([0.0], [0.0], [1.0], tris, inv_depth)
    got = dict(zip(res.fragments.triangle.tolist(), res.visible_area.tolist()))
    ref = _grid_visible_areas(tris, inv_depth, 500)
    assert sum(got.values()) == pytest.approx(ref.sum(), abs=0.01)
    assert max(abs(got.get(t, 0.0) - ref[t]) for t in range(12)) < 0.02


def test_a_fragment_behind_three_overlapping_ones_is_sampled_not_truncated():
    """Four layers in one cell, each nearer one overlapping all the farther ones: the
    second-order inclusion-exclusion over-counts the far layer's visible area (a
    terrain's ridges stacking in one pixel); the cell must be resolved by sampling."""
    screen = np.array([[[-5, -5], [5, -5], [0, 5]],                 # far: the whole cell
                       [[-10, -10], [0.7, -10], [0.7, 10]],         # x <= 0.7 in the cell
                       [[-10, 0.7], [-10, -10], [10, 0.7]],         # y <= 0.7
                       [[0.3, 0.9], [0.3, -50], [50, 0.9]]], dtype=float)  # x >= 0.3, y <= 0.9
    inv_depth = np.array([[0, 0, 1.0], [0, 0, 2.0], [0, 0, 3.0], [0, 0, 4.0]])
    res = cov.resolve_cells([0.0], [0.0], [1.0], screen, inv_depth)
    got = dict(zip(res.fragments.triangle.tolist(), res.visible_area.tolist()))
    assert res.deep_cells == 1
    assert sum(got.values()) == pytest.approx(1.0, abs=0.01)  # the truncated sum gave 1.28
    assert got[0] == pytest.approx(0.03, abs=0.01)  # only x > 0.7, y > 0.9 shows the far layer
    ref = _grid_visible_areas(screen, inv_depth, 400)
    # 16 x 16 points: about 1/16 of a unit of boundary length per boundary (two here)
    assert max(abs(got.get(t, 0.0) - ref[t]) for t in range(4)) < 2.5 / cov.DEEP_SAMPLES


def test_polygon_moments_of_a_rectangle_and_a_triangle():
    xv, yv, _ = cov.square_polygons([1.0], [2.0], 2.0)
    a, m, s2 = cov.polygon_moments(xv, yv)
    assert a[0] == pytest.approx(4.0) and m[0] == pytest.approx([2.0, 3.0])
    assert s2[0] == pytest.approx(np.diag([4.0 / 12, 4.0 / 12]), abs=1e-14)
    # right triangle (0,0), (1,0), (0,1): Var x = 1/18, Cov = -1/36
    a, m, s2 = cov.polygon_moments(np.array([[0.0, 1.0, 0.0, 0.0]]), np.array([[0.0, 0.0, 1.0, 1.0]]))
    assert a[0] == pytest.approx(0.5) and m[0] == pytest.approx([1 / 3, 1 / 3])
    assert s2[0] == pytest.approx(np.array([[1 / 18, -1 / 36], [-1 / 36, 1 / 18]]), abs=1e-14)


def test_deep_cells_take_the_given_number_of_samples(monkeypatch):
    rng = np.random.default_rng(4)
    tris = rng.uniform(-0.6, 1.6, (12, 3, 2))
    inv_depth = np.stack([rng.uniform(-0.2, 0.2, 12), rng.uniform(-0.2, 0.2, 12), 1.0 + np.arange(12.0)], axis=1)
    monkeypatch.setattr(cov, "MAX_EXACT_FRAGMENTS", 4)
    ref = _grid_visible_areas(tris, inv_depth, 500)
    errs = {}
    for n in (2, 8, 32):
        res = cov.resolve_cells([0.0], [0.0], [1.0], tris, inv_depth, deep_samples=n)
        got = np.zeros(12)
        got[res.fragments.triangle] = res.visible_area
        # every sample point goes to one fragment: the areas are multiples of 1/n^2
        assert np.allclose(got * n * n, np.round(got * n * n), atol=1e-9)
        errs[n] = np.abs(got - ref).max()
    assert errs[32] < errs[2] and errs[32] < 0.02


def test_take_cells_and_concat_resolutions_rebuild_a_resolution():
    rng = np.random.default_rng(9)
    tris = rng.uniform(-0.5, 4.5, (30, 3, 2))
    inv_depth = np.stack([rng.uniform(-0.1, 0.1, 30), rng.uniform(-0.1, 0.1, 30), 1.0 + rng.random(30)], axis=1)
    x0, y0, size = np.array([0.0, 1.0, 2.0, 3.0]), np.array([1.0, 2.0, 1.0, 3.0]), np.ones(4)
    whole = cov.resolve_cells(x0, y0, size, tris, inv_depth)
    keep = np.array([True, False, True, True])
    part = cov.take_cells(whole, keep)
    assert set(part.fragments.cell.tolist()) <= {0, 1, 2}
    other = cov.resolve_cells(x0[~keep], y0[~keep], size[~keep], tris, inv_depth)
    both = cov.concat_resolutions(part, other, int(keep.sum()))
    # cells renumbered: kept cells first (0, 2, 3 -> 0, 1, 2), then cell 1 -> 3
    new_of_old = {0: 0, 2: 1, 3: 2, 1: 3}

    def per_cell(res, cells):
        area = np.bincount(res.fragments.cell, weights=res.visible_area, minlength=cells)
        piece = np.bincount(res.fragments.cell[res.pieces.fragment], weights=res.pieces.sign * res.pieces.area,
                            minlength=cells)
        return area, piece

    a_whole, p_whole = per_cell(whole, 4)
    a_both, p_both = per_cell(both, 4)
    for old, new in new_of_old.items():
        assert a_both[new] == pytest.approx(a_whole[old], abs=1e-12)
        assert p_both[new] == pytest.approx(p_whole[old], abs=1e-12)
    # every piece still belongs to a fragment of its own cell and triangle
    assert both.pieces.fragment.max() < both.fragments.cell.size
    assert both.occluded_pairs == whole.occluded_pairs + other.occluded_pairs


def test_clip_halfplane_keeps_polygons_inside_the_line_exactly_as_the_general_clip():
    rng = np.random.default_rng(3)
    xv, yv, nv = cov.square_polygons(rng.uniform(0, 5, 400), rng.uniform(0, 5, 400), rng.uniform(0.1, 2, 400))
    ang = rng.uniform(0, 2 * np.pi, 400)
    a, b = np.cos(ang), np.sin(ang)
    c = -(a * rng.uniform(-3, 8, 400) + b * rng.uniform(-3, 8, 400))
    # a first clip gives polygons of 3 to 5 vertices, padded
    xv, yv, nv = cov.clip_halfplane(xv, yv, nv, a, b, c)
    ang2 = rng.uniform(0, 2 * np.pi, 400)
    a2, b2 = np.cos(ang2), np.sin(ang2)
    c2 = -(a2 * rng.uniform(-3, 8, 400) + b2 * rng.uniform(-3, 8, 400))
    f0 = a2[:, None] * xv + b2[:, None] * yv + c2[:, None]
    whole = ((f0 >= 0) | (np.arange(xv.shape[1])[None, :] >= nv[:, None])).all(axis=1)
    assert 50 < whole.sum() < 350  # both paths are exercised
    got = cov.clip_halfplane(xv, yv, nv, a2, b2, c2)
    ref = cov._clip_halfplane_general(xv, yv, nv, f0)
    for g, r in zip(got, ref):
        assert np.array_equal(g, r)
