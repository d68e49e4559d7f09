"""Blender's camera model: projection matrix, sensor fit, shift, pixel aspect, rays."""
import json
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from parasat.camera import (camera_to_pixel_affine, check_camera_values, pixel_rays, project_points,
                            projection_matrix, sensor_fit_resolved, validate_camera, viewplane)
from parasat.errors import SceneError
from parasat.limits import LimitError

from render_helpers import Camera, look_at

CASES = [
    dict(type="PERSP", lens=50, sensor_width=36, sensor_height=24, sensor_fit="AUTO", shift_x=0.1, shift_y=-0.2,
         resolution_x=640, resolution_y=480, pixel_aspect_x=1, pixel_aspect_y=1),
    dict(type="PERSP", lens=35, sensor_width=36, sensor_height=24, sensor_fit="AUTO", shift_x=0.1, shift_y=0.3,
         resolution_x=300, resolution_y=500, pixel_aspect_x=1, pixel_aspect_y=1),
    dict(type="PERSP", lens=35, sensor_width=30, sensor_height=20, sensor_fit="VERTICAL", shift_x=0.2, shift_y=0.1,
         resolution_x=640, resolution_y=480, pixel_aspect_x=1.5, pixel_aspect_y=1),
    dict(type="PERSP", lens=35, sensor_width=30, sensor_height=20, sensor_fit="HORIZONTAL", shift_x=0.2,
         shift_y=0.1, resolution_x=400, resolution_y=480, pixel_aspect_x=1, pixel_aspect_y=1.7),
    dict(type="PERSP", lens=80, sensor_width=36, sensor_height=24, sensor_fit="AUTO", shift_x=-0.3, shift_y=0.1,
         resolution_x=500, resolution_y=480, pixel_aspect_x=1, pixel_aspect_y=1.2),
    dict(type="ORTHO", ortho_scale=5.0, sensor_width=36, sensor_height=24, sensor_fit="AUTO", shift_x=0.1,
         shift_y=0.2, resolution_x=640, resolution_y=480, pixel_aspect_x=1, pixel_aspect_y=1),
    dict(type="ORTHO", ortho_scale=3.0, sensor_width=36, sensor_height=24, sensor_fit="VERTICAL", shift_x=0.1,
         shift_y=0.2, resolution_x=640, resolution_y=480, pixel_aspect_x=2, pixel_aspect_y=1),
]

BPY_SCRIPT = textwrap.dedent("""
    import json, sys
    import bpy
    cases = json.loads(sys.stdin.read())
    bpy.ops.wm.read_factory_settings(use_empty=True)
    cd = bpy.data.cameras.new("c")
    ob = bpy.data.objects.new("c", cd)
    bpy.context.scene.collection.objects.link(ob)
    out = []
    for c in cases:
        for k in ("type", "sensor_width", "sensor_height", "sensor_fit", "shift_x", "shift_y"):
            setattr(cd, k, c[k])
        if c["type"] == "ORTHO":
            cd.ortho_scale = c["ortho_scale"]
        else:
            cd.lens = c["lens"]
        cd.clip_start, cd.clip_end = 0.3, 70.0
        dg = bpy.context.evaluated_depsgraph_get()
        dg.update()
        m = ob.calc_matrix_camera(dg, x=c["resolution_x"], y=c["resolution_y"], scale_x=c["pixel_aspect_x"],
                                  scale_y=c["pixel_aspect_y"])
        out.append([list(row) for row in m])
    print("RESULT" + json.dumps(out))
""")


def test_projection_matches_blender_calc_matrix_camera():
    """Compare with pip bpy in a subprocess (skipped where bpy cannot import)."""
    probe = subprocess.run([sys.executable, "-c", "import bpy"], capture_output=True, timeout=300)
    if probe.returncode != 0:
        pytest.skip("bpy is not importable here")
    res = subprocess.run([sys.executable, "-c", BPY_SCRIPT], input=json.dumps(CASES), capture_output=True,
                         text=True, timeout=300)
    assert res.returncode == 0, res.stderr[-2000:]
    line = next(ln for ln in res.stdout.splitlines() if ln.startswith("RESULT"))
    mats = json.loads(line[len("RESULT"):])
    for case, m in zip(CASES, mats):
        cam = Camera(clip_start=0.3, clip_end=70.0, **case)
        np.testing.assert_allclose(projection_matrix(cam), np.array(m), rtol=2e-6, atol=2e-6,
                                   err_msg=str(case))


