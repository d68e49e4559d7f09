"""The scene camera and the render size -> core :class:`parasat.scene.Camera`.

The camera looks down its local -Z axis; pixel (i, j) covers [i, i+1) x [j, j+1) with
row 0 at the bottom, as in Blender's renders.
"""
from __future__ import annotations

from typing import List

import numpy as np
from parasat.limits import MAX_RENDER_PIXELS as _CORE_MAX_RENDER_PIXELS
from parasat.limits import LimitError, check_render_size
from parasat.scene import Camera

from .common import ExtractionError, matrix_to_numpy

#: Largest render accepted, in pixels (width x height): the core's limit
#: (:data:`parasat.limits.MAX_RENDER_PIXELS`, 67.1 Mpx), the same for every entry point.
MAX_RENDER_PIXELS = int(_CORE_MAX_RENDER_PIXELS)


def render_resolution(scene, settings) -> tuple:
    """Render size ``(width, height)`` in pixels.

    Parameters
    ----------
    scene : bpy.types.Scene
    settings : ParasatSettings
        ``scene.parasat``: its resolution override, when enabled, wins.

    Returns
    -------
    (int, int)
        The scene's ``resolution_x/y`` times ``resolution_percentage`` (Blender's integer
        rule ``x * percentage // 100``, at least 1), or the add-on's override.
    """
    if settings.use_resolution_override:
        return int(settings.resolution_x), int(settings.resolution_y)
    r = scene.render
    pct = int(r.resolution_percentage)
    return max(1, r.resolution_x * pct // 100), max(1, r.resolution_y * pct // 100)


def check_resolution(width: int, height: int) -> None:
    """Raise :class:`ExtractionError` if ``width x height`` is empty or too large to render.

    Parameters
    ----------
    width, height : int
        Pixels.

    Raises
    ------
    ExtractionError
        An empty size, more than :data:`MAX_RENDER_PIXELS`, or more memory than the
        core's estimate allows (:func:`parasat.limits.check_render_size`, as for the CLI).
    """
    if width < 1 or height < 1:
        raise ExtractionError(f"render resolution {width} x {height} is empty")
    try:
        check_render_size(width, height, MAX_RENDER_PIXELS, hint="lower the resolution or the resolution percentage")
    except LimitError as exc:
        raise ExtractionError(str(exc)) from None


def scene_camera(scene):
    """The scene's camera object.

    Parameters
    ----------
    scene : bpy.types.Scene

    Returns
    -------
    bpy.types.Object
        ``scene.camera``, a camera object.

    Raises
    ------
    ExtractionError
        The scene has no camera, or its camera is not a camera object.
    """
    cam_obj = scene.camera
    if cam_obj is None:
        raise ExtractionError(f"scene {scene.name!r} has no camera: add one and set it as the scene camera")
    if cam_obj.type != "CAMERA":
        raise ExtractionError(f"scene camera {cam_obj.name!r} is not a camera object")
    return cam_obj


def camera_from_object(cam_obj, width: int, height: int, scene) -> Camera:
    """Core :class:`parasat.scene.Camera` from a Blender camera object.

    Parameters
    ----------
    cam_obj : bpy.types.Object
        The (evaluated) camera object; its ``matrix_world`` has its scale removed
        (Blender ignores camera scale).
    width, height : int
        The render size in pixels (:func:`render_resolution`).
    scene : bpy.types.Scene
        For the pixel aspect.

    Returns
    -------
    parasat.scene.Camera
        Lens and sensor in millimetres, shifts in units of the larger image dimension,
        ortho scale and clip distances in scene units.

    Raises
    ------
    ExtractionError
        A panoramic camera, or a zero scale.
    """
    cam = cam_obj.data
    if cam.type not in ("PERSP", "ORTHO"):
        raise ExtractionError(f"camera {cam_obj.name!r} is {cam.type.lower()}; parasat supports perspective and "
                              f"orthographic cameras")
    m = matrix_to_numpy(cam_obj.matrix_world)
    norms = np.linalg.norm(m[:3, :3], axis=0)
    if np.any(norms <= 0):
        raise ExtractionError(f"camera {cam_obj.name!r} has a zero scale")
    m[:3, :3] = m[:3, :3] / norms
    r = scene.render
    return Camera(matrix_world=m, type=cam.type, lens=float(cam.lens), sensor_width=float(cam.sensor_width),
                  sensor_height=float(cam.sensor_height), sensor_fit=cam.sensor_fit, shift_x=float(cam.shift_x),
                  shift_y=float(cam.shift_y), ortho_scale=float(cam.ortho_scale), clip_start=float(cam.clip_start),
                  clip_end=float(cam.clip_end), resolution_x=int(width), resolution_y=int(height),
                  pixel_aspect_x=float(r.pixel_aspect_x), pixel_aspect_y=float(r.pixel_aspect_y))


def camera_effect_warnings(scene) -> List[str]:
    """Warnings for render effects the scene has switched on that parasat does not simulate.

    Parameters
    ----------
    scene : bpy.types.Scene

    Returns
    -------
    list of str
        Motion blur (Render Properties) and the scene camera's depth of field, when on.
    """
    out = []
    if getattr(scene.render, "use_motion_blur", False):
        out.append("motion blur is on in the render settings: parasat renders the frame without it")
    cam = scene.camera
    dof = getattr(getattr(cam, "data", None), "dof", None)
    if dof is not None and dof.use_dof:
        out.append(f"camera {cam.name!r}: depth of field is on: parasat renders everything in focus")
    return out
