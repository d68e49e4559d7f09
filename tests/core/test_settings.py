"""Every render setting is declared once (parasat.settings): the record, the validation
and its messages, defaults that behave as values, the filter options derived from the
filters' own declarations, the command lines built from it, and docs/settings.md."""
import argparse
import dataclasses
import os
import sys

import numpy as np
import pytest

from parasat.filters import METHODS, UnknownOptionError, option_specs
from parasat.plan import DEFAULT_TOLERANCE, make_plan
from parasat.render import render
from parasat.scenes import builtin
from parasat.settings import (BY_NAME, ENTRY_POINTS, SETTINGS, RenderSettings, SettingValueError,
                              UnknownSettingError, add_arguments, given_settings, settings_document, settings_for,
                              validate_settings)

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def test_the_committed_docs_table_is_the_declarations():
    with open(os.path.join(REPO, "docs", "settings.md"), encoding="utf-8") as fh:
        committed = fh.read()
    assert committed == settings_document(), "docs/settings.md is stale: write parasat.settings.settings_document()"
    for s in SETTINGS:
        assert f"| `{s.name}` | `{s.flag}` |" in committed


def test_the_record_is_frozen_typed_and_has_one_field_per_setting():
    record = validate_settings()
    assert [f.name for f in dataclasses.fields(RenderSettings)] == [s.name for s in SETTINGS]
    assert record == RenderSettings() and record.as_dict() == {s.name: s.default for s in SETTINGS}
    with pytest.raises(dataclasses.FrozenInstanceError):
        record.tolerance = 0.1
    assert record.tolerance == DEFAULT_TOLERANCE == 0.06 and record.changed() == {}
    got = validate_settings({"method": "msat", "subdivisions": [np.int64(4), 2.0]}, k=np.float32(0.25), edges=np.bool_(0))
    assert got.subdivisions == (4, 2) and type(got.subdivisions[0]) is int and got.k == 0.25 and got.edges is False
    assert got.changed() == {"subdivisions": (4, 2), "k": 0.25, "edges": False}


def test_filter_settings_are_the_filters_own_options():
    for method in METHODS:
        for opt in option_specs(method):
            derived = [s for s in SETTINGS if s.filter_name == opt.name and method in s.methods]
            assert len(derived) == 1, (method, opt.name)
            d = derived[0].option
            assert (d.default, d.kind, d.low, d.high, d.low_open, d.help) == (
                opt.default, opt.kind, opt.low, opt.high, opt.low_open, opt.help)
    # msat's own staircase bound is a setting apart from the renderer's knob
    assert BY_NAME["staircase_tolerance"].filter_name == "tolerance" and BY_NAME["staircase_tolerance"].methods == (
        "msat",)
    assert BY_NAME["tolerance"].filter_name == "" and BY_NAME["tolerance"].methods == ()
    ewa = validate_settings(method="ewa", alpha=3)
    assert ewa.filter_options() == {"max_anisotropy": 8.0, "alpha": 3.0}
    assert validate_settings(staircase_tolerance=0.1).filter_options() == {"subdivisions": (16, 8), "k": 0.5,
                                                                           "tolerance": 0.1}


@pytest.mark.parametrize("given, needle", [
    ({"tolerance": 3.0}, r"tolerance must be None or a finite number in [1e-06, 1] (the accuracy knob"),
    ({"tolerance": "0.1"}, "tolerance must be None or a finite number in [1e-06, 1]"),
    ({"tile_size": 0}, "tile_size must be an integer in [1, 65536] (tile side in pixels), got 0"),
    ({"tile_size": 16.5}, "got 16.5"),
    ({"central_step": 0.0}, "central_step must be a finite number > 0"),
    ({"central_step": float("nan")}, "got nan"),
    ({"edges": 1}, "edges must be True or False"),
    ({"jacobian": "forward"}, "jacobian must be one of 'analytic', 'central', 'quad'"),
    ({"magnification": "nearest"}, "magnification must be one of None, 'filter', 'bilinear'"),
    ({"method": "fancy"}, "method must be one of 'point', 'bilinear'"),
    ({"max_pixels": 0}, "max_pixels must be None or an integer in [1, 4611686018427387904]"),
    ({"subdivisions": (0, 4)}, "msat: subdivisions must be two integers in [1, 256]"),
    ({"staircase_tolerance": 0.0}, "msat: staircase_tolerance must be None or a finite number in [1e-06, 1]"),
    ({"method": "ewa", "alpha": 0.0}, "ewa: alpha must be a finite number > 0"),
])
def test_a_bad_value_names_the_setting_what_it_accepts_and_the_value(given, needle):
    with pytest.raises(SettingValueError) as info:
        validate_settings(given)
    assert needle in str(info.value) and isinstance(info.value, ValueError)
    bad = next(k for k in given if k != "method" or len(given) == 1)
    assert info.value.setting == bad and repr(given[bad])[:4] in str(info.value)


