"""Case 9: 8- and 16-bit integer textures.

parasat keeps 8/16-bit texels as integers and builds an int64 summed-area table
(exact by construction); the float path on the same values, being integer-valued,
builds a table of the same exact integers stored as float64 (sums below 2^53 are
exact). So every filter must give bit-identical results on ``Texture(uint_array)``
and ``Texture(uint_array.astype(float64))``.
"""
import numpy as np
import pytest

import parasat
from stability_helpers import METHODS, check_invariants, rotation, run


def _footprints(n=80, size=64, seed=91):
    rng = np.random.default_rng(seed)
    c = rng.uniform(-10, size + 10, (n, 2))
    j = np.array([rotation(a) @ np.diag(s) for a, s in zip(rng.uniform(0, np.pi, n),
                                                          10 ** rng.uniform(-3, 2, (n, 2)))])
    j[:5] = 0.0
    j[5:10] = np.diag([3.0, 0.5])
    return c, j


@pytest.mark.parametrize("dtype", [np.uint8, np.uint16])
@pytest.mark.parametrize("wrap", ["repeat", "clip"])
@pytest.mark.parametrize("method", METHODS)
def test_integer_path_equals_float_path(method, wrap, dtype):
    """Case: 64 x 64 x 3 uint8 (0..255) and uint16 (0..65535) random textures; 80
    footprints (zero, axis-aligned, rotated, 1e-3 .. 100 texels, partly outside);
    repeat and clip.

    Property: results on the integer texture are identical to those on the same values
    as float64; finite, within [min, max], deterministic, constant reproduced.

    Bound: np.array_equal (bit-identical): both tables hold the same exact integers
    and every query converts entries to float64 before any arithmetic.
    """
    rng = np.random.default_rng(92)
    top = np.iinfo(dtype).max
    arr = rng.integers(0, top, (64, 64, 3), endpoint=True).astype(dtype)
    ti = parasat.Texture(arr, wrap=wrap)
    tf = parasat.Texture(arr.astype(np.float64), wrap=wrap)
    assert ti.integer_pixels is not None and tf.integer_pixels is None
    c, j = _footprints()
    gi = run(ti, method, c, j)
    gf = run(tf, method, c, j)
    differ = ~(gi == gf).all(axis=1)
    assert np.array_equal(gi, gf), (f"{method}/{wrap}/{np.dtype(dtype).name}: integer and float paths differ on "
                                    f"{int(differ.sum())} footprints, max {np.abs(gi - gf).max():.3g}")
    check_invariants(gi, ti, rerun=lambda t: run(t, method, c, j), label=f"{method}/{wrap}")


@pytest.mark.parametrize("dtype", [np.uint8, np.uint16])
def test_integer_table_is_exact(dtype):
    """Case: a 300 x 200 x 2 texture of the dtype's maximum value (the worst case for
    the table's magnitude) and a random one.

    Property: the SAT built for an integer texture is int64 and equals the exact
    cumulative sum of (texel - offset) computed with Python integers along one row
    and one column and with int64 numpy everywhere (no float anywhere); its exact
    flag is set.

    Bound: exact equality.
    """
    from parasat.tables.sat import sat_for

    rng = np.random.default_rng(93)
    top = np.iinfo(dtype).max
    for arr in (np.full((300, 200, 2), top, dtype=dtype),
                rng.integers(0, top, (300, 200, 2), endpoint=True).astype(dtype)):
        tex = parasat.Texture(arr)
        parasat.filter_footprints(tex, np.array([[0.5, 0.5]]), np.array([np.eye(2) * 0.1]), method="sat")
        sat = sat_for(tex)
        assert sat.table.dtype == np.int64 and sat.exact
        off = sat.offset.astype(np.int64)
        ref = np.zeros((301, 201, 2), dtype=np.int64)
        ref[1:, 1:] = np.cumsum(np.cumsum(arr.astype(np.int64) - off, axis=0), axis=1)
        assert np.array_equal(sat.table, ref)
        # Python-integer spot check of the far corner
        for ch in range(2):
            total = sum(int(v) - int(off[ch]) for v in arr[:, :, ch].ravel().tolist())
            assert int(sat.table[300, 200, ch]) == total
