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

DEFAULT_IMAGE_NAME = "parasat_render"


def _msat_defaults():
    """The core's msat defaults ((I, J), k); register() imports the core before this module."""
    from parasat.filters import msat

    (sub_i, sub_j), k = msat.DEFAULT_SUBDIVISIONS, msat.DEFAULT_K
    return int(sub_i), int(sub_j), float(k)


_SUB_I, _SUB_J, _K = _msat_defaults()


def _default_tolerance():
    """The core's default accuracy knob (:data:`parasat.plan.DEFAULT_TOLERANCE`)."""
    from parasat.plan import DEFAULT_TOLERANCE

    return float(DEFAULT_TOLERANCE)


class ParasatSettings(bpy.types.PropertyGroup):
    """parasat settings of one scene (``scene.parasat``)."""

    method: EnumProperty(name="Filter", items=FILTER_ITEMS, default="msat",
                         description="Texture filter used over each pixel's footprint")
    sub_i: IntProperty(name="Sub I", default=_SUB_I, min=1, max=64,
                       description="Subdivisions per corner triangle when S/T <= k (thin footprints)")
    sub_j: IntProperty(name="Sub J", default=_SUB_J, min=1, max=64,
                       description="Subdivisions per corner triangle when S/T > k")
    k: FloatProperty(name="k", default=_K, min=0.0, max=1.0,
                     description="Threshold on parallelogram area / bounding-box area choosing Sub I or Sub J")
    tolerance: FloatProperty(name="Tolerance", default=_default_tolerance(), min=1e-6, max=1.0, precision=4,
                             step=0.01,
                             description="Accuracy against time, as a fraction of the texture's value range: msat's "
                                         "staircase, the split of perspective pixels and the cheap part of edge "
                                         "pixels (smaller is more accurate and slower)")
    exact_edges: BoolProperty(name="Exact Edges", default=True,
                              description="Resolve pixels at silhouettes, occlusions, material borders and UV seams "
                                          "exactly (off: one coverage sample per pixel)")
    jacobian: EnumProperty(name="Jacobian", items=JACOBIAN_ITEMS, default="analytic",
                           description="How the screen-to-texture Jacobian is obtained")
    use_resolution_override: BoolProperty(
        name="Override Resolution", default=False,
        description="Render at the size below instead of the scene's render resolution x percentage")
    resolution_x: IntProperty(name="Width", default=640, min=1, max=65536, subtype="PIXEL")
    resolution_y: IntProperty(name="Height", default=480, min=1, max=65536, subtype="PIXEL")
    image_name: StringProperty(name="Image", default=DEFAULT_IMAGE_NAME,
                               description="Name of the float image the render is written to")
    exr_path: StringProperty(name="EXR", default="", subtype="FILE_PATH",
                             description="Optional: also write the render to this OpenEXR file")
    # Written by the operator after a successful render (read-only in the panel).
    last_plan: StringProperty(name="Plan", default="")
    last_time: StringProperty(name="Time", default="")
    last_image: StringProperty(name="Last Image", default="")


CLASSES = (ParasatSettings,)


def register():
    for cls in CLASSES:
        bpy.utils.register_class(cls)
    bpy.types.Scene.parasat = bpy.props.PointerProperty(type=ParasatSettings)


def unregister():
    del bpy.types.Scene.parasat
    for cls in reversed(CLASSES):
        bpy.utils.unregister_class(cls)
