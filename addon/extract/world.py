"""The scene's world -> the core's constant background colour (``Scene.world_color``)."""
from __future__ import annotations

import numpy as np

from .nodes import upstream
from .versions import shader_node_tree


def world_color_of(scene, warnings) -> np.ndarray:
    """The background colour, linear RGB, as the world lights the scene in Cycles.

    Parameters
    ----------
    scene : bpy.types.Scene
    warnings : list of str
        Extended when the Background node is driven by links, or the world's surface is
        not a Background node.

    Returns
    -------
    numpy.ndarray
        float64 (3,): the Background node's colour times its strength; black for no world
        or nothing on the World Output's Surface; ``world.color`` without a node tree or
        with an unsupported surface node.
    """
    world = scene.world
    if world is None:
        return np.zeros(3)
    tree = shader_node_tree(world)
    if tree is not None:
        out = tree.get_output_node("CYCLES")
        if out is not None:
            node, _ = upstream(out.inputs["Surface"])
            if node is not None and node.type == "BACKGROUND":
                col, strength = node.inputs["Color"], node.inputs["Strength"]
                if col.is_linked or strength.is_linked:
                    warnings.append(f"world {world.name!r}: the Background colour/strength is driven by node "
                                    f"links, which parasat does not evaluate; using the socket values")
                return np.array(tuple(col.default_value)[:3], dtype=np.float64) * float(strength.default_value)
            if node is None:
                return np.zeros(3)
            warnings.append(f"world {world.name!r}: surface node {node.bl_label!r} is not supported; using the "
                            f"world's viewport colour")
    return np.array(tuple(world.color)[:3], dtype=np.float64)


def world_visibility(scene) -> dict:
    """The world's Cycles Ray Visibility as core scene fields: ``world_camera``,
    ``world_diffuse``, ``world_glossy`` (all True without a world)."""
    world = scene.world
    vis = getattr(world, "cycles_visibility", None) if world is not None else None
    if vis is None:
        return {"world_camera": True, "world_diffuse": True, "world_glossy": True}
    return {"world_camera": bool(vis.camera), "world_diffuse": bool(vis.diffuse), "world_glossy": bool(vis.glossy)}
