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


def is_owned(block) -> bool:
    """True if the datablock *block* (an image or text) was created by parasat (and is local,
    so it may be overwritten)."""
    return block is not None and block.library is None and bool(block.get(OWNER_KEY, False))


def free_or_owned_name(collection, base: str, what: str = "images") -> str:
    """The name a parasat datablock called *base* goes to in *collection* (``bpy.data.images``,
    ``bpy.data.texts``): *base* itself if free or parasat's own, else the first of ``base.001``,
    ``base.002``, ... that is free or parasat's own.

    Raises
    ------
    OutputError
        If all :data:`MAX_NAME_SUFFIX` alternatives are taken by the user's datablocks.
    """
    for k in range(MAX_NAME_SUFFIX + 1):
        name = base if k == 0 else f"{base}.{k:03d}"
        block = collection.get(name)
        if block is None or is_owned(block):
            return name
    raise OutputError(f"{what} {base!r} to {base}.{MAX_NAME_SUFFIX:03d} all exist and belong to you; choose "
                      f"another output {what[:-1]} name")


def target_image_name(base: str) -> str:
    """The image name a render called *base* goes to (:func:`free_or_owned_name` in
    ``bpy.data.images``; an empty *base* means ``parasat_render``).

    Raises
    ------
    OutputError
        If all :data:`MAX_NAME_SUFFIX` alternatives are taken by the user's images.
    """
    return free_or_owned_name(bpy.data.images, base.strip() or "parasat_render")


#: The Text datablock the full plan of the last render goes to (the panel's "Full Plan" opens it).
PLAN_TEXT_NAME = "parasat plan"


def write_plan_text(plan: str):
    """Write the full render plan into parasat's Text datablock :data:`PLAN_TEXT_NAME` (or
    ``parasat plan.001`` ... if the user has a text of that name); return the text.

    Raises
    ------
    OutputError
        If every candidate name belongs to the user's texts.
    """
    name = free_or_owned_name(bpy.data.texts, PLAN_TEXT_NAME, what="texts")
    text = bpy.data.texts.get(name)
    if text is None:
        text = bpy.data.texts.new(name)
        text[OWNER_KEY] = True
    text.clear()
    text.write(plan.rstrip("\n") + "\n")
    return text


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


def redraw_all(context) -> None:
    """Tag every area of every window for redraw (buttons re-run their operators' poll:
    the render buttons grey out while a render runs and come back when it ends)."""
    for window in getattr(context.window_manager, "windows", []):
        screen = window.screen
        for area in (screen.areas if screen is not None else []):
            area.tag_redraw()


def show_result(context, image) -> str:
    """Bring *image* into view after an interactive render; return where it is shown.

    An open Image Editor shows it ("image editor"). Otherwise the result is shown as
    Blender shows a render (Preferences > Interface > Editors > Render In: a new window, an
    Image Editor taking over the largest area, or full screen), through ``render.view_show``,
    and that editor is given *image* (its name, e.g. "new window"). With Render In set to
    Keep User Interface nothing changes ("").
    """
    if show_in_image_editor(context, image):
        return "image editor"
    mode = context.preferences.view.render_display_type
    if mode == "NONE" or context.window is None:
        return ""
    bpy.ops.render.view_show("INVOKE_DEFAULT")
    return {"WINDOW": "new window", "SCREEN": "full screen", "AREA": "image editor"}.get(mode, mode.lower()) \
        if show_in_image_editor(context, image) else ""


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
