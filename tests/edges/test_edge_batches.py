"""The edge pass works in bounded batches: tiny batch budgets give the same render,
and no clipping call takes more candidate pairs than its budget (unless one pixel
alone has more)."""
import os
import sys

import numpy as np
import pytest

from parasat import coverage as cov
from parasat import features as feat
from parasat import fragments as frag
from parasat.render import render
from parasat.render_setup import prepare_render
from parasat.scene import Mesh, Scene
from parasat.scenes import builtin

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import edge_scenes as E  # noqa: E402

#: Tiny budgets: every batch loop runs many times on the small scenes below.
TINY = {"PAIRS_PER_BATCH": 40, "ROWS_PER_BATCH": 7, "CROSSINGS_PER_BATCH": 11, "SEGMENTS_PER_BATCH": 5}

#: Same renderer on the same machine: the batches change no arithmetic, only how many
#: rows go through it at once (allowing for vectorised reductions that depend on length).
IMAGE_ATOL = 1e-9

COUNTS = ("edge_cells", "edge_fragments", "edge_units", "edge_deep_cells", "pixels_split_edge", "subpixels_edge",
          "edge_fragments_cheap", "edge_fragments_boxed", "edge_pieces")


def _set_budgets(monkeypatch, budgets):
    for name, value in budgets.items():
        mod = feat if name == "SEGMENTS_PER_BATCH" else frag if name == "CROSSINGS_PER_BATCH" else cov
        monkeypatch.setattr(mod, name, value)


def _record_clip_calls(monkeypatch):
    """Wrap coverage.cell_fragments: per call, the pairs and the distinct pixels of their cells."""
    calls = []
    original = cov.cell_fragments

    def recording(cell, triangle, cell_x0, cell_y0, cell_size, planes):
        cell = np.asarray(cell, dtype=np.int64)
        px = np.floor(np.asarray(cell_x0)[cell]).astype(np.int64)
        py = np.floor(np.asarray(cell_y0)[cell]).astype(np.int64)
        calls.append((cell.size, np.unique(py * 100000 + px).size))
        return original(cell, triangle, cell_x0, cell_y0, cell_size, planes)

    monkeypatch.setattr(cov, "cell_fragments", recording)
    return calls


@pytest.mark.parametrize("name", ["rock-terrain", "wood-cylinder"])
def test_tiny_batches_give_the_same_render(monkeypatch, name):
    big = {k: 1 << 40 for k in TINY}
    _set_budgets(monkeypatch, big)
    whole = render(builtin(name, (64, 48)), "msat", processes=1)
    _set_budgets(monkeypatch, TINY)
    calls = _record_clip_calls(monkeypatch)
    batched = render(builtin(name, (64, 48)), "msat", processes=1)
    assert whole.stats["edge_cells"] > 0 and whole.stats["pixels_split_edge"] > 0  # both passes ran
    assert len(calls) > 20  # many batches
    np.testing.assert_allclose(batched.image, whole.image, rtol=0, atol=IMAGE_ATOL)
    for key in COUNTS:
        assert batched.stats[key] == whole.stats[key], key


def test_clipping_batches_are_bounded(monkeypatch):
    _set_budgets(monkeypatch, TINY)
    calls = _record_clip_calls(monkeypatch)
    render(builtin("rock-terrain", (64, 48)), "msat", processes=1)
    pairs = np.array([c[0] for c in calls])
    pixels = np.array([c[1] for c in calls])
    budget = TINY["PAIRS_PER_BATCH"]
    # a call over budget holds the pairs of one pixel only (a pixel is never split)
    assert (pixels[pairs > budget] == 1).all()
    # and the pixels of a tile were not all clipped at once: the largest call is a
    # small share of all the pairs clipped
    assert pairs.max() < 0.05 * pairs.sum()


