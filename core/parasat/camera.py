"""Blender's camera model: world -> camera -> NDC -> pixel.

This reproduces Blender's ``Object.calc_matrix_camera`` (``BKE_camera_params``:
``compute_viewplane`` followed by ``perspective_m4`` / ``orthographic_m4``) so that a
point lands on the same pixel as in Cycles.

Conventions
-----------
* Camera space: the camera looks down its local -Z axis, +Y up, +X right.
  ``Camera.matrix_world`` maps camera-local to world coordinates.
* NDC: x, y in [-1, 1] across the image, +y up.
* Pixels: ``x_pix = (ndc_x + 1) / 2 * W``, ``y_pix = (ndc_y + 1) / 2 * H``; pixel
  (i, j) covers [i, i+1) x [j, j+1), its centre is (i + 0.5, j + 0.5), row 0 is the
  bottom row.
* Sensor fit: ``AUTO`` fits the sensor width to the larger of ``W * pixel_aspect_x``
  and ``H * pixel_aspect_y``; ``HORIZONTAL`` fits ``sensor_width`` to the image width;
  ``VERTICAL`` fits ``sensor_height`` to the image height.
* Lens shift is in units of the fitted dimension (for AUTO: the larger one), as in
  Blender.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .errors import SceneError
from .limits import MAX_CAMERA_SHIFT, MAX_RENDER_DIMENSION, LimitError, check_int
from .scene import Camera


def validate_camera(cam: Camera) -> None:
    """Raise :class:`~parasat.errors.SceneError` if *cam* cannot be rendered.

    Checks that the resolution is at least 1x1, the lens, sensor, ortho scale and
    pixel aspect are positive and finite, ``0 < clip_start < clip_end`` (perspective;
    orthographic only needs ``clip_start < clip_end``) and that ``matrix_world`` is
    finite and invertible.
    """
    def pos(name):
        val = float(getattr(cam, name))
        if not np.isfinite(val) or val <= 0:
            raise SceneError(f"camera {name} must be a positive finite number, got {val!r}")

    for name in ("resolution_x", "resolution_y"):  # range checked before any int conversion
        check_int(f"camera {name}", getattr(cam, name), 1, MAX_RENDER_DIMENSION)
    for name in ("sensor_width", "sensor_height", "pixel_aspect_x", "pixel_aspect_y"):
        pos(name)
    if cam.type == "PERSP":
        pos("lens")
        pos("clip_start")
    else:
        pos("ortho_scale")
    for name in ("clip_start", "clip_end", "shift_x", "shift_y"):
        if not np.isfinite(float(getattr(cam, name))):
            raise SceneError(f"camera {name} must be finite, got {getattr(cam, name)!r}")
    if not float(cam.clip_end) > float(cam.clip_start):
        raise SceneError(f"camera clip_end ({cam.clip_end}) must be larger than clip_start ({cam.clip_start})")
    m = np.asarray(cam.matrix_world, dtype=np.float64)
    if not np.all(np.isfinite(m)):
        raise SceneError("camera matrix_world has non-finite entries")
    if abs(np.linalg.det(m[:3, :3])) < 1e-12:
        raise SceneError("camera matrix_world is singular (zero scale?); it must be invertible")


def sensor_fit_resolved(cam: Camera) -> str:
    """``"HORIZONTAL"`` or ``"VERTICAL"``: the fit Blender actually uses for *cam*.

    AUTO becomes HORIZONTAL when ``W * pixel_aspect_x >= H * pixel_aspect_y``.
    """
    if cam.sensor_fit != "AUTO":
        return cam.sensor_fit
    sx = cam.resolution_x * cam.pixel_aspect_x
    sy = cam.resolution_y * cam.pixel_aspect_y
    return "HORIZONTAL" if sx >= sy else "VERTICAL"


@dataclass(frozen=True)
class Viewplane:
    """The view plane rectangle at distance ``clip_start`` (perspective) or the ortho
    view rectangle, in camera-space units: ``xmin, xmax, ymin, ymax``."""

    xmin: float
    xmax: float
    ymin: float
    ymax: float


def viewplane(cam: Camera) -> Viewplane:
    """Blender's ``BKE_camera_params_compute_viewplane`` for *cam* (zoom 1, no offset).

    Returns
    -------
    Viewplane
        For a perspective camera the rectangle on the plane z = -clip_start, for an
        orthographic camera the rectangle in camera x, y (world units).
    """
    w, h = int(cam.resolution_x), int(cam.resolution_y)
    ycor = cam.pixel_aspect_y / cam.pixel_aspect_x
    if cam.type == "ORTHO":
        pixsize = float(cam.ortho_scale)
    else:
        sensor = cam.sensor_height if cam.sensor_fit == "VERTICAL" else cam.sensor_width
        pixsize = sensor * cam.clip_start / cam.lens
    fit = sensor_fit_resolved(cam)
    viewfac = w if fit == "HORIZONTAL" else ycor * h
    pixsize /= viewfac
    dx = cam.shift_x * viewfac
    dy = cam.shift_y * viewfac
    return Viewplane(xmin=(-0.5 * w + dx) * pixsize, xmax=(0.5 * w + dx) * pixsize,
                     ymin=(-0.5 * ycor * h + dy) * pixsize, ymax=(0.5 * ycor * h + dy) * pixsize)


def check_camera_values(cam) -> None:
    """Raise :class:`~parasat.limits.LimitError` for camera values that
    :func:`validate_camera` does not cover: lens shift beyond
    +-:data:`parasat.limits.MAX_CAMERA_SHIFT` or a view plane float64 cannot resolve."""
    for name in ("shift_x", "shift_y"):
        val = float(getattr(cam, name))
        if not math.isfinite(val) or abs(val) > MAX_CAMERA_SHIFT:
            raise LimitError(f"camera {name} must be a finite number within +-{MAX_CAMERA_SHIFT:g} "
                             f"(units of the larger image side), got {val!r}")
    try:
        with np.errstate(all="ignore"):
            vp = viewplane(cam)
        xs, ys = vp.xmax - vp.xmin, vp.ymax - vp.ymin
        scale = max(abs(vp.xmin), abs(vp.xmax), abs(vp.ymin), abs(vp.ymax))
        ok = all(math.isfinite(t) for t in (vp.xmin, vp.xmax, vp.ymin, vp.ymax, xs, ys)) and xs > 1e-12 * scale \
            and ys > 1e-12 * scale and xs > 0 and ys > 0
    except (ZeroDivisionError, OverflowError, ValueError):
        ok = False
    if not ok:
        raise LimitError(f"camera lens {cam.lens!r}, sensor {cam.sensor_width!r} x {cam.sensor_height!r}, "
                         f"ortho_scale {cam.ortho_scale!r}, clip_start {cam.clip_start!r} and shift "
                         f"({cam.shift_x!r}, {cam.shift_y!r}) give a view plane float64 cannot resolve")


def projection_matrix(cam: Camera) -> np.ndarray:
    """The 4x4 camera-to-clip matrix, equal to Blender's ``calc_matrix_camera``.

    Perspective: OpenGL ``glFrustum`` of the view plane at ``clip_start``;
    orthographic: ``glOrtho`` of the ortho view rectangle. Row-major (apply as
    ``P @ [x, y, z, 1]``).
    """
    vp = viewplane(cam)
    n, f = float(cam.clip_start), float(cam.clip_end)
    l, r, b, t = vp.xmin, vp.xmax, vp.ymin, vp.ymax
    m = np.zeros((4, 4))
    if cam.type == "ORTHO":
        m[0, 0] = 2.0 / (r - l)
        m[1, 1] = 2.0 / (t - b)
        m[2, 2] = -2.0 / (f - n)
        m[0, 3] = -(r + l) / (r - l)
        m[1, 3] = -(t + b) / (t - b)
        m[2, 3] = -(f + n) / (f - n)
        m[3, 3] = 1.0
    else:
        m[0, 0] = 2.0 * n / (r - l)
        m[1, 1] = 2.0 * n / (t - b)
        m[0, 2] = (r + l) / (r - l)
        m[1, 2] = (t + b) / (t - b)
        m[2, 2] = -(f + n) / (f - n)
        m[2, 3] = -2.0 * f * n / (f - n)
        m[3, 2] = -1.0
    return m


def world_to_camera(cam: Camera) -> np.ndarray:
    """The 4x4 world-to-camera matrix (inverse of ``matrix_world``)."""
    return np.linalg.inv(np.asarray(cam.matrix_world, dtype=np.float64))


def camera_to_pixel_affine(cam: Camera):
    """Per-axis affine maps from camera space to pixels.

    Returns ``(sx, ox, sy, oy)`` such that, for a perspective camera,
    ``x_pix = sx * (x_c / -z_c) + ox`` and ``y_pix = sy * (y_c / -z_c) + oy``; for an
    orthographic camera ``x_pix = sx * x_c + ox``, ``y_pix = sy * y_c + oy``.
    Equivalent to applying :func:`projection_matrix` then ``(ndc + 1) / 2 * W``.
    """
    p = projection_matrix(cam)
    w, h = int(cam.resolution_x), int(cam.resolution_y)
    if cam.type == "ORTHO":
        # ndc = P00 x + P03
        return (0.5 * w * p[0, 0], 0.5 * w * (p[0, 3] + 1.0), 0.5 * h * p[1, 1], 0.5 * h * (p[1, 3] + 1.0))
    # ndc_x = (P00 x + P02 z) / (-z) = P00 (x / -z) - P02
    return (0.5 * w * p[0, 0], 0.5 * w * (1.0 - p[0, 2]), 0.5 * h * p[1, 1], 0.5 * h * (1.0 - p[1, 2]))


def project_points(cam: Camera, points_world) -> np.ndarray:
    """Project world points to pixel coordinates.

    Parameters
    ----------
    cam : Camera
    points_world : array_like (N, 3), world units.

    Returns
    -------
    ndarray (N, 3)
        ``(x_pix, y_pix, depth)`` with depth = distance along the view axis (-z in
        camera space, world units). Points with depth <= 0 (perspective) get NaN
        pixel coordinates.
    """
    pts = np.asarray(points_world, dtype=np.float64).reshape(-1, 3)
    cam_pts = pts @ world_to_camera(cam)[:3, :3].T + world_to_camera(cam)[:3, 3]
    sx, ox, sy, oy = camera_to_pixel_affine(cam)
    depth = -cam_pts[:, 2]
    out = np.empty((pts.shape[0], 3))
    out[:, 2] = depth
    if cam.type == "ORTHO":
        out[:, 0] = sx * cam_pts[:, 0] + ox
        out[:, 1] = sy * cam_pts[:, 1] + oy
    else:
        with np.errstate(divide="ignore", invalid="ignore"):
            ok = depth > 0
            inv = np.where(ok, 1.0 / np.where(ok, depth, 1.0), np.nan)
        out[:, 0] = sx * cam_pts[:, 0] * inv + ox
        out[:, 1] = sy * cam_pts[:, 1] * inv + oy
    return out


def pixel_rays(cam: Camera, x_pix, y_pix):
    """Camera rays through pixel positions, in world space.

    Parameters
    ----------
    x_pix, y_pix : array_like, pixel coordinates (centre of pixel i is i + 0.5).

    Returns
    -------
    origin, direction : ndarray (..., 3)
        World-space ray origins and directions. Perspective: origin is the camera
        position and the direction has camera-space z = -1 (so a ray parameter t is
        the depth along the view axis). Orthographic: origins on the plane z = 0 of
        camera space, direction the view axis.
    """
    x = np.asarray(x_pix, dtype=np.float64)
    y = np.asarray(y_pix, dtype=np.float64)
    sx, ox, sy, oy = camera_to_pixel_affine(cam)
    a = (x - ox) / sx
    b = (y - oy) / sy
    m = np.asarray(cam.matrix_world, dtype=np.float64)
    if cam.type == "ORTHO":
        local_o = np.stack([a, b, np.zeros_like(a)], axis=-1)
        origin = local_o @ m[:3, :3].T + m[:3, 3]
        direction = np.broadcast_to(-m[:3, 2], origin.shape).copy()
    else:
        local_d = np.stack([a, b, -np.ones_like(a)], axis=-1)
        direction = local_d @ m[:3, :3].T
        origin = np.broadcast_to(m[:3, 3], direction.shape).copy()
    return origin, direction
