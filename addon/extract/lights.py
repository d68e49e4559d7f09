"""Blender light objects -> core :class:`parasat.scene.Light` (sun, point, spot and area
lights, with Cycles' ray visibility and Cast Shadow)."""
from __future__ import annotations

import math

from parasat.scene import Light

from .common import matrix_to_numpy

#: Light types the core renders.
SUPPORTED_LIGHTS = ("SUN", "POINT", "SPOT", "AREA")


def cast_shadow(data) -> bool:
    """The light's Cast Shadow: ``use_shadow`` (Blender 4.x and 5.0; Blender 3.4 keeps
    Cycles' own switch, ``data.cycles.cast_shadow``, beside it: both must be on)."""
    cycles = getattr(data, "cycles", None)  # absent from 4.x light datablocks
    return bool(data.use_shadow) and bool(getattr(cycles, "cast_shadow", True))


def _area_settings(obj, data, warnings) -> dict:
    """The core area-light fields of *data* (shape and sizes), warning about what the
    core does not simulate (a spread below 180 degrees, portals)."""
    spread = float(getattr(data, "spread", math.pi))
    if spread < math.pi - 1e-4:
        warnings.append(f"light {obj.name!r}: an area light spread of {math.degrees(spread):.0f} degrees is not "
                        f"simulated; it is rendered with 180 degrees (light leaves the whole front side)")
    return {"shape": data.shape, "size": float(data.size), "size_y": float(data.size_y)}


def _light_of(obj, ev, warnings):
    """The core light of one light object (evaluated *ev*), or None when it renders nothing."""
    data = ev.data
    if data.type == "AREA" and getattr(getattr(data, "cycles", None), "is_portal", False):
        warnings.append(f"light {obj.name!r}: a portal is a sampling hint in Cycles, not a light; skipped")
        return None
    kwargs = {"cast_shadow": cast_shadow(data), "diffuse": bool(obj.visible_diffuse),
              "glossy": bool(obj.visible_glossy)}
    if data.type == "SPOT":
        kwargs.update(spot_size=float(data.spot_size), spot_blend=float(data.spot_blend))
    if data.type == "AREA":
        kwargs.update(_area_settings(obj, data, warnings))
    return Light(type=data.type, color=tuple(data.color), power=float(data.energy),
                 matrix_world=matrix_to_numpy(ev.matrix_world), **kwargs)


def lights_from_scene(scene, depsgraph, warnings):
    """Core lights of the scene's light objects that render.

    Parameters
    ----------
    scene : bpy.types.Scene
    depsgraph : bpy.types.Depsgraph
        The lights are read evaluated (drivers and animation applied).
    warnings : list of str
        Extended with one warning per light type the core does not render and per
        setting it does not simulate (area light spread, portals).

    Returns
    -------
    list of parasat.scene.Light
        Colour linear RGB; power as Blender's (watts for point, spot and area lights,
        irradiance strength in W/m^2 for the sun); spot size (full cone angle, radians)
        and blend (0..1); area shape and sizes (world units before the object's scale);
        ``matrix_world`` (sun, spot and area lights shine down their local -Z); the
        object's Ray Visibility (diffuse, glossy) and the light's Cast Shadow.
    """
    lights = []
    for obj in scene.objects:
        if obj.type != "LIGHT" or obj.hide_render:
            continue
        ev = obj.evaluated_get(depsgraph)
        if ev.data.type not in SUPPORTED_LIGHTS:
            warnings.append(f"light {obj.name!r}: {ev.data.type.lower()} lights are not supported; skipped")
            continue
        light = _light_of(obj, ev, warnings)
        if light is not None:
            lights.append(light)
    return lights
