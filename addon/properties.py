"""Render settings stored on the scene: ``scene.parasat`` (a PropertyGroup).

The render settings' properties (filter, tolerance, edges, split, Jacobian, the
filters' options ...) are made from the core's declaration by
:func:`settings_bridge.property_definitions` (defaults, ranges, tooltips: see
:mod:`parasat.settings`); this module adds what belongs to the add-on alone: the
occluders, the resolution override, the output image and paths, and the last render's
summary. register() imports the core before this module.
"""
from __future__ import annotations

import bpy
from bpy.props import BoolProperty, EnumProperty, IntProperty, StringProperty

from .settings_bridge import property_definitions

#: What the other visible mesh objects do (the core's ``parasat.scene.OCCLUDER_MODES``).
OCCLUDER_ITEMS = (
    ("none", "None", "Render the active mesh alone; other objects are ignored"),
    ("holdout", "Holdout", "Other visible meshes hide what is behind them and leave a transparent hole "
                           "(alpha 0) where they are in front, as Blender's object holdout"),
    ("render", "Render", "Other visible meshes are rendered too, with their own materials"),
)

DEFAULT_IMAGE_NAME = "parasat_render"

#: Path properties that accept Blender's "//" (relative to the .blend); the option exists from 4.5 on.
_RELATIVE_PATH = {"PATH_SUPPORTS_BLEND_RELATIVE"} if bpy.app.version >= (4, 5, 0) else set()


class ParasatSettings(bpy.types.PropertyGroup):
    """parasat settings of one scene (``scene.parasat``)."""

    # Render by default: with other meshes in view it matches Cycles (tests/bench/bench_occluders.py,
    # 128 x 96, three meshes and a sun: whole-image RMSE 0.0042 against None's 0.126, in 0.43 s
    # against 0.14 s; Cycles 16 spp 0.0105 in 0.25 s); None renders the active mesh alone, and warns.
    occluders: EnumProperty(
        name="Occluders", items=OCCLUDER_ITEMS, default="render",
        description="What the other visible mesh objects do (the active mesh is always rendered; "
                    "Render, the default, renders what the camera sees)")
    use_resolution_override: BoolProperty(
        name="Override Resolution", default=False,
        description="Render at the size below instead of the scene's render resolution x percentage")
    resolution_x: IntProperty(name="Width", default=640, min=1, max=65536, subtype="PIXEL")
    resolution_y: IntProperty(name="Height", default=480, min=1, max=65536, subtype="PIXEL")
    image_name: StringProperty(name="Image", default=DEFAULT_IMAGE_NAME,
                               description="Name of the float image the render is written to")
    exr_path: StringProperty(name="EXR", default="", subtype="FILE_PATH", options=_RELATIVE_PATH,
                             description="Optional: also write the render to this OpenEXR file")
    animation_path: StringProperty(
        name="Animation", default="//parasat/frame_####.exr", subtype="FILE_PATH", options=_RELATIVE_PATH,
        description="Render Animation writes one OpenEXR file per frame here; #### becomes the frame number "
                    "(as in Blender's output path)")
    # Written by the operator after a successful render (read-only in the panel).
    last_plan: StringProperty(name="Plan", default="")
    last_time: StringProperty(name="Time", default="")
    last_image: StringProperty(name="Last Image", default="")
    last_summary: StringProperty(name="Summary", default="",
                                 description="Short lines on the last render: image, size, filter, time, pixel counts")
    last_warnings: StringProperty(name="Warnings", default="", description="The last render's warnings, one a line")
    last_plan_text: StringProperty(name="Plan Text", default="",
                                   description="The Text datablock holding the last render's full plan")


# the render settings' properties first (the panel's order), then the add-on's own
ParasatSettings.__annotations__ = {**property_definitions(), **ParasatSettings.__annotations__}

CLASSES = (ParasatSettings,)


def register():
    for cls in CLASSES:
        bpy.utils.register_class(cls)
    bpy.types.Scene.parasat = bpy.props.PointerProperty(type=ParasatSettings)


def unregister():
    del bpy.types.Scene.parasat
    for cls in reversed(CLASSES):
        bpy.utils.unregister_class(cls)