def test_sensor_fit_and_shift_known_answers():
    cam = Camera(resolution_x=100, resolution_y=100, pixel_aspect_x=1, pixel_aspect_y=2)
    assert sensor_fit_resolved(cam) == "VERTICAL"  # 100 * 1 < 100 * 2
    cam = Camera(resolution_x=200, resolution_y=100, lens=36.0, sensor_width=36.0, clip_start=1.0)
    vp = viewplane(cam)  # horizontal fit: half width = sensor/2 / lens at distance 1
    assert (vp.xmin, vp.xmax) == pytest.approx((-0.5, 0.5))
    assert (vp.ymin, vp.ymax) == pytest.approx((-0.25, 0.25))
    cam.shift_x, cam.shift_y = 0.25, 0.25  # in units of the larger dimension (the width here)
    vp = viewplane(cam)
    assert (vp.xmin, vp.xmax, vp.ymin, vp.ymax) == pytest.approx((-0.25, 0.75, 0.0, 0.5))
    # a point on the optical axis lands on the image centre (no shift)
    cam = Camera(matrix_world=look_at((1, 2, 3), (4, 5, 0)), resolution_x=64, resolution_y=48)
    p = project_points(cam, [[4, 5, 0]])
    assert p[0, :2] == pytest.approx([32.0, 24.0])


def test_project_points_agrees_with_matrix_and_rays_invert_it():
    rng = np.random.default_rng(0)
    for case in CASES:
        cam = Camera(matrix_world=look_at((1, -2, 3), (0, 1, 0)), clip_start=0.3, clip_end=70.0, **case)
        w2c = np.linalg.inv(cam.matrix_world)
        pts = rng.normal(size=(50, 3)) * 2 + np.array([0, 1, 0])
        pix = project_points(cam, pts)
        ph = np.concatenate([pts, np.ones((50, 1))], axis=1) @ (projection_matrix(cam) @ w2c).T
        ndc = ph[:, :2] / ph[:, 3:]
        ok = pix[:, 2] > 0
        ref = (ndc + 1) / 2 * np.array([cam.resolution_x, cam.resolution_y])
        np.testing.assert_allclose(pix[ok, :2], ref[ok], rtol=1e-9, atol=1e-7)
        o, d = pixel_rays(cam, pix[ok, 0], pix[ok, 1])
        t = pix[ok, 2] if cam.type == "PERSP" else pix[ok, 2]
        np.testing.assert_allclose(o + t[:, None] * d, pts[ok], atol=1e-9)
        assert len(camera_to_pixel_affine(cam)) == 4


def test_validate_camera_rejects_unusable_cameras():
    for bad, msg in ((dict(lens=0.0), "lens"), (dict(resolution_x=0), "resolution_x"),
                     (dict(clip_start=1.0, clip_end=0.5), "clip_end"), (dict(sensor_width=-1.0), "sensor_width"),
                     (dict(matrix_world=np.zeros((4, 4))), "singular"),
                     (dict(type="ORTHO", ortho_scale=0.0), "ortho_scale")):
        with pytest.raises(SceneError, match=msg):
            validate_camera(Camera(**bad))
    validate_camera(Camera())


def test_check_camera_values_rejects_huge_shift_and_unresolvable_view_plane():
    for field in ("shift_x", "shift_y"):
        with pytest.raises(LimitError, match=f"camera {field} must be a finite number within"):
            check_camera_values(Camera(**{field: 1e300}))
    with pytest.raises(LimitError, match="view plane float64 cannot resolve"):
        check_camera_values(Camera(lens=1e308, clip_start=1e-300))  # the view plane underflows to 0
    check_camera_values(Camera(shift_x=0.25, shift_y=-0.5))
