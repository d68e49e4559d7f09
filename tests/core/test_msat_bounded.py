"""msat's error-bounded subdivision rule (``tolerance``): Sub per footprint from the
staircase's worst-case error, as the alternative to the paper's two-level (I, J, k) rule."""
from __future__ import annotations

import math

import numpy as np
import pytest

from parasat.cli import main
from parasat.filters import filter_footprints
from parasat.filters.msat import BOUNDED_LEVELS, bounded_subdivisions, table_reads
from parasat.plan import make_plan
from parasat.render import render
from parasat.scenes import builtin
from parasat.texture import Texture


def _rot(theta, major, minor):
    c, s = math.cos(theta), math.sin(theta)
    return np.array([[major * c, -minor * s], [major * s, minor * c]])


def test_bounded_subdivisions_follow_the_bound():
    # a square rotated by 45 degrees: |px py| + |qx qy| = |p x q|, so Sub = ceil(1 / (4 tau))
    jac = _rot(math.pi / 4, 10.0, 10.0)[None]
    for tau, expected in ((0.25, 1), (0.1, 3), (1 / 32, 8), (0.01, 32)):
        need = math.ceil(1 / (4 * tau) - 1e-12)
        level = min(v for v in BOUNDED_LEVELS if v >= need)
        assert level == expected
        assert bounded_subdivisions(jac, tau, 64)[0] == expected
    # the cap, and a degenerate footprint gets the cap
    assert bounded_subdivisions(jac, 1e-4, 16)[0] == 16
    assert bounded_subdivisions(np.array([[[2.0, 4.0], [1.0, 2.0]]]), 0.1, 24)[0] == 24
    # thin sheared footprints need more strips than fat ones at the same tolerance
    thin = _rot(0.3, 40.0, 1.0)[None]
    assert bounded_subdivisions(thin, 0.05, 256)[0] > bounded_subdivisions(_rot(0.3, 4.0, 4.0)[None], 0.05, 256)[0]


def test_tolerance_reproduces_constants_and_converges():
    rng = np.random.default_rng(3)
    n = 4000
    uv = rng.random((n, 2))
    jt = np.stack([_rot(t, m, m / a) for t, m, a in zip(rng.uniform(0, np.pi, n), rng.uniform(2, 40, n),
                                                         rng.uniform(1, 8, n))])
    const = Texture(np.full((64, 64, 2), 0.37), wrap="repeat")
    vals = filter_footprints(const, uv, jt / 64, "msat", subdivisions=(64, 1), tolerance=0.05)
    assert np.allclose(vals, 0.37, atol=1e-12)
    tex = Texture(rng.random((64, 64)), wrap="repeat")
    ref = filter_footprints(tex, uv, jt / 64, "exact")
    errs, reads = [], []
    for tau in (0.2, 0.05, 0.0125):
        v = filter_footprints(tex, uv, jt / 64, "msat", subdivisions=(64, 1), tolerance=tau)
        errs.append(float(np.sqrt(np.mean((v - ref) ** 2))))
        reads.append(float(table_reads(jt, subdivisions=(64, 1), tolerance=tau).mean()))
        # the bound holds footprint by footprint (value range of this texture is < 1)
        assert np.max(np.abs(v - ref)) <= tau + 1e-9
    assert errs[0] > errs[1] > errs[2] and reads[0] < reads[1] < reads[2]


def test_tolerance_validation_and_plumbing(tmp_path, capsys):
    jac = np.array([[[3.0, 1.0], [0.5, 2.0]]]) / 16
    tex = Texture(np.random.default_rng(0).random((16, 16)))
    for bad in (0.0, -1.0, 2.0, float("nan"), "x"):
        with pytest.raises(ValueError, match="tolerance"):
            filter_footprints(tex, np.array([[0.5, 0.5]]), jac, "msat", tolerance=bad)
    scene = builtin("checker-plane", (40, 30))
    # the render setting is staircase_tolerance (msat's own option); the renderer's knob
    # tolerance does not set it (it did when given explicitly, before the two were split)
    assert make_plan(scene, "msat", tolerance=0.1).filter_options["tolerance"] is None
    bounded = make_plan(scene, "msat", staircase_tolerance=0.1)
    assert bounded.filter_options["tolerance"] == 0.1 and bounded.coverage["tolerance"] == 0.06
    for other in ("point", "bilinear", "mipmap", "ewa", "sat", "exact"):
        with pytest.raises(ValueError, match="staircase_tolerance=0.1 applies only to filter method"):
            make_plan(scene, other, staircase_tolerance=0.1)
        # the knob is every filter's (folds, edge fragments; the split for the box filters)
        assert make_plan(scene, other, tolerance=0.1).coverage["tolerance"] == 0.1
    assert "tolerance" not in make_plan(scene, "sat", tolerance=0.1).filter_options
    for name in ("tolerance", "staircase_tolerance"):
        with pytest.raises(ValueError, match=rf"{name} must be None or a finite number in \[1e-06, 1\].*got 3.0"):
            make_plan(scene, "msat", **{name: 3.0})
    a = render(scene, "msat", subdivisions=(32, 1), staircase_tolerance=0.05).image
    b = render(scene, "exact").image
    assert np.sqrt(np.mean((a - b) ** 2)) < 0.02
    assert main(["render", "--scene", "checker-plane", "--res", "32", "24", "--staircase-tolerance", "0.05", "-q",
                 "--out", str(tmp_path / "t.png")]) == 0
    assert (tmp_path / "t.png").exists()
    assert main(["render", "--scene", "checker-plane", "--filter", "mipmap", "--staircase-tolerance", "0.05",
                 "--plan"]) == 2
    assert capsys.readouterr().err.startswith("parasat: error: --staircase-tolerance: option staircase_tolerance")
    assert main(["render", "--scene", "checker-plane", "--res", "32", "24", "--filter", "mipmap", "--tolerance",
                 "0.05", "--plan"]) == 0
