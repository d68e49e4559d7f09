"""The other visible mesh objects: left out, holdouts, or rendered with their own materials.

What they do is the panel's Occluders setting (:data:`parasat.scene.OCCLUDER_MODES`);
the core counts ``Scene.meshes[0]`` as the active mesh and the rest as occluders.
"""
from __future__ import annotations

from typing import List

import numpy as np
from parasat.camera import project_points
from parasat.scene import OCCLUDER_MODES

from .common import ExtractionError, matrix_to_numpy
from .materials import core_material, slot_texture, surface_of
from .mesh import mesh_from_object


def occluder_objects(context, active):
    """The mesh objects other than *active* that a render of the view layer shows.

    Parameters
    ----------
    context : bpy.types.Context
    active : bpy.types.Object
        The rendered object, left out.

    Returns
    -------
    list of bpy.types.Object
        In the view layer (excluded collections are not), not disabled for rendering
        (``hide_render``, also through the collections holding them); viewport-only
        hiding (the eye icon) does not count, as for Cycles. In name order.
    """
    out = [ob for ob in context.view_layer.objects
           if ob.type == "MESH" and ob != active and not disabled_in_renders(ob)]
    return sorted(out, key=lambda o: o.name)


def disabled_in_renders(ob) -> bool:
    """True when *ob* is disabled in renders (``hide_render``, the camera icon), itself or
    through a collection holding it: Cycles renders nothing of it, not even its shadow.

    Parameters
    ----------
    ob : bpy.types.Object

    Returns
    -------
    bool
    """
    return bool(ob.hide_render) or any(coll.hide_render for coll in ob.users_collection)


def active_visibility_warnings(ob) -> List[str]:
    """A warning when the rendered (active) object is disabled in renders
    (:func:`disabled_in_renders`): parasat renders it as asked, Cycles would not.

    Parameters
    ----------
    ob : bpy.types.Object, the rendered object.

    Returns
    -------
    list of str
        One warning or none. (Ray Visibility > Camera off is the plan's warning, as it is
        the core mesh's flag.)
    """
    if not disabled_in_renders(ob):
        return []
    return [f"object {ob.name!r} is disabled in renders (Restrict Render / the camera icon, itself or through "
            f"its collection): Cycles renders nothing of it, not even its shadow; parasat renders it as asked"]


def _pixels_in_view(ob, camera) -> int:
    """Pixels of the frame inside the projected world bounding box of *ob* (0 when none)."""
    width, height = int(camera.resolution_x), int(camera.resolution_y)
    matrix = matrix_to_numpy(ob.matrix_world)
    corners = np.array([tuple(c) for c in ob.bound_box], dtype=np.float64) @ matrix[:3, :3].T + matrix[:3, 3]
    px = project_points(camera, corners)
    if not (px[:, 2] > 0).any():
        return 0  # behind the camera
    if np.isnan(px[:, :2]).any():  # crossing the camera plane: it may cover the whole frame
        x0, x1, y0, y1 = 0.0, float(width), 0.0, float(height)
    else:
        x0, x1 = np.clip([px[:, 0].min(), px[:, 0].max()], 0, width)
        y0, y1 = np.clip([px[:, 1].min(), px[:, 1].max()], 0, height)
    return int(np.ceil((x1 - x0) * (y1 - y0)))


def unrendered_objects_warning(context, active, camera) -> List[str]:
    """A warning naming the other visible mesh objects in view, which Occluders: None leaves out.

    Parameters
    ----------
    context : bpy.types.Context
    active : bpy.types.Object
        The rendered object.
    camera : parasat.scene.Camera
        The core camera (its resolution is the frame).

    Returns
    -------
    list of str
        One warning, or none when no other object is in view; one more naming the
        objects hidden from the camera (Ray Visibility > Camera off) that still cast
        shadows or occlude world light, which None leaves out too. Each object's world
        bounding box is projected with *camera*; the pixels of its projected box inside
        the frame bound how many pixels it could cover ("up to"). Objects wholly behind
        the camera or outside the frame are not named.
    """
    shown, shadows = [], []
    for ob in occluder_objects(context, active):
        if not ob.visible_camera:  # Ray Visibility > Camera off: not in view, but it may block light
            if ob.visible_shadow or ob.visible_diffuse:
                shadows.append(repr(ob.name))
            continue
        pixels = _pixels_in_view(ob, camera)
        if pixels > 0:
            shown.append(f"{ob.name!r} (up to {pixels:,} px)")
    out = []
    if shown:
        out.append(f"{len(shown)} other visible object(s) in view are not rendered (Occluders: None): "
                   f"{', '.join(shown)}; set the parasat panel's Occluders to Render to include them, or to Holdout "
                   f"to cut them out")
    if shadows:
        out.append(f"{len(shadows)} object(s) hidden from the camera but casting shadows or occluding world light "
                   f"(Ray Visibility) are left out (Occluders: None): {', '.join(shadows)}; set the parasat panel's "
                   f"Occluders to Render to include their shadows")
    return out


