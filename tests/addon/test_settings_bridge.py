"""The add-on's render settings come from the core's declaration (addon/settings_bridge.py):
generated properties, reading them back (no float32 guess), the operator and the panel
using them, and the same set of settings as parasat render, render-batch and render.py."""
import math

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

from addon_helpers import draw_panel_log, image_pixels, textured_scene  # noqa: E402


def test_every_offered_setting_is_a_property_with_the_declared_default_range_and_help(addon_module):
    from addon.settings_bridge import addon_settings, property_names
    from parasat.settings import SETTINGS

    rna = bpy.types.Scene.bl_rna.properties["parasat"].fixed_type.properties
    for s in addon_settings():
        names = property_names(s.name)
        value = rna[names[-1]]
        assert s.help_text().startswith(value.description[:40]), s.name
        if s.kind in ("int", "float", "optional_float", "int_pair"):
            assert math.isclose(value.hard_min, s.option.low, rel_tol=1e-6) or not math.isfinite(s.option.low)
            if math.isfinite(s.option.high):
                assert math.isclose(value.hard_max, s.option.high, rel_tol=1e-6), s.name
        if s.kind.startswith("optional_"):
            assert rna[names[0]].default == (s.default is not None), s.name
        if s.kind == "choice":
            keys = [i.identifier for i in value.enum_items]
            assert keys == ["AUTO" if c is None else c for c in s.option.choices], s.name
    # every setting is offered, or left out with its reason in the declaration
    offered = {s.name for s in addon_settings()}
    assert all(dict(s.not_in).get("addon") for s in SETTINGS if s.name not in offered)


def test_the_defaults_read_back_as_the_core_defaults_exactly(clean):
    from addon.settings_bridge import float32_value, read_settings
    from parasat.plan import make_plan
    from parasat.settings import validate_settings

    props = clean.scene.parasat
    got = read_settings(props)
    assert got["tolerance"] == 0.06 and got["staircase_tolerance"] is None and got["magnification"] is None
    assert validate_settings(got) == validate_settings()  # the defaults, exactly: no float32 residue
    assert float32_value(np.float32(0.02)) == 0.02 and float32_value(np.float32(1e-6)) == 1e-6
    textured_scene(resolution=(16, 12))
    from addon import extract

    scene = extract.build_scene(clean, props).scene
    assert make_plan(scene, **got).to_dict() == make_plan(scene).to_dict()


def test_switches_choices_and_other_filters_options(clean):
    from addon.settings_bridge import read_settings, store_settings

    props = clean.scene.parasat
    props.use_tolerance = False
    props.tolerance = 0.02
    props.magnification = "bilinear"
    props.split = False
    got = read_settings(props)
    assert got["tolerance"] is None and got["magnification"] == "bilinear" and got["split"] is False
    props.use_tolerance = True
    assert read_settings(props)["tolerance"] == 0.02  # what was typed, not its float32 neighbour
    props.method = "ewa"
    got = read_settings(props)
    assert {"alpha", "max_anisotropy"} <= set(got) and not {"k", "subdivisions", "max_rows"} & set(got)
    store_settings(props, {"method": "msat", "staircase_tolerance": 0.05, "subdivisions": (32, 2)})
    assert (props.use_staircase_tolerance, props.sub_i, props.sub_j) == (True, 32, 2)
    assert read_settings(props)["staircase_tolerance"] == 0.05
    with pytest.raises((ValueError, TypeError)):
        store_settings(props, {"max_rows": 2 ** 40})  # beyond what the property holds: refused, not clamped


def test_the_operator_renders_with_the_panels_settings(clean, tmp_path):
    from test_operator import core_reference

    textured_scene(resolution=(24, 18))
    props = clean.scene.parasat
    props.split = False
    props.use_staircase_tolerance = True
    props.staircase_tolerance = 0.03
    props.sub_i = 32
    props.tile_size = 8
    assert bpy.ops.parasat.render() == {"FINISHED"}
    got = image_pixels(bpy.data.images[props.last_image])
    ref = core_reference(clean, tmp_path, "msat", split=False, staircase_tolerance=0.03, subdivisions=(32, 8),
                         tile_size=8)
    np.testing.assert_allclose(got, ref, atol=1e-6, rtol=0)
    assert "staircase_tolerance=0.03" in props.last_plan and "split=False" in props.last_plan


def test_a_setting_out_of_range_is_an_error_and_changes_nothing(clean):
    textured_scene(resolution=(16, 12))
    props = clean.scene.parasat
    props.jacobian = "central"
    props.central_step = 0.0  # the property's minimum; the core wants > 0
    with pytest.raises(RuntimeError, match=r"central_step must be a finite number > 0.*got 0.0"):
        bpy.ops.parasat.render()
    assert "parasat_render" not in bpy.data.images and props.last_plan == ""


def test_the_panel_draws_every_setting_whatever_the_filter(clean):
    """Every offered setting is drawn for every filter (another filter's options greyed out),
    so the panel's layout, and the render buttons' place, does not change with the filter."""
    from addon.settings_bridge import addon_settings, property_names

    props = clean.scene.parasat
    logs = []
    for method in ("msat", "ewa", "exact", "point"):
        props.method = method
        log = draw_panel_log(clean)
        drawn = {args[1] for name, args, kw in log if name == "prop" and len(args) > 1}
        assert {n for s in addon_settings() for n in property_names(s.name)} <= drawn, method
        logs.append([(name, args) for name, args, kw in log if name in ("prop", "operator")])
    assert all(log == logs[0] for log in logs)
