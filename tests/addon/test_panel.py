"""The panels (Properties and 3D-viewport sidebar), the "Last render" box, the plan Text and redraws (pip bpy)."""
import pytest

import bpy
from addon_helpers import draw_panel_log, emission_material, make_camera, make_plane, textured_scene


def draw(context, panel="PARASAT_PT_render"):
    return draw_panel_log(context, panel)


def labels(log):
    return [kw.get("text", "") for name, _, kw in log if name == "label"]


def warned_scene(context):
    """A plane whose material has no image (it warns 'no image texture'), point filter."""
    plane = make_plane()
    plane.data.materials.append(emission_material("flat", None, color=(0.2, 0.4, 0.6, 1.0)))
    make_camera()
    context.scene.render.resolution_x, context.scene.render.resolution_y = 24, 18
    context.view_layer.objects.active = plane
    context.scene.parasat.method = "point"


def test_wrap_width_and_lines():
    from addon.panel import wrap_lines, wrap_width

    assert wrap_width(300) == 37 == wrap_width(300, 0.0) and wrap_width(600, 2.0) == 37 and wrap_width(10) == 16
    text = ("material 'flat' has no image texture feeding its colour; rendering its base colour "
            "supercalifragilisticexpialidocious-and-then-some-more-characters-than-fit\nsecond line")
    lines = wrap_lines(text, 20)
    assert all(len(line) <= 20 for line in lines)
    assert "".join(lines).replace(" ", "") == text.replace("\n", "").replace(" ", "")  # nothing dropped
    assert lines[-1] == "second line"


def test_last_render_box_summary_warnings_and_plan_text(clean):
    from addon.panel import DEFAULT_REGION_WIDTH, wrap_width

    warned_scene(clean)
    assert bpy.ops.parasat.render() == {"FINISHED"}
    s = clean.scene.parasat
    warnings = s.last_warnings.splitlines()
    assert any("no image texture" in w for w in warnings), warnings
    summary = s.last_summary.splitlines()
    assert summary[0] == "parasat_render: 24 x 18 px" and summary[1].startswith("point filter, ")
    assert summary[1].endswith(" s") and "edge px" in summary[2] and "split px" in summary[2]
    # the full plan: in the Text datablock (parasat's own), the box has the button that opens it
    text = bpy.data.texts[s.last_plan_text]
    assert text.name == "parasat plan" and text["parasat_owned"] is True
    assert text.as_string().rstrip("\n") == s.last_plan.rstrip("\n")
    log = draw(clean)
    assert ("operator", ("parasat.show_plan",), {"icon": "TEXT"}) in log
    shown = labels(log)
    width = wrap_width(DEFAULT_REGION_WIDTH)
    start = shown.index("Last render")
    box = shown[start + 1:]
    assert box[:3] == summary and box[3] == f"{len(warnings)} warning" + ("s" if len(warnings) > 1 else "")
    assert all(len(line) <= width for line in box), (width, box)  # readable at the default width: nothing to cut
    # every warning in full, word-wrapped
    assert " ".join(box[4:]).split() == " ".join(warnings).split()
    assert not any(line.startswith("  ") for line in box)  # no plan line dumped into the panel


def test_plan_text_never_overwrites_a_users_text(clean):
    mine = bpy.data.texts.new("parasat plan")
    mine.write("my notes")
    textured_scene(resolution=(16, 12))
    clean.scene.parasat.method = "point"
    assert bpy.ops.parasat.render() == {"FINISHED"}
    assert mine.as_string() == "my notes" and "parasat_owned" not in mine
    assert clean.scene.parasat.last_plan_text == "parasat plan.001"
    assert bpy.data.texts["parasat plan.001"].as_string().startswith("Render plan for scene")
    bpy.ops.parasat.render()  # the next render reuses parasat's own text
    assert sorted(t.name for t in bpy.data.texts) == ["parasat plan", "parasat plan.001"]


def test_show_plan_operator(clean, capfd):
    assert not bpy.ops.parasat.show_plan.poll()  # nothing rendered yet
    textured_scene(resolution=(16, 12))
    clean.scene.parasat.method = "point"
    bpy.ops.parasat.render()
    capfd.readouterr()
    assert bpy.ops.parasat.show_plan() == {"FINISHED"}  # background: no window, it names the text
    assert "the full plan is the Text 'parasat plan'" in capfd.readouterr().out
    bpy.data.texts.remove(bpy.data.texts["parasat plan"])
    with pytest.raises(RuntimeError, match="plan text 'parasat plan' was deleted; render again"):
        bpy.ops.parasat.show_plan()


