"""Case 4: tiny footprints, 1e-6 of a texel, anywhere.

A footprint 1e-6 texel across has an area of 1e-12 texel^2; a SAT query is four
table entries of magnitude up to W H max|texel| subtracted and divided by that area,
so a naive implementation turns 1e-16 relative rounding into O(1) noise. The exact
answers are trivial: the texel containing the footprint, or - on a texel edge or
corner - the neighbours' exact area shares (for a centrally symmetric footprint
centred on an edge, one half each; a square centred on a corner, one quarter each
by its 90-degree symmetry).
"""
import numpy as np
import pytest

import stability_oracle as so
from stability_helpers import METHODS, check_invariants, random_pixels, rotation, run, texture

WRAPS = ("repeat", "extend", "clip", "mirror")


def _case():
    """60 footprints: 1e-6-texel squares and 1e-6 x 4e-7 parallelograms at 5 rotations,
    centred inside texels, exactly on vertical and horizontal texel edges, exactly on
    texel corners, on the texture border (x = 0, x = 64) and near the far corner."""
    rng = np.random.default_rng(41)
    centres = []
    kinds = []
    for _ in range(8):
        centres.append(rng.uniform(0, 64, 2)); kinds.append("inside")
    for _ in range(4):
        centres.append([float(rng.integers(1, 64)), rng.uniform(0, 64)]); kinds.append("vedge")
        centres.append([rng.uniform(0, 64), float(rng.integers(1, 64))]); kinds.append("hedge")
        centres.append([float(rng.integers(1, 64)), float(rng.integers(1, 64))]); kinds.append("corner")
    centres += [[0.0, 17.3], [64.0, 17.3], [0.0, 0.0], [64.0, 64.0], [63.9999995, 63.9999995]]
    kinds += ["border"] * 5
    c, j = [], []
    for centre in centres:
        for k, phi in enumerate((0.0, 0.2, np.pi / 4, 1.0, np.pi / 2)):
            shape = np.diag([1e-6, 1e-6]) if k % 2 == 0 else np.diag([1e-6, 4e-7])
            c.append(centre)
            j.append(rotation(phi) @ shape)
    return np.array(c, dtype=np.float64), np.array(j)


@pytest.mark.parametrize("wrap", WRAPS)
@pytest.mark.parametrize("method", METHODS)
def test_tiny_footprints(method, wrap):
    """Case: 145 footprints of 1e-6 texel (squares and 1e-6 x 4e-7 parallelograms, five
    rotations) inside texels, on texel edges, on texel corners, on the texture border,
    64 x 64 texture, values in [0, 1], every wrap.

    Property: box methods (sat, msat, exact) return the texel, or the neighbours'
    exact area shares on edges and corners (brute-force clipped-cell oracle, computed
    in cell-local coordinates); point returns the texel containing the centre;
    bilinear and mipmap their documented magnification value, bilinear interpolation
    of level 0; ewa the value it gives for J = 0 (its documented point limit): EWA must
    be continuous as J -> 0. No cancellation noise.

    Bound: 1e-9 absolute (the brief's figure): a clean implementation is at the 1e-15
    level, a naive SAT quotient at O(1e-16 * 64^2 / 1e-12) ~ 0.4.
    Measured: sat and msat 9e-16, exact 5.6e-10. Before commits 14d9e1b and ea9df11
    msat was off by 4.2e-4 on texel edges (staircase in its small regime) and sat by
    3.6e-9 at x = 64 (box corners rounded before the overlap weights).
    """
    pix = random_pixels(64, 64, 1, seed=42)
    tex = texture(pix, wrap=wrap)
    c, j = _case()
    got = run(tex, method, c, j)
    if method in ("sat", "msat", "exact"):
        want = so.footprint_average(pix, wrap, c, j) if method != "sat" else so.bbox_average(pix, wrap, c, j)
    elif method == "point":
        want = so.point_sample(pix, wrap, c)
    elif method == "ewa":
        # continuity at the degenerate limit: a 1e-6 texel footprint must give what the
        # documented point limit (J = 0) gives
        want = run(tex, method, c, np.zeros_like(j))
    else:
        want = so.bilinear_sample(pix, wrap, c)
    check_invariants(got, tex, rerun=lambda t: run(t, method, c, j), oracle=want,
                     atol=1e-9 if method != "point" else 0.0, label=f"{method}/{wrap}")


@pytest.mark.parametrize("method", ("sat", "msat", "exact"))
def test_tiny_edge_and_corner_shares_are_exact_halves_and_quarters(method):
    """Case: a 1e-6 texel square (axis-aligned and rotated by pi/4 and 0.2) centred on a
    vertical edge, a horizontal edge and a corner of a texture whose four texels around
    (5, 9) are 0, 1, 10, 100 (repeat).

    Property: the closed-form shares: 1/2 + 1/2 on an edge, 1/4 each on a corner (the
    rotated square keeps the quarter split by its 90-degree symmetry); independent of
    the oracle. For sat the rotated square's bounding box is centred the same way.

    Bound: 1e-9 absolute (values up to 100: relative 1e-11).
    """
    pix = np.zeros((16, 16))
    pix[8, 4], pix[8, 5], pix[9, 4], pix[9, 5] = 0.0, 1.0, 10.0, 100.0
    tex = texture(pix)
    cases = []
    for phi in (0.0, np.pi / 4, 0.2):
        jj = rotation(phi) @ np.diag([1e-6, 1e-6])
        cases += [((5.0, 9.5), jj, (10.0 + 100.0) / 2), ((4.5, 9.0), jj, (0.0 + 10.0) / 2),
                  ((5.0, 9.0), jj, (0.0 + 1.0 + 10.0 + 100.0) / 4)]
    c = np.array([x[0] for x in cases])
    j = np.array([x[1] for x in cases])
    want = np.array([[x[2]] for x in cases])
    got = run(tex, method, c, j)
    check_invariants(got, tex, rerun=lambda t: run(t, method, c, j), oracle=want, atol=1e-9, label=method)
