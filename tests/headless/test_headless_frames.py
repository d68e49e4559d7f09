"""Frame ranges in the real Blender binary (3.4 on CI): ``export_scene.py --frames`` and
``render.py --frames`` on a .blend whose camera moves (linear keys), checked against the
animation and against the core's render of the exported frames."""
import os

import numpy as np
import pytest

from headless_helpers import REPO, run_blender, script

DX = 0.3  # camera metres along x per frame


@pytest.fixture(scope="module")
def moving_blend(tmp_path_factory, blender_version):
    """The demo scene (32 x 18) with the camera keyed at frames 1 and 4, DX m apart per frame."""
    tmp = tmp_path_factory.mktemp("moving")
    blend = tmp / "moving.blend"
    make = tmp / "make.py"
    make.write_text(
        "import sys, bpy\n"
        f"sys.path.insert(0, {os.path.join(REPO, 'blender_scripts')!r})\n"
        "import make_demo_scene\n"
        "scene, plane, camera = make_demo_scene.build_demo_scene((32, 18))\n"
        "bpy.context.preferences.edit.keyframe_new_interpolation_type = 'LINEAR'\n"
        "x0 = camera.location.x\n"
        "camera.keyframe_insert('location', frame=1)\n"
        f"camera.location.x = x0 + {3 * DX}\n"
        "camera.keyframe_insert('location', frame=4)\n"
        "for fc in camera.animation_data.action.fcurves:\n"
        "    for key in fc.keyframe_points: key.interpolation = 'LINEAR'\n"
        "scene.frame_start, scene.frame_end = 1, 4\n"
        "scene.frame_set(1)\n"
        "for image in bpy.data.images:\n"
        "    if image.source == 'GENERATED': image.pack()\n"
        f"bpy.ops.wm.save_as_mainfile(filepath={str(blend)!r})\n"
        "print('X0', x0)\n")
    proc = run_blender("-P", make)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    x0 = float([line for line in proc.stdout.splitlines() if line.startswith("X0 ")][0].split()[1])
    return blend, x0


def test_export_and_render_frames_follow_the_animation(moving_blend, tmp_path):
    from parasat.imageio import read_image
    from parasat.render import render
    from parasat.scene import load_scene

    blend, x0 = moving_blend
    proc = run_blender("-P", script("export_scene.py"), "--", "--frames", "1-4", "--out",
                       tmp_path / "frame_####.npz", blend=blend)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert len([line for line in proc.stdout.splitlines() if line.startswith("frame ")]) == 4
    proc = run_blender("-P", script("render.py"), "--", "--frames", "1-4:3", "--filter", "sat", "--out",
                       tmp_path / "frame_####.exr", blend=blend)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    progress = [line for line in proc.stdout.splitlines() if "parasat: frame " in line]
    assert len(progress) == 2 and "frame 4 (2/2)" in progress[1], proc.stdout
    assert sorted(p for p in os.listdir(tmp_path) if p.endswith(".exr")) == ["frame_0001.exr", "frame_0004.exr"]
    renders = {}
    for f in (1, 2, 3, 4):
        scene = load_scene(tmp_path / f"frame_{f:04d}.npz")
        assert scene.camera.matrix_world[0, 3] == pytest.approx(x0 + DX * (f - 1), abs=1e-5)
        renders[f] = render(scene, "sat").image
    for f in (1, 4):
        np.testing.assert_allclose(read_image(tmp_path / f"frame_{f:04d}.exr", colorspace="linear"), renders[f],
                                   atol=1e-6)
    assert np.abs(renders[1] - renders[4]).max() > 0.05 and np.abs(renders[1] - renders[2]).max() > 0.01


def test_frames_option_errors(moving_blend, tmp_path):
    blend, _ = moving_blend
    proc = run_blender("-P", script("render.py"), "--", "--frames", "4-1", "--out", tmp_path / "f_####.exr",
                       blend=blend)
    assert proc.returncode == 2 and "--frames" in proc.stderr and "before the first" in proc.stderr, proc.stderr
    assert os.listdir(tmp_path) == []
