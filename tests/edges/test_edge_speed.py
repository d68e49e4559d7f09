"""The edge pass's faster paths give the answers of the plain ones (issue 24): deep cells
sampled row by row, pairs outside a triangle skipping the clipping, sampled cells
skipping the second-order pieces, whole polygons copied past the half-plane clip."""
import numpy as np
import pytest

from parasat import coverage as cov


def _point_winners(frags, sel, planes, inv_depth, x0, y0, size, n):
    """Reference for coverage._sample_cells: every fragment of *sel* tested on all n x n
    points of its cell (the rule the row-by-row sampler must reproduce), nearest inside
    wins, ties to the cell's first fragment in *sel*'s order; areas per fragment of *sel*."""
    g = (np.arange(n) + 0.5) / n
    gx, gy = (a.ravel() for a in np.meshgrid(g, g, indexing="xy"))
    out = np.zeros(frags.cell.size)
    for c in np.unique(frags.cell[sel]):
        f = sel[frags.cell[sel] == c]
        px, py = x0[c] + gx * size[c], y0[c] + gy * size[c]
        pl, dz = planes[frags.triangle[f]], inv_depth[frags.triangle[f]]
        inside = np.ones((f.size, px.size), bool)
        for k in range(3):
            inside &= pl[:, k, 0, None] * px + pl[:, k, 1, None] * py + pl[:, k, 2, None] >= 0
        near = np.where(inside, dz[:, 0, None] * px + dz[:, 1, None] * py + dz[:, 2, None], -np.inf)
        hit = inside.any(axis=0)
        win = np.argmax(near, axis=0)  # the first maximum: ties to the earlier fragment
        out[f] = np.bincount(win[hit], minlength=f.size) * size[c] ** 2 / (n * n)
    return out


def _stacked_cells(seed, ncell=6, ntri=40, coincident=0):
    rng = np.random.default_rng(seed)
    x0 = rng.integers(0, 4, ncell).astype(float) + np.arange(ncell) * 5.0
    y0 = rng.integers(0, 4, ncell).astype(float)
    size = rng.choice([1.0, 0.5, 0.25], ncell)
    cell = rng.integers(0, ncell, ntri)
    tri = (np.stack([x0[cell], y0[cell]], 1)[:, None, :]
           + rng.uniform(-0.4, 1.4, (ntri, 3, 2)) * size[cell][:, None, None])
    depth = np.stack([rng.uniform(-0.1, 0.1, ntri), rng.uniform(-0.1, 0.1, ntri), 1.0 + rng.random(ntri)], 1)
    if coincident:  # copies of triangle 0 with its depth plane: tied at every point
        tri = np.concatenate([tri, np.repeat(tri[:1], coincident, 0)])
        depth = np.concatenate([depth, np.repeat(depth[:1], coincident, 0)])
    planes = cov.triangle_edge_planes(tri)
    pairs = cov.candidate_pairs(x0, y0, size, tri.min(axis=1), tri.max(axis=1), np.arange(tri.shape[0]))
    frags = cov.cell_fragments(pairs[0], pairs[1], x0, y0, size, planes)
    return frags, planes, depth, x0, y0, size


@pytest.mark.parametrize("seed,n,coincident", [(1, 16, 0), (2, 8, 0), (3, 16, 3), (4, 5, 2)])
def test_row_sampling_takes_the_points_of_the_point_by_point_rule(seed, n, coincident):
    frags, planes, depth, x0, y0, size = _stacked_cells(seed, coincident=coincident)
    assert frags.cell.size > 20
    sel = np.arange(frags.cell.size)[::-1].copy()  # any order of the selection
    got = cov._sample_cells(frags, sel, planes, depth, x0, y0, size, n)
    ref = _point_winners(frags, sel, planes, depth, x0, y0, size, n)[sel]
    # the same points (a point within rounding of an edge could go either way: none here)
    assert np.abs(got - ref).max() <= 1e-12
    # every sampled point of a covered cell goes to exactly one fragment
    per_cell = np.bincount(frags.cell[sel], weights=got, minlength=size.size)
    assert np.all(per_cell <= size ** 2 + 1e-12)


