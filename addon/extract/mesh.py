"""Blender mesh objects -> core :class:`parasat.scene.Mesh`, evaluated as Cycles renders them.

Positions go to world space; per-corner data (UVs, shading normals, colours, tangents)
is read per triangle corner, ``(T, 3, ...)``; a mirrored object (negative determinant)
has its corners reversed so that front faces stay counter-clockwise.
"""
from __future__ import annotations

import contextlib
from dataclasses import dataclass
from typing import List, Optional

import numpy as np
from parasat.scene import MESH_FLAGS, Mesh

from .common import ExtractionError, matrix_to_numpy
from .versions import MESH_CORNER_NORMALS, shadow_terminator_offset


def uv_layer(mesh, name, object_name):
    """The UV layer *name* of *mesh* (None: the one Cycles renders with, ``active_render``).

    Parameters
    ----------
    mesh : bpy.types.Mesh
    name : str or None
    object_name : str
        Named in the errors.

    Returns
    -------
    bpy.types.MeshUVLoopLayer

    Raises
    ------
    ExtractionError
        The mesh has no UV map, or none called *name*.
    """
    layers = mesh.uv_layers
    if len(layers) == 0:
        raise ExtractionError(f"mesh object {object_name!r} has no UV map; add one (UV Editing) or unwrap it")
    if name is None:
        for layer in layers:
            if layer.active_render:
                return layer
        return layers.active or layers[0]
    layer = layers.get(name)
    if layer is None:
        raise ExtractionError(f"mesh object {object_name!r} has no UV map called {name!r} (named by a UV Map "
                              f"node); its UV maps are {[l.name for l in layers]}")
    return layer


def modifier_render_settings(obj):
    """The modifier settings of *obj* whose render value differs from the viewport's.

    Parameters
    ----------
    obj : bpy.types.Object

    Returns
    -------
    list of (bpy.types.Modifier, str, object)
        ``(modifier, attribute, render value)``: ``show_viewport`` takes ``show_render``;
        Subdivision Surface and Multires ``levels`` take ``render_levels``.
    """
    changes = []
    for mod in obj.modifiers:
        if mod.show_viewport != mod.show_render:
            changes.append((mod, "show_viewport", mod.show_render))
        if mod.type in ("SUBSURF", "MULTIRES") and mod.levels != mod.render_levels:
            changes.append((mod, "levels", mod.render_levels))
    return changes


@contextlib.contextmanager
def render_evaluated_mesh(context, obj):
    """The mesh of *obj* as Cycles renders it: modifiers at their render settings.

    Blender's Python depsgraph evaluates modifiers at their viewport settings; Cycles
    uses the render ones. For the duration of the ``with`` block every modifier of
    *obj* shows as it does in renders (:func:`modifier_render_settings`), the object is
    evaluated, and on exit the temporary mesh is freed and the user's settings are put
    back exactly (also after an exception). Nothing is saved or left tagged.

    This is the add-on's one way to get the render-evaluated mesh (the operator, the
    headless scripts and the export use it; call it once per frame for animations).

    Parameters
    ----------
    context : bpy.types.Context
    obj : bpy.types.Object, a mesh object (the original, not an evaluated copy).

    Yields
    ------
    (bpy.types.Object, bpy.types.Mesh)
        The evaluated object (``matrix_world``, ``material_slots``) and its mesh
        (``to_mesh()`` result, valid inside the block only).
    """
    changes = modifier_render_settings(obj)
    saved = [(holder, attr, getattr(holder, attr)) for holder, attr, _ in changes]
    try:
        for holder, attr, value in changes:
            setattr(holder, attr, value)
        # Scripts may edit data without tagging it (e.g. uv_layers.remove): re-evaluate the object.
        obj.update_tag(refresh={"OBJECT", "DATA"})
        depsgraph = context.evaluated_depsgraph_get()
        ob_eval = obj.evaluated_get(depsgraph)
        me = ob_eval.to_mesh()
        try:
            yield ob_eval, me
        finally:
            ob_eval.to_mesh_clear()
    finally:
        for holder, attr, value in reversed(saved):
            if getattr(holder, attr) != value:
                setattr(holder, attr, value)
        if saved:
            obj.update_tag(refresh={"OBJECT", "DATA"})


