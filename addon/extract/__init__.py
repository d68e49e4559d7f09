"""Blender scene -> parasat core :class:`parasat.scene.Scene`.

Everything here reads Blender data and copies it into the core's plain dataclasses;
no filtering or geometry happens in the add-on. The functions run on Blender's main
thread. They raise :class:`ExtractionError` (with a message meant for the user) when
the scene cannot be rendered, and collect non-fatal problems as warning strings.

Conventions are the core's (see :mod:`parasat.scene`): world space is Blender's,
the camera looks down local -Z, image row 0 is the bottom row, texture row 0 is
v = 0, UVs are Blender's (origin bottom-left).

One module per datablock; each imports only the ones listed before it (no cycles):

========================  ==========================================================
``versions``              what differs between Blender 3.4, 4.x and 5.0
``common``                :class:`ExtractionError`, matrices
``nodes``                 walking node links (reroutes, muted nodes)
``chains``                colour, float and UV-mapping node chains -> ColorOps
``combos``                nodes combining several images -> a parasat.combine tree
``principled``            Principled BSDF parameters, parameter images, normal maps
``images``                Image Texture nodes, UDIM tiles, texels as Cycles reads them
``materials``             material slots -> core materials
``mesh``                  the render-evaluated mesh, UVs, corner normals/colours/tangents
``camera``                render size, the camera
``lights``, ``world``     lights, the background colour or environment map (HDRI)
``occluders``             the other visible mesh objects
========================  ==========================================================

This package's ``__init__`` finds the core (:func:`addon.core_import.ensure_core`)
before any submodule runs: they import ``parasat`` at module level.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import List

from ..core_import import ensure_core

ensure_core()  # the submodules import parasat at module level; Python runs this file before any of them

from parasat.scene import Scene  # noqa: E402

from .camera import (MAX_RENDER_PIXELS, camera_effect_warnings, camera_from_object, check_resolution,  # noqa: E402
                     render_resolution, scene_camera)
from .chains import scene_luminance  # noqa: E402
from .common import ExtractionError  # noqa: E402
from .images import texture_from_image_node  # noqa: E402
from .lights import lights_from_scene  # noqa: E402
from .materials import (SlotMaterials, SurfaceInfo, image_with_nodes, normal_map_image,  # noqa: E402
                        parameter_images, slot_materials, surface_of, unread_inputs)
from .mesh import (corner_colors, corner_normals, corner_tangents, mesh_from_object,  # noqa: E402
                   modifier_render_settings, modifier_warnings, ray_visibility, render_evaluated_mesh)
from .occluders import (active_visibility_warnings, disabled_in_renders, occluder_meshes,  # noqa: E402
                        occluder_objects, unrendered_objects_warning)
from .principled import normal_map_source, parameter_sources, principled_params_of  # noqa: E402
from .versions import NODE_TREES_ALWAYS_ON, blender_at_least, shader_node_tree  # noqa: E402
from .world import environment_of, world_color_of, world_visibility  # noqa: E402

__all__ = [
    "MAX_RENDER_PIXELS", "NODE_TREES_ALWAYS_ON", "Extraction", "ExtractionError", "SlotMaterials", "SurfaceInfo",
    "blender_at_least", "build_scene", "camera_effect_warnings", "camera_from_object", "check_resolution",
    "corner_colors", "corner_normals", "corner_tangents", "image_with_nodes", "lights_from_scene",
    "mesh_from_object", "modifier_render_settings", "modifier_warnings", "normal_map_image", "normal_map_source",
    "occluder_meshes", "occluder_objects", "active_visibility_warnings", "disabled_in_renders",
    "parameter_images", "parameter_sources", "principled_params_of", "ray_visibility",
    "render_evaluated_mesh", "render_resolution", "scene_camera", "scene_luminance", "shader_node_tree",
    "slot_materials", "surface_of", "texture_from_image_node", "unread_inputs", "unrendered_objects_warning",
    "world_color_of", "world_visibility", "environment_of",
]


@dataclass
class Extraction:
    """What :func:`build_scene` produces.

    Attributes
    ----------
    scene : parasat.scene.Scene
    resolution : (int, int)
        ``(width, height)`` in pixels.
    warnings : list of str
        Non-fatal problems to report to the user.
    object_name : str
    """

    scene: object
    resolution: tuple
    warnings: List[str] = field(default_factory=list)
    object_name: str = ""


def _object_to_render(context, obj):
    """*obj*, or the active object; it must be a mesh object."""
    if obj is None:
        obj = context.view_layer.objects.active if context.view_layer else None
    if obj is None:
        raise ExtractionError("no active object: select the mesh to render (click it in the viewport or outliner)")
    if obj.type != "MESH":
        raise ExtractionError(f"active object {obj.name!r} is a {obj.type.lower()}, not a mesh")
    return obj


def _check_one_per_object(obj, slots: SlotMaterials, warnings) -> None:
    """The slots must agree on the colour attribute and the normal maps' UV map (the mesh
    carries one of each); reports an object none of whose slots is textured."""
    if len(set(slots.color_names)) > 1:
        raise ExtractionError(f"object {obj.name!r}: its materials read different colour attributes "
                              f"{sorted(set(slots.color_names))}; parasat reads one per object")
    if len(set(slots.tangent_uvs)) > 1:
        raise ExtractionError(f"object {obj.name!r}: its normal maps use different UV maps "
                              f"{sorted(set(slots.tangent_uvs))}; parasat reads one tangent frame per object")
    if slots.textured == 0:
        warnings.append(f"object {obj.name!r}: no image texture feeds the surface colour of its material(s); "
                        f"rendering the base colour")


def _active_mesh(context, obj, slots: SlotMaterials, warnings):
    """The rendered object's core mesh with the corner colours and tangents its materials read.

    Where Blender cannot compute the tangents (n-gons) the normal maps are dropped from
    ``slots.materials``, with a warning.
    """
    mesh = mesh_from_object(context, obj, slots.uv_names, slots.color_names[0] if slots.color_names else None,
                            slots.tangent_uvs[0] if slots.tangent_uvs else False)
    if slots.tangent_uvs and mesh.tangents is None:
        warnings.append(f"object {obj.name!r}: Blender cannot compute the tangents its normal map needs (a face "
                        f"has more than four corners), so the normal map is not applied; add a Triangulate "
                        f"modifier to render it")
        for material in slots.materials:
            material.normal_map = None
    return mesh


def build_scene(context, settings, obj=None) -> Extraction:
    """Extract the core scene for the active mesh object of *context*.

    Parameters
    ----------
    context : bpy.types.Context
    settings : ParasatSettings
        ``scene.parasat`` (resolution override; ``occluders``: what the other visible
        mesh objects do, see :func:`occluder_meshes`). The active mesh is
        ``scene.meshes[0]``, occluders follow.
    obj : bpy.types.Object, optional
        The object to render; default the active object.

    Returns
    -------
    Extraction

    Raises
    ------
    ExtractionError
        No active object, not a mesh, no camera, no UV map, image problems,
        resolution beyond :data:`MAX_RENDER_PIXELS`.
    """
    scene = context.scene
    obj = _object_to_render(context, obj)
    cam_obj = scene_camera(scene)
    width, height = render_resolution(scene, settings)
    check_resolution(width, height)
    warnings = []
    # Scripts may edit data without tagging it (e.g. uv_layers.remove): re-evaluate the object.
    obj.update_tag(refresh={"OBJECT", "DATA"})
    depsgraph = context.evaluated_depsgraph_get()
    slots = slot_materials([slot.material for slot in obj.evaluated_get(depsgraph).material_slots] or [None],
                           warnings)
    _check_one_per_object(obj, slots, warnings)
    warnings.extend(modifier_warnings(obj))
    warnings.extend(active_visibility_warnings(obj))
    warnings.extend(camera_effect_warnings(scene))
    mesh = _active_mesh(context, obj, slots, warnings)
    camera = camera_from_object(cam_obj.evaluated_get(depsgraph), width, height, scene)
    lights = lights_from_scene(scene, depsgraph, warnings)
    world = world_color_of(scene, warnings)  # looked up here at call time (tests replace it)
    environment = environment_of(scene, warnings)
    if environment is not None:  # the map replaces the Background colour; its mean is the core's world_color
        world = environment.mean_radiance()
    if settings.occluders == "none":
        warnings.extend(unrendered_objects_warning(context, obj, camera))
    materials = slots.materials
    meshes = [mesh] + occluder_meshes(context, obj, depsgraph, settings.occluders, materials, warnings)
    core_scene = Scene(camera=camera, meshes=meshes, materials=materials, lights=lights, world_color=world,
                       name=f"{scene.name}/{obj.name}", warnings=list(warnings),
                       film_transparent=bool(scene.render.film_transparent), environment=environment,
                       **world_visibility(scene))
    return Extraction(scene=core_scene, resolution=(width, height), warnings=warnings, object_name=obj.name)