def test_hidden_crossings_in_batches_match_one_pass(monkeypatch):
    """visible_crossings tested in batches of a few crossings keeps exactly the same ones
    (a big quad in front of a small one hides the small one's outline)."""
    from parasat.plan import make_plan
    from parasat.raster import bin_triangles, make_tiles, rasterize_tile

    p0, t0, u0 = E.quad(-1.6, 1.6, -1.2, 1.7, z=0.0)
    p1, t1, u1 = E.quad(-0.37, 0.55, -0.43, 0.51, z=-0.45)
    mesh = Mesh("hidden_below", np.concatenate([p0, p1]), np.concatenate([t0, t1 + 4]), np.concatenate([u0, u1]))
    scene = Scene(camera=E.camera(), meshes=[mesh], materials=[E.textured("tex", 5)], world_color=np.zeros(3))
    plan = make_plan(scene, "msat")
    setup, geom = prepare_render(scene, plan).edges, plan.geometry
    tile = make_tiles(geom.width, geom.height, geom.width)[0]
    tri_map, _ = rasterize_tile(geom, tile, bin_triangles(geom, geom.width)[0])
    monkeypatch.setattr(frag, "CROSSINGS_PER_BATCH", 1 << 40)
    one = frag.visible_crossings(setup, tile, tri_map)
    monkeypatch.setattr(frag, "CROSSINGS_PER_BATCH", 3)
    many = frag.visible_crossings(setup, tile, tri_map)
    assert setup.crossings.i.size > one.i.size > 0
    for field in setup.crossings.__dataclass_fields__:
        np.testing.assert_array_equal(getattr(many, field), getattr(one, field))


def test_small_box_candidates_match_the_box_test(monkeypatch):
    """Pixel cells paired with small triangles by listing their boxes' pixels give the
    pairs, in the order, of the all-pairs box test (boxes on and off integer lines)."""
    rng = np.random.default_rng(5)
    for _ in range(60):
        n = int(rng.integers(1, 200))
        c = rng.choice(400, size=int(rng.integers(1, 120)), replace=False)
        cx, cy = (c % 20).astype(float) - 2.0, (c // 20).astype(float)
        ext = rng.exponential(2.0, (n, 2)) + rng.choice([0.0, 30.0], (n, 1), p=[0.8, 0.2])
        lo = rng.uniform(-4, 24, (n, 2)) - ext / 2
        hi = lo + ext
        on_lines = rng.random(n) < 0.3
        lo[on_lines], hi[on_lines] = np.round(lo[on_lines]), np.round(hi[on_lines])
        tris = rng.integers(0, n, int(rng.integers(1, 2 * n)))
        fast = cov.candidate_pairs(cx, cy, np.ones(cx.size), lo, hi, tris)
        monkeypatch.setattr(cov, "SMALL_BOX_PIXELS", -1)  # every triangle through the box test
        slow = cov.candidate_pairs(cx, cy, np.ones(cx.size), lo, hi, tris)
        monkeypatch.undo()
        np.testing.assert_array_equal(fast[0], slow[0])
        np.testing.assert_array_equal(fast[1], slow[1])


def test_sampled_cells_give_a_tied_point_to_one_fragment():
    """Two triangles meeting on a column of sample points at equal depth: each point
    counts once, for the first fragment (the tie rule the sampler checks for first)."""
    edge = 8.5 / 16  # the ninth column of 16 x 16 points
    screen = np.array([[[edge, -10.0], [edge, 10.0], [-20.0, 0.0]], [[edge, -10.0], [21.0, 0.0], [edge, 10.0]]])
    planes = cov.triangle_edge_planes(screen)
    depth = np.array([[0.0, 0.0, 1.0], [0.0, 0.0, 1.0]])
    one = np.array([0.0])
    frags = cov.cell_fragments(np.array([0, 0]), np.array([0, 1]), one, one, one + 1.0, planes)
    vis = cov._sample_cells(frags, np.arange(frags.cell.size), planes, depth, one, one, one + 1.0, 16)
    left = frags.triangle == 0
    assert vis.sum() == pytest.approx(1.0, abs=1e-12)
    assert vis[left].sum() == pytest.approx(9 / 16, abs=1e-12)


def test_join_crossings_is_the_concatenation_and_frees_the_parts():
    rng = np.random.default_rng(2)

    def part(n):
        return feat.PixelCrossings(i=rng.integers(0, 9, n), j=rng.integers(0, 9, n), p0=rng.random((n, 2)),
                                   p1=rng.random((n, 2)), inv0=rng.random(n), inv1=rng.random(n),
                                   kind=rng.integers(0, 3, n), mesh=rng.integers(0, 2, n))

    parts = [part(5), part(0), part(3)]
    expected = {k: np.concatenate([getattr(p, k) for p in parts]) for k in feat.PixelCrossings.__dataclass_fields__}
    joined = feat.join_crossings(parts)
    assert parts == []
    for k, v in expected.items():
        np.testing.assert_array_equal(getattr(joined, k), v)
