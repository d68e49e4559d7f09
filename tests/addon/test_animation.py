"""Frames in Blender (pip bpy): the "Render Animation" operator and ``export_scene.py --frames``
on a scene whose camera moves, and the bpy-free frame-range / ``#`` path rules."""
import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

import bpy
from addon_helpers import textured_scene

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
EXPORT = os.path.join(REPO, "blender_scripts", "export_scene.py")
RES = (24, 18)


def test_frame_ranges_and_hash_paths():
    from addon import frames

    assert frames.parse_frame_range("1-250") == (1, 250, 1)
    assert frames.parse_frame_range("3-9:3") == (3, 9, 3)
    assert frames.parse_frame_range("7") == (7, 7, 1)
    assert frames.parse_frame_range("-2-2") == (-2, 2, 1)
    assert frames.frame_numbers(3, 9, 3) == [3, 6, 9] and frames.frame_numbers(1, 4, 2) == [1, 3]
    for bad in ("", "a-b", "5-1", "1-5:0", "1-5:-1"):
        with pytest.raises(ValueError):
            frames.parse_frame_range(bad)
    assert frames.frame_path("/o/frame_####.exr", 7) == "/o/frame_0007.exr"
    assert frames.frame_path("/o/f_##.exr", 123) == "/o/f_123.exr"
    assert frames.frame_path("/o/f_####.exr", -7) == "/o/f_-0007.exr"
    assert frames.frame_path("/o/a#_b###.exr", 5) == "/o/a#_b005.exr"  # the last run of # is the frame
    assert frames.frame_path("/o/shot.exr", 12) == "/o/shot0012.exr"


def moving_camera_scene(start=1, end=3, dx=0.2):
    """The textured plane with a camera moving dx metres along x per frame (linear keys)."""
    scene = bpy.context.scene
    plane = textured_scene(resolution=RES)
    cam = scene.camera
    prefs = bpy.context.preferences.edit
    old = prefs.keyframe_new_interpolation_type
    prefs.keyframe_new_interpolation_type = "LINEAR"
    try:
        x0 = cam.location.x
        scene.frame_set(start)
        cam.keyframe_insert("location", frame=start)
        cam.location.x = x0 + dx * (end - start)
        cam.keyframe_insert("location", frame=end)
    finally:
        prefs.keyframe_new_interpolation_type = old
    scene.frame_start, scene.frame_end = start, end
    scene.frame_set(start)
    return plane, x0


def core_frame(context, frame):
    """The core's render of what the add-on extracts at *frame*."""
    from addon import extract
    from parasat.render import render

    context.scene.frame_set(frame)
    s = context.scene.parasat
    ex = extract.build_scene(context, s)
    return render(ex.scene, s.method, subdivisions=(s.sub_i, s.sub_j), k=s.k).image, ex.scene


def read_exr(path):
    from parasat.imageio import read_image

    return read_image(path)


def test_render_animation_writes_every_frame_as_the_animation_says(clean, tmp_path):
    _, x0 = moving_camera_scene()
    scene = clean.scene
    scene.frame_set(2)
    scene.parasat.animation_path = str(tmp_path / "anim" / "frame_####.exr")  # the folder is created
    assert bpy.ops.parasat.render_animation() == {"FINISHED"}
    assert scene.frame_current == 2  # the user's frame is restored
    paths = [tmp_path / "anim" / f"frame_{f:04d}.exr" for f in (1, 2, 3)]
    assert all(p.is_file() for p in paths) and sorted(os.listdir(tmp_path / "anim")) == [p.name for p in paths]
    images = [read_exr(p) for p in paths]
    for f, img in zip((1, 2, 3), images):
        ref, core_scene = core_frame(clean, f)
        assert abs(core_scene.camera.matrix_world[0, 3] - (x0 + 0.2 * (f - 1))) < 1e-5
        np.testing.assert_allclose(img, ref, atol=1e-6, rtol=0)
    assert np.abs(images[0] - images[2]).max() > 0.05 and np.abs(images[0] - images[1]).max() > 0.01
    assert bpy.data.images[scene.parasat.last_image].size[:] == RES


def test_render_animation_refuses_bad_paths_and_writes_nothing(clean, tmp_path):
    moving_camera_scene()
    s = clean.scene.parasat
    for bad, message in ((str(tmp_path / "frame_####.png"), "must end in .exr"), ("", "set the animation"),
                         ("//rel/frame_####.exr", "not saved")):
        s.animation_path = bad
        with pytest.raises(RuntimeError, match=message):
            bpy.ops.parasat.render_animation()
    assert os.listdir(tmp_path) == []
    clean.scene.camera = None  # a frame that fails stops the animation with its message
    s.animation_path = str(tmp_path / "f_####.exr")
    with pytest.raises(RuntimeError, match="no camera"):
        bpy.ops.parasat.render_animation()
    assert os.listdir(tmp_path) == []


