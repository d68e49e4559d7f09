"""Writing a render into a float image datablock without touching the user's images.

An image the add-on created carries the custom property ``parasat_owned = True``.
Only such images are ever overwritten; if the requested name belongs to an image the
user made, the next free name ``<name>.001``, ``<name>.002``, ... is used instead.
"""
from __future__ import annotations

import bpy
import numpy as np

OWNER_KEY = "parasat_owned"

#: How many numbered alternatives to ``<name>`` are tried before giving up.
MAX_NAME_SUFFIX = 999


class OutputError(RuntimeError):
    """The render could not be written (no free image name)."""


def is_owned(image) -> bool:
    """True if *image* was created by parasat (and is local, so it may be overwritten)."""
    return image is not None and image.library is None and bool(image.get(OWNER_KEY, False))


def target_image_name(base: str) -> str:
    """The image name a render called *base* goes to.

    *base* itself if free or parasat's own, else the first of ``base.001``,
    ``base.002``, ... that is free or parasat's own.

    Raises
    ------
    OutputError
        If all :data:`MAX_NAME_SUFFIX` alternatives are taken by the user's images.
    """
    base = base.strip() or "parasat_render"
    for k in range(MAX_NAME_SUFFIX + 1):
        name = base if k == 0 else f"{base}.{k:03d}"
        image = bpy.data.images.get(name)
        if image is None or is_owned(image):
            return name
    raise OutputError(f"images {base!r} to {base}.{MAX_NAME_SUFFIX:03d} all exist and belong to you; choose "
                      f"another output image name")


def write_image(name: str, rgba: np.ndarray):
    """Write an RGBA float render into the parasat-owned float image *name*.

    Parameters
    ----------
    name : str
        From :func:`target_image_name` (free or parasat-owned).
    rgba : ndarray (H, W, 4)
        Linear RGBA, row 0 at the bottom (Blender's pixel order).

    Returns
    -------
    bpy.types.Image
    """
    rgba = np.ascontiguousarray(rgba, dtype=np.float32)
    h, w = rgba.shape[:2]
    image = bpy.data.images.get(name)
    if image is not None and not is_owned(image):
        raise OutputError(f"image {name!r} belongs to you; parasat will not overwrite it")
    if image is not None and (not image.is_float or image.source != "GENERATED"):
        bpy.data.images.remove(image)
        image = None
    if image is None:
        image = bpy.data.images.new(name, w, h, alpha=True, float_buffer=True)
        image[OWNER_KEY] = True
    elif tuple(image.size) != (w, h):
        image.scale(w, h)
    image.pixels.foreach_set(rgba.reshape(-1))
    image.update()
    return image


def show_in_image_editor(context, image) -> bool:
    """Display *image* in every open Image Editor; True if there was one."""
    shown = False
    wm = context.window_manager
    for window in getattr(wm, "windows", []):
        screen = window.screen
        if screen is None:
            continue
        for area in screen.areas:
            if area.type == "IMAGE_EDITOR":
                area.spaces.active.image = image
                area.tag_redraw()
                shown = True
    return shown