def corner_normals(me) -> Optional[np.ndarray]:
    """Per-loop shading normals (L, 3) float64 in object space, or None when every face is flat.

    Blender 4.1+ has ``Mesh.corner_normals`` (smooth/flat faces, sharp edges, Smooth by
    Angle, custom normals all resolved); 3.x computes split normals with
    ``calc_normals_split()`` (honouring Shade Smooth, Auto Smooth's angle and custom
    split normals) into ``loops[].normal`` (:data:`addon.extract.versions.MESH_CORNER_NORMALS`).

    Parameters
    ----------
    me : bpy.types.Mesh

    Returns
    -------
    numpy.ndarray or None
        Unit normals per loop (Blender's loop order).
    """
    nl = len(me.loops)
    if MESH_CORNER_NORMALS:
        if me.normals_domain == "FACE":
            return None
    else:
        smooth = np.zeros(len(me.polygons), dtype=bool)
        me.polygons.foreach_get("use_smooth", smooth)
        if not smooth.any() and not me.has_custom_normals:
            return None
    data = np.empty(nl * 3, dtype=np.float32)
    if MESH_CORNER_NORMALS:
        me.corner_normals.foreach_get("vector", data)
    else:
        me.calc_normals_split()
        me.loops.foreach_get("normal", data)
    return data.reshape(nl, 3).astype(np.float64)


def corner_colors(me, name, loops, tris, object_name):
    """Linear RGBA (3 T, 4) of colour attribute *name* at the triangles' corners.

    Corner-domain attributes are read per loop, point-domain ones per vertex; byte and
    float colours both come back linear (Blender's ``color``).

    Parameters
    ----------
    me : bpy.types.Mesh
    name : str
        The attribute's name; "" for the mesh's render colour attribute.
    loops, tris : numpy.ndarray
        int (3 T,): the loop and the vertex of each triangle corner.
    object_name : str
        Named in the errors.

    Returns
    -------
    numpy.ndarray
        float64 (3 T, 4).

    Raises
    ------
    ExtractionError
        The mesh has no such colour attribute, or it is stored per face or edge.
    """
    attributes = me.color_attributes
    layer = None
    if len(attributes):
        if name:
            layer = attributes.get(name)
        else:
            index = attributes.render_color_index
            layer = attributes[index if 0 <= index < len(attributes) else 0]
    if layer is None:
        raise ExtractionError(f"mesh object {object_name!r}: its material reads the colour attribute "
                              f"{name or '(render default)'!r}, which the mesh does not have (add it under Object "
                              f"Data > Color Attributes, or fix the node's name)")
    values = np.empty(len(layer.data) * 4, dtype=np.float32)
    layer.data.foreach_get("color", values)
    values = values.reshape(-1, 4).astype(np.float64)
    if layer.domain == "CORNER":
        return values[loops]
    if layer.domain == "POINT":
        return values[tris]
    raise ExtractionError(f"mesh object {object_name!r}: colour attribute {layer.name!r} is stored per "
                          f"{layer.domain.lower()}; parasat reads corner and point colours")


def corner_tangents(me, uv_name, object_name):
    """MikkTSpace tangents per loop of a UV map, as Blender computes them (``calc_tangents``).

    Parameters
    ----------
    me : bpy.types.Mesh
    uv_name : str or None
        The UV map (None: the active-render map).
    object_name : str
        Named in the errors.

    Returns
    -------
    numpy.ndarray or None
        float64 (L, 4): xyz the object-space tangent, w the bitangent sign; None when
        Blender cannot compute them (a face with more than four corners).
    """
    layer = uv_layer(me, uv_name, object_name)
    try:
        me.calc_tangents(uvmap=layer.name)
    except RuntimeError:  # n-gons: Blender computes tangents of triangles and quads only
        return None
    n = len(me.loops)
    tangent = np.empty(n * 3, dtype=np.float32)
    sign = np.empty(n, dtype=np.float32)
    me.loops.foreach_get("tangent", tangent)
    me.loops.foreach_get("bitangent_sign", sign)
    return np.concatenate([tangent.reshape(n, 3), sign[:, None]], axis=1).astype(np.float64)


