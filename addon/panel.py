"""The parasat panel: Properties editor > Render tab, and the 3D viewport's sidebar (N) > parasat tab.

Both panels draw the same thing (:func:`draw_panel`): the settings, the two render
buttons, and the last render's short summary, its warnings word-wrapped in full and a
button that opens the full plan (the Text datablock ``parasat plan``).
"""
from __future__ import annotations

import textwrap

import bpy

from .extract import render_resolution

#: Render Animation asks before rendering more frames than this (the button shows the count).
CONFIRM_FRAMES = 50

#: Width of the Properties editor in the default Layout workspace, in pixels at UI scale 1
#: (used when the panel is drawn without a region, e.g. in tests).
DEFAULT_REGION_WIDTH = 300

#: Average width of a character of Blender's interface font at UI scale 1, in pixels
#: (generous, so a wrapped line is not cut), and the panel's margins.
CHAR_WIDTH = 7.0
PANEL_MARGIN = 40


def wrap_width(region_width: float, ui_scale: float = 1.0) -> int:
    """How many characters fit on one label line of a panel *region_width* pixels wide.

    Parameters
    ----------
    region_width : float
        The region's width in pixels (``context.region.width``).
    ui_scale : float, optional
        Preferences > Interface > Resolution Scale (``preferences.system.ui_scale``); 0 or
        less (background mode) counts as 1.

    Returns
    -------
    int
        At least 16.
    """
    scale = float(ui_scale) if ui_scale and ui_scale > 0 else 1.0  # 0 in background mode
    return max(16, int((float(region_width) - PANEL_MARGIN * scale) / (CHAR_WIDTH * scale)))


def wrap_lines(text: str, width: int) -> list:
    """*text* word-wrapped into lines of at most *width* characters (each line of *text* is
    wrapped on its own; a word longer than *width* is broken; nothing is dropped)."""
    out = []
    for line in text.splitlines():
        out.extend(textwrap.wrap(line, width=width, break_long_words=True, break_on_hyphens=False) or [""])
    return out


def frame_count(scene) -> int:
    """Number of frames Render Animation renders: the scene's range with its step
    (:func:`frames.frame_numbers`, as the operator counts them)."""
    from .frames import frame_numbers

    return len(frame_numbers(scene.frame_start, scene.frame_end, max(1, int(scene.frame_step))))


def _label_width(context) -> int:
    region = getattr(context, "region", None)
    width = region.width if region is not None and region.width > 1 else DEFAULT_REGION_WIDTH
    return wrap_width(width, context.preferences.system.ui_scale)


def draw_last_render(layout, context, settings):
    """The "Last render" box: summary lines, the warnings wrapped in full, the Full Plan button."""
    box = layout.box()
    box.label(text="Last render", icon="INFO")
    width = _label_width(context)
    summary = settings.last_summary or f"{settings.last_image} ({settings.last_time})"
    col = box.column(align=True)
    for line in wrap_lines(summary, width):
        col.label(text=line)
    warnings = [w for w in settings.last_warnings.splitlines() if w.strip()]
    col.label(text=f"{len(warnings)} warning{'' if len(warnings) == 1 else 's'}" if warnings else "no warnings",
              icon="ERROR" if warnings else "CHECKMARK")
    for text in warnings:
        wcol = box.column(align=True)
        for line in wrap_lines(text, width - 2):
            wcol.label(text=line)
    box.operator("parasat.show_plan", icon="TEXT")


def draw_render_settings(layout, settings):
    """The render settings, as the core declares them (:func:`settings_bridge.addon_settings`).
    Every setting is drawn whatever the filter, so the layout (and the buttons below it)
    never moves; another filter's options, and ``central_step`` unless the Jacobian is
    central differences, are greyed out. A setting that may be None is a switch and its
    value (greyed out when off)."""
    from .settings_bridge import addon_settings, property_names, used_by

    for s in addon_settings():
        names = property_names(s.name)
        in_use = used_by(s, settings.method) and (s.name != "central_step" or settings.jacobian == "central")
        if s.kind.startswith("optional_"):
            row = layout.row(heading=settings.bl_rna.properties[names[1]].name)
            row.active = in_use
            row.prop(settings, names[0], text="")
            value = row.row()
            value.active = in_use and bool(getattr(settings, names[0]))
            value.prop(settings, names[1], text="")
            continue
        group = layout.column(align=len(names) > 1)
        group.active = in_use
        for name in names:
            group.prop(settings, name)


def draw_panel(layout, context):
    """Everything the parasat panels show (shared by the Properties and the sidebar panel)."""
    settings = context.scene.parasat
    layout.use_property_split = True
    layout.use_property_decorate = False
    col = layout.column()
    draw_render_settings(col, settings)
    col.prop(settings, "occluders")
    col.separator()
    col.column(heading="Resolution").prop(settings, "use_resolution_override", text="Override")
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
    from .operators import PARASAT_OT_render, PARASAT_OT_render_animation

    busy = "Rendering ... (Esc cancels)"
    layout.operator("parasat.render", icon="RENDER_STILL",
                    text=busy if PARASAT_OT_render._running else "Render Active Mesh")
    anim = layout.column()
    anim.use_property_split = True
    anim.prop(settings, "animation_path")
    scene = context.scene
    anim.label(text=f"Frames {scene.frame_start}-{scene.frame_end}"
                    + (f" step {scene.frame_step}" if scene.frame_step != 1 else "") + " (scene)")
    n = frame_count(scene)
    anim.operator("parasat.render_animation", icon="RENDER_ANIMATION",
                  text=busy if PARASAT_OT_render_animation._running
                  else f"Render Animation ({n} frame{'' if n == 1 else 's'})")
    if settings.last_plan:
        draw_last_render(layout, context, settings)


class _ParasatPanel:
    """What both parasat panels share: the label and :func:`draw_panel`."""

    bl_label = "parasat"

    def draw(self, context):
        draw_panel(self.layout, context)


class PARASAT_PT_render(_ParasatPanel, bpy.types.Panel):
    """parasat settings, the render buttons and the last render's summary (Properties > Render)."""

    bl_idname = "PARASAT_PT_render"
    bl_space_type = "PROPERTIES"
    bl_region_type = "WINDOW"
    bl_context = "render"


class PARASAT_PT_sidebar(_ParasatPanel, bpy.types.Panel):
    """The same panel in the 3D viewport's sidebar (N), tab "parasat"."""

    bl_idname = "PARASAT_PT_sidebar"
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "parasat"


CLASSES = (PARASAT_PT_render, PARASAT_PT_sidebar)


def register():
    for cls in CLASSES:
        bpy.utils.register_class(cls)


def unregister():
    for cls in reversed(CLASSES):
        bpy.utils.unregister_class(cls)
