"""What differs between the Blender versions the add-on runs in (3.4, 4.x, 5.0), in one place.

The extraction modules ask these names instead of comparing ``bpy.app.version`` or
probing attributes themselves. Socket names that changed between 3.x and 4.x (the
Principled BSDF's) are read by trying the 4.x name first, then the 3.x one
(:func:`addon.extract.nodes.socket_named`); that is a property of the node, not of the
running Blender, and stays with the code that reads the node.
"""
from __future__ import annotations

import bpy

#: The running Blender, ``(major, minor, patch)``.
BLENDER_VERSION = tuple(bpy.app.version[:3])


def blender_at_least(major: int, minor: int = 0, patch: int = 0) -> bool:
    """True when the running Blender is version ``major.minor.patch`` or newer.

    Parameters
    ----------
    major, minor, patch : int
        The version to compare with (``blender_at_least(4, 1)``: 4.1.0 or newer).

    Returns
    -------
    bool
    """
    return BLENDER_VERSION >= (int(major), int(minor), int(patch))


#: Blender 5.0 renders every material and world through its node tree: ``use_nodes`` is
#: deprecated there (reading it warns) and ``world.use_nodes = False`` is ignored.
NODE_TREES_ALWAYS_ON = blender_at_least(5, 0)

#: Blender 4.1+ resolves shading normals per corner itself (``Mesh.corner_normals``, and
#: ``Mesh.normals_domain`` says whether any face is smooth); 3.x computes split normals with
#: ``Mesh.calc_normals_split()`` into ``loops[].normal``.
MESH_CORNER_NORMALS = blender_at_least(4, 1)


def shader_node_tree(idblock):
    """The node tree Cycles renders a material or world with, or None.

    Parameters
    ----------
    idblock : bpy.types.Material or bpy.types.World

    Returns
    -------
    bpy.types.ShaderNodeTree or None
        ``idblock.node_tree``; None when it has none, or before Blender 5.0 when its
        ``use_nodes`` is off (then Cycles uses the datablock's plain colour). From 5.0 on
        ``use_nodes`` is not read (deprecated, and node trees are always on).
    """
    if not NODE_TREES_ALWAYS_ON and not idblock.use_nodes:
        return None
    return idblock.node_tree


#: Parasat's (and Cycles') default shadow terminator geometry offset.
DEFAULT_TERMINATOR_OFFSET = 0.1


def shadow_terminator_offset(obj) -> float:
    """The object's Shadow Terminator > Geometry Offset (Object Properties > Shading).

    Parameters
    ----------
    obj : bpy.types.Object

    Returns
    -------
    float
        ``Object.shadow_terminator_geometry_offset`` (a fraction of the triangle, 0 to 1)
        where Blender has it on the object (4.x, 5.0); :data:`DEFAULT_TERMINATOR_OFFSET`
        (0.1) where it has not (3.4 keeps the setting in ``Object.cycles``, which parasat
        does not read, so 3.4 renders always use the default).
    """
    return float(getattr(obj, "shadow_terminator_geometry_offset", DEFAULT_TERMINATOR_OFFSET))