def _loop_triangle_ints(me, prop, per_triangle):
    """int64 array of a ``loop_triangles`` property (foreach_get wants the property's own C type)."""
    tmp = np.empty(len(me.loop_triangles) * per_triangle, dtype=np.int32)
    me.loop_triangles.foreach_get(prop, tmp)
    return tmp.astype(np.int64)


def _corner_uvs(me, uv_names, loops, mat_idx, object_name):
    """float64 (3 T, 2) UVs per triangle corner, each slot's triangles from its own UV map."""
    uvs = np.zeros((len(loops), 2), dtype=np.float64)
    needed = {}
    for slot, name in enumerate(uv_names or [None]):
        if name == "":
            continue
        needed.setdefault(name, []).append(slot)
    nl = len(me.loops)
    for name, slots in needed.items():
        sel = np.isin(mat_idx, slots)
        if not sel.any():
            continue
        layer = uv_layer(me, name, object_name)
        data = np.empty(nl * 2, dtype=np.float32)
        layer.data.foreach_get("uv", data)
        data = data.reshape(nl, 2).astype(np.float64)
        sel3 = np.repeat(sel, 3)
        uvs[sel3] = data[loops[sel3]]
    return uvs


@dataclass
class _ObjectSpaceMesh:
    """What :func:`mesh_from_object` reads from the evaluated mesh, before it goes to world space."""

    positions: np.ndarray  # (V, 3) float64, object space
    triangles: np.ndarray  # (T, 3) int64 vertex indices
    loops: np.ndarray  # (3 T,) int64, the loop of each triangle corner
    material_index: np.ndarray  # (T,) int64, clipped to the slots
    uvs: np.ndarray  # (3 T, 2) float64
    matrix: np.ndarray  # (4, 4) float64, the evaluated object's matrix_world
    loop_normals: Optional[np.ndarray] = None  # (L, 3), corner_normals
    colors: Optional[np.ndarray] = None  # (3 T, 4), corner_colors
    loop_tangents: Optional[np.ndarray] = None  # (L, 4), corner_tangents


def _read_evaluated(ob_eval, me, uv_names, color_name, tangent_uv, object_name) -> _ObjectSpaceMesh:
    """Read the evaluated mesh's triangles and corner data (see :func:`mesh_from_object`)."""
    loop_tangents = None if tangent_uv is False else corner_tangents(me, tangent_uv, object_name)
    me.calc_loop_triangles()
    nv, nt = len(me.vertices), len(me.loop_triangles)
    if nt == 0:
        raise ExtractionError(f"mesh object {object_name!r} has no faces")
    co = np.empty(nv * 3, dtype=np.float32)
    me.vertices.foreach_get("co", co)
    tris = _loop_triangle_ints(me, "vertices", 3)
    loops = _loop_triangle_ints(me, "loops", 3)
    n_slots = max(1, len(uv_names))
    mat_idx = np.clip(_loop_triangle_ints(me, "material_index", 1), 0, n_slots - 1)
    return _ObjectSpaceMesh(
        positions=co.reshape(nv, 3).astype(np.float64), triangles=tris.reshape(nt, 3), loops=loops,
        material_index=mat_idx, uvs=_corner_uvs(me, uv_names, loops, mat_idx, object_name),
        matrix=matrix_to_numpy(ob_eval.matrix_world), loop_normals=corner_normals(me),
        colors=None if color_name is None else corner_colors(me, color_name, loops, tris, object_name),
        loop_tangents=loop_tangents)


def _world_tangents(m: _ObjectSpaceMesh, mirrored):
    """(T, 3, 4) world tangents: directions transform by the object matrix itself; a mirrored
    frame reverses the corners and flips the bitangent sign (Cycles' negative-scale rule)."""
    if m.loop_tangents is None:
        return None
    nt = len(m.triangles)
    t = m.loop_tangents[m.loops]
    t[:, :3] = t[:, :3] @ m.matrix[:3, :3].T
    if mirrored:
        t = t.reshape(nt, 3, 4)[:, ::-1].reshape(-1, 4)
        t[:, 3] = -t[:, 3]
    return t.reshape(nt, 3, 4)