def run_script_in_pip_bpy(blend, script, args):
    """Run a blender_scripts/ script with pip bpy in a fresh process on *blend*."""
    code = textwrap.dedent(f"""
        import os, runpy, sys
        import bpy
        bpy.ops.wm.open_mainfile(filepath={str(blend)!r})
        sys.argv = [{script!r}, "--"] + {[str(a) for a in args]!r}
        code = 0
        try:
            runpy.run_path({script!r}, run_name="__main__")
        except SystemExit as exc:
            code = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
        sys.stdout.flush(); sys.stderr.flush()
        os._exit(code)  # pip bpy can hang in its destructors at a normal exit
    """)
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300, cwd=REPO)


def test_export_scene_frames_in_pip_bpy(clean, tmp_path):
    _, x0 = moving_camera_scene(start=1, end=5, dx=0.25)
    blend = tmp_path / "moving.blend"
    for image in bpy.data.images:
        image.pack()  # generated pixels are not saved otherwise
    bpy.ops.wm.save_as_mainfile(filepath=str(blend), copy=True)
    out = tmp_path / "scenes"
    out.mkdir()
    proc = run_script_in_pip_bpy(blend, EXPORT, ["--frames", "1-5:2", "--out", out / "frame_####.npz"])
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert sorted(os.listdir(out)) == ["frame_0001.npz", "frame_0003.npz", "frame_0005.npz"]
    lines = [line for line in proc.stdout.splitlines() if line.startswith("frame ")]
    assert len(lines) == 3 and lines[1].startswith("frame 3 (2/3):")
    from parasat.render import render
    from parasat.scene import load_scene

    images = []
    for f in (1, 3, 5):
        scene = load_scene(out / f"frame_{f:04d}.npz")
        assert abs(scene.camera.matrix_world[0, 3] - (x0 + 0.25 * (f - 1))) < 1e-5
        images.append(render(scene, "msat").image)
    assert np.abs(images[0] - images[2]).max() > 0.05
    proc = run_script_in_pip_bpy(blend, EXPORT, ["--frames", "5-1", "--out", out / "x_####.npz"])
    assert proc.returncode == 2 and "--frames" in proc.stderr


class _Event:
    def __init__(self, type, value="NOTHING"):
        self.type, self.value = type, value


def _fake_animation_operator():
    """Stand-in ``self`` for the animation operator's modal loop (operators cannot be
    instantiated outside an operator call, and pip bpy has no window for a real one)."""
    import types

    from addon.operators import PARASAT_OT_render_animation as Op

    class Fake:
        _timer = None

    fake = Fake()
    fake.reports = []
    fake.report = lambda kind, msg: fake.reports.append((set(kind), msg))
    for name in ("_start", "_prepare_frame", "_finish_frame", "_end", "_launch", "_status", "_cleanup"):
        setattr(fake, name, types.MethodType(getattr(Op, name), fake))
    return fake, Op


@pytest.mark.parametrize("press_esc", [False, True])
def test_render_animation_modal_loop_runs_all_frames_or_stops_on_esc(clean, tmp_path, press_esc):
    moving_camera_scene()
    clean.scene.parasat.animation_path = str(tmp_path / "m_####.exr")
    clean.scene.frame_set(3)
    fake, Op = _fake_animation_operator()
    assert fake._start(clean) and fake._launch(clean)
    if press_esc:  # while frame 1 renders: it stops between tiles (or is written, if already done)
        assert Op.modal(fake, clean, _Event("ESC", "PRESS")) == {"RUNNING_MODAL"}
    for _ in range(100000):
        result = Op.modal(fake, clean, _Event("TIMER"))
        if result != {"PASS_THROUGH"}:
            break
        fake._thread.join(timeout=0.01)
    written = sorted(os.listdir(tmp_path))
    assert clean.scene.frame_current == 3
    if press_esc:
        assert result == {"CANCELLED"} and len(written) <= 1
        assert any("cancelled" in msg for _, msg in fake.reports)
    else:
        assert result == {"FINISHED"} and written == ["m_0001.exr", "m_0002.exr", "m_0003.exr"]
        for f in (1, 2, 3):
            np.testing.assert_allclose(read_exr(tmp_path / f"m_{f:04d}.exr"), core_frame(clean, f)[0], atol=1e-6)
    assert not Op._running


def test_panel_shows_the_animation_path_range_and_button(clean):
    from addon_helpers import draw_panel_log

    moving_camera_scene(start=2, end=9)
    clean.scene.frame_step = 3
    log = draw_panel_log(clean)
    assert "animation_path" in [a[1][1] for a in log if a[0] == "prop"]
    assert ("operator", ("parasat.render_animation",), {"icon": "RENDER_ANIMATION",
                                                       "text": "Render Animation (3 frames)"}) in log
    assert "Frames 2-9 step 3 (scene)" in [a[2].get("text", "") for a in log if a[0] == "label"]
