"""Screen-space truth for crops of a scene: render the crop k times finer with the
exact filter, one centre sample per fine pixel and no edge treatment or splitting
(the code path of the renderer before edge coverage), then box-average k x k.

The fine render sees the camera through :func:`crop_camera`: the same view, its
pixel grid k times finer, restricted to pixels [x0, x0 + w) x [y0, y0 + h) of the
original image. Residual against the box-filter limit: edge pixels carry a coverage
quantisation of about 1/k of the contrast along the edge; interior pixels the
perspective non-linearity of a (1/k)-pixel footprint (about 1/k^2 of the
single-footprint error).
"""
from __future__ import annotations

import copy

import numpy as np

from parasat import camera as camlib
from parasat.render import render


def crop_camera(cam, x0: int, y0: int, w: int, h: int, k: int):
    """A camera whose image is pixels [x0, x0+w) x [y0, y0+h) of *cam*'s, k times finer.

    Returns a copy of *cam* with ``sensor_fit = "HORIZONTAL"``, resolution (w k, h k)
    and sensor width and lens shift solved so that fine pixel coordinates are
    ``x' = (x - x0) k``, ``y' = (y - y0) k``. Raises AssertionError if the solved
    camera does not reproduce that map (non-square pixels).
    """
    sx, ox, sy, oy = camlib.camera_to_pixel_affine(cam)
    c = copy.deepcopy(cam)
    c.sensor_fit = "HORIZONTAL"
    c.resolution_x, c.resolution_y = int(w * k), int(h * k)
    c.shift_x = c.shift_y = 0.0
    c.sensor_width = 1.0
    if cam.type == "ORTHO":
        c.ortho_scale = 1.0
        s1 = camlib.camera_to_pixel_affine(c)[0]
        c.ortho_scale = s1 / (k * sx)
    else:
        s1 = camlib.camera_to_pixel_affine(c)[0]
        c.sensor_width = s1 / (k * sx)
    a0 = camlib.camera_to_pixel_affine(c)
    c.shift_x, c.shift_y = 1.0, 1.0
    a1 = camlib.camera_to_pixel_affine(c)
    tx, ty = k * (ox - x0), k * (oy - y0)
    c.shift_x = (tx - a0[1]) / (a1[1] - a0[1])
    c.shift_y = (ty - a0[3]) / (a1[3] - a0[3])
    got = camlib.camera_to_pixel_affine(c)
    assert np.allclose(got, (k * sx, tx, k * sy, ty), rtol=1e-9, atol=1e-6), (got, (k * sx, tx, k * sy, ty))
    return c


def screen_truth(scene, x0: int, y0: int, w: int, h: int, k: int = 16):
    """Box-filtered truth of pixels [x0, x0+w) x [y0, y0+h): ndarray (h, w, 4)."""
    sc = copy.copy(scene)
    sc.camera = crop_camera(scene.camera, x0, y0, w, h, k)
    img = render(sc, "exact", tolerance=None, edges=False, split=False).image.astype(np.float64)
    return img.reshape(h, k, w, k, 4).mean(axis=(1, 3))
