"""Case 6: exact boundaries.

Footprints whose corners sit exactly on integer texel coordinates, centres at u = 1.0
and u = -0.0, a footprint of exactly one texel, and exactly axis-aligned footprints
(where msat must reduce to sat bit for bit). Texel j covers [j, j+1): the half-open
convention decides every tie.
"""
import numpy as np
import pytest

import parasat
import stability_oracle as so
from stability_helpers import METHODS, check_invariants, random_pixels, reference, run, texture

WRAPS = ("repeat", "extend", "clip", "mirror")


@pytest.mark.parametrize("wrap", WRAPS)
@pytest.mark.parametrize("method", METHODS)
def test_integer_corners_give_block_means(method, wrap):
    """Case: axis-aligned boxes with integer texel corners (1x1, 3x4, 16x16, 5x40
    crossing the texture edge, 2x1 at the origin), 16 x 16 texture.

    Property: the box methods' average is the plain mean of the covered (wrapped)
    texels; point and bilinear give their centre sample (the centres fall on texel
    edges and corners here: the half-open convention and the bilinear midpoint);
    mipmap and ewa the invariants.

    Bound: 1e-13 absolute (four exact-lattice table entries of magnitude <= 16^2 / 4
    after centring; no interpolation weights other than 0 and 1); point exact.
    """
    pix = random_pixels(16, 16, 1, seed=61)
    tex = texture(pix, wrap=wrap)
    boxes = [(2, 3, 3, 4), (2, 3, 5, 7), (0, 0, 16, 16), (-3, 10, 2, 50), (0, 0, 2, 1), (15, 15, 16, 16)]
    c = np.array([[(x0 + x1) / 2, (y0 + y1) / 2] for x0, y0, x1, y1 in boxes], dtype=np.float64)
    j = np.array([np.diag([x1 - x0, y1 - y0]) for x0, y0, x1, y1 in boxes], dtype=np.float64)
    want = []
    for x0, y0, x1, y1 in boxes:
        rows = np.arange(y0, y1)
        cols = np.arange(x0, x1)
        rr, cc = np.meshgrid(rows, cols, indexing="ij")
        want.append(so.texel_values(pix, wrap, rr.ravel(), cc.ravel()).mean(axis=0))
    got = run(tex, method, c, j)
    if method in ("point", "bilinear"):
        want = reference(method, tex, c, j)
    elif method not in ("sat", "msat", "exact"):
        want = None
    check_invariants(got, tex, rerun=lambda t: run(t, method, c, j),
                     oracle=None if want is None else np.array(want), atol=0.0 if method == "point" else 1e-13,
                     label=f"{method}/{wrap}")


@pytest.mark.parametrize("wrap", WRAPS)
@pytest.mark.parametrize("method", METHODS)
def test_one_texel_footprint(method, wrap):
    """Case: J = identity (exactly one texel, axis-aligned) centred on texel centres,
    including the four corner texels, 16 x 16.

    Property: box methods, point, bilinear and mipmap (LOD log2(1) = 0: bilinear at a
    texel centre) return the texel itself; ewa is a Gaussian over the neighbourhood, so
    only the invariants apply to it.

    Bound: 1e-13 absolute (box: four lattice entries; bilinear: weights exactly 0/1).
    """
    pix = random_pixels(16, 16, 2, seed=62)
    tex = texture(pix, wrap=wrap)
    idx = [(0, 0), (0, 15), (15, 0), (15, 15), (7, 9), (3, 12)]
    c = np.array([[jj + 0.5, ii + 0.5] for ii, jj in idx])
    j = np.tile(np.eye(2), (len(idx), 1, 1))
    got = run(tex, method, c, j)
    want = np.array([pix[ii, jj] for ii, jj in idx])
    check_invariants(got, tex, rerun=lambda t: run(t, method, c, j),
                     oracle=None if method == "ewa" else want, atol=1e-13, label=f"{method}/{wrap}")