def _occluder_materials(ob, ob_eval, warnings):
    """``(core materials, UV map per slot)`` of an occluder rendered with its own materials.

    Only the colour image is read (no colour attributes, parameter images or normal
    maps), and unread node inputs are not reported.
    """
    materials, uv_names = [], []
    slots = [slot.material for slot in ob_eval.material_slots] or [None]
    for k, mat in enumerate(slots):
        info = surface_of(mat, warnings)
        mat_name = mat.name if mat is not None else f"{ob.name} (empty slot {k})"
        image, use = slot_texture(info, mat_name, warnings, no_image_use="TRANSPARENCY")
        uv_names.append(info.uv_map if image is not None else "")
        materials.append(core_material(info, mat_name, image, use))
    return materials, uv_names


def _occluder_mesh(context, ob, uv_names, mode, warnings):
    """The occluder's core mesh, or None (with a warning) when it has no faces."""
    try:
        return mesh_from_object(context, ob, uv_names)
    except ExtractionError as exc:
        if "has no faces" in str(exc):
            warnings.append(f"occluder {ob.name!r} has no faces; skipped")
            return None
        raise ExtractionError(f"occluder {ob.name!r} ({mode}): {exc}") from None


def occluder_meshes(context, active, depsgraph, mode, materials, warnings):
    """Core meshes of the other visible mesh objects for occluder *mode*.

    Parameters
    ----------
    context : bpy.types.Context
    active : bpy.types.Object, the rendered (active) mesh object, excluded.
    depsgraph : bpy.types.Depsgraph
        For the objects' evaluated material slots.
    mode : {"none", "holdout", "render"}
        ``none``: no occluders (empty list). ``holdout``: every other visible mesh becomes
        a holdout mesh (``Mesh.holdout``: it hides what is behind it and leaves a hole,
        RGBA 0, as Blender's object holdout); no UVs or materials are read. ``render``:
        every other visible mesh is rendered with its own materials (appended to
        *materials*; its ``material_index`` offset accordingly); objects with Blender's
        Object > Visibility > Holdout set stay holdouts. Every occluder keeps its own
        ray visibility (:func:`addon.extract.mesh.ray_visibility`: hidden from the
        camera it still casts shadows, and so on; its materials are not read and its
        ``material_index`` is 0, as the camera never shows them).
    materials : list of parasat.scene.Material, extended in place (``render``).
    warnings : list of str, extended with skipped objects.

    Returns
    -------
    list of parasat.scene.Mesh

    Raises
    ------
    ExtractionError
        On an unknown mode, or (``render``) an occluder that cannot be rendered (for
        example a textured material on an object without UV map).
    """
    if mode not in OCCLUDER_MODES:
        raise ExtractionError(f"occluders must be one of {', '.join(OCCLUDER_MODES)}, got {mode!r}")
    if mode == "none":
        return []
    out = []
    for ob in occluder_objects(context, active):
        ob_eval = ob.evaluated_get(depsgraph)
        holdout = mode == "holdout" or bool(ob.is_holdout)  # Object > Visibility > Holdout
        unseen = not ob.visible_camera  # only blocks light: its materials are never shown
        if holdout or unseen:
            new_materials, uv_names = [], [""] * max(1, len(ob_eval.material_slots))
        else:
            new_materials, uv_names = _occluder_materials(ob, ob_eval, warnings)
        mesh = _occluder_mesh(context, ob, uv_names, mode, warnings)
        if mesh is None:
            continue
        mesh.holdout = holdout
        if holdout or unseen:
            mesh.material_index = np.zeros_like(mesh.material_index)
        else:
            mesh.material_index = mesh.material_index + len(materials)
            materials.extend(new_materials)
        out.append(mesh)
    return out
