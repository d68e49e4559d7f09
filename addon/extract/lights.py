"""Blender light objects -> core :class:`parasat.scene.Light` (sun, point and spot lights)."""
from __future__ import annotations

from parasat.scene import Light

from .common import matrix_to_numpy

#: Light types the core renders; the others (AREA) are skipped with a warning.
SUPPORTED_LIGHTS = ("SUN", "POINT", "SPOT")


def lights_from_scene(scene, depsgraph, warnings):
    """Core lights of the scene's light objects that render.

    Parameters
    ----------
    scene : bpy.types.Scene
    depsgraph : bpy.types.Depsgraph
        The lights are read evaluated (drivers and animation applied).
    warnings : list of str
        Extended with one warning per skipped light (area lights).

    Returns
    -------
    list of parasat.scene.Light
        Colour linear RGB; power as Blender's (watts for point and spot lights,
        irradiance strength in W/m^2 for the sun); spot size (full cone angle, radians)
        and blend (0..1); ``matrix_world`` (sun and spot shine down their local -Z).
    """
    lights = []
    for obj in scene.objects:
        if obj.type != "LIGHT" or obj.hide_render:
            continue
        ev = obj.evaluated_get(depsgraph)
        data = ev.data
        if data.type not in SUPPORTED_LIGHTS:
            warnings.append(f"light {obj.name!r}: {data.type.lower()} lights are not supported; skipped")
            continue
        kwargs = {}
        if data.type == "SPOT":
            kwargs = {"spot_size": float(data.spot_size), "spot_blend": float(data.spot_blend)}
        lights.append(Light(type=data.type, color=tuple(data.color), power=float(data.energy),
                            matrix_world=matrix_to_numpy(ev.matrix_world), **kwargs))
    return lights
