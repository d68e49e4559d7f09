"""Filter options are declared once per filter module and checked by one function,
wherever they are given (issue 11): defaults, normalisation, the two exception types,
and every filter's options reachable from make_plan / render."""
import numpy as np
import pytest

from parasat.filters import (METHODS, OptionValueError, UnknownOptionError, filter_footprints, option_specs,
                             validate_options)
from parasat.texture import Texture


def test_every_method_declares_its_options_with_defaults_that_validate():
    for method in METHODS:
        specs = option_specs(method)
        assert all(s.name and s.kind for s in specs)
        assert validate_options(method, {}) == {s.name: s.default for s in specs}
    assert [s.name for s in option_specs("msat")] == ["subdivisions", "k", "tolerance"]
    assert [s.name for s in option_specs("ewa")] == ["max_anisotropy", "alpha"]
    assert [s.name for s in option_specs("exact")] == ["max_rows"]
    assert option_specs("point") == () and option_specs("sat") == ()


def test_values_are_normalised_and_none_means_the_default():
    got = validate_options("msat", {"subdivisions": [np.int64(4), 2.0], "k": np.float32(0.25), "tolerance": None})
    assert got == {"subdivisions": (4, 2), "k": 0.25, "tolerance": None}
    assert type(got["subdivisions"][0]) is int and type(got["k"]) is float
    assert validate_options("ewa", {"max_anisotropy": 4})["max_anisotropy"] == 4.0
    assert validate_options("exact", {"max_rows": np.int32(64)}) == {"max_rows": 64}


@pytest.mark.parametrize("method, options, match", [
    ("msat", {"subdivisions": (0, 4)}, "subdivisions"),
    ("msat", {"subdivisions": (1, 257)}, r"subdivisions must be two integers in \[1, 256\]"),
    ("msat", {"subdivisions": 4}, "subdivisions"),  # a scalar is not a pair (make_plan used to accept it)
    ("msat", {"subdivisions": (2.5, 3)}, "subdivisions"),
    ("msat", {"k": 1.5}, "k must be"),
    ("msat", {"k": "x"}, "k must be"),
    ("msat", {"tolerance": 0.0}, "tolerance"),
    ("ewa", {"max_anisotropy": 0.5}, "max_anisotropy"),
    ("ewa", {"alpha": 0.0}, "alpha must be a finite number > 0"),
    ("ewa", {"alpha": float("nan")}, "alpha"),
    ("exact", {"max_rows": 2}, "max_rows"),
    ("exact", {"max_rows": 64.0}, "max_rows"),
])
def test_bad_values_raise_option_value_error_naming_the_option(method, options, match):
    with pytest.raises(OptionValueError, match=match) as info:
        validate_options(method, options)
    assert isinstance(info.value, ValueError) and not isinstance(info.value, UnknownOptionError)


def test_an_option_the_filter_does_not_take_is_refused_everywhere():
    with pytest.raises(UnknownOptionError, match=r"k=0.5 applies only to filter method\(s\) msat, not 'exact'"):
        validate_options("exact", {"k": 0.5})
    with pytest.raises(UnknownOptionError, match="unknown option 'bogus'"):
        validate_options("msat", {"bogus": 1})
    tex = Texture(np.random.default_rng(0).random((8, 8, 1)))
    uv, jac = np.full((1, 2), 0.3), np.array([[[0.2, 0.0], [0.0, 0.2]]])
    for method, opts in (("point", {"k": 0.5}), ("sat", {"subdivisions": (2, 2)}), ("ewa", {"max_rows": 8}),
                         ("exact", {"alpha": 1.0})):
        with pytest.raises(UnknownOptionError) as info:  # filter_footprints checks through the same function
            filter_footprints(tex, uv, jac, method, **opts)
        assert isinstance(info.value, TypeError) and isinstance(info.value, ValueError)


def test_every_filters_options_reach_the_filter_through_render():
    from parasat.plan import make_plan
    from parasat.render import render
    from parasat.scenes import builtin

    scene = builtin("checker-plane", (24, 18))
    base = render(scene, "ewa").image
    assert not np.array_equal(render(scene, "ewa", max_anisotropy=2.0).image, base)
    assert np.array_equal(render(scene, "ewa", max_anisotropy=8.0, alpha=2.0).image, base)  # the defaults
    assert not np.array_equal(render(scene, "exact", max_rows=4).image, render(scene, "exact").image)
    plan = make_plan(scene, "ewa", alpha=3.0)
    assert plan.filter_options == {"max_anisotropy": 8.0, "alpha": 3.0}
    assert "alpha=3.0" in str(plan)
    with pytest.raises(UnknownOptionError, match="k=0.5 applies only"):
        make_plan(scene, "exact", k=0.5)
    with pytest.raises(OptionValueError, match="subdivisions"):
        render(scene, "msat", subdivisions=(1, 300))
