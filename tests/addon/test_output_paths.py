"""Output paths with one rule everywhere: ``//`` (the .blend's folder) refused in an unsaved file
with one message (panel EXR, Render Animation, render.py --out), and render.py --frames creating
missing folders as the panel's Render Animation does (pip bpy)."""
import os
import subprocess
import sys
import textwrap

import pytest

import bpy
from addon_helpers import textured_scene
from test_animation import moving_camera_scene, run_script_in_pip_bpy

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
RENDER = os.path.join(REPO, "blender_scripts", "render.py")
UNSAVED = "is relative to the .blend file (//), which is not saved yet: save the file or give an absolute path"


def test_output_path_rule(tmp_path):
    from addon.frames import OutputPathError, output_path

    blend = str(tmp_path / "shots" / "a.blend")
    assert output_path("//out/x.exr", blend) == str(tmp_path / "shots" / "out" / "x.exr")
    assert output_path("//../x.exr", blend) == str(tmp_path / "x.exr")
    assert output_path(str(tmp_path / "y.exr"), "") == str(tmp_path / "y.exr")
    assert output_path(" rel/z.exr ", "") == os.path.abspath("rel/z.exr")
    with pytest.raises(OutputPathError, match=r"EXR path '//x.exr' " + UNSAVED.replace("(", r"\(").replace(")", r"\)")):
        output_path("//x.exr", "", "EXR path")
    with pytest.raises(OutputPathError, match="--out is empty"):
        output_path("  ", blend, "--out")


def test_panel_refuses_double_slash_in_an_unsaved_file_with_one_message(clean, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # where Blender would have written a '//' path of an unsaved file
    moving_camera_scene()
    s = clean.scene.parasat
    s.method = "point"
    s.exr_path = "//still.exr"
    with pytest.raises(RuntimeError, match=r"EXR path '//still.exr' is relative to the \.blend file \(//\)"):
        bpy.ops.parasat.render()
    s.exr_path = ""
    s.animation_path = "//anim/f_####.exr"
    with pytest.raises(RuntimeError, match=r"animation path '//anim/f_####.exr' is relative to the \.blend file"):
        bpy.ops.parasat.render_animation()
    assert os.listdir(tmp_path) == [] and "parasat_render" not in bpy.data.images


def test_panel_double_slash_is_the_blend_folder_once_saved(clean, tmp_path):
    moving_camera_scene()
    for image in bpy.data.images:
        image.pack()
    blend = tmp_path / "shot" / "scene.blend"
    blend.parent.mkdir()
    bpy.ops.wm.save_as_mainfile(filepath=str(blend))
    s = bpy.context.scene.parasat
    s.method = "point"
    s.exr_path = "//still.exr"
    assert bpy.ops.parasat.render() == {"FINISHED"}
    assert (tmp_path / "shot" / "still.exr").is_file()


def test_render_py_frames_create_missing_folders_like_the_panel(clean, tmp_path):
    moving_camera_scene(start=1, end=3)
    for image in bpy.data.images:
        image.pack()
    blend = tmp_path / "moving.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(blend), copy=True)
    out = tmp_path / "new" / "deeper" / "frame_####.exr"
    proc = run_script_in_pip_bpy(blend, RENDER, ["--frames", "1-3", "--filter", "point", "--out", out])
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert sorted(os.listdir(tmp_path / "new" / "deeper")) == ["frame_0001.exr", "frame_0002.exr", "frame_0003.exr"]
    # '//' is the .blend's folder for render.py too
    proc = run_script_in_pip_bpy(blend, RENDER, ["--frames", "2-2", "--filter", "point", "--out",
                                                 "//rel/f_####.exr"])
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert os.listdir(tmp_path / "rel") == ["f_0002.exr"]


def test_render_py_refuses_double_slash_in_an_unsaved_file(tmp_path):
    code = textwrap.dedent(f"""
        import os, runpy, sys
        import bpy
        bpy.ops.wm.read_factory_settings()
        sys.argv = [{RENDER!r}, "--", "--out", "//x.exr"]
        code = 0
        try:
            runpy.run_path({RENDER!r}, run_name="__main__")
        except SystemExit as exc:
            code = exc.code if isinstance(exc.code, int) else 1
        sys.stdout.flush(); sys.stderr.flush()
        os._exit(code)
    """)
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300, cwd=str(tmp_path))
    assert proc.returncode == 1, proc.stdout + proc.stderr
    assert f"render.py: error: --out '//x.exr' {UNSAVED}" in proc.stderr
    assert os.listdir(tmp_path) == []
