"""Render settings stored on the scene: ``scene.parasat`` (a PropertyGroup)."""
from __future__ import annotations

import bpy
from bpy.props import BoolProperty, EnumProperty, FloatProperty, IntProperty, StringProperty

#: Filter methods offered in the UI (the core's ``parasat.filters.METHODS``).
FILTER_ITEMS = (
    ("point", "Point", "One nearest-texel sample per pixel (aliases)"),
    ("bilinear", "Bilinear", "Bilinear interpolation at the pixel centre (aliases)"),
    ("mipmap", "Mip-map", "Williams trilinear mip-map (isotropic, blurs oblique views)"),
    ("sat", "SAT", "Crow summed-area table over the footprint's bounding box"),
    ("msat", "Modified SAT", "Summed-area table corrected by rectangle subdivision of the parallelogram"),
    ("ewa", "EWA", "Heckbert elliptical weighted average on a mip pyramid"),
    ("exact", "Exact", "Exact box-filtered integral over the pixel parallelogram (reference)"),
)

JACOBIAN_ITEMS = (
    ("analytic", "Analytic", "Exact derivative of the projective screen-to-texture map"),
    ("central", "Central differences", "The paper's central differences of the screen-to-texture map"),
    ("quad", "Exact quad", "Filter the exact projective preimage quad of each pixel (exact integral)"),
)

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


def _msat_options():
    """The core's declared msat options (defaults, ranges, help) by name; register()
    imports the core before this module."""
    from parasat.filters import option_specs

    return {opt.name: opt for opt in option_specs("msat")}


_MSAT = _msat_options()
_SUB, _K = _MSAT["subdivisions"], _MSAT["k"]


def _default_tolerance():
    """The core's default accuracy knob (:data:`parasat.plan.DEFAULT_TOLERANCE`)."""
    from parasat.plan import DEFAULT_TOLERANCE

    return float(DEFAULT_TOLERANCE)


class ParasatSettings(bpy.types.PropertyGroup):
    """parasat settings of one scene (``scene.parasat``)."""

    method: EnumProperty(name="Filter", items=FILTER_ITEMS, default="msat",
                         description="Texture filter used over each pixel's footprint")
    sub_i: IntProperty(name="Sub I", default=int(_SUB.default[0]), min=int(_SUB.low), max=int(_SUB.high),
                       soft_max=64, description="Subdivisions per corner triangle when S/T <= k (thin footprints)")
    sub_j: IntProperty(name="Sub J", default=int(_SUB.default[1]), min=int(_SUB.low), max=int(_SUB.high),
                       soft_max=64, description="Subdivisions per corner triangle when S/T > k")
    k: FloatProperty(name="k", default=float(_K.default), min=float(_K.low), max=float(_K.high),
                     description="Threshold on parallelogram area / bounding-box area choosing Sub I or Sub J")
    tolerance: FloatProperty(name="Tolerance", default=_default_tolerance(), min=1e-6, max=1.0, precision=4,
                             step=0.01,
                             description="Accuracy against time, as a fraction of the texture's value range: msat's "
                                         "staircase, the split of perspective pixels, the cheap part of edge "
                                         "pixels, which bends of faceted surfaces count as edges and, from 0.2, "
                                         "one colour per smooth surface in an edge pixel (smaller is more "
                                         "accurate and slower)")
    exact_edges: BoolProperty(name="Exact Edges", default=True,
                              description="Resolve pixels at silhouettes, occlusions, material borders and UV seams "
                                          "exactly (off: one coverage sample per pixel)")
    jacobian: EnumProperty(name="Jacobian", items=JACOBIAN_ITEMS, default="analytic",
                           description="How the screen-to-texture Jacobian is obtained")
    occluders: EnumProperty(
        name="Occluders", items=OCCLUDER_ITEMS, default="none",
        description="What the other visible mesh objects do (the active mesh is always rendered)")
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


CLASSES = (ParasatSettings,)


def register():
    for cls in CLASSES:
        bpy.utils.register_class(cls)
    bpy.types.Scene.parasat = bpy.props.PointerProperty(type=ParasatSettings)


def unregister():
    del bpy.types.Scene.parasat
    for cls in reversed(CLASSES):
        bpy.utils.unregister_class(cls)
