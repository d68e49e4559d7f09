"""The scene's world -> the core's background: a uniform colour (``Scene.world_color``) or an
HDRI (``Scene.environment``, :class:`parasat.environment.EnvironmentMap`).

An HDRI world is World Output <- Background, whose Color is an Environment Texture node
(equirectangular projection) whose Vector is unlinked, or a Texture Coordinate node's
Generated output, directly or through one Mapping node (its rotation is read; a location
or a non-uniform scale is reported). Anything else feeding the Background is reported,
naming the node, and the socket values are used.
"""
from __future__ import annotations

import mathutils
import numpy as np
from parasat.environment import EnvironmentMap

from .images import _still_texture, texels_as_cycles  # the image decoding the materials use
from .nodes import upstream
from .versions import shader_node_tree

#: Environment Texture interpolations the core models (the others are rendered as Linear).
_ENV_INTERPOLATIONS = {"Closest": "Closest", "Linear": "Linear", "Cubic": "Linear", "Smart": "Linear"}


def _background_node(world):
    """The Background node on the world's Cycles output, ``False`` for nothing on the
    Surface, None without a node tree or output; plus the other surface node if any."""
    tree = shader_node_tree(world)
    if tree is None:
        return None, None
    out = tree.get_output_node("CYCLES")
    if out is None:
        return None, None
    node, _ = upstream(out.inputs["Surface"])
    if node is None:
        return False, None
    if node.type == "BACKGROUND":
        return node, None
    return None, node


def world_color_of(scene, warnings) -> np.ndarray:
    """The background colour, linear RGB, as the world lights the scene in Cycles.

    Parameters
    ----------
    scene : bpy.types.Scene
    warnings : list of str
        Extended when the Background node is driven by links other than an environment
        texture (:func:`environment_of`), or the world's surface is not a Background node.

    Returns
    -------
    numpy.ndarray
        float64 (3,): the Background node's colour times its strength; black for no world
        or nothing on the World Output's Surface; ``world.color`` without a node tree or
        with an unsupported surface node. For an HDRI world (:func:`environment_of`) the
        socket values, which the environment map replaces (its mean radiance is what the
        core's ``world_color`` then holds).
    """
    world = scene.world
    if world is None:
        return np.zeros(3)
    node, other = _background_node(world)
    if node is False:
        return np.zeros(3)
    if node is not None:
        col, strength = node.inputs["Color"], node.inputs["Strength"]
        fed, _ = upstream(col)
        env_fed = fed is not None and fed.type == "TEX_ENVIRONMENT"
        if (col.is_linked and not env_fed) or strength.is_linked:
            what = fed.bl_label if (col.is_linked and fed is not None and not env_fed) else "a link"
            warnings.append(f"world {world.name!r}: the Background colour/strength is driven by {what!r} node "
                            f"link(s), which parasat does not evaluate; using the socket values")
        return np.array(tuple(col.default_value)[:3], dtype=np.float64) * float(strength.default_value)
    if other is not None:
        warnings.append(f"world {world.name!r}: surface node {other.bl_label!r} is not supported; using the "
                        f"world's viewport colour")
    return np.array(tuple(world.color)[:3], dtype=np.float64)


def _mapping_rotation(node, world_name, warnings) -> np.ndarray:
    """World direction -> map direction (3, 3) of a Mapping node on the texture's Vector."""
    kind = node.vector_type
    if any(node.inputs[k].is_linked for k in ("Vector", "Location", "Rotation", "Scale")
           if k in node.inputs and k != "Vector"):
        warnings.append(f"world {world_name!r}: Mapping node {node.name!r} has linked inputs, which parasat does "
                        f"not evaluate; using the socket values")
    rot = np.array(mathutils.Euler(tuple(node.inputs["Rotation"].default_value), "XYZ").to_matrix(),
                   dtype=np.float64)
    scale = np.array(tuple(node.inputs["Scale"].default_value), dtype=np.float64) if "Scale" in node.inputs \
        else np.ones(3)
    loc = np.array(tuple(node.inputs["Location"].default_value), dtype=np.float64) if "Location" in node.inputs \
        else np.zeros(3)
    if kind in ("POINT", "TEXTURE") and np.any(loc != 0.0):
        warnings.append(f"world {world_name!r}: Mapping node {node.name!r}: a location is not simulated for an "
                        f"environment texture (only the rotation is); ignoring it")
    if np.ptp(scale) > 1e-6 * max(np.abs(scale).max(), 1e-300) or np.any(scale <= 0.0):
        warnings.append(f"world {world_name!r}: Mapping node {node.name!r}: a non-uniform or negative scale is not "
                        f"simulated for an environment texture (only the rotation is); ignoring it")
    return rot.T if kind == "TEXTURE" else rot