def _world_mesh(m: _ObjectSpaceMesh, name, terminator_offset) -> Mesh:
    """The core Mesh in world space; a mirrored object's corners reversed (front faces counter-clockwise)."""
    nt = len(m.triangles)
    linear = m.matrix[:3, :3]
    world = m.positions @ linear.T + m.matrix[:3, 3]
    tris, uvs, colors = m.triangles, m.uvs.reshape(nt, 3, 2), m.colors
    normals = None
    if m.loop_normals is not None:  # normals transform by the inverse transpose: n_world = n_local @ inv(M)
        normals = (m.loop_normals[m.loops] @ np.linalg.inv(linear)).reshape(nt, 3, 3)
    mirrored = np.linalg.det(linear) < 0
    if mirrored:
        tris = tris[:, ::-1].copy()
        uvs = uvs[:, ::-1].copy()
        if normals is not None:
            normals = normals[:, ::-1].copy()
        if colors is not None:
            colors = colors.reshape(nt, 3, 4)[:, ::-1].reshape(-1, 4)
    return Mesh(name=name, positions=world, triangles=tris, uvs=uvs, material_index=m.material_index,
                normals=normals, colors=None if colors is None else colors.reshape(nt, 3, 4),
                tangents=_world_tangents(m, mirrored), terminator_offset=terminator_offset)


def ray_visibility(obj) -> dict:
    """The object's own Cycles ray visibility, as :class:`parasat.scene.Mesh` keywords.

    Object Properties > Visibility > Ray Visibility: ``Object.visible_camera``,
    ``visible_shadow``, ``visible_diffuse``, ``visible_glossy`` (Object properties since
    Blender 3.0; the same names in 3.4, 4.x and 5.0). Transmission and volume scatter are
    not read (parasat has neither).

    Parameters
    ----------
    obj : bpy.types.Object
        The original object.

    Returns
    -------
    dict
        ``{"visible_camera": bool, ...}`` for every name of :data:`parasat.scene.MESH_FLAGS`.
    """
    return {flag: bool(getattr(obj, flag, True)) for flag in MESH_FLAGS}


def mesh_from_object(context, obj, uv_names, color_name=None, tangent_uv=False) -> Mesh:
    """Core :class:`parasat.scene.Mesh` from a mesh object, modifiers applied at render settings.

    Parameters
    ----------
    context : bpy.types.Context
        For the evaluated depsgraph (:func:`render_evaluated_mesh`).
    obj : bpy.types.Object
        The (original) mesh object.
    uv_names : list
        Per material slot, the UV map its texture reads (None: the active-render
        map; the string ``""`` marks a slot that needs no UVs). Triangles of a slot
        get that map's UVs; material indices beyond the slots go to the last one.
    color_name : str or None
        The colour attribute a material shows (:func:`corner_colors`; "" the render
        one), read into ``Mesh.colors``; None: none.
    tangent_uv : str, None or False
        The UV map whose MikkTSpace tangents a normal map needs (None: the active-render
        map), read into ``Mesh.tangents``; False: none.

    Returns
    -------
    parasat.scene.Mesh
        The mesh in world space (with per-corner shading normals when some face is
        smooth), with the object's shadow terminator offset and ray visibility
        (:func:`ray_visibility`).

    Raises
    ------
    ExtractionError
        No faces, a missing UV map or colour attribute.
    """
    with render_evaluated_mesh(context, obj) as (ob_eval, me):
        object_space = _read_evaluated(ob_eval, me, uv_names, color_name, tangent_uv, obj.name)
    mesh = _world_mesh(object_space, obj.name, shadow_terminator_offset(obj))
    for flag, value in ray_visibility(obj).items():
        setattr(mesh, flag, value)
    return mesh


def modifier_warnings(obj) -> List[str]:
    """Warnings for modifier settings Cycles renders differently from what parasat evaluates.

    Parameters
    ----------
    obj : bpy.types.Object
        The original object (its Cycles settings).

    Returns
    -------
    list of str
        One warning when Cycles' adaptive subdivision is on for *obj*.
    """
    out = []
    cycles = getattr(obj, "cycles", None)  # None when the Cycles add-on is disabled
    if cycles is not None and getattr(cycles, "use_adaptive_subdivision", False):
        out.append(f"object {obj.name!r}: Cycles' adaptive subdivision (experimental) is not simulated; parasat "
                   f"uses the Subdivision modifier's render levels")
    return out