def test_unknown_names_and_other_filters_options_are_refused():
    with pytest.raises(UnknownSettingError, match="unknown render setting.*'tolerence'.*the settings are method"):
        validate_settings(tolerence=0.1)
    with pytest.raises(UnknownOptionError, match=r"k=0.5 applies only to filter method\(s\) msat, not 'exact' "
                                                 r"\(exact takes max_rows\)") as info:
        validate_settings(method="exact", k=0.5)
    assert info.value.setting == "k"
    assert validate_settings(method="exact", k=None, subdivisions=None).k == 0.5  # None: not given


def _used(method):
    return [s for s in SETTINGS if not s.methods or method in s.methods]


@pytest.mark.parametrize("method", METHODS)
def test_giving_every_default_explicitly_plans_exactly_as_giving_none(method):
    scene = builtin("wood-cylinder", (24, 18))
    bare = make_plan(scene, method)
    for s in _used(method):
        if s.name == "method":
            continue
        explicit = make_plan(scene, method, **{s.name: s.default})
        assert explicit.to_dict() == bare.to_dict(), s.name
        assert explicit.settings == bare.settings and explicit.filter_options == bare.filter_options, s.name
    everything = make_plan(scene, method, **{s.name: s.default for s in _used(method) if s.name != "method"})
    assert everything.to_dict() == bare.to_dict() and str(everything) == str(bare)


def test_giving_the_defaults_explicitly_renders_the_same_image():
    scene = builtin("checker-plane", (32, 24))
    for method in ("msat", "exact"):
        defaults = {s.name: s.default for s in _used(method) if s.name != "method"}
        assert np.array_equal(render(scene, method, processes=1).image,
                              render(scene, method, processes=1, **defaults).image), method


def test_the_knob_no_longer_sets_msats_staircase_bound():
    scene = builtin("checker-plane", (32, 24))
    knob = make_plan(scene, "msat", tolerance=0.02)
    assert knob.filter_options["tolerance"] is None and knob.coverage["tolerance"] == 0.02
    both = make_plan(scene, "msat", tolerance=0.02, staircase_tolerance=0.02)
    assert both.filter_options["tolerance"] == 0.02
    assert "staircase_tolerance=0.02" in str(both) and "staircase_tolerance=None" in str(knob)


def test_the_plan_lists_the_settings_of_its_filter():
    text = str(make_plan(builtin("checker-plane", (32, 24)), "ewa", alpha=3.0))
    line = next(x for x in text.splitlines() if x.startswith("  settings "))
    assert "alpha=3.0" in line and "max_anisotropy=8.0" in line and "tolerance=0.06" in line
    assert "subdivisions" not in line and "max_rows" not in line


def test_command_line_flags_come_from_the_declaration():
    parser = argparse.ArgumentParser(add_help=False)
    add_arguments(parser, "cli")
    assert given_settings(parser.parse_args([]), "cli") == {}
    args = parser.parse_args(["--filter", "ewa", "--tolerance", "none", "--no-split", "--tile", "32", "--sub", "4", "2",
                              "--ewa-alpha", "3", "--max-pixels", "100", "--staircase-tolerance", "0.1"])
    assert given_settings(args, "cli") == {"method": "ewa", "tolerance": None, "split": False, "tile_size": 32,
                                           "subdivisions": (4, 2), "alpha": 3.0, "max_pixels": 100,
                                           "staircase_tolerance": 0.1}
    flags = {a.option_strings[0] for a in parser._actions if a.option_strings}
    assert flags == {s.flag for s in settings_for("cli")}


def test_every_entry_point_offers_every_setting_or_says_why_not():
    for s in SETTINGS:
        for entry, why in s.not_in:
            assert entry in ENTRY_POINTS and len(why) > 20, (s.name, entry)
    assert {s.name for s in SETTINGS if not s.offered_by("cli")} == {"max_footprint"}
    assert {s.name for s in settings_for("cli")} == {s.name for s in settings_for("batch")}
    assert {s.name for s in SETTINGS} - {s.name for s in settings_for("addon")} == {"max_footprint", "max_pixels"}
    with pytest.raises(ValueError, match="unknown entry point"):
        settings_for("gui")


def _render_script_parser_flags():
    sys.path.insert(0, os.path.join(REPO, "blender_scripts"))
    import render as render_script

    args = render_script.parse_args(["--out", "o.exr"])
    assert render_script.requested_settings(args) == {}  # nothing given: the scene's settings stay
    return {a.option_strings[0] for a in render_script.build_parser()._actions if a.option_strings}


def test_parasat_render_render_batch_and_render_py_offer_the_same_settings():
    from parasat.cli import build_parser

    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    own = {"render": {"--scene", "--out", "--png", "--plan", "--processes"},
           "render-batch": {"--out-dir", "--workers", "--scheduler", "--connect-timeout", "--gather", "--overwrite",
                            "--retries"}}
    shared = {"--res", "--occluders", "--texture", "--colorspace", "--half", "--max-texture-pixels", "--quiet",
              "-h"}
    for command, entry in (("render", "cli"), ("render-batch", "batch")):
        flags = {a.option_strings[0] for a in sub.choices[command]._actions if a.option_strings}
        assert flags - own[command] - shared == {s.flag for s in settings_for(entry)}, command
    script = _render_script_parser_flags()
    script_own = {"-h", "--out", "--object", "--res", "--frame", "--frames", "--occluders"}
    assert script - script_own == {s.flag for s in settings_for("render_script")}