@pytest.mark.parametrize("wrap", WRAPS)
@pytest.mark.parametrize("method", METHODS)
def test_u_one_and_negative_zero(method, wrap):
    """Case: centres at u = 1.0, u = 0.0, u = -0.0 and v likewise (point-like J = 0 and a
    half-texel box), 16 x 16.

    Property: u = -0.0 is u = 0.0 (bit-identical results: -0.0 must not select texel
    -1). u = 1.0 is the start of the next period under repeat (identical to u = 0.0),
    the last texel under mirror and extend, and outside (0) under clip for the point
    sample; the box methods' point limit follows the same half-open rule.

    Bound: exact (np.array_equal) for the -0.0/0.0 and the repeat 1.0/0.0 identities;
    point-sample conventions exact for point, 1e-13 for the box methods (their point
    limit goes through table differences).
    """
    pix = random_pixels(16, 16, 1, seed=63)
    tex = texture(pix, wrap=wrap)
    v = 0.40625  # a texel interior in v (6.5 texels)
    zero = np.zeros((1, 2, 2))
    half = np.diag([0.5 / 16, 0.5 / 16])[None]
    for jac in (zero, half):
        a = parasat.filter_footprints(tex, np.array([[0.0, v]]), jac, method=method)
        b = parasat.filter_footprints(tex, np.array([[-0.0, v]]), jac, method=method)
        assert np.array_equal(a, b), f"{method}/{wrap}: u=-0.0 {b} differs from u=0.0 {a}"
        a2 = parasat.filter_footprints(tex, np.array([[v, 0.0]]), jac, method=method)
        b2 = parasat.filter_footprints(tex, np.array([[v, -0.0]]), jac, method=method)
        assert np.array_equal(a2, b2), f"{method}/{wrap}: v=-0.0 differs from v=0.0"
        one = parasat.filter_footprints(tex, np.array([[1.0, v]]), jac, method=method)
        if wrap == "repeat":
            assert np.array_equal(one, a), f"{method}: u=1.0 {one} differs from u=0.0 {a} under repeat"
        check_invariants(one, tex, rerun=lambda t: parasat.filter_footprints(t, np.array([[1.0, v]]), jac,
                                                                              method=method),
                         label=f"{method}/{wrap}/u=1")
    if method in ("point", "sat", "msat", "exact"):
        got = parasat.filter_footprints(tex, np.array([[1.0, v], [0.0, v], [-0.0, v]]), np.zeros((3, 2, 2)),
                                        method=method)
        row = 6
        want_one = {"repeat": pix[row, 0], "mirror": pix[row, 15], "extend": pix[row, 15], "clip": 0.0}[wrap]
        tol = 0.0 if method == "point" else 1e-13
        assert abs(got[0, 0] - want_one) <= tol, f"{method}/{wrap}: point at u=1.0 gave {got[0, 0]}, want {want_one}"
        assert abs(got[1, 0] - pix[row, 0, 0]) <= tol and abs(got[2, 0] - pix[row, 0, 0]) <= tol


@pytest.mark.parametrize("wrap", WRAPS)
def test_msat_equals_sat_bit_for_bit_on_axis_aligned(wrap):
    """Case: 400 exactly axis-aligned footprints (diagonal J with random signs, and
    anti-diagonal J: a 90-degree rotation, also axis-aligned), sizes 1e-7 .. 300
    texels, centres anywhere in [-40, 56] texels, 4 channels.

    Property: msat treats the parallelogram that is its own bounding box with plain
    Crow SAT: the result is bit-for-bit the sat filter's (np.array_equal).

    Bound: exact equality.
    """
    pix = random_pixels(16, 16, 4, seed=64)
    tex = texture(pix, wrap=wrap)
    rng = np.random.default_rng(65)
    n = 400
    c = rng.uniform(-40.0, 56.0, (n, 2))
    size = 10 ** rng.uniform(-7, np.log10(300), (n, 2))
    sign = rng.choice([-1.0, 1.0], (n, 2))
    j = np.zeros((n, 2, 2))
    anti = rng.random(n) < 0.3
    j[~anti, 0, 0] = (size * sign)[~anti, 0]
    j[~anti, 1, 1] = (size * sign)[~anti, 1]
    j[anti, 0, 1] = (size * sign)[anti, 0]
    j[anti, 1, 0] = (size * sign)[anti, 1]
    a = run(tex, "msat", c, j)
    b = run(tex, "sat", c, j)
    differ = ~(a == b).all(axis=1)
    assert np.array_equal(a, b), (f"msat differs from sat on {int(differ.sum())} axis-aligned footprints, "
                                  f"max {np.abs(a - b).max():.3g}")
    check_invariants(a, tex, rerun=lambda t: run(t, "msat", c, j), label=f"msat/{wrap}")