def _vector_rotation(env_node, world_name, warnings) -> np.ndarray:
    """The map rotation of what feeds the Environment Texture's Vector (identity: unlinked or
    Generated coordinates); other sources are reported and ignored."""
    node, out = upstream(env_node.inputs["Vector"])
    rotation = np.eye(3)
    if node is not None and node.type == "MAPPING":
        rotation = _mapping_rotation(node, world_name, warnings)
        node, out = upstream(node.inputs["Vector"])
    if node is None or (node.type == "TEX_COORD" and out.name == "Generated"):
        return rotation
    what = f"{node.bl_label!r}" + (f" output {out.name!r}" if out is not None else "")
    warnings.append(f"world {world_name!r}: the Environment Texture {env_node.name!r} Vector comes from {what}, "
                    f"which parasat does not evaluate; using the view direction (Generated)")
    return rotation


class _EnvironmentTexels:
    """The texture maker :func:`addon.extract.images._still_texture` calls: the linear
    colour Cycles looks up (alpha associated, sRGB decoded), no alpha output used."""

    def __init__(self, image, label, warnings):
        self.image, self.label, self.warnings = image, label, warnings

    def texture(self, raw, name, source):
        kwargs, _ = texels_as_cycles(raw, self.image, False, False, self.label, self.warnings)
        return kwargs["pixels"][:, :, :3], source


def environment_of(scene, warnings):
    """The HDRI world of *scene* as a core :class:`~parasat.environment.EnvironmentMap`, or
    None when the world is not Background <- Environment Texture.

    Parameters
    ----------
    scene : bpy.types.Scene
    warnings : list of str
        Extended with what is not simulated (mirror-ball projection: None is returned and
        the uniform colour renders; Cubic/Smart interpolation; a Mapping location or
        non-uniform scale; other nodes on the Vector; a linked Strength; no image).

    Returns
    -------
    EnvironmentMap or None
        Pixels linear RGB as Cycles reads them (8-bit sRGB decoded, float images as
        Blender holds them, colour associated with alpha), the Mapping rotation, the
        Background Strength, the node's interpolation.

    Raises
    ------
    addon.extract.common.ExtractionError
        A missing or unreadable image file.
    """
    world = scene.world
    if world is None:
        return None
    node, _ = _background_node(world)
    if not node:
        return None
    env_node, _ = upstream(node.inputs["Color"])
    if env_node is None or env_node.type != "TEX_ENVIRONMENT":
        return None
    label = f"world {world.name!r}: Environment Texture {env_node.name!r}"
    if env_node.projection != "EQUIRECTANGULAR":
        warnings.append(f"{label}: projection {env_node.projection!r} is not supported (equirectangular only); "
                        f"rendering the Background colour")
        return None
    image = env_node.image
    if image is None:
        warnings.append(f"{label} has no image; rendering the Background colour")
        return None
    interpolation = _ENV_INTERPOLATIONS.get(env_node.interpolation, "Linear")
    if env_node.interpolation not in ("Closest", "Linear"):
        warnings.append(f"{label}: interpolation {env_node.interpolation!r} is rendered as 'Linear'")
    pixels, _ = _still_texture(image, f"world {world.name}", _EnvironmentTexels(image, label, warnings))
    bad = ~np.isfinite(pixels) | (pixels < 0.0)
    if bad.any():
        warnings.append(f"{label}: {int(bad.sum())} NaN, infinite or negative texel value(s) rendered as 0")
        pixels = np.where(bad, 0.0, pixels)
    return EnvironmentMap(pixels=pixels, rotation=_vector_rotation(env_node, world.name, warnings),
                          strength=max(float(node.inputs["Strength"].default_value), 0.0),
                          interpolation=interpolation, name=image.name)


def world_visibility(scene) -> dict:
    """The world's Cycles Ray Visibility as core scene fields: ``world_camera``,
    ``world_diffuse``, ``world_glossy`` (all True without a world)."""
    world = scene.world
    vis = getattr(world, "cycles_visibility", None) if world is not None else None
    if vis is None:
        return {"world_camera": True, "world_diffuse": True, "world_glossy": True}
    return {"world_camera": bool(vis.camera), "world_diffuse": bool(vis.diffuse), "world_glossy": bool(vis.glossy)}
