"""Case 7: large textures, 8192 x 8192 and 1024 x 16384 (rows x columns), one channel.

A SAT entry grows with the texel count: the uncentred far-corner entry of an 8192^2
texture of values in [0, 1] is ~3.4e7, and a one-texel query is the difference of four
such entries. float64 has ~2.2e-16 relative spacing, 7e-9 absolute at 3.4e7, which is
already above the 1e-9 bound; parasat centres the table on the mean and accumulates
in long double (tables/sat.py), and the exact filter takes F relative to the footprint
centre (polygon_integral).

Measured counterexample (not an option in parasat): a float32 cumulative-sum table
of the same 8192^2 uniform texture (seed 71, /tmp/f32_sat.py, np.cumsum with
dtype=float32) returns 0.0 for the far-corner texel whose value is 0.30869: absolute
error 0.309, the whole value (the corner entry is 33553162.0 > 2^24, float32 spacing
4). Centring on the mean in float32 still leaves 5.4e-7 (8192^2) and 2.3e-6
(1024 x 16384): 500x and 2000x the bound.

Memory: the float64 texture is 512 MB, its SAT 512 MB; the exact filter's row tables
add ~2 GB (measured peak RSS 3.2 GB for the 8192^2 case). The fixture frees all of
it after the module's tests (measured ~19 s for 8192^2 with all three methods).
"""
import gc

import numpy as np
import pytest

import parasat
from stability_helpers import check_invariants

SHAPES = {"8192x8192": (8192, 8192), "1024x16384": (1024, 16384)}


@pytest.fixture(scope="module", params=list(SHAPES))
def big(request):
    h, w = SHAPES[request.param]
    rng = np.random.default_rng(72)
    pix = rng.random((h, w), dtype=np.float32)  # converted to float64 by Texture
    tex = parasat.Texture(pix, wrap="repeat", name=request.param)
    del pix
    yield tex
    tex._tables.clear()
    del tex
    gc.collect()


def _queries(h, w):
    """One-texel footprints on the far corner texel (H-1, W-1), the other corners and the
    centre, plus 0.37 x 0.61 texel boxes inside the far-corner texel (any box inside one
    texel must return that texel) and a 3.25 x 2.5 box ending at the far corner."""
    texels = [(h - 1, w - 1), (0, w - 1), (h - 1, 0), (0, 0), (h // 2, w // 2 - 1)]
    c = [[j + 0.5, i + 0.5] for i, j in texels]
    jac = [np.eye(2)] * len(texels)
    want_idx = list(texels)
    c.append([w - 0.3, h - 0.4])
    jac.append(np.diag([0.37, 0.61]))
    want_idx.append((h - 1, w - 1))
    c.append([w - 0.5, h - 0.5])
    jac.append(np.array([[0.2, 0.1], [-0.15, 0.3]]))  # rotated, inside the corner texel
    want_idx.append((h - 1, w - 1))
    return np.array(c), np.array(jac), want_idx


@pytest.mark.parametrize("method", ("sat", "msat", "exact"))
def test_large_texture_corner_texel(big, method):
    """Case: 8192 x 8192 and 1024 x 16384 float textures (values in [0, 1], 1 channel);
    one-texel queries on the far corner texel, the other corners and the centre; boxes
    and a rotated parallelogram strictly inside the far-corner texel.

    Property: each query reproduces its texel; finite, in range, deterministic.

    Bound: 1e-9 absolute (the brief's figure). Measured: sat/msat 9e-16 at the corners,
    6e-15 at the centre (centred long-double table), exact 0. A float32 table fails by
    0.31 (see module docstring).
    """
    tex = big
    h, w = tex.height, tex.width
    c, j, idx = _queries(h, w)
    scale = np.array([w, h], dtype=np.float64)
    uv = c / scale
    jac = j / scale[None, :, None]
    got = parasat.filter_footprints(tex, uv, jac, method=method)
    want = np.array([tex.pixels[i, jj] for i, jj in idx])
    check_invariants(got, tex, rerun=lambda t: parasat.filter_footprints(t, uv, jac, method=method),
                     oracle=want, atol=1e-9, constant=False, label=f"{method}/{tex.name}")


def test_large_texture_box_of_rows(big):
    """Case: a 3.25 x 2.5 texel box ending exactly at the far corner (sat), compared with
    the exact overlap-weighted sum of its 4 x 3 texels taken with math.fsum.

    Property: fractional-corner interpolation near the largest table entries keeps the
    bound. Bound: 1e-9 absolute.
    """
    import math
    tex = big
    h, w = tex.height, tex.width
    x0, x1, y0, y1 = w - 3.25, float(w), h - 2.5, float(h)
    uv = np.array([[(x0 + x1) / 2 / w, (y0 + y1) / 2 / h]])
    jac = np.array([np.diag([(x1 - x0) / w, (y1 - y0) / h])])
    got = parasat.filter_footprints(tex, uv, jac, method="sat")[0, 0]
    terms = []
    for i in range(h - 3, h):
        wy = min(i + 1, y1) - max(i, y0)
        for jj in range(w - 4, w):
            wx = min(jj + 1, x1) - max(jj, x0)
            terms.append(wx * wy * float(tex.pixels[i, jj, 0]))
    want = math.fsum(terms) / ((x1 - x0) * (y1 - y0))
    assert abs(got - want) <= 1e-9, f"{tex.name}: {got} vs {want}"
