"""Properties editor > Render tab > parasat panel."""
from __future__ import annotations

import bpy

from .extract import render_resolution


class PARASAT_PT_render(bpy.types.Panel):
    """parasat settings, the render button and the last render's plan summary."""

    bl_label = "parasat"
    bl_idname = "PARASAT_PT_render"
    bl_space_type = "PROPERTIES"
    bl_region_type = "WINDOW"
    bl_context = "render"

    def draw(self, context):
        layout = self.layout
        settings = context.scene.parasat
        layout.use_property_split = True
        layout.use_property_decorate = False
        col = layout.column()
        col.prop(settings, "method")
        sub = col.column(align=True)
        sub.active = settings.method == "msat"
        sub.prop(settings, "sub_i")
        sub.prop(settings, "sub_j")
        sub.prop(settings, "k")
        col.prop(settings, "jacobian")
        col.prop(settings, "occluders")
        col.prop(settings, "tolerance")
        col.prop(settings, "exact_edges")
        col.separator()
        col.prop(settings, "use_resolution_override")
        if settings.use_resolution_override:
            res = col.column(align=True)
            res.prop(settings, "resolution_x")
            res.prop(settings, "resolution_y")
        else:
            w, h = render_resolution(context.scene, settings)
            col.label(text=f"Resolution: {w} x {h} (scene)")
        col.prop(settings, "image_name")
        col.prop(settings, "exr_path")
        layout.separator()
        layout.operator("parasat.render", icon="RENDER_STILL")
        anim = layout.column()
        anim.use_property_split = True
        anim.prop(settings, "animation_path")
        scene = context.scene
        anim.label(text=f"Frames {scene.frame_start}-{scene.frame_end}"
                        + (f" step {scene.frame_step}" if scene.frame_step != 1 else "") + " (scene)")
        anim.operator("parasat.render_animation", icon="RENDER_ANIMATION")
        if settings.last_plan:
            box = layout.box()
            box.label(text=f"Last render: {settings.last_image}  ({settings.last_time})")
            for line in settings.last_plan.splitlines():
                box.label(text=line)


CLASSES = (PARASAT_PT_render,)


def register():
    for cls in CLASSES:
        bpy.utils.register_class(cls)


def unregister():
    for cls in reversed(CLASSES):
        bpy.utils.unregister_class(cls)
