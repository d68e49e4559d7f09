"""Issue 27, causes I, J, K and Q: the headless scripts' frame ranges and output names.

I: frames outside Blender's limits were not checked: ``render.py --frames=-5--1`` wrote
frame 0 (not asked for); ``export_scene.py --frames 1048573-1048576`` exited 0 with
frames 1048575/6 silently holding frame 1048574 (Blender clamps). J: ``render.py
--frames 1-1000000000`` built the whole frame list first (a MemoryError, ~36 GB).
K: ``export_scene.py --frames 1-2 --out s/scene.exr`` wrote .npz archives named .exr.
Q: ``render.py --frames 1-3 --out f/frame_####.EXR`` exited 0 with files that were not
OpenEXR. Now ranges are checked against Blender's own frame limits before anything is
written (exit 2, one line) and kept as ``range`` objects, export refuses anything but
``.npz``, and render.py checks that every file it wrote is in the format its extension
names, whatever the case. Runs the real ``blender`` binary (3.4 on CI).
"""
import os
import subprocess
import sys

import pytest

sys.path.insert(0, os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "headless"))
from headless_helpers import BLENDER, SCRIPTS, run_blender, script  # noqa: E402

sys.path.insert(0, SCRIPTS)
import _common  # noqa: E402
import render as render_script  # noqa: E402

from parasat.imageio import read_image  # noqa: E402


@pytest.fixture(scope="module")
def blend(tmp_path_factory):
    path = tmp_path_factory.mktemp("h27") / "demo.blend"
    proc = run_blender("-P", script("make_demo_scene.py"), "--", path, "--res", 16, 9)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    return path


def assert_refused(proc, *needles):
    """Exit 2, one ``error:`` line naming *needles*, no traceback."""
    assert proc.returncode == 2, proc.stdout + proc.stderr
    assert "Traceback" not in proc.stderr and "MemoryError" not in proc.stderr
    errors = [ln for ln in proc.stderr.splitlines() if "error:" in ln]
    assert len(errors) == 1, proc.stderr
    for needle in needles:
        assert needle in errors[0], proc.stderr


@pytest.mark.parametrize("frames, shown", [
    ("=-5--1", "--frames -5--1: frames must be within 0..1048574"),           # cause I: frame 0 was written
    (" 1048573-1048576", "--frames 1048573-1048576: frames must be within 0..1048574"),
    (" 1-1000000000", "--frames 1-1000000000: frames must be within 0..1048574"),  # cause J: a MemoryError
])
def test_render_frames_outside_blenders_limits_are_refused(blend, tmp_path, frames, shown):
    args = [f"--frames{frames}"] if frames.startswith("=") else ["--frames", frames.strip()]
    proc = run_blender("-P", script("render.py"), "--", *args, "--out", tmp_path / "frame_####.exr", blend=blend)
    assert_refused(proc, shown, "Blender's frame limits")
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("args, shown", [
    (["--frames", "1048573-1048576"], "--frames 1048573-1048576: frames must be within -1048574..1048574"),
    (["--frames=-1048580--1048570"], "frames must be within -1048574..1048574"),
    (["--frame", "2000000"], "--frame 2000000: must be within -1048574..1048574"),
])
def test_export_frames_outside_blenders_limits_are_refused(blend, tmp_path, args, shown):
    proc = run_blender("-P", script("export_scene.py"), "--", *args, "--out", tmp_path / "s_####.npz", blend=blend)
    assert_refused(proc, shown)
    assert list(tmp_path.iterdir()) == []


def test_negative_frames_export_where_blender_has_them(blend, tmp_path):
    """frame_set reaches negative frames: export writes them, with Blender's own -0002 names."""
    proc = run_blender("-P", script("export_scene.py"), "--", "--frames=-2-0", "--out", tmp_path / "s_####.npz",
                       blend=blend)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s_-0001.npz", "s_-0002.npz", "s_0000.npz"]


