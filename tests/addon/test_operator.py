"""The parasat.render operator end to end (pip bpy): result, ownership rule, errors, cancel."""
import numpy as np
import pytest

import bpy
from addon_helpers import image_pixels, make_camera, make_image, make_plane, emission_material, textured_scene

METHODS = ("point", "bilinear", "mipmap", "sat", "msat", "ewa", "exact")


def core_available(method):
    from parasat.plan import method_available

    return method_available(method)


def core_reference(context, tmp_path, method, **opts):
    """The core's render of the scene the add-on exports (saved and reloaded as .npz)."""
    from addon import extract
    from parasat.render import render
    from parasat.scene import load_scene, save_scene

    ex = extract.build_scene(context, context.scene.parasat)
    path = tmp_path / "scene.npz"
    save_scene(ex.scene, path)
    return render(load_scene(path), method, **opts).image


def snapshot_images():
    return {img.name: image_pixels(img).copy() for img in bpy.data.images}


@pytest.mark.parametrize("method", METHODS)
def test_operator_result_equals_core_render_of_exported_scene(clean, tmp_path, method):
    if not core_available(method):
        pytest.skip(f"core filter {method!r} is not in this checkout yet")
    textured_scene(resolution=(24, 18))
    settings = clean.scene.parasat
    settings.method = method
    assert bpy.ops.parasat.render() == {"FINISHED"}
    img = bpy.data.images[settings.last_image]
    assert img.name == "parasat_render" and img["parasat_owned"] is True and img.is_float
    assert tuple(img.size) == (24, 18)
    got = image_pixels(img)
    opts = {"subdivisions": (settings.sub_i, settings.sub_j), "k": settings.k} if method == "msat" else {}
    # the panel's accuracy knob and edge switch, as the operator passes them
    from addon.operators import render_options

    opts.update({k: v for k, v in render_options(settings).items() if k in ("tolerance", "edges")})
    ref = core_reference(clean, tmp_path, method, **opts)
    assert got.shape == ref.shape == (18, 24, 4)
    np.testing.assert_allclose(got, ref, atol=1e-6, rtol=0)
    covered = got[..., 3] > 0
    assert covered.any() and np.ptp(got[..., :3]) > 0.1  # a real textured picture, not a constant
    assert settings.last_plan and settings.last_time.endswith(" s")


def test_rerender_reuses_own_image_and_resizes(clean):
    textured_scene(resolution=(16, 12))
    s = clean.scene.parasat
    s.method = "point"
    bpy.ops.parasat.render()
    clean.scene.render.resolution_x = 20
    bpy.ops.parasat.render()
    names = [img.name for img in bpy.data.images if img.get("parasat_owned")]
    assert names == ["parasat_render"]
    assert tuple(bpy.data.images["parasat_render"].size) == (20, 12)


def test_user_image_with_the_name_is_never_overwritten(clean):
    textured_scene(resolution=(16, 12))
    clean.scene.parasat.method = "point"
    user = make_image("parasat_render", np.full((4, 4, 4), 0.25, dtype=np.float32), float_buffer=True)
    before = image_pixels(user).copy()
    bpy.ops.parasat.render()
    assert clean.scene.parasat.last_image == "parasat_render.001"
    assert tuple(user.size) == (4, 4) and "parasat_owned" not in user
    np.testing.assert_array_equal(image_pixels(user), before)
    bpy.ops.parasat.render()  # the second render reuses parasat's own .001
    assert sorted(img.name for img in bpy.data.images if img.name.startswith("parasat_render")) == \
        ["parasat_render", "parasat_render.001"]


def _assert_error_and_nothing_changed(context, match):
    images = snapshot_images()
    settings = context.scene.parasat
    plan_before = settings.last_plan
    with pytest.raises(RuntimeError, match=match):
        bpy.ops.parasat.render()
    after = snapshot_images()
    assert set(after) == set(images), "an image was created or removed"
    for name, px in images.items():
        np.testing.assert_array_equal(after[name], px)
    assert settings.last_plan == plan_before


def _render_once(context):
    context.scene.parasat.method = "point"
    assert bpy.ops.parasat.render() == {"FINISHED"}


def test_error_no_active_object(clean):
    textured_scene()
    _render_once(clean)
    clean.view_layer.objects.active = None
    _assert_error_and_nothing_changed(clean, "no active object")


def test_error_not_a_mesh(clean):
    textured_scene()
    _render_once(clean)
    clean.view_layer.objects.active = clean.scene.camera
    _assert_error_and_nothing_changed(clean, "'Camera' is a camera, not a mesh")


def test_error_no_camera(clean):
    textured_scene()
    _render_once(clean)
    clean.scene.camera = None
    _assert_error_and_nothing_changed(clean, "has no camera")