def test_failed_render_keeps_the_last_render_box(clean):
    textured_scene(resolution=(16, 12))
    clean.scene.parasat.method = "point"
    bpy.ops.parasat.render()
    s = clean.scene.parasat
    before = (s.last_summary, s.last_warnings, s.last_plan_text, bpy.data.texts["parasat plan"].as_string())
    clean.scene.camera = None
    with pytest.raises(RuntimeError, match="has no camera"):
        bpy.ops.parasat.render()
    assert (s.last_summary, s.last_warnings, s.last_plan_text, bpy.data.texts["parasat plan"].as_string()) == before


def test_sidebar_panel_draws_the_same_as_the_properties_panel(clean):
    assert bpy.types.PARASAT_PT_sidebar.bl_space_type == "VIEW_3D"
    assert bpy.types.PARASAT_PT_sidebar.bl_region_type == "UI"
    assert bpy.types.PARASAT_PT_sidebar.bl_category == "parasat"
    assert bpy.types.PARASAT_PT_render.bl_space_type == "PROPERTIES"  # kept
    textured_scene(resolution=(16, 12))
    bpy.ops.parasat.render()
    assert draw(clean, "PARASAT_PT_sidebar") == draw(clean, "PARASAT_PT_render")


def test_animation_button_shows_the_frame_count(clean):
    clean.scene.frame_start, clean.scene.frame_end, clean.scene.frame_step = 1, 250, 1
    ops = [kw.get("text") for name, args, kw in draw(clean) if name == "operator"
           and args == ("parasat.render_animation",)]
    assert ops == ["Render Animation (250 frames)"]
    clean.scene.frame_start = clean.scene.frame_end = 7
    ops = [kw.get("text") for name, args, kw in draw(clean) if name == "operator"
           and args == ("parasat.render_animation",)]
    assert ops == ["Render Animation (1 frame)"]


def test_redraw_all_tags_every_area_of_every_window():
    import types

    from addon.output import redraw_all

    tagged = []
    area = lambda n: types.SimpleNamespace(tag_redraw=lambda: tagged.append(n))  # noqa: E731
    windows = [types.SimpleNamespace(screen=types.SimpleNamespace(areas=[area("a"), area("b")])),
               types.SimpleNamespace(screen=None), types.SimpleNamespace(screen=types.SimpleNamespace(areas=[area("c")]))]
    redraw_all(types.SimpleNamespace(window_manager=types.SimpleNamespace(windows=windows)))
    assert tagged == ["a", "b", "c"]


def test_modal_cleanup_clears_running_and_redraws(clean, monkeypatch):
    """The modal operators' clean-up (end of a render started by a click) clears the
    one-at-a-time flag and then redraws every area, so the buttons' labels say so at once."""
    from addon import operators, output

    class FakeModal(operators._ModalJob):
        _running = True
        _timer = None

        def _status(self, context, text):
            pass

    calls = []
    monkeypatch.setattr(output, "redraw_all", lambda context: calls.append(FakeModal._running))
    FakeModal()._cleanup(clean)
    assert calls == [False]


@pytest.mark.parametrize("running", ["PARASAT_OT_render", "PARASAT_OT_render_animation"])
def test_buttons_stay_usable_while_a_render_runs_and_refuse_a_second(clean, capfd, monkeypatch, running):
    """Never greyed out (a button disabled under the pointer ignores clicks after the render
    until the pointer leaves it): the label says a render runs, a click is refused with a
    warning and changes nothing."""
    from addon import operators

    textured_scene(resolution=(16, 12))
    monkeypatch.setattr(getattr(operators, running), "_running", True)
    assert bpy.ops.parasat.render.poll() and bpy.ops.parasat.render_animation.poll()
    texts = {args[0]: kw["text"] for name, args, kw in draw(clean) if name == "operator" and "text" in kw}
    busy = "Rendering ... (Esc cancels)"
    which = "parasat.render" if running == "PARASAT_OT_render" else "parasat.render_animation"
    assert texts[which] == busy and list(texts.values()).count(busy) == 1
    capfd.readouterr()
    assert bpy.ops.parasat.render() == {"CANCELLED"}
    assert bpy.ops.parasat.render_animation() == {"CANCELLED"}
    out = capfd.readouterr().out
    assert out.count("a render is already running; wait for it or press Esc to cancel it") == 2
    assert "parasat_render" not in bpy.data.images and not clean.scene.parasat.last_plan
