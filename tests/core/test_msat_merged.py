"""msat's one-group evaluation of small calls (every Sub padded with zero-coefficient
points) gives the values of the per-Sub groups, to rounding."""
import numpy as np
import pytest

import parasat.filters.msat as msat
from parasat import filters
from parasat.texture import Texture


@pytest.mark.parametrize("wrap", ["repeat", "extend", "clip", "mirror"])
@pytest.mark.parametrize("tolerance", [None, 1e-4, 0.06, 0.5])
def test_merged_groups_match_per_sub_groups(monkeypatch, wrap, tolerance):
    rng = np.random.default_rng(7)
    tex = Texture(rng.random((48, 64, 3)), wrap=wrap)
    n = 600
    uv = rng.random((n, 2)) * 1.4 - 0.2  # some footprints leave the texture
    jac = rng.normal(size=(n, 2, 2)) * rng.choice([0.01, 0.05, 0.3], size=(n, 1, 1))
    opts = {} if tolerance is None else {"tolerance": tolerance}
    subs = msat._subs(jac * [[64], [48]], *msat._classify(jac * [[64], [48]])[4:6], *msat._rule(opts))
    if tolerance in (0.06, 0.5):  # several Sub levels in one call
        assert np.unique(subs).size > 2
    monkeypatch.setattr(msat, "_MERGE_GROUPS_BELOW", 0)
    grouped = filters.filter_footprints(tex, uv, jac, "msat", **opts)
    monkeypatch.setattr(msat, "_MERGE_GROUPS_BELOW", 10 ** 6)
    merged = filters.filter_footprints(tex, uv, jac, "msat", **opts)
    # the SAT's entries reach W H = 3072: rounding of the signed sums is ~1e-13 of a texel value
    np.testing.assert_allclose(merged, grouped, rtol=0, atol=1e-11)


def test_mixed_patterns_are_each_subs_own_points():
    subs = np.array([1, 3, 4])
    ua, ub, pattern = msat._mixed_patterns(subs, 4)
    for row, s in enumerate(subs):
        ua_s, ub_s, pat_s = msat._patterns(int(s))
        used = pattern[row, 0] != 0
        keep = np.concatenate([[0, 1], 2 + np.arange(s), 2 + 4 + np.arange(s)])
        np.testing.assert_array_equal(ua[row, 0, keep], ua_s)
        np.testing.assert_array_equal(ub[row, 0, keep], ub_s)
        np.testing.assert_array_equal(pattern[row, 0, keep], pat_s)
        assert used[keep].all() and np.count_nonzero(pattern[row, 0]) == 2 * s + 2
