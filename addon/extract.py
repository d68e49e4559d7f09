"""Blender scene -> parasat core :class:`parasat.scene.Scene`.

Everything here reads Blender data and copies it into the core's plain dataclasses;
no filtering or geometry happens in the add-on. The functions run on Blender's main
thread. They raise :class:`ExtractionError` (with a message meant for the user) when
the scene cannot be rendered, and collect non-fatal problems as warning strings.

Conventions are the core's (see :mod:`parasat.scene`): world space is Blender's,
the camera looks down local -Z, image row 0 is the bottom row, texture row 0 is
v = 0, UVs are Blender's (origin bottom-left).
"""
from __future__ import annotations

import os
from dataclasses import dataclass, field
from typing import List, Optional

import bpy
import numpy as np

from .core_import import ensure_core

def _core_render_limit() -> int:
    ensure_core()
    from parasat.limits import MAX_RENDER_PIXELS as limit

    return int(limit)


#: Largest render accepted, in pixels (width x height): the core's limit
#: (:data:`parasat.limits.MAX_RENDER_PIXELS`, 67.1 Mpx), the same for every entry point.
MAX_RENDER_PIXELS = _core_render_limit()

#: Image Texture node interpolations the core models exactly; others are approximated.
_INTERPOLATION_MAP = {"Closest": "Closest", "Linear": "Linear", "Cubic": "Linear", "Smart": "Linear"}

_LINEAR_SPACES = {"Linear", "Linear Rec.709", "Non-Color", "Raw", "Linear CIE-XYZ E", "Linear Rec.2020",
                  "Linear FilmLight E-Gamut", "ACEScg", "scene_linear"}

#: Node types followed transparently when walking links upstream.
_PASS_THROUGH = {"REROUTE"}


class ExtractionError(ValueError):
    """The Blender scene cannot be rendered; the message says what to fix."""


@dataclass
class Extraction:
    """What :func:`build_scene` produces.

    Attributes
    ----------
    scene : parasat.scene.Scene
    resolution : (int, int)
        ``(width, height)`` in pixels.
    warnings : list of str
        Non-fatal problems to report to the user.
    object_name : str
    """

    scene: object
    resolution: tuple
    warnings: List[str] = field(default_factory=list)
    object_name: str = ""


@dataclass
class SurfaceInfo:
    """The parts of a material's node tree the core models."""

    shading: str = "DIFFUSE"
    base_color: tuple = (0.8, 0.8, 0.8, 1.0)
    image_node: Optional[object] = None
    emission_strength: float = 1.0
    uv_map: Optional[str] = None  # None: the mesh's active-render UV map


# ----------------------------------------------------------------- helpers
def srgb_to_linear(values: np.ndarray) -> np.ndarray:
    """Decode sRGB-encoded values in [0, 1] to linear light (IEC 61966-2-1).

    Blender's ``image.pixels`` of an 8-bit sRGB image holds the *encoded* values
    (128/255 -> 0.502) while Cycles shades with the decoded value (0.216).

    Parameters
    ----------
    values : ndarray, float
        Encoded values (any shape).

    Returns
    -------
    ndarray float64, same shape.
    """
    v = np.asarray(values, dtype=np.float64)
    return np.where(v <= 0.04045, v / 12.92, ((v + 0.055) / 1.055) ** 2.4)