def test_row_sampling_in_small_batches_gives_the_one_batch_answer(monkeypatch):
    frags, planes, depth, x0, y0, size = _stacked_cells(5, ncell=10, ntri=80)
    sel = np.arange(frags.cell.size)
    whole = cov._sample_cells(frags, sel, planes, depth, x0, y0, size, 16)
    monkeypatch.setattr(cov, "SAMPLE_ROWS_PER_BATCH", 7)  # a cell per batch or more
    assert np.allclose(cov._sample_cells(frags, sel, planes, depth, x0, y0, size, 16), whole, atol=1e-12)


def test_budget_ends_cut_whole_groups():
    cum = np.array([3, 3, 10, 11, 30, 31])  # rows per group: 3, 0, 7, 1, 19, 1
    ends = cov._budget_ends(cum, 8)
    assert ends == [3, 11, 30, 31]  # [3 + 0] [7 + 1] [19 alone] [1]
    assert cov._budget_ends(np.zeros(0, int), 8) == []


def test_outside_triangles_finds_exactly_the_pairs_with_no_overlap():
    rng = np.random.default_rng(7)
    xv, yv, nv = cov.square_polygons(rng.uniform(0, 3, 500), rng.uniform(0, 3, 500), rng.uniform(0.2, 1.0, 500))
    tri = rng.uniform(-1, 4, (500, 3, 2))
    planes = cov.triangle_edge_planes(tri)
    out = cov.outside_triangles(xv, yv, planes)
    cx, cy, cnv = cov.clip_by_triangles(xv, yv, nv, planes)
    area = cov.polygon_area(cx, cy)
    assert out.any() and (~out).any()
    assert np.all(area[out] <= 1e-12)  # outside an edge: nothing to clip
    # not outside an edge of the triangle: they meet, or the triangle is outside the square
    lo, hi = tri.min(axis=1), tri.max(axis=1)
    beside = ((hi[:, 0] <= xv[:, 0]) | (lo[:, 0] >= xv[:, 1]) | (hi[:, 1] <= yv[:, 0]) | (lo[:, 1] >= yv[:, 2]))
    assert np.all((area > 0) | beside | out)
    assert (area[~out] > 0).mean() > 0.5
    # a square touching the triangle along an edge: outside with or without a margin
    t = cov.triangle_edge_planes(np.array([[[1.0, 0.0], [2.0, 0.0], [1.0, 1.0]]]))
    sx, sy, _ = cov.square_polygons([0.0], [0.0], 1.0)
    assert cov.outside_triangles(sx, sy, t)[0]
    assert cov.outside_triangles(sx + 1e-12, sy, t, margin=1e-9)[0]
    assert not cov.outside_triangles(sx + 1e-12, sy, t)[0]


def _terrace(layers):
    """*layers* nearer and nearer strips over a far square, each strip tiled by two
    triangles (their shared edge crosses the cell): fronts that touch along an edge."""
    tris, depth = [[[-5, -5], [5, -5], [0, 5]]], [[0, 0, 1.0]]
    for k in range(layers):
        lo = 0.15 * k
        tris += [[[lo, -5], [lo + 0.6, -5], [lo, 5]], [[lo + 0.6, -5], [lo + 0.6, 5], [lo, 5]]]
        depth += [[0, 0, 2.0 + k]] * 2
    return np.array(tris, float), np.array(depth)