def test_error_no_uv_map(clean):
    plane = textured_scene()
    _render_once(clean)
    plane.data.uv_layers.remove(plane.data.uv_layers[0])
    _assert_error_and_nothing_changed(clean, "has no UV map")


def test_error_missing_image_file(clean, tmp_path):
    textured_scene()
    _render_once(clean)
    img = bpy.data.images["tex"]
    img.source = "FILE"
    img.filepath = str(tmp_path / "missing.png")
    images = {i.name for i in bpy.data.images}
    with pytest.raises(RuntimeError, match="missing.png' is missing"):
        bpy.ops.parasat.render()
    assert {i.name for i in bpy.data.images} == images


def test_error_resolution_guard(clean):
    textured_scene()
    _render_once(clean)
    s = clean.scene.parasat
    s.use_resolution_override = True
    s.resolution_x, s.resolution_y = 10000, 8000
    _assert_error_and_nothing_changed(clean, r"10000 x 8000 \(80\.0 Mpx\) exceeds parasat's memory limit")


def test_error_exr_directory_missing(clean, tmp_path):
    textured_scene()
    _render_once(clean)
    clean.scene.parasat.exr_path = str(tmp_path / "nowhere" / "out.exr")
    _assert_error_and_nothing_changed(clean, "does not exist")
    assert not (tmp_path / "nowhere").exists()


def test_core_scene_error_is_reported(clean):
    textured_scene()
    _render_once(clean)
    clean.scene.camera.data.clip_start = 10.0
    clean.scene.camera.data.clip_end = 1.0
    _assert_error_and_nothing_changed(clean, "scene cannot be rendered: camera clip_end")


def test_untextured_material_warns_and_renders_base_colour(clean, capsys):
    plane = make_plane()
    plane.data.materials.append(emission_material("flat", None, color=(0.2, 0.4, 0.6, 1.0)))
    make_camera()
    clean.scene.render.resolution_x, clean.scene.render.resolution_y = 16, 12
    clean.view_layer.objects.active = plane
    assert bpy.ops.parasat.render() == {"FINISHED"}
    px = image_pixels(bpy.data.images["parasat_render"])
    world = (px[..., :3] == 0).all(axis=2)
    assert (~world).sum() > 30  # about a third of the 16 x 12 frame shows the plane
    # every pixel is the base colour times its exact coverage over the black world
    cover = px[..., 0] / 0.2
    np.testing.assert_allclose(px[..., :3], cover[..., None] * np.array([0.2, 0.4, 0.6]), atol=1e-6)
    assert cover.max() <= 1 + 1e-6 and (np.abs(cover - 1) < 1e-6).sum() > 30


@pytest.mark.parametrize("writer", ["core", "blender"])
def test_exr_written_and_equal_to_image(clean, tmp_path, monkeypatch, writer):
    from addon import exr
    from parasat.imageio import read_image

    if writer == "blender":  # what happens inside a real Blender, whose Python has no OpenEXR package
        monkeypatch.setattr(exr, "openexr_available", lambda: False)

    textured_scene(resolution=(16, 12))
    s = clean.scene.parasat
    s.method = "point"
    s.exr_path = str(tmp_path / "out.exr")
    assert bpy.ops.parasat.render() == {"FINISHED"}
    back = read_image(str(tmp_path / "out.exr"), colorspace="linear")
    np.testing.assert_allclose(back[..., :4], image_pixels(bpy.data.images["parasat_render"]), atol=1e-6)
    assert [p.name for p in tmp_path.iterdir()] == ["out.exr"]  # no temporary file left
    assert sorted(i.name for i in bpy.data.images) == ["parasat_render", "tex"]  # writer's image removed


def test_cancelled_job_changes_nothing(clean):
    from addon import extract, operators

    textured_scene(resolution=(16, 12))
    _render_once(clean)
    before = snapshot_images()
    plan = clean.scene.parasat.last_plan
    ex = extract.build_scene(clean, clean.scene.parasat)
    job = operators.RenderJob(ex, {"method": "point", "jacobian": "analytic", "tile_size": 4}, "parasat_render", "")
    calls = []
    job._should_cancel = lambda: len(calls) >= 2
    job._progress = lambda f: calls.append(f)
    job.run()
    assert job.done and job.cancelled and job.result is None and calls == [pytest.approx(1 / 12),
                                                                             pytest.approx(2 / 12)]
    reports = []
    assert operators.finish(clean, job, lambda kind, msg: reports.append((kind, msg))) == {"CANCELLED"}
    assert reports and "cancelled" in reports[0][1]
    after = snapshot_images()
    assert set(after) == set(before)
    for name in before:
        np.testing.assert_array_equal(after[name], before[name])
    assert clean.scene.parasat.last_plan == plan


