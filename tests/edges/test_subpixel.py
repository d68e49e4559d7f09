"""The perspective split (parasat.subpixel): the rectangle shapes and the adaptive refinement."""
import numpy as np
import pytest

from parasat import subpixel
from parasat.geometry import Q_W
from parasat.render import render
from parasat.scenes import builtin


def _stretch(cw, nx, ny):
    return np.abs(cw[:, 0]) / nx + np.abs(cw[:, 1]) / ny


@pytest.mark.parametrize("n", [2, 3, 4, 8])
def test_split_shape_meets_the_square_split_stretch_with_no_more_sub_pixels(n):
    rng = np.random.default_rng(n)
    cw = np.column_stack([rng.normal(size=200) * rng.choice([0.0, 1e-3, 1.0], 200), rng.normal(size=200),
                          np.full(200, 50.0)])
    x = rng.uniform(0, 10, 200)
    y = rng.uniform(0, 10, 200)
    nx, ny = subpixel.split_shape(cw, x, y, np.full(200, n))
    assert np.all(nx * ny <= n * n) and np.all((nx >= 1) & (ny >= 1) & (nx <= 8) & (ny <= 8))
    square = _stretch(cw, n, n)
    assert np.all(_stretch(cw, nx, ny) <= (1 + subpixel.SHAPE_SLACK) * square * (1 + 1e-12) + 1e-300)


def test_split_shape_cuts_only_across_the_depth_gradient():
    cw = np.array([[0.0, 2.0, 10.0], [2.0, 0.0, 10.0], [1.0, 1.0, 10.0]])
    nx, ny = subpixel.split_shape(cw, np.zeros(3), np.zeros(3), np.array([4, 4, 4]))
    assert (nx[0], ny[0]) == (1, 4)  # a level camera over a ground plane: rows only
    assert (nx[1], ny[1]) == (4, 1)
    assert nx[2] * ny[2] == 16  # an even gradient: the square split is the fewest


def test_split_values_cut_a_level_ground_plane_into_rows_and_match_the_square_split():
    sc = builtin("checker-plane")
    plan = render(sc, "msat", edges=False, split=False, tolerance=None).plan
    geom = plan.geometry
    from parasat import raster, texel

    tile = raster.Tile(0, 0, 512, 190, 262)
    tri_map, _ = raster.rasterize_tile(geom, tile, np.arange(geom.triangle_count))
    jj, ii = np.nonzero(tri_map >= 0)
    tri, x, y = tri_map[jj, ii], ii + 0.5, jj + 190 + 0.5
    mat = sc.materials[0]

    def lookup(uv, jac):
        return texel.surface_rgba(mat, uv, jac, None, method="msat", options={}, magnification="filter")

    index, values, counts = subpixel.split_values(geom, lookup, tri, x, y, 0.06, 1e3)
    assert index.size > 1000 and np.all(counts[:, 0] == 1) and np.all(counts[:, 1] >= 2)
    assert np.all(geom.coef[tri[index], Q_W][:, 0] == 0)  # level camera: depth changes along y only
    # the same pixels as n x n squares: the same accuracy in 1/n of the lookups (the
    # difference is far under the tolerance's value scale, tolerance / 50)
    n = counts[:, 1]
    sq = np.zeros_like(values)
    for m in np.unique(n):
        k = np.nonzero(n == m)[0]
        p = index[k]
        sq[k] = subpixel._subpixel_average(geom, lookup, tri[p], x[p], y[p], int(m), int(m), 1e3)
    diff = np.abs(values - sq)[:, :3]
    assert np.sqrt((diff ** 2).mean()) < 0.06 / 50 and values[:, 3].min() == pytest.approx(1.0)