@pytest.mark.parametrize("layers,sampled", [(1, 0), (3, 1)])
def test_sampled_cells_are_those_with_three_overlapping_fronts(layers, sampled):
    """A strip tiled by two triangles touches itself along their shared edge: no
    second-order piece, exact; three overlapping strips over the far square give more
    than two second-order pieces: sampled."""
    tri, depth = _terrace(layers)
    res = cov.resolve_cells([0.0], [0.0], [1.0], tri, depth)
    assert res.deep_cells == sampled
    vis = np.zeros(tri.shape[0])
    np.add.at(vis, res.fragments.triangle, res.visible_area)
    far = 1.0 - min(1.0, 0.15 * (layers - 1) + 0.6)
    assert vis[0] == pytest.approx(far, abs=2.5 / cov.DEEP_SAMPLES if sampled else 1e-12)
    assert vis.sum() == pytest.approx(1.0, abs=0.02 if sampled else 1e-12)


def test_likely_third_skips_no_cell_the_clipped_pieces_would_keep_exact():
    """On random stacks the cells sampled with the separating-axis shortcut are those
    the clipped second-order pieces find: the shortcut only saves the clipping."""
    for seed in range(6):
        frags, planes, depth, x0, y0, size = _stacked_cells(10 + seed, ncell=8, ntri=60)
        order, _ = cov._deep_split(frags, True)
        i, j = cov._pairs_within_groups(frags.cell[order])
        i, j = order[i], order[j]
        _, _, plain = cov._overlap_pieces(frags, planes, depth, i, j, cov.MAX_VERTICES + 3, False)
        _, _, quick = cov._overlap_pieces(frags, planes, depth, i, j, cov.MAX_VERTICES + 3, True)
        assert set(quick.tolist()) == set(plain.tolist())


def test_sampled_cells_skip_the_second_order_clipping(monkeypatch):
    tri, depth = _terrace(3)
    planes = cov.triangle_edge_planes(tri)
    frags = cov.cell_fragments(np.zeros(tri.shape[0], int), np.arange(tri.shape[0]), np.zeros(1), np.zeros(1),
                               np.ones(1), planes)
    order, _ = cov._deep_split(frags, True)
    i, j = cov._pairs_within_groups(frags.cell[order])
    i, j = order[i], order[j]
    clipped = []
    inner = cov.clip_by_triangles
    monkeypatch.setattr(cov, "clip_by_triangles", lambda xv, *a: clipped.append(len(xv)) or inner(xv, *a))
    _, _, plain = cov._overlap_pieces(frags, planes, depth, i, j, cov.MAX_VERTICES + 3, False)
    rows_plain, clipped[:] = sum(clipped), []
    _, _, quick = cov._overlap_pieces(frags, planes, depth, i, j, cov.MAX_VERTICES + 3, True)
    assert list(quick) == list(plain) == [0]
    assert sum(clipped) < rows_plain


@pytest.mark.parametrize("padded", [True, False])
def test_clip_halfplane_whole_polygons_match_the_general_clip(padded):
    """Polygons inside the line are copied, not clipped: the same vertices and padding
    as the general path, also for rows whose entries past nv are not repeats."""
    rng = np.random.default_rng(11)
    n, v = 300, 6
    ang = np.sort(rng.uniform(0, 2 * np.pi, (n, v)), axis=1)
    xv, yv = np.cos(ang) + rng.uniform(-3, 3, (n, 1)), np.sin(ang)
    nv = rng.integers(0, v + 1, n)
    last = np.maximum(nv - 1, 0)
    tail = np.arange(v)[None, :] >= nv[:, None]
    if padded:
        xv = np.where(tail, xv[np.arange(n), last][:, None], xv)
        yv = np.where(tail, yv[np.arange(n), last][:, None], yv)
        xv[nv == 0], yv[nv == 0] = xv[nv == 0, :1], yv[nv == 0, :1]
    a, b = rng.normal(size=n), rng.normal(size=n)
    c = rng.normal(size=n) * 2 + np.where(rng.random(n) < 0.5, 10.0, 0.0)  # about half kept whole
    got = cov.clip_halfplane(xv, yv, nv, a, b, c)
    ref = cov._clip_halfplane_general(xv, yv, nv, a[:, None] * xv + b[:, None] * yv + c[:, None])
    for g, r in zip(got, ref):
        assert np.allclose(g, r, rtol=0, atol=1e-12)