def test_job_progress_reaches_one(clean):
    from addon import extract, operators

    textured_scene(resolution=(16, 12))
    ex = extract.build_scene(clean, clean.scene.parasat)
    job = operators.RenderJob(ex, {"method": "point", "jacobian": "analytic", "tile_size": 8}, "x", "")
    seen = []
    job._progress = seen.append
    job.run()
    assert job.error is None and seen[-1] == pytest.approx(1.0) and len(seen) == 4


def test_registration():
    assert bpy.types.PARASAT_PT_render.bl_context == "render"
    assert bpy.types.PARASAT_OT_render.bl_label == "Render Active Mesh"
    assert "parasat" in bpy.types.Scene.bl_rna.properties


def test_setting_defaults_follow_the_core(clean):
    from parasat.filters import msat

    s = clean.scene.parasat
    assert (s.sub_i, s.sub_j) == tuple(msat.DEFAULT_SUBDIVISIONS)
    assert s.k == pytest.approx(msat.DEFAULT_K)
    assert s.method == "msat" and s.jacobian == "analytic" and s.image_name == "parasat_render"
    from parasat.filters import METHODS

    assert [item.identifier for item in s.bl_rna.properties["method"].enum_items] == list(METHODS)


def test_job_in_a_thread_cancels_between_tiles(clean):
    """What the interactive (modal) path does: the core render in a thread, Esc sets the flag."""
    import threading

    from addon import extract, operators

    textured_scene(resolution=(32, 32))
    ex = extract.build_scene(clean, clean.scene.parasat)
    job = operators.RenderJob(ex, {"method": "exact", "jacobian": "analytic", "tile_size": 4}, "x", "")
    first_tile = threading.Event()
    resume = threading.Event()
    progress = []

    def on_progress(fraction):
        progress.append(fraction)
        first_tile.set()
        resume.wait(timeout=60)

    job._progress = on_progress
    thread = threading.Thread(target=job.run, kwargs={"record_warnings": False})
    thread.start()
    assert first_tile.wait(timeout=60)
    job.cancel_requested = True  # Esc in the modal handler
    resume.set()
    thread.join(timeout=60)
    assert not thread.is_alive() and job.done and job.cancelled and job.result is None
    assert progress == [pytest.approx(1 / 64)]


class _Event:
    def __init__(self, type, value="NOTHING"):
        self.type, self.value = type, value


def _fake_modal_operator(context, job, thread):
    """Stand-in ``self`` for PARASAT_OT_render.modal (Blender operators cannot be instantiated
    outside an operator call, and pip bpy has no window to run a real modal loop)."""
    import types

    from addon import operators

    fake = types.SimpleNamespace(_job=job, _thread=thread, _timer=None, reports=[], statuses=[])
    fake.report = lambda kind, msg: fake.reports.append((set(kind), msg))
    fake._status = lambda ctx, text: fake.statuses.append(text)
    fake._cleanup = lambda ctx: fake.statuses.append("cleanup")
    fake._finish = lambda ctx, j: operators.finish(ctx, j, fake.report)
    return fake


def _drive_modal(context, fake, first_events=()):
    from addon.operators import PARASAT_OT_render

    for event in first_events:
        assert PARASAT_OT_render.modal(fake, context, event) == {"RUNNING_MODAL"}
    for _ in range(100000):
        result = PARASAT_OT_render.modal(fake, context, _Event("TIMER"))
        if result != {"PASS_THROUGH"}:
            return result
        fake._thread.join(timeout=0.01)
    raise AssertionError("modal loop did not finish")


@pytest.mark.parametrize("press_esc", [False, True])
def test_modal_loop_finishes_or_cancels(clean, press_esc):
    import threading

    from addon import extract, operators

    textured_scene(resolution=(32, 32))
    _render_once(clean)
    before = snapshot_images()
    ex = extract.build_scene(clean, clean.scene.parasat)
    gate = threading.Event()
    job = operators.RenderJob(ex, {"method": "exact", "jacobian": "analytic", "tile_size": 8}, "parasat_render", "")
    job._progress = lambda f: (setattr(job, "progress", f), gate.wait(timeout=60))
    thread = threading.Thread(target=job.run, kwargs={"record_warnings": False})
    thread.start()
    fake = _fake_modal_operator(clean, job, thread)
    if press_esc:  # while the first tile is held back
        assert operators.PARASAT_OT_render.modal(fake, clean, _Event("ESC", "PRESS")) == {"RUNNING_MODAL"}
        assert job.cancel_requested
    gate.set()
    result = _drive_modal(clean, fake)
    assert "cleanup" in fake.statuses
    if press_esc:
        assert result == {"CANCELLED"} and job.cancelled
        assert any("cancelled" in msg for _, msg in fake.reports)
        after = snapshot_images()
        for name in before:
            np.testing.assert_array_equal(after[name], before[name])
    else:
        assert result == {"FINISHED"} and not job.cancelled
        assert tuple(bpy.data.images["parasat_render"].size) == (32, 32)
        np.testing.assert_array_equal(image_pixels(bpy.data.images["parasat_render"]), job.result.image)