def test_the_frames_are_a_range_never_a_list():
    """In plain Python (Blender's 3.4 limits as fallback): a range, however long."""
    parser = render_script.argparse.ArgumentParser()
    frames = _common.parse_frames_option(parser, "0-1048574:1", "frame_start")
    assert isinstance(frames, range) and len(frames) == 1048575 and frames[-1] == 1048574
    frames = _common.parse_frames_option(parser, "3-11:4", "frame_start")
    assert isinstance(frames, range) and list(frames) == [3, 7, 11]
    with pytest.raises(SystemExit) as exit_info:
        _common.parse_frames_option(parser, "1-1000000000", "frame_start")
    assert exit_info.value.code == 2


def test_the_fallback_frame_limits_are_blenders(blend):
    """BLENDER_FRAME_LIMITS (used without bpy) match what this Blender reads from its RNA."""
    if BLENDER is None:
        pytest.skip("no blender binary")
    code = (f"import sys; sys.path.insert(0, {SCRIPTS!r}); import _common; "
            "print('LIMITS', _common.blender_frame_limits('frame_current'), _common.blender_frame_limits('frame_start'))")
    proc = subprocess.run([BLENDER, "-b", "--factory-startup", "--python-expr", code], capture_output=True, text=True,
                          timeout=300)
    line = [ln for ln in proc.stdout.splitlines() if ln.startswith("LIMITS")][0]
    fallback = _common.BLENDER_FRAME_LIMITS
    assert line == f"LIMITS {fallback['frame_current']} {fallback['frame_start']}"


@pytest.mark.parametrize("args", [["--frames", "1-2", "--out", "s/scene.exr"], ["--out", "scene.exr"],
                                  ["--out", "scene"]])
def test_export_refuses_an_extension_other_than_npz(blend, tmp_path, args):
    out = [str(tmp_path / a) if a.startswith(("s/", "scene")) else a for a in args]
    (tmp_path / "s").mkdir()
    proc = run_blender("-P", script("export_scene.py"), "--", *out, blend=blend)
    assert_refused(proc, "--out must end in .npz")
    assert list((tmp_path / "s").iterdir()) == [] and sorted(p.name for p in tmp_path.iterdir()) == ["s"]


def test_an_upper_case_npz_is_a_scene_archive(blend, tmp_path):
    proc = run_blender("-P", script("export_scene.py"), "--", "--out", tmp_path / "scene.NPZ", blend=blend)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    from parasat.scene import load_scene

    assert load_scene(tmp_path / "scene.NPZ").camera.resolution_x == 16


def test_upper_case_exr_frames_are_openexr(blend, tmp_path):
    out = tmp_path / "f"
    out.mkdir()
    proc = run_blender("-P", script("render.py"), "--", "--frames", "1-3", "--out", out / "frame_####.EXR",
                       blend=blend)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    names = sorted(p.name for p in out.iterdir())
    assert names == ["frame_0001.EXR", "frame_0002.EXR", "frame_0003.EXR"]
    for name in names:
        assert (out / name).read_bytes()[:4] == b"v/1\x01"
        assert read_image(out / name).shape == (9, 16, 4)


def test_single_upper_case_exr_or_png_is_that_format(blend, tmp_path):
    for name, magic in (("one.EXR", b"v/1\x01"), ("one.PNG", b"\x89PNG")):
        proc = run_blender("-P", script("render.py"), "--", "--out", tmp_path / name, blend=blend)
        assert proc.returncode == 0, proc.stdout + proc.stderr
        assert (tmp_path / name).read_bytes()[:len(magic)] == magic


def test_file_in_the_wrong_format_is_an_error(tmp_path):
    """The check render.py runs on what it wrote: a PNG named .EXR is refused."""
    fake = tmp_path / "frame_0001.EXR"
    fake.write_bytes(b"\x89PNG\r\n\x1a\n" + b"\0" * 16)
    with pytest.raises(_common.ScriptError, match=r"is not an OpenEXR file \(it starts with b'\\x89PNG'\)"):
        render_script.check_written(str(fake), "EXR")
    with pytest.raises(_common.ScriptError, match="was not written"):
        render_script.check_written(str(tmp_path / "missing.exr"), "EXR")
    render_script.check_written(str(fake), "PNG")