def render_resolution(scene, settings) -> tuple:
    """Render size ``(width, height)`` in pixels.

    The scene's ``resolution_x/y`` times ``resolution_percentage`` (Blender's integer
    rule ``x * percentage // 100``), or the add-on's override when enabled.
    """
    if settings.use_resolution_override:
        return int(settings.resolution_x), int(settings.resolution_y)
    r = scene.render
    pct = int(r.resolution_percentage)
    return max(1, r.resolution_x * pct // 100), max(1, r.resolution_y * pct // 100)


def check_resolution(width: int, height: int) -> None:
    """Raise :class:`ExtractionError` if ``width x height`` exceeds :data:`MAX_RENDER_PIXELS`."""
    from parasat.limits import LimitError, check_render_size

    if width < 1 or height < 1:
        raise ExtractionError(f"render resolution {width} x {height} is empty")
    try:  # the core's check: pixel limit and memory estimate, as for the CLI and render()
        check_render_size(width, height, MAX_RENDER_PIXELS,
                          hint="lower the resolution or the resolution percentage")
    except LimitError as exc:
        raise ExtractionError(str(exc)) from None


def _matrix_np(m) -> np.ndarray:
    return np.array([list(row) for row in m], dtype=np.float64)


def _upstream(socket):
    """The (node, output socket) feeding *socket*, through reroutes and muted nodes.

    Muted links count as unlinked. Returns ``(None, None)`` when nothing feeds it.
    """
    for _ in range(256):  # guards against cycles in broken node trees
        links = [link for link in socket.links if link.is_valid and not link.is_muted]
        if not links:
            return None, None
        link = links[0]
        node, out = link.from_node, link.from_socket
        if node.type in _PASS_THROUGH:
            socket = node.inputs[0]
            continue
        if node.mute:
            passed = [il.from_socket for il in node.internal_links if il.to_socket == out]
            if not passed:
                return None, None
            socket = passed[0]
            continue
        return node, out
    return None, None


def _input(node, *names):
    """The first input socket of *node* called one of *names* (Blender 3.x / 4.x names)."""
    for name in names:
        sock = node.inputs.get(name)
        if sock is not None:
            return sock
    return None


def _color_source(socket, material_name, warnings, what):
    """Image Texture node feeding a colour socket, or None (then the socket's own colour)."""
    node, out = _upstream(socket)
    if node is None:
        return None
    if node.type == "TEX_IMAGE" and out.name == "Color":
        return node
    warnings.append(f"material {material_name!r}: {what} comes from a {node.bl_label!r} node, which parasat "
                    f"does not evaluate; using the socket's colour instead")
    return None


def _uv_map_of(image_node, material_name, warnings):
    """UV map name the Image Texture node reads (None: active-render map)."""
    vec = image_node.inputs.get("Vector")
    if vec is None:
        return None
    node, out = _upstream(vec)
    if node is None:
        return None
    if node.type == "UVMAP":
        return node.uv_map or None
    if node.type == "TEX_COORD" and out.name == "UV":
        return None
    warnings.append(f"material {material_name!r}: the image's Vector input comes from a {node.bl_label!r} node "
                    f"({out.name}), which parasat does not evaluate; using the mesh's UV map unchanged")
    return None


def surface_of(material, warnings) -> SurfaceInfo:
    """Read what the core needs from a material (shading, colour, image node, UV map).

    EMISSION when the surface shader is an Emission node, or a Principled BSDF whose
    base colour is black and unlinked while its emission strength is positive; DIFFUSE
    otherwise (Principled and Diffuse BSDF). The image is the Image Texture node
    feeding the shading colour (Emission Color, Base Color, Color).
    """
    if material is None:
        return SurfaceInfo()
    name = material.name
    fallback = SurfaceInfo(base_color=tuple(material.diffuse_color))
    if not material.use_nodes or material.node_tree is None:
        return fallback
    out_node = material.node_tree.get_output_node("CYCLES")
    if out_node is None:
        warnings.append(f"material {name!r} has no active Material Output node; using its viewport colour")
        return fallback
    shader, _ = _upstream(out_node.inputs["Surface"])
    if shader is None:
        warnings.append(f"material {name!r}: nothing is connected to the Material Output's Surface; "
                        f"using its viewport colour")
        return fallback

    def from_socket(sock, shading, strength, what):
        node = _color_source(sock, name, warnings, what)
        color = (1.0, 1.0, 1.0, 1.0) if node is not None else tuple(sock.default_value)
        info = SurfaceInfo(shading=shading, base_color=color, image_node=node, emission_strength=strength)
        if node is not None:
            info.uv_map = _uv_map_of(node, name, warnings)
        return info

    def strength_of(sock):
        if sock is None:
            return 1.0
        if sock.is_linked:
            warnings.append(f"material {name!r}: the emission strength is driven by a node link, which parasat "
                            f"does not evaluate; using its value {sock.default_value:g}")
        return float(sock.default_value)

    if shader.type == "EMISSION":
        return from_socket(shader.inputs["Color"], "EMISSION", strength_of(_input(shader, "Strength")),
                           "the Emission colour")
    if shader.type == "BSDF_PRINCIPLED":
        base = _input(shader, "Base Color")
        emission = _input(shader, "Emission Color", "Emission")
        strength_sock = _input(shader, "Emission Strength")
        strength = float(strength_sock.default_value) if strength_sock is not None else 1.0
        base_black = not base.is_linked and max(tuple(base.default_value)[:3]) <= 0.0
        emits = (emission is not None and strength > 0.0
                 and (emission.is_linked or max(tuple(emission.default_value)[:3]) > 0.0))
        if emits and base_black:
            return from_socket(emission, "EMISSION", strength_of(strength_sock), "the Emission Color")
        if emits:
            warnings.append(f"material {name!r}: the Principled BSDF both reflects and emits; parasat renders "
                            f"its diffuse part only (make the Base Color black for an emission-only surface)")
        return from_socket(base, "DIFFUSE", 1.0, "the Base Color")
    if shader.type == "BSDF_DIFFUSE":
        return from_socket(shader.inputs["Color"], "DIFFUSE", 1.0, "the Diffuse colour")
    warnings.append(f"material {name!r}: surface shader {shader.bl_label!r} is not supported (Emission, "
                    f"Principled BSDF and Diffuse BSDF are); shading it diffuse with its viewport colour")
    return fallback


def texture_from_image_node(node, material_name):
    """Core :class:`parasat.scene.ImageTexture` from a Blender Image Texture node.

    Pixels are linear: 8-bit sRGB images are decoded, Non-Color/linear 8-bit data
    are left alone, float images are already linear in Blender. RGB only (the
    image's alpha does not reach the surface colour). The node's extension
    (REPEAT/EXTEND/CLIP/MIRROR) becomes the wrap mode.

    Returns
    -------
    (ImageTexture or None, list of str)
        None (and a warning) when the node has no image.

    Raises
    ------
    ExtractionError
        Unsupported image source, missing or unreadable file, empty image.
    """
    core = ensure_core()
    from parasat.scene import ImageTexture
    from parasat.texture import Texture

    warnings = []
    image = node.image
    if image is None:
        warnings.append(f"material {material_name!r}: the Image Texture node {node.name!r} has no image; "
                        f"rendering the base colour")
        return None, warnings
    label = f"image {image.name!r}"
    if image.source in ("TILED", "MOVIE", "SEQUENCE"):
        raise ExtractionError(f"{label} (material {material_name!r}) is a {image.source.lower()} image; parasat "
                              f"renders single still images only")
    path = ""
    if image.source == "FILE" and image.packed_file is None:
        path = bpy.path.abspath(image.filepath, library=image.library)
        if not os.path.isfile(path):
            raise ExtractionError(f"{label} (material {material_name!r}): file {path!r} is missing")
    width, height = image.size[:]  # reading the size loads the image
    if width == 0 or height == 0 or not image.has_data:
        raise ExtractionError(f"{label} (material {material_name!r}) could not be loaded"
                              + (f" from {path!r} (unreadable or unsupported file)" if path else
                                 " (it has no pixels: zero size)"))
    n = width * height
    flat = np.empty(len(image.pixels), dtype=np.float32)
    if flat.size == 0 or flat.size % n:
        raise ExtractionError(f"{label} (material {material_name!r}) has no readable pixels")
    image.pixels.foreach_get(flat)
    channels = flat.size // n
    pixels = flat.reshape(height, width, channels).astype(np.float64)
    if channels == 1:
        pixels = np.repeat(pixels, 3, axis=2)
    elif channels == 2:
        pixels = np.repeat(pixels[:, :, :1], 3, axis=2)
    else:
        pixels = pixels[:, :, :3]
    space = image.colorspace_settings.name
    if not image.is_float:
        if space == "sRGB":
            pixels = srgb_to_linear(pixels)
        elif space not in _LINEAR_SPACES:
            warnings.append(f"{label}: colour space {space!r} is not supported for 8-bit images; decoding it "
                            f"as sRGB")
            pixels = srgb_to_linear(pixels)
    interpolation = _INTERPOLATION_MAP.get(node.interpolation, "Linear")
    if node.interpolation not in ("Closest", "Linear"):
        warnings.append(f"{label}: interpolation {node.interpolation!r} is rendered as 'Linear'")
    if getattr(node, "projection", "FLAT") != "FLAT":
        warnings.append(f"{label}: projection {node.projection!r} is ignored (parasat maps by UV, as 'Flat')")
    wrap = node.extension.lower()
    if wrap not in core.WRAP_MODES:
        raise ExtractionError(f"{label}: extension {node.extension!r} is not supported")
    texture = Texture(pixels, wrap=wrap, name=image.name)
    source = path or image.filepath or f"<{image.source.lower()} image {image.name}>"
    return ImageTexture(texture=texture, interpolation=interpolation, colorspace=space, source=source), warnings


def camera_from_object(cam_obj, width: int, height: int, scene):
    """Core :class:`parasat.scene.Camera` from a Blender camera object (evaluated).

    ``matrix_world`` has its scale removed (Blender ignores camera scale).
    """
    from parasat.scene import Camera

    cam = cam_obj.data
    if cam.type not in ("PERSP", "ORTHO"):
        raise ExtractionError(f"camera {cam_obj.name!r} is {cam.type.lower()}; parasat supports perspective and "
                              f"orthographic cameras")
    m = _matrix_np(cam_obj.matrix_world)
    norms = np.linalg.norm(m[:3, :3], axis=0)
    if np.any(norms <= 0):
        raise ExtractionError(f"camera {cam_obj.name!r} has a zero scale")
    m[:3, :3] = m[:3, :3] / norms
    r = scene.render
    return Camera(matrix_world=m, type=cam.type, lens=float(cam.lens), sensor_width=float(cam.sensor_width),
                  sensor_height=float(cam.sensor_height), sensor_fit=cam.sensor_fit, shift_x=float(cam.shift_x),
                  shift_y=float(cam.shift_y), ortho_scale=float(cam.ortho_scale), clip_start=float(cam.clip_start),
                  clip_end=float(cam.clip_end), resolution_x=int(width), resolution_y=int(height),
                  pixel_aspect_x=float(r.pixel_aspect_x), pixel_aspect_y=float(r.pixel_aspect_y))


def _uv_layer(mesh, name, object_name):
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


def mesh_from_object(obj, depsgraph, uv_names):
    """Core :class:`parasat.scene.Mesh` from a mesh object, modifiers applied.

    Parameters
    ----------
    obj : bpy.types.Object
        The (original) mesh object.
    depsgraph : bpy.types.Depsgraph
    uv_names : list
        Per material slot, the UV map its texture reads (None: the active-render
        map; the string ``""`` marks a slot that needs no UVs). Triangles of a slot
        get that map's UVs.

    Returns
    -------
    (Mesh, int)
        The mesh in world space and the number of material slots referenced.
    """
    from parasat.scene import Mesh

    ob_eval = obj.evaluated_get(depsgraph)
    me = ob_eval.to_mesh()
    try:
        me.calc_loop_triangles()
        nv, nt = len(me.vertices), len(me.loop_triangles)
        if nt == 0:
            raise ExtractionError(f"mesh object {obj.name!r} has no faces")
        co = np.empty(nv * 3, dtype=np.float32)
        me.vertices.foreach_get("co", co)
        tris = np.empty(nt * 3, dtype=np.int64)
        loops = np.empty(nt * 3, dtype=np.int64)
        mat_idx = np.empty(nt, dtype=np.int64)
        # foreach_get wants the property's own C type for ints
        tmp = np.empty(nt * 3, dtype=np.int32)
        me.loop_triangles.foreach_get("vertices", tmp)
        tris[:] = tmp
        me.loop_triangles.foreach_get("loops", tmp)
        loops[:] = tmp
        tmp1 = np.empty(nt, dtype=np.int32)
        me.loop_triangles.foreach_get("material_index", tmp1)
        mat_idx[:] = tmp1
        n_slots = max(1, len(uv_names))
        mat_idx = np.clip(mat_idx, 0, n_slots - 1)
        uvs = np.zeros((nt * 3, 2), dtype=np.float64)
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
            layer = _uv_layer(me, name, obj.name)
            data = np.empty(nl * 2, dtype=np.float32)
            layer.data.foreach_get("uv", data)
            data = data.reshape(nl, 2).astype(np.float64)
            sel3 = np.repeat(sel, 3)
            uvs[sel3] = data[loops[sel3]]
        matrix = _matrix_np(ob_eval.matrix_world)
    finally:
        ob_eval.to_mesh_clear()
    local = co.reshape(nv, 3).astype(np.float64)
    world = local @ matrix[:3, :3].T + matrix[:3, 3]
    tris = tris.reshape(nt, 3)
    uvs = uvs.reshape(nt, 3, 2)
    if np.linalg.det(matrix[:3, :3]) < 0:  # mirrored object: keep front faces counter-clockwise
        tris = tris[:, ::-1].copy()
        uvs = uvs[:, ::-1].copy()
    return Mesh(name=obj.name, positions=world, triangles=tris, uvs=uvs, material_index=mat_idx), n_slots


def lights_from_scene(scene, depsgraph, warnings):
    """Core lights (SUN, POINT, SPOT) of the visible light objects; AREA lights are skipped."""
    from parasat.scene import Light

    lights = []
    for obj in scene.objects:
        if obj.type != "LIGHT" or obj.hide_render:
            continue
        ev = obj.evaluated_get(depsgraph)
        data = ev.data
        if data.type not in ("SUN", "POINT", "SPOT"):
            warnings.append(f"light {obj.name!r}: {data.type.lower()} lights are not supported; skipped")
            continue
        kwargs = {}
        if data.type == "SPOT":
            kwargs = {"spot_size": float(data.spot_size), "spot_blend": float(data.spot_blend)}
        lights.append(Light(type=data.type, color=tuple(data.color), power=float(data.energy),
                            matrix_world=_matrix_np(ev.matrix_world), **kwargs))
    return lights


def world_color_of(scene, warnings) -> np.ndarray:
    """Background colour: the world's Background node colour x strength, else ``world.color``."""
    world = scene.world
    if world is None:
        return np.zeros(3)
    if world.use_nodes and world.node_tree is not None:
        out = world.node_tree.get_output_node("CYCLES")
        if out is not None:
            node, _ = _upstream(out.inputs["Surface"])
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


def build_scene(context, settings, obj=None) -> Extraction:
    """Extract the core scene for the active mesh object of *context*.

    Parameters
    ----------
    context : bpy.types.Context
    settings : ParasatSettings
        ``scene.parasat`` (resolution override; ``occluders``: what the other visible
        mesh objects do, see :func:`occluder_meshes`). The active mesh is
        ``scene.meshes[0]``, occluders follow.
    obj : bpy.types.Object, optional
        The object to render; default the active object.

    Returns
    -------
    Extraction

    Raises
    ------
    ExtractionError
        No active object, not a mesh, no camera, no UV map, image problems,
        resolution beyond :data:`MAX_RENDER_PIXELS`.
    """
    ensure_core()
    from parasat.scene import Material, Scene

    scene = context.scene
    if obj is None:
        obj = context.view_layer.objects.active if context.view_layer else None
    if obj is None:
        raise ExtractionError("no active object: select the mesh to render (click it in the viewport or outliner)")
    if obj.type != "MESH":
        raise ExtractionError(f"active object {obj.name!r} is a {obj.type.lower()}, not a mesh")
    cam_obj = scene.camera
    if cam_obj is None:
        raise ExtractionError(f"scene {scene.name!r} has no camera: add one and set it as the scene camera")
    if cam_obj.type != "CAMERA":
        raise ExtractionError(f"scene camera {cam_obj.name!r} is not a camera object")
    width, height = render_resolution(scene, settings)
    check_resolution(width, height)

    warnings = []
    # Scripts may edit data without tagging it (e.g. uv_layers.remove): re-evaluate the object.
    obj.update_tag(refresh={"OBJECT", "DATA"})
    depsgraph = context.evaluated_depsgraph_get()
    ob_eval = obj.evaluated_get(depsgraph)
    slots = [slot.material for slot in ob_eval.material_slots]
    if not slots:
        slots = [None]
    materials, uv_names, textured = [], [], 0
    for k, mat in enumerate(slots):
        info = surface_of(mat, warnings)
        image = None
        mat_name = mat.name if mat is not None else f"(empty slot {k})"
        if info.image_node is not None:
            image, image_warnings = texture_from_image_node(info.image_node, mat_name)
            warnings.extend(image_warnings)
        if image is not None:
            textured += 1
            uv_names.append(info.uv_map)
        else:
            uv_names.append("")
        materials.append(Material(name=mat_name, base_color=np.array(info.base_color, dtype=np.float64),
                                  image=image, shading=info.shading, emission_strength=info.emission_strength))
    if textured == 0:
        warnings.append(f"object {obj.name!r}: no image texture feeds the surface colour of its material(s); "
                        f"rendering the base colour")
    mesh, _ = mesh_from_object(obj, depsgraph, uv_names)
    camera = camera_from_object(cam_obj.evaluated_get(depsgraph), width, height, scene)
    lights = lights_from_scene(scene, depsgraph, warnings)
    world = world_color_of(scene, warnings)
    meshes = [mesh] + occluder_meshes(context, obj, depsgraph, getattr(settings, "occluders", "none"), materials,
                                      warnings)
    core_scene = Scene(camera=camera, meshes=meshes, materials=materials, lights=lights, world_color=world,
                       name=f"{scene.name}/{obj.name}")
    if hasattr(core_scene, "film_transparent"):
        core_scene.film_transparent = bool(scene.render.film_transparent)
    return Extraction(scene=core_scene, resolution=(width, height), warnings=warnings, object_name=obj.name)


# ----------------------------------------------------------------- occluders
def occluder_objects(context, active):
    """The mesh objects other than *active* that a render of the view layer shows:
    in the view layer (excluded collections are not), not disabled for rendering
    (``hide_render``, also through the collections holding them). Viewport-only hiding
    (the eye icon) does not count, as for Cycles. In name order."""
    out = []
    for ob in context.view_layer.objects:
        if ob.type != "MESH" or ob == active or ob.hide_render:
            continue
        if any(coll.hide_render for coll in ob.users_collection):
            continue
        out.append(ob)
    return sorted(out, key=lambda o: o.name)


def occluder_meshes(context, active, depsgraph, mode, materials, warnings):
    """Core meshes of the other visible mesh objects for occluder *mode*.

    Parameters
    ----------
    context : bpy.types.Context
    active : bpy.types.Object, the rendered (active) mesh object, excluded.
    depsgraph : bpy.types.Depsgraph
    mode : {"none", "holdout", "render"}
        ``none``: no occluders (empty list). ``holdout``: every other visible mesh becomes
        a holdout mesh (``Mesh.holdout``: it hides what is behind it and leaves a hole,
        RGBA 0, as Blender's object holdout); no UVs or materials are read. ``render``:
        every other visible mesh is rendered with its own materials (appended to
        *materials*; its ``material_index`` offset accordingly); objects with Blender's
        Object > Visibility > Holdout set stay holdouts.
    materials : list of parasat.scene.Material, extended in place (``render``).
    warnings : list of str, extended with skipped objects.

    Returns
    -------
    list of parasat.scene.Mesh

    Raises
    ------
    ExtractionError
        On an unknown mode, or (``render``) an occluder that cannot be rendered (for
        example a textured material on an object without UV map).
    """
    from parasat.scene import OCCLUDER_MODES, Material

    if mode not in OCCLUDER_MODES:
        raise ExtractionError(f"occluders must be one of {', '.join(OCCLUDER_MODES)}, got {mode!r}")
    if mode == "none":
        return []
    out = []
    for ob in occluder_objects(context, active):
        ob_eval = ob.evaluated_get(depsgraph)
        holdout = mode == "holdout" or bool(getattr(ob, "is_holdout", False))
        if holdout:
            slots, uv_names = [None], [""] * max(1, len(ob_eval.material_slots))
        else:
            slots = [slot.material for slot in ob_eval.material_slots] or [None]
            uv_names = []
        first = len(materials)
        new_materials = []
        if not holdout:
            for k, mat in enumerate(slots):
                info = surface_of(mat, warnings)
                mat_name = mat.name if mat is not None else f"{ob.name} (empty slot {k})"
                image = None
                if info.image_node is not None:
                    image, image_warnings = texture_from_image_node(info.image_node, mat_name)
                    warnings.extend(image_warnings)
                uv_names.append(info.uv_map if image is not None else "")
                new_materials.append(Material(name=mat_name, base_color=np.array(info.base_color, dtype=np.float64),
                                              image=image, shading=info.shading,
                                              emission_strength=info.emission_strength))
        try:
            mesh, _ = mesh_from_object(ob, depsgraph, uv_names)
        except ExtractionError as exc:
            if "has no faces" in str(exc):
                warnings.append(f"occluder {ob.name!r} has no faces; skipped")
                continue
            raise ExtractionError(f"occluder {ob.name!r} ({mode}): {exc}") from None
        mesh.holdout = holdout
        if holdout:
            mesh.material_index = np.zeros_like(mesh.material_index)
        else:
            mesh.material_index = mesh.material_index + first
            materials.extend(new_materials)
        out.append(mesh)
    return out