@pytest.mark.parametrize("jacobian", ["central", "quad"])
def test_jacobian_modes_reach_the_core(clean, tmp_path, jacobian):
    textured_scene(resolution=(24, 18))
    s = clean.scene.parasat
    s.method, s.jacobian = "msat", jacobian
    assert bpy.ops.parasat.render() == {"FINISHED"}
    ref = core_reference(clean, tmp_path, "msat", jacobian=jacobian, subdivisions=(s.sub_i, s.sub_j), k=s.k)
    np.testing.assert_allclose(image_pixels(bpy.data.images["parasat_render"]), ref, atol=1e-6, rtol=0)
    assert jacobian in s.last_plan or jacobian in s.last_plan.lower()


def test_demo_scene_script_builds_in_blender_4_and_renders(clean, tmp_path):
    import importlib.util
    import os

    from addon_helpers import REPO

    spec = importlib.util.spec_from_file_location(
        "make_demo_scene", os.path.join(REPO, "blender_scripts", "make_demo_scene.py"))
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    out = tmp_path / "demo.blend"
    module.main([str(out), "--res", "32", "18"])  # resets to factory settings: re-enable below
    assert out.is_file()
    import addon_utils

    addon_utils.enable("addon", default_set=False)
    bpy.ops.wm.open_mainfile(filepath=str(out))
    scene = bpy.context.scene
    assert bpy.context.view_layer.objects.active.name == "CheckerPlane"
    assert (scene.render.resolution_x, scene.render.resolution_y) == (32, 18)
    assert bpy.ops.parasat.render() == {"FINISHED"}
    px = image_pixels(bpy.data.images["parasat_render"])
    assert px[:3, :, 0].max() > 0.9 and px[:3, :, 0].min() < 0.1 and px[-3:, :, :3].max() == 0.0


def test_own_warnings_keeps_parasat_warnings_and_shows_the_others(addon_module):
    import warnings

    from addon.operators import own_warnings
    from parasat.texture import BadTexelWarning

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        warnings.warn("'Material.use_nodes' is expected to be removed in Blender 6.0", DeprecationWarning)
        warnings.warn("texture 't': replaced 1 NaN/Inf texel value(s) with 0.0", BadTexelWarning)
        warnings.warn("overflow encountered in multiply", RuntimeWarning)
        mine = list(caught)
    with warnings.catch_warnings(record=True) as shown:
        warnings.simplefilter("always")
        texts = own_warnings(mine)
    assert texts == ["texture 't': replaced 1 NaN/Inf texel value(s) with 0.0"]
    # the others are not lost: shown as Python shows a warning (the console), not reported
    assert [(w.category, str(w.message)) for w in shown] == [
        (DeprecationWarning, "'Material.use_nodes' is expected to be removed in Blender 6.0"),
        (RuntimeWarning, "overflow encountered in multiply")]


def test_render_reads_no_deprecated_property_and_reports_no_blender_warning(clean, capfd):
    """Blender 5.0 deprecates Material/World.use_nodes (node trees are always on): a render
    must not read it, and a warning of Blender's (here one raised during the extraction)
    is not reported to the user as a parasat warning."""
    import warnings

    from addon import extract

    textured_scene(resolution=(16, 12))
    world = bpy.data.worlds.new("w")
    world.use_nodes = True  # the set-up may warn under 5.0; the render below must not
    clean.scene.world = world
    original = extract.world_color_of

    def world_color_with_blender_warning(scene, warnings_out):
        warnings.warn("'World.foo' is expected to be removed in Blender 6.0", DeprecationWarning)
        return original(scene, warnings_out)

    capfd.readouterr()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        assert bpy.ops.parasat.render() == {"FINISHED"}
        extract.world_color_of = world_color_with_blender_warning
        try:
            assert bpy.ops.parasat.render() == {"FINISHED"}
        finally:
            extract.world_color_of = original
    out = capfd.readouterr()
    assert not [w for w in caught if "use_nodes" in str(w.message)], [str(w.message) for w in caught]
    assert "World.foo" not in out.out  # not reported (reports print to stdout in background mode)
    assert [str(w.message) for w in caught if "World.foo" in str(w.message)] == [
        "'World.foo' is expected to be removed in Blender 6.0"]  # shown once, as Python shows warnings
    assert "rendered 'Plane'" in out.out
