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

import contextlib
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


#: Blender 5.0 renders every material and world through its node tree: ``use_nodes`` is
#: deprecated there (reading it warns) and ``world.use_nodes = False`` is ignored.
NODE_TREES_ALWAYS_ON = bpy.app.version >= (5, 0, 0)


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
    principled: Optional[dict] = None  # PRINCIPLED parameters (principled_params_of), Material keywords
    #: Opacity factor of the surface (Mix Shader with a Transparent BSDF and a constant Fac,
    #: Principled BSDF Alpha); multiplies the texture's alpha when ``alpha_node`` is set.
    alpha: float = 1.0
    #: Image Texture node whose Alpha output is the surface's opacity (Mix Shader Fac or
    #: Principled Alpha), or None.
    alpha_node: Optional[object] = None
    #: Input sockets whose links parasat reads (``as_pointer()`` values); any other linked
    #: input upstream of the Material Output is reported as not evaluated.
    read_sockets: set = field(default_factory=set)
    #: Nodes already reported as not supported (``as_pointer()``): not walked further.
    reported_nodes: set = field(default_factory=set)
    #: Per-texel colour nodes between the image and the shader, image first (parasat.nodes.ColorOp).
    color_ops: tuple = ()
    #: Affine UV map of the Mapping nodes before the image (2 x 3), or None.
    uv_transform: Optional[object] = None
    #: The colour attribute a Color Attribute / Attribute node feeds the colour with ("": the
    #: mesh's render colour attribute), or None when the colour does not come from one.
    color_attribute: Optional[str] = None
    #: PRINCIPLED parameters read from images: name -> (Image Texture node, colour ops ending in
    #: the colour -> float step, UV map name, UV transform) (:func:`parameter_sources`).
    parameter_sources: dict = field(default_factory=dict)
    #: A tangent-space Normal Map into the shader's Normal: (Image Texture node, colour ops, UV
    #: map of the image, UV transform, strength, tangent UV map) (:func:`normal_map_source`), or None.
    normal_map: Optional[tuple] = None


# ----------------------------------------------------------------- helpers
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


def _by_identifier(node, identifier):
    """The input socket of *node* with this identifier (the Mix node's A_Color, B_Color ...), or None."""
    for sock in node.inputs:
        if sock.identifier == identifier:
            return sock
    return None


def _color_node_inputs(node):
    """``(colour inputs, constant inputs)`` of a per-texel colour node, or None if *node* is not one.

    The colour inputs are those an image may feed (the op is then a function of that
    image); the constant inputs must be unlinked.
    """
    if node.type == "MIX" and getattr(node, "data_type", "") == "RGBA":
        return [_by_identifier(node, "A_Color"), _by_identifier(node, "B_Color")], [_by_identifier(node, "Factor_Float")]
    if node.type == "MIX_RGB":
        return [node.inputs["Color1"], node.inputs["Color2"]], [node.inputs["Fac"]]
    if node.type == "INVERT":
        return [node.inputs["Color"]], [node.inputs["Fac"]]
    if node.type == "GAMMA":
        return [node.inputs["Color"]], [node.inputs["Gamma"]]
    if node.type == "BRIGHTCONTRAST":
        return [node.inputs["Color"]], [node.inputs["Bright"], node.inputs["Contrast"]]
    if node.type == "HUE_SAT":
        return [node.inputs["Color"]], [node.inputs[n] for n in ("Hue", "Saturation", "Value", "Fac")]
    if node.type == "RGBTOBW":
        return [node.inputs[0]], []
    if node.type == "VALTORGB":
        return [node.inputs["Fac"]], []
    return None


def scene_luminance() -> tuple:
    """The colour -> float weights Cycles uses in this Blender: the Y row of its colour
    configuration's scene linear -> XYZ (D65) matrix (they differ between 4.5 and 5.0)."""
    import mathutils

    return tuple(float(mathutils.Color(c).from_scene_linear_to_xyz_d65()[1])
                 for c in ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0)))


def _color_op(node, image_input):
    """The core ColorOp of a per-texel colour node whose image arrives on *image_input*."""
    ensure_core()
    from parasat.nodes import RAMP_TABLE_SIZE, ColorOp

    if node.type in ("MIX", "MIX_RGB"):
        new_mix = node.type == "MIX"
        first, second = _color_node_inputs(node)[0]
        const = second if image_input == first else first
        fac = float((_by_identifier(node, "Factor_Float") if new_mix else node.inputs["Fac"]).default_value)
        if not new_mix or node.clamp_factor:
            fac = min(max(fac, 0.0), 1.0)
        clamp = bool(node.clamp_result if new_mix else node.use_clamp)
        return ColorOp("MIX", factor=fac, blend=node.blend_type, color=tuple(const.default_value)[:3],
                       image_first=image_input == first, clamp=clamp)
    if node.type == "INVERT":
        return ColorOp("INVERT", factor=float(node.inputs["Fac"].default_value))
    if node.type == "GAMMA":
        return ColorOp("GAMMA", values=(float(node.inputs["Gamma"].default_value),))
    if node.type == "BRIGHTCONTRAST":
        return ColorOp("BRIGHT_CONTRAST", values=(float(node.inputs["Bright"].default_value),
                                                  float(node.inputs["Contrast"].default_value)))
    if node.type == "RGBTOBW":
        return ColorOp("RGB_TO_BW", luminance=scene_luminance())
    if node.type == "VALTORGB":  # Cycles' table: the ramp at i / (RAMP_TABLE_SIZE - 1)
        ramp = node.color_ramp
        n = RAMP_TABLE_SIZE
        table = [c for i in range(n) for c in tuple(ramp.evaluate(i / (n - 1)))[:3]]
        return ColorOp("RAMP", values=(0.0 if ramp.interpolation == "CONSTANT" else 1.0, *table),
                       luminance=scene_luminance())
    return ColorOp("HUE_SAT", factor=float(node.inputs["Fac"].default_value),
                   values=tuple(float(node.inputs[n].default_value) for n in ("Hue", "Saturation", "Value")))


def _color_source(socket, material_name, warnings, what, read=None):
    """``(Image Texture node, colour ops)`` feeding a colour socket, or ``(None, ())``.

    Walks back through per-texel colour nodes (Mix/MixRGB with a constant colour and
    factor, Invert, Gamma, Bright/Contrast, Hue/Saturation/Value; :mod:`parasat.nodes`)
    to an Image Texture's Color; the ops come back image first. Anything else is
    reported and the socket's own colour is used (node None).
    """
    read = set() if read is None else read
    ops = []
    for _ in range(64):
        node, out = _upstream(socket)
        if node is None:
            if ops:
                warnings.append(f"material {material_name!r}: {what} goes through colour nodes fed by no image; "
                                f"parasat evaluates such chains on an image only; using the socket's colour")
            return None, ()
        if node.type == "TEX_IMAGE" and out.name == "Color":
            return node, tuple(reversed(ops))
        io = _color_node_inputs(node)
        if io is None or (node.type == "VALTORGB" and out.name != "Color"):
            break
        colour_inputs, constants = io
        linked = [sock for sock in colour_inputs if sock is not None and sock.is_linked]
        if len(linked) != 1 or any(sock is not None and sock.is_linked for sock in constants):
            warnings.append(f"material {material_name!r}: {what} comes from {node.bl_label!r} node {node.name!r} "
                            f"with {'several linked colours' if len(linked) > 1 else 'a linked factor or value'}; "
                            f"parasat evaluates a colour node on one image and constants only; using the "
                            f"socket's colour instead")
            return None, ()
        ops.append(_color_op(node, linked[0]))
        read.update(sock.as_pointer() for sock in node.inputs)
        socket = linked[0]
    warnings.append(f"material {material_name!r}: {what} comes from a {node.bl_label!r} node, which parasat "
                    f"does not evaluate; using the socket's colour instead")
    return None, ()


def _color_attribute_of(socket):
    """The colour attribute name a Color Attribute or Attribute node feeds *socket* with
    ("" for the Color Attribute node's default: the render colour attribute), else None."""
    node, out = _upstream(socket)
    if node is None:
        return None
    if node.type == "VERTEX_COLOR" and out.name == "Color":
        return node.layer_name or ""
    if node.type == "ATTRIBUTE" and out.name == "Color" and getattr(node, "attribute_type", "GEOMETRY") == "GEOMETRY":
        return node.attribute_name
    return None


def corner_colors(me, name, loops, tris, object_name):
    """Linear RGBA (3 T, 4) of colour attribute *name* ("" the render one) at the triangles' corners.

    Corner-domain attributes are read per loop, point-domain ones per vertex; byte and
    float colours both come back linear (Blender's ``color``). Raises ExtractionError
    when the mesh has no such colour attribute.
    """
    attributes = getattr(me, "color_attributes", None)
    layer = None
    if attributes is not None and len(attributes):
        if name:
            layer = attributes.get(name)
        else:
            index = getattr(attributes, "render_color_index", 0)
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


#: Principled inputs that may come from an image: (socket name, core parameter name).
_PARAMETER_SOCKETS = (("Roughness", "roughness"), ("Metallic", "metallic"))

#: Separate Color (3.3+) and Separate RGB (legacy) outputs -> channel index.
_SEPARATE_OUTPUTS = {"Red": 0, "Green": 1, "Blue": 2, "R": 0, "G": 1, "B": 2}


def parameter_sources(shader, material_name, warnings, read) -> dict:
    """The Principled float inputs fed by an image: name -> (node, ops, UV map, UV transform).

    Accepted: an Image Texture's Color through per-texel colour nodes, then either one
    channel of a Separate Color / Separate RGB node (RGB mode) or Cycles' implicit colour
    -> float conversion (the luminance, :func:`scene_luminance`). Anything else keeps the
    socket's value (principled_params_of reports it).
    """
    ensure_core()
    from parasat.nodes import ColorOp

    found = {}
    for socket_name, name in _PARAMETER_SOCKETS:
        sock = _input(shader, socket_name)
        if sock is None or not sock.is_linked:
            continue
        float_ops, sock_in = _float_chain(sock, read)
        node, out = _upstream(sock_in)
        if node is None:
            continue
        final = ColorOp("RGB_TO_BW", luminance=scene_luminance())
        colour_in = sock_in
        if node.type in ("SEPARATE_COLOR", "SEPRGB") and out.name in _SEPARATE_OUTPUTS \
                and getattr(node, "mode", "RGB") == "RGB":
            final = ColorOp("CHANNEL", values=(float(_SEPARATE_OUTPUTS[out.name]),))
            colour_in = node.inputs[0]
            read.add(colour_in.as_pointer())
        silent = []
        image_node, ops = _color_source(colour_in, material_name, silent, f"the Principled {socket_name}", read)
        if image_node is None:
            continue  # principled_params_of names what feeds the socket
        uv_map, transform = _uv_map_of(image_node, material_name, warnings, read)
        read.add(sock.as_pointer())
        found[name] = (image_node, tuple(ops) + (final,) + float_ops, uv_map, transform)
    return found


def _float_op_of(node):
    """``(ColorOp, the input carrying the value)`` of a Math / Map Range / Clamp node with one
    linked value input and constants elsewhere, or None."""
    ensure_core()
    from parasat.nodes import MATH_OPERATIONS, ColorOp

    if node.type == "MATH" and node.operation in MATH_OPERATIONS:
        a, b = node.inputs[0], node.inputs[1]
        if a.is_linked == b.is_linked:
            return None
        value, other = (a, b) if a.is_linked else (b, a)
        return ColorOp("MATH", values=(float(MATH_OPERATIONS.index(node.operation)), float(other.default_value),
                                       1.0 if a.is_linked else 0.0, 1.0 if node.use_clamp else 0.0)), value
    if node.type == "MAP_RANGE" and getattr(node, "data_type", "FLOAT") == "FLOAT" \
            and node.interpolation_type == "LINEAR":
        value = node.inputs["Value"]
        ends = [node.inputs[n] for n in ("From Min", "From Max", "To Min", "To Max")]
        if any(sock.is_linked for sock in ends):
            return None
        return ColorOp("MAP_RANGE", values=tuple(float(sock.default_value) for sock in ends)
                       + (1.0 if node.clamp else 0.0,)), value
    if node.type == "CLAMP" and node.clamp_type == "MINMAX":
        lo, hi = node.inputs["Min"], node.inputs["Max"]
        if lo.is_linked or hi.is_linked:
            return None
        return ColorOp("CLAMP", values=(float(lo.default_value), float(hi.default_value))), node.inputs["Value"]
    return None


def _float_chain(sock, read):
    """The float nodes (Math, Map Range, Clamp) feeding *sock*, in evaluation order, and the socket
    above them: ``(ops, socket)``."""
    ops = []
    for _ in range(64):
        node, _out = _upstream(sock)
        found = None if node is None else _float_op_of(node)
        if found is None:
            break
        op, value_input = found
        ops.append(op)
        read.update(s.as_pointer() for s in node.inputs)
        sock = value_input
    return tuple(reversed(ops)), sock


def normal_map_source(shader, material_name, warnings, read):
    """A tangent-space Normal Map node fed by an image into *shader*'s Normal, or None.

    Returns ``(image node, colour ops, image UV map, UV transform, strength, tangent UV map)``
    (UV map names None for the active-render map). Other Normal links are left to
    :func:`unread_inputs`, which names them.
    """
    sock = _input(shader, "Normal")
    if sock is None or not sock.is_linked:
        return None
    node, _out = _upstream(sock)
    if node is None or node.type != "NORMAL_MAP" or node.space != "TANGENT":
        return None
    strength = node.inputs.get("Strength")
    if strength is not None and strength.is_linked:
        return None
    image_node, ops = _color_source(node.inputs["Color"], material_name, [], "the Normal Map's Color", read)
    if image_node is None:
        return None
    uv_map, transform = _uv_map_of(image_node, material_name, warnings, read)
    read.update({sock.as_pointer(), node.inputs["Color"].as_pointer()})
    if strength is not None:
        read.add(strength.as_pointer())
    return (image_node, tuple(ops), uv_map, transform, float(strength.default_value) if strength is not None else 1.0,
            node.uv_map or None)


def _mapping_transform(node):
    """The 2 x 3 UV transform of a Mapping node with unlinked inputs, or None if it has links."""
    ensure_core()
    from parasat.nodes import mapping_uv_transform

    values = {}
    for name, default in (("Location", (0.0, 0.0, 0.0)), ("Rotation", (0.0, 0.0, 0.0)), ("Scale", (1.0, 1.0, 1.0))):
        sock = node.inputs.get(name)
        if sock is not None and sock.is_linked:
            return None
        values[name] = tuple(sock.default_value) if sock is not None else default
    return mapping_uv_transform(node.vector_type, values["Location"], values["Rotation"], values["Scale"])


def _uv_map_of(image_node, material_name, warnings, read=None):
    """``(UV map name, UV transform)`` the Image Texture node reads.

    The name is None for the active-render map; the transform is the composed 2 x 3
    affine map of the Mapping nodes between the UV and the image (None: none).
    """
    ensure_core()
    from parasat.nodes import compose_uv_transforms

    vec = image_node.inputs.get("Vector")
    transform = None
    for _ in range(64):
        if vec is None:
            return None, transform
        if read is not None:
            read.add(vec.as_pointer())
        node, out = _upstream(vec)
        if node is None:
            return None, transform
        if node.type == "UVMAP":
            return node.uv_map or None, transform
        if node.type == "TEX_COORD" and out.name == "UV":
            return None, transform
        if node.type == "MAPPING" and node.vector_type in ("POINT", "TEXTURE", "VECTOR"):
            inner = _mapping_transform(node)
            if inner is not None and not node.inputs["Vector"].is_linked:
                warnings.append(f"material {material_name!r}: Mapping node {node.name!r} has nothing on its Vector "
                                f"input, so Cycles reads the image at one constant point; parasat does not evaluate "
                                f"that and reads the mesh's UV map unchanged")
                return None, None
            if inner is not None:
                transform = compose_uv_transforms(transform, inner)
                if read is not None:
                    read.update(sock.as_pointer() for sock in node.inputs)
                vec = node.inputs.get("Vector")
                continue
        break
    warnings.append(f"material {material_name!r}: the image's Vector input comes from a {node.bl_label!r} node "
                    f"({out.name}), which parasat does not evaluate; using the mesh's UV map unchanged")
    return None, None


def parameter_images(info, mat_name, has_image, uv_names, warnings) -> dict:
    """Core parameter images of *info*'s sources (:func:`parameter_sources`); the slot's UV map
    (the last entry of *uv_names*) is set when the colour needs none. A map on another UV map
    than the slot's is reported and left out (the triangles carry one UV map per slot)."""
    maps = {}
    for name, (node, ops, uv_map, transform) in sorted(info.parameter_sources.items()):
        if not has_image and uv_names[-1] == "":
            uv_names[-1] = uv_map
        if uv_map != uv_names[-1]:
            warnings.append(f"material {mat_name!r}: the {name} image {node.name!r} reads UV map {uv_map!r}, the "
                            f"colour {uv_names[-1]!r}; parasat reads one UV map per material, so the {name} keeps "
                            f"its socket value")
            continue
        image, _use, image_warnings = texture_from_image_node(node, mat_name)
        warnings.extend(image_warnings)
        image.uv_transform = transform
        image.color_ops = ops
        maps[name] = image
    return maps


def normal_map_image(info, mat_name, has_uvs, uv_names, tangent_uvs, warnings):
    """``(core ImageTexture or None, strength)`` of *info*'s normal map; records its tangent UV map
    in *tangent_uvs*. The image and the tangents must use the slot's UV map (reported otherwise)."""
    if info.normal_map is None:
        return None, 1.0
    node, ops, uv_map, transform, strength, tangent_uv = info.normal_map
    if not has_uvs and uv_names[-1] == "":
        uv_names[-1] = uv_map
    if uv_map != uv_names[-1] or (tangent_uv or None) != (uv_map or None):
        warnings.append(f"material {mat_name!r}: the normal map {node.name!r} (UV map {uv_map!r}, tangents of "
                        f"{tangent_uv!r}) does not use the material's UV map {uv_names[-1]!r}; parasat reads one "
                        f"UV map per material, so the normal map is left out")
        return None, 1.0
    image, _use, image_warnings = texture_from_image_node(node, mat_name)
    warnings.extend(image_warnings)
    image.uv_transform = transform
    image.color_ops = ops
    tangent_uvs.append(uv_map)
    return image, strength


def image_with_nodes(image, info):
    """*image* (a core ImageTexture, or None) with the node graph's UV transform and colour ops of *info*."""
    if image is None:
        return None
    image.uv_transform = info.uv_transform
    image.color_ops = tuple(info.color_ops)
    for tile in (image.udim_tiles or {}).values():
        tile.color_ops = tuple(info.color_ops)
    return image


def _opacity_of(shader, name, warnings, read):
    """Resolve a Mix Shader with a Transparent BSDF: ``(shader node, opacity)``.

    *opacity* is ``("constant", value)`` or ``("alpha", image node)`` (the node's Alpha
    output is the opacity). A Mix Shader whose Fac is the Alpha output and whose first
    input is the Transparent BSDF (the usual cut-out) gives ``("alpha", node)``; with the
    Transparent BSDF second the opacity would be 1 - alpha, which is reported and read as
    opaque. Other Mix Shaders are returned unchanged (the caller reports them).
    """
    if shader is None or shader.type != "MIX_SHADER":
        return shader, ("constant", 1.0)
    fac, first, second = shader.inputs[0], shader.inputs[1], shader.inputs[2]
    a, _ = _upstream(first)
    b, _ = _upstream(second)
    transparent_first = a is not None and a.type == "BSDF_TRANSPARENT"
    transparent_second = b is not None and b.type == "BSDF_TRANSPARENT"
    if transparent_first == transparent_second:
        return shader, ("constant", 1.0)
    transparent, surface = (a, b) if transparent_first else (b, a)
    read.update({fac.as_pointer(), first.as_pointer(), second.as_pointer()})
    tcol = transparent.inputs.get("Color")
    if tcol is not None:
        read.add(tcol.as_pointer())
        if tcol.is_linked or min(tuple(tcol.default_value)[:3]) < 1.0:
            warnings.append(f"material {name!r}: the Transparent BSDF {transparent.name!r} is tinted or "
                            f"driven by a link; parasat renders it as clear (white) transparency")
    if surface is None:
        warnings.append(f"material {name!r}: Mix Shader {shader.name!r} mixes a Transparent BSDF with "
                        f"nothing; rendering it as fully transparent")
        return None, ("constant", 0.0)
    src, out = _upstream(fac)
    if src is None:
        value = float(fac.default_value)
        return surface, ("constant", value if transparent_first else 1.0 - value)
    if src.type == "TEX_IMAGE" and out.name == "Alpha" and transparent_first:
        return surface, ("alpha", src)
    warnings.append(f"material {name!r}: the Fac of Mix Shader {shader.name!r} comes from "
                    f"{'the Alpha of' if out.name == 'Alpha' else 'a'} {src.bl_label!r} node "
                    f"({src.name!r}, output {out.name!r}) in a way parasat does not evaluate (it reads Fac = "
                    f"an Image Texture's Alpha with the Transparent BSDF in the first shader input, or a "
                    f"constant Fac); rendering the surface opaque")
    return surface, ("constant", 1.0)


def surface_of(material, warnings) -> SurfaceInfo:
    """Read what the core needs from a material (shading, colour, image node, UV map, opacity).

    EMISSION when the surface shader is an Emission node, or a Principled BSDF whose
    base colour is black and unlinked while its emission strength is positive;
    PRINCIPLED for other Principled BSDFs (parameters from :func:`principled_params_of`);
    DIFFUSE for a Diffuse BSDF. The image is the Image Texture node
    feeding the shading colour (Emission Color, Base Color, Color).

    Opacity as Cycles reads it (Cycles ignores the material's EEVEE blend settings): a
    Mix Shader of a Transparent BSDF (first input) and the surface shader, with Fac a
    constant or an Image Texture's Alpha output; the Principled BSDF's Alpha socket (a
    constant or an Image Texture's Alpha). A Transparent BSDF alone is fully transparent.
    """
    if material is None:
        return SurfaceInfo()
    name = material.name
    fallback = SurfaceInfo(base_color=tuple(material.diffuse_color))
    tree = shader_node_tree(material)
    if tree is None:
        return fallback
    out_node = tree.get_output_node("CYCLES")
    if out_node is None:
        warnings.append(f"material {name!r} has no active Material Output node; using its viewport colour")
        return fallback
    read = {out_node.inputs["Surface"].as_pointer()}
    fallback.read_sockets = read
    shader, _ = _upstream(out_node.inputs["Surface"])
    if shader is None:
        warnings.append(f"material {name!r}: nothing is connected to the Material Output's Surface; "
                        f"using its viewport colour")
        return fallback
    if shader.type == "BSDF_TRANSPARENT":
        read.update(s.as_pointer() for s in shader.inputs)
        return SurfaceInfo(shading="EMISSION", base_color=(0.0, 0.0, 0.0, 1.0), alpha=0.0, read_sockets=read)
    shader, opacity = _opacity_of(shader, name, warnings, read)
    if shader is None:
        return SurfaceInfo(shading="EMISSION", base_color=(0.0, 0.0, 0.0, 1.0), alpha=0.0, read_sockets=read)

    def from_socket(sock, shading, strength, what):
        read.add(sock.as_pointer())
        attribute = _color_attribute_of(sock)
        if attribute is not None:
            info = SurfaceInfo(shading=shading, base_color=(1.0, 1.0, 1.0, 1.0), emission_strength=strength,
                               read_sockets=read, color_attribute=attribute,
                               alpha=float(opacity[1]) if opacity[0] == "constant" else 1.0)
            return info
        node, ops = _color_source(sock, name, warnings, what, read)
        color = (1.0, 1.0, 1.0, 1.0) if node is not None else tuple(sock.default_value)
        info = SurfaceInfo(shading=shading, base_color=color, image_node=node, emission_strength=strength,
                           read_sockets=read, color_ops=ops)
        if node is not None:
            info.uv_map, info.uv_transform = _uv_map_of(node, name, warnings, read)
        kind, value = opacity
        if kind == "constant":
            info.alpha = float(value)
        elif node is not None and value == node:
            info.alpha_node = node
        else:
            warnings.append(f"material {name!r}: the opacity comes from the Alpha of Image Texture node "
                            f"{value.name!r}, which is not the node giving the colour; parasat reads the alpha "
                            f"of the colour's own image only, so the surface renders opaque")
        return info

    def strength_of(sock):
        if sock is None:
            return 1.0
        read.add(sock.as_pointer())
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
        alpha_sock = _input(shader, "Alpha")
        if alpha_sock is not None:
            read.add(alpha_sock.as_pointer())
            src, out = _upstream(alpha_sock)
            if src is None:
                opacity = ("constant", opacity[1] * float(alpha_sock.default_value)) if opacity[0] == "constant" \
                    else opacity
            elif src.type == "TEX_IMAGE" and out.name == "Alpha" and opacity == ("constant", 1.0):
                opacity = ("alpha", src)
            else:
                warnings.append(f"material {name!r}: the Principled BSDF's Alpha comes from a {src.bl_label!r} "
                                f"node ({src.name!r}, output {out.name!r}), which parasat does not evaluate; "
                                f"rendering the surface opaque")
        if emits and base_black:
            if emission is not None and not emission.is_linked:
                read.add(base.as_pointer())
            return from_socket(emission, "EMISSION", strength_of(strength_sock), "the Emission Color")
        if strength_sock is not None:
            read.add(strength_sock.as_pointer())
        if emission is not None and not emission.is_linked:
            read.add(emission.as_pointer())
        info = from_socket(base, "PRINCIPLED", 1.0, "the Base Color")
        info.normal_map = normal_map_source(shader, name, warnings, read)
        info.parameter_sources = parameter_sources(shader, name, warnings, read)
        handled = {sock for sock, key in _PARAMETER_SOCKETS if key in info.parameter_sources}
        info.principled = principled_params_of(shader, name, warnings, read, from_images=handled)
        return info
    if shader.type == "BSDF_DIFFUSE":
        info = from_socket(shader.inputs["Color"], "DIFFUSE", 1.0, "the Diffuse colour")
        info.normal_map = normal_map_source(shader, name, warnings, read)
        return info
    warnings.append(f"material {name!r}: surface shader {shader.bl_label!r} ({shader.name!r}) is not supported "
                    f"(Emission, Principled BSDF, Diffuse BSDF, and a Mix Shader of one of them with a Transparent "
                    f"BSDF are); shading it diffuse with its viewport colour")
    fallback.read_sockets = read
    fallback.reported_nodes = {shader.as_pointer()}
    return fallback


#: Principled BSDF inputs that change the surface when non-zero but are not simulated:
#: (Blender 4.x name, Blender 3.x name, what).
_PRINCIPLED_UNSIMULATED = (
    ("Coat Weight", "Clearcoat", "coat"),
    ("Sheen Weight", "Sheen", "sheen"),
    ("Subsurface Weight", "Subsurface", "subsurface scattering"),
    ("Transmission Weight", "Transmission", "transmission"),
    ("Anisotropic", "Anisotropic", "anisotropy"),
    ("Thin Film Thickness", None, "thin film"),
    ("Diffuse Roughness", None, "diffuse roughness"),
)


def principled_params_of(shader, material_name, warnings, read=None, from_images=()) -> dict:
    """The PRINCIPLED parameters of a Principled BSDF node, as :class:`parasat.scene.Material`
    keywords (``metallic``, ``roughness``, ``ior``, ``specular_ior_level``,
    ``specular_tint``, ``emission_color``, ``emission_strength``,
    ``glossy_multiscatter``).

    Blender 4.x names are read first, then 3.x's: 3.x "Specular" s gives normal-incidence
    reflectance 0.08 s, which is 4.x's IOR 1.5 with Specular IOR Level s; 3.x's float
    "Specular Tint" (towards the base colour's hue) and Disney diffuse are not
    simulated (warned when they matter). Linked sockets use their own value with a
    warning; non-zero coat, sheen, subsurface, transmission, anisotropy, thin film and
    diffuse roughness are warned about (not simulated). *read*, when given, collects
    the ``as_pointer()`` of every socket read. *from_images*: socket names read from
    images (:func:`parameter_sources`), not reported.
    """

    def value(*names, default=0.0):
        sock = _input(shader, *names)
        if sock is None:
            return default, None
        if read is not None:
            read.add(sock.as_pointer())
        v = sock.default_value
        v = tuple(v)[:3] if hasattr(v, "__len__") else float(v)
        if sock.is_linked and sock.name not in from_images:
            shown = ", ".join(f"{c:g}" for c in v) if isinstance(v, tuple) else f"{v:g}"
            src, _out = _upstream(sock)
            what = f"a {src.bl_label!r} node ({src.name!r})" if src is not None else "a node link"
            warnings.append(f"material {material_name!r}: the Principled BSDF's {sock.name} comes from {what}, "
                            f"which parasat does not evaluate; using its value {shown}")
        return v, sock

    params = {}
    params["metallic"] = min(max(value("Metallic")[0], 0.0), 1.0)
    params["roughness"] = min(max(value("Roughness", default=0.5)[0], 0.0), 1.0)
    level, level_sock = value("Specular IOR Level", default=None)
    if level_sock is not None:  # Blender 4.x
        params["ior"] = max(value("IOR", default=1.5)[0], 1e-3)
        params["specular_ior_level"] = min(max(level, 0.0), 1.0)
        tint, _ = value("Specular Tint", default=(1.0, 1.0, 1.0))
        params["specular_tint"] = tuple(max(c, 0.0) for c in tint)
        color, _ = value("Emission Color", default=(0.0, 0.0, 0.0))
    else:  # Blender 3.x: F0 = 0.08 x Specular
        spec, _ = value("Specular", default=0.5)
        params["ior"] = 1.5
        params["specular_ior_level"] = min(max(spec, 0.0), 1.0)
        tint, _ = value("Specular Tint", default=0.0)
        if isinstance(tint, float) and tint > 0:
            warnings.append(f"material {material_name!r}: the Principled BSDF's Specular Tint {tint:g} (Blender "
                            f"3.x, towards the base colour's hue) is not simulated; the specular reflection is "
                            f"untinted")
        params["specular_tint"] = (1.0, 1.0, 1.0)
        color, _ = value("Emission", default=(0.0, 0.0, 0.0))
    params["emission_color"] = tuple(max(c, 0.0) for c in color)
    params["emission_strength"] = max(value("Emission Strength", default=1.0)[0], 0.0)
    for new, old, what in _PRINCIPLED_UNSIMULATED:
        v, sock = value(new) if _input(shader, new) is not None else (value(old) if old else (0.0, None))
        if sock is not None and (sock.is_linked or (not isinstance(v, tuple) and v != 0.0)):
            warnings.append(f"material {material_name!r}: the Principled BSDF's {sock.name} "
                            f"({v if isinstance(v, tuple) else format(v, 'g')}) is not simulated: parasat renders "
                            f"its {what} as absent")
    distribution = getattr(shader, "distribution", "MULTI_GGX")
    params["glossy_multiscatter"] = distribution == "MULTI_GGX"
    if distribution not in ("GGX", "MULTI_GGX"):
        warnings.append(f"material {material_name!r}: the Principled BSDF's {distribution} distribution is not "
                        f"simulated; using multiscatter GGX")
        params["glossy_multiscatter"] = True
    return params


#: Inputs whose links never change what parasat renders (they are not sockets a shader reads).
_IGNORED_INPUTS = {"Weight"}

#: Nodes whose read inputs :func:`unread_inputs` follows further upstream (other nodes were
#: already reported where they are used).
_READ_NODES = {"OUTPUT_MATERIAL", "MIX_SHADER", "BSDF_TRANSPARENT", "EMISSION", "BSDF_PRINCIPLED", "BSDF_DIFFUSE",
               "TEX_IMAGE", "UVMAP", "TEX_COORD", "MIX", "MIX_RGB", "INVERT", "GAMMA", "BRIGHTCONTRAST", "HUE_SAT",
               "MAPPING", "VERTEX_COLOR", "ATTRIBUTE", "RGBTOBW", "VALTORGB", "SEPARATE_COLOR", "SEPRGB", "NORMAL_MAP", "MATH", "MAP_RANGE", "CLAMP"}


def unread_inputs(material, read_sockets, warnings, reported_nodes=()) -> None:
    """Report every linked input upstream of the Material Output that parasat does not read.

    Walks the node tree from the active Material Output (Surface, Volume, Displacement
    and any further input) and, for each linked input socket that is not in
    *read_sockets* (``as_pointer()`` values of the sockets :func:`surface_of` read),
    appends a warning naming the node and input and the node feeding it (a Normal Map
    into the Principled Normal, a Noise Texture into Roughness, a Volume shader ...).
    Nodes in *reported_nodes* were reported already and are not walked.
    """
    tree = None if material is None else shader_node_tree(material)
    if tree is None:
        return
    out_node = tree.get_output_node("CYCLES")
    if out_node is None:
        return
    seen, stack = set(), [out_node]
    while stack:
        node = stack.pop()
        if node.as_pointer() in seen:
            continue
        seen.add(node.as_pointer())
        for sock in node.inputs:
            if not sock.is_linked or not getattr(sock, "enabled", True) or sock.name in _IGNORED_INPUTS:
                continue
            src, out = _upstream(sock)
            if src is None:
                continue
            if sock.as_pointer() in read_sockets:
                if src.type in _READ_NODES and src.as_pointer() not in reported_nodes:
                    stack.append(src)
                continue
            if node.type == "OUTPUT_MATERIAL":
                what = f"the Material Output's {sock.name}"
            else:
                what = f"input {sock.name!r} of {node.bl_label!r} node {node.name!r}"
            warnings.append(f"material {material.name!r}: {what} comes from {src.bl_label!r} node {src.name!r} "
                            f"(output {out.name!r}), which parasat does not simulate; it is ignored")


#: Colour spaces Cycles treats as data: no alpha association, no colour conversion.
_DATA_SPACES = {"Non-Color", "Raw", "Generic Data"}


def _tile_path(path, number):
    """*path* with Blender's UDIM tokens (``<UDIM>``, ``<UVTILE>``) replaced for tile *number*."""
    u, v = (number - 1001) % 10, (number - 1001) // 10
    return path.replace("<UDIM>", f"{number:04d}").replace("<UVTILE>", f"u{u + 1}_v{v + 1}")


def _read_pixels(image, label, material_name):
    """``image.pixels`` as float32 (H, W, C), row 0 bottom. Raises ExtractionError if empty."""
    width, height = image.size[:]  # reading the size loads the image
    if width == 0 or height == 0 or not image.has_data:
        return None
    n = width * height
    flat = np.empty(len(image.pixels), dtype=np.float32)
    if flat.size == 0 or flat.size % n:
        raise ExtractionError(f"{label} (material {material_name!r}) has no readable pixels")
    image.pixels.foreach_get(flat)
    return flat.reshape(height, width, flat.size // n)


def _texels_as_cycles(raw, image, alpha_as_opacity, linear_interpolation, label, warnings):
    """Texels of one image as Cycles looks them up -> (texture kwargs, texture_alpha use).

    Cycles stores 8-bit images with their alpha associated, by its integer rule
    ``c * a // 255`` on the encoded bytes, unless the colour space is data or the alpha
    mode is Channel Packed (None drops the alpha); float images come premultiplied from
    Blender. A lookup interpolates the stored values, divides by alpha when the node's
    Alpha output is used, then decodes sRGB. Colour-only wiring therefore shows the
    associated colour (``ASSOCIATED``); Alpha used as opacity gives straight colour x
    alpha (``TRANSPARENCY``, filtered premultiplied).
    """
    space = image.colorspace_settings.name
    h, w, channels = raw.shape
    if channels == 1:
        rgb, alpha = np.repeat(raw, 3, axis=2), None
    elif channels == 2:
        rgb, alpha = np.repeat(raw[:, :, :1], 3, axis=2), raw[:, :, 1:2]
    else:
        rgb, alpha = raw[:, :, :3], (raw[:, :, 3:4] if channels >= 4 else None)
    if alpha is not None and (image.alpha_mode == "NONE" or float(alpha.min()) >= 1.0):
        alpha = None  # alpha ignored, or opaque everywhere: nothing to associate
    data = space in _DATA_SPACES
    associate = alpha is not None and not data and image.alpha_mode != "CHANNEL_PACKED"
    srgb = not image.is_float and not data and space not in _LINEAR_SPACES
    if srgb and space != "sRGB":
        warnings.append(f"{label}: colour space {space!r} is not supported for 8-bit images; decoding it as sRGB")
    use = "TRANSPARENCY" if (alpha_as_opacity and alpha is not None) else ("ASSOCIATED" if associate
                                                                           else "STRAIGHT")
    out = {"alpha_mode": "STRAIGHT", "srgb_encoded": None, "srgb_encoded_alpha_mode": "STRAIGHT"}
    if image.is_float:
        # Blender's float buffers are associated already (Channel Packed ones are not)
        colour = rgb.astype(np.float64)
        if use == "TRANSPARENCY":
            a = alpha.astype(np.float64)
            if associate:  # Cycles: colour / alpha (not for alpha 0), x alpha by the Mix: alpha 0 shows nothing
                colour = np.where(a > 0.0, colour, 0.0)
            out["pixels"] = np.concatenate([colour, a], axis=2)
            out["alpha_mode"] = "PREMULTIPLIED" if associate else "STRAIGHT"
        else:
            out["pixels"] = colour
        return out, use
    # 8-bit: the bytes Cycles stores
    e = np.rint(rgb.astype(np.float64) * 255.0).astype(np.int64)
    if alpha is not None:
        ea = np.rint(alpha.astype(np.float64) * 255.0).astype(np.int64)
        if associate:
            e = (e * ea) // 255
    from parasat.imageio import srgb_to_linear

    decode = srgb_to_linear if srgb else (lambda v: np.asarray(v, dtype=np.float64))
    if use == "TRANSPARENCY":
        a = ea / 255.0
        v = e / 255.0
        if associate:  # per texel: unassociate (Cycles skips alpha 0 and 1), decode, x alpha
            partial = (a > 0.0) & (a < 1.0)
            v = np.where(partial, v / np.where(partial, a, 1.0), v)
        out["pixels"] = np.concatenate([decode(v) * a, a], axis=2)
        out["alpha_mode"] = "PREMULTIPLIED"
        stored = np.concatenate([e, ea], axis=2)
        out["srgb_encoded_alpha_mode"] = "PREMULTIPLIED" if associate else "STRAIGHT"
    else:
        out["pixels"] = decode(e / 255.0)
        stored = e
    if srgb and linear_interpolation:
        out["srgb_encoded"] = stored.astype(np.uint8)
    return out, use


def texture_from_image_node(node, material_name, alpha_as_opacity=False):
    """Core :class:`parasat.scene.ImageTexture` from a Blender Image Texture node.

    Texels are what Cycles looks up, in linear light: 8-bit sRGB images decoded,
    Non-Color/linear data left alone, float images as Blender holds them; the alpha
    rules of :func:`_texels_as_cycles`. For 8-bit sRGB images with Linear (or Cubic,
    Smart) interpolation the encoded bytes go along (``srgb_encoded``) so magnified
    pixels interpolate encoded values and decode after, as Cycles does. UDIM (tiled)
    images give one texture per tile (``udim_tiles``), read from the tile files. The
    node's extension (REPEAT/EXTEND/CLIP/MIRROR) becomes the wrap mode.

    Parameters
    ----------
    node : bpy.types.ShaderNodeTexImage
    material_name : str
    alpha_as_opacity : bool
        The node's Alpha output is the surface's opacity (Mix Shader Fac with a
        Transparent BSDF, or the Principled Alpha).

    Returns
    -------
    (ImageTexture or None, str, list of str)
        The texture (None and a warning when the node has no image), the material's
        ``texture_alpha`` use, the warnings.

    Raises
    ------
    ExtractionError
        Unsupported image source, missing or unreadable file, empty image.
    """
    core = ensure_core()
    from parasat.imageio import srgb_to_linear
    from parasat.scene import ImageTexture
    from parasat.texture import Texture

    warnings = []
    image = node.image
    if image is None:
        warnings.append(f"material {material_name!r}: the Image Texture node {node.name!r} has no image; "
                        f"rendering the base colour")
        return None, "STRAIGHT", warnings
    label = f"image {image.name!r}"
    if image.source in ("MOVIE", "SEQUENCE"):
        raise ExtractionError(f"{label} (material {material_name!r}) is a {image.source.lower()} image; parasat "
                              f"renders still and UDIM tiled images only")
    interpolation = _INTERPOLATION_MAP.get(node.interpolation, "Linear")
    if node.interpolation not in ("Closest", "Linear"):
        warnings.append(f"{label}: interpolation {node.interpolation!r} is rendered as 'Linear'")
    if getattr(node, "projection", "FLAT") != "FLAT":
        warnings.append(f"{label}: projection {node.projection!r} is ignored (parasat maps by UV, as 'Flat')")
    wrap = node.extension.lower()
    if wrap not in core.WRAP_MODES:
        raise ExtractionError(f"{label}: extension {node.extension!r} is not supported")
    linear = interpolation == "Linear"

    def make(raw, name, source):
        kwargs, use = _texels_as_cycles(raw, image, alpha_as_opacity, linear, label, warnings)
        pixels = kwargs.pop("pixels")
        enc = kwargs.pop("srgb_encoded")
        return ImageTexture(texture=Texture(pixels, wrap=wrap, name=name), interpolation=interpolation,
                            colorspace=image.colorspace_settings.name, source=source,
                            srgb_encoded=None if enc is None else Texture(enc, wrap=wrap, name=name),
                            **kwargs), use

    if image.source == "TILED":
        return _udim_texture(image, label, material_name, make) + (warnings,)
    path = ""
    if image.source == "FILE" and image.packed_file is None:
        path = bpy.path.abspath(image.filepath, library=image.library)
        if not os.path.isfile(path):
            raise ExtractionError(f"{label} (material {material_name!r}): file {path!r} is missing")
    raw = _read_pixels(image, label, material_name)
    if raw is None:
        raise ExtractionError(f"{label} (material {material_name!r}) could not be loaded"
                              + (f" from {path!r} (unreadable or unsupported file)" if path else
                                 " (it has no pixels: zero size)"))
    source = path or image.filepath or f"<{image.source.lower()} image {image.name}>"
    tex, use = make(raw, image.name, source)
    return tex, use, warnings


def _udim_texture(image, label, material_name, make):
    """(ImageTexture with ``udim_tiles``, use) of a tiled image, one texture per tile file."""
    if image.packed_file is not None or len(getattr(image, "packed_files", [])) > 0:
        raise ExtractionError(f"{label} (material {material_name!r}) is a packed UDIM image; parasat reads UDIM "
                              f"tiles from their files: unpack it (File > External Data > Unpack Resources)")
    pattern = bpy.path.abspath(image.filepath, library=image.library)
    if not pattern or ("<UDIM>" not in pattern and "<UVTILE>" not in pattern):
        raise ExtractionError(f"{label} (material {material_name!r}) is a UDIM image without tile files "
                              f"(file path {image.filepath!r} has no <UDIM> token); save its tiles "
                              f"(Image > Save) first")
    tiles, use = {}, "STRAIGHT"
    for tile in image.tiles:
        path = _tile_path(pattern, tile.number)
        if not os.path.isfile(path):
            raise ExtractionError(f"{label} (material {material_name!r}): UDIM tile {tile.number} file {path!r} "
                                  f"is missing")
        tmp = bpy.data.images.load(path, check_existing=False)
        try:
            tmp.colorspace_settings.name = image.colorspace_settings.name
            tmp.alpha_mode = image.alpha_mode
            raw = _read_pixels(tmp, f"{label} tile {tile.number}", material_name)
            if raw is None:
                raise ExtractionError(f"{label} (material {material_name!r}): UDIM tile {tile.number} could not "
                                      f"be loaded from {path!r}")
            if tmp.is_float != image.is_float:
                raise ExtractionError(f"{label} (material {material_name!r}): UDIM tile {tile.number} is "
                                      f"{'float' if tmp.is_float else '8-bit'} unlike the image; parasat needs "
                                      f"all tiles of one kind")
            tiles[int(tile.number)], use = make(raw, f"{image.name}.{tile.number}", path)
        finally:
            bpy.data.images.remove(tmp)
    if not tiles:
        raise ExtractionError(f"{label} (material {material_name!r}) is a UDIM image with no tiles")
    first = tiles[min(tiles)]
    from parasat.scene import ImageTexture

    top = ImageTexture(texture=first.texture, interpolation=first.interpolation, colorspace=first.colorspace,
                       source=pattern, alpha_mode=first.alpha_mode, srgb_encoded=first.srgb_encoded,
                       srgb_encoded_alpha_mode=first.srgb_encoded_alpha_mode, udim_tiles=tiles)
    return top, use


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


def _render_settings(obj):
    """(holder, attribute, render value) for every modifier setting whose render value differs."""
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
    *obj* shows as it does in renders (``show_viewport`` takes ``show_render``;
    Subdivision Surface and Multires ``levels`` take ``render_levels``), the object is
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
    changes = _render_settings(obj)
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
    split normals) into ``loops[].normal``.
    """
    nl = len(me.loops)
    smooth = np.zeros(len(me.polygons), dtype=bool)
    me.polygons.foreach_get("use_smooth", smooth)
    custom = bool(getattr(me, "has_custom_normals", False))
    if hasattr(me, "normals_domain"):  # 4.1+
        if me.normals_domain == "FACE":
            return None
    elif not smooth.any() and not custom:
        return None
    data = np.empty(nl * 3, dtype=np.float32)
    if hasattr(me, "corner_normals"):
        me.corner_normals.foreach_get("vector", data)
    else:
        me.calc_normals_split()
        me.loops.foreach_get("normal", data)
    return data.reshape(nl, 3).astype(np.float64)


def mesh_from_object(obj, depsgraph, uv_names, context=None, color_name=None, tangent_uv=False):
    """Core :class:`parasat.scene.Mesh` from a mesh object, modifiers applied at render settings.

    Parameters
    ----------
    obj : bpy.types.Object
        The (original) mesh object.
    depsgraph : bpy.types.Depsgraph
        Unused (kept for callers); the mesh comes from :func:`render_evaluated_mesh`.
    uv_names : list
        Per material slot, the UV map its texture reads (None: the active-render
        map; the string ``""`` marks a slot that needs no UVs). Triangles of a slot
        get that map's UVs.
    context : bpy.types.Context, default ``bpy.context``.
    color_name : str or None
        The colour attribute a material shows (:func:`corner_colors`; "" the render
        one), read into ``Mesh.colors``; None: none.
    tangent_uv : str, None or False
        The UV map whose MikkTSpace tangents a normal map needs (None: the active-render
        map), read into ``Mesh.tangents``; False: none.

    Returns
    -------
    (Mesh, int)
        The mesh in world space (with per-corner shading normals when some face is
        smooth) and the number of material slots referenced.
    """
    from parasat.scene import Mesh

    with render_evaluated_mesh(context or bpy.context, obj) as (ob_eval, me):
        loop_tangents = None if tangent_uv is False else corner_tangents(me, tangent_uv, obj.name)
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
        loop_normals = corner_normals(me)
        colors = None if color_name is None else corner_colors(me, color_name, loops, tris, obj.name)
        matrix = _matrix_np(ob_eval.matrix_world)
    local = co.reshape(nv, 3).astype(np.float64)
    world = local @ matrix[:3, :3].T + matrix[:3, 3]
    tris = tris.reshape(nt, 3)
    uvs = uvs.reshape(nt, 3, 2)
    normals = None
    if loop_normals is not None:
        # normals transform by the inverse transpose: n_world = n_local @ inv(M)
        inv = np.linalg.inv(matrix[:3, :3])
        normals = (loop_normals[loops] @ inv).reshape(nt, 3, 3)
    if np.linalg.det(matrix[:3, :3]) < 0:  # mirrored object: keep front faces counter-clockwise
        tris = tris[:, ::-1].copy()
        uvs = uvs[:, ::-1].copy()
        if normals is not None:
            normals = normals[:, ::-1].copy()
        if colors is not None:
            colors = colors.reshape(nt, 3, 4)[:, ::-1].reshape(-1, 4)
    tangents = None
    if loop_tangents is not None:
        t = loop_tangents[loops]
        t[:, :3] = t[:, :3] @ matrix[:3, :3].T  # tangents are directions: the object matrix itself
        if np.linalg.det(matrix[:3, :3]) < 0:
            t = t.reshape(nt, 3, 4)[:, ::-1].reshape(-1, 4)
            t[:, 3] = -t[:, 3]  # a mirrored frame flips the bitangent (Cycles' negative-scale rule)
        tangents = t.reshape(nt, 3, 4)
    return Mesh(name=obj.name, positions=world, triangles=tris, uvs=uvs, material_index=mat_idx,
                normals=normals, colors=None if colors is None else colors.reshape(nt, 3, 4),
                tangents=tangents), n_slots


def corner_tangents(me, uv_name, object_name):
    """MikkTSpace tangents (loops, 4) of UV map *uv_name* (None: the active-render map) as Blender
    computes them (``calc_tangents``): xyz the object-space tangent, w the bitangent sign; None
    when Blender cannot compute them (a face with more than four corners)."""
    layer = _uv_layer(me, uv_name, object_name)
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
    tree = shader_node_tree(world)
    if tree is not None:
        out = tree.get_output_node("CYCLES")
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


def camera_effect_warnings(scene) -> List[str]:
    """Warnings for render effects the scene has switched on that parasat does not simulate:
    motion blur (Render Properties) and the scene camera's depth of field."""
    out = []
    if getattr(scene.render, "use_motion_blur", False):
        out.append("motion blur is on in the render settings: parasat renders the frame without it")
    cam = scene.camera
    dof = getattr(getattr(cam, "data", None), "dof", None)
    if dof is not None and dof.use_dof:
        out.append(f"camera {cam.name!r}: depth of field is on: parasat renders everything in focus")
    return out


def modifier_warnings(obj) -> List[str]:
    """Warnings for modifier settings Cycles renders differently from what parasat evaluates."""
    out = []
    cycles = getattr(obj, "cycles", None)
    if cycles is not None and getattr(cycles, "use_adaptive_subdivision", False):
        out.append(f"object {obj.name!r}: Cycles' adaptive subdivision (experimental) is not simulated; parasat "
                   f"uses the Subdivision modifier's render levels")
    return out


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
    materials, uv_names, textured, color_names, tangent_uvs = [], [], 0, [], []
    for k, mat in enumerate(slots):
        info = surface_of(mat, warnings)
        unread_inputs(mat, info.read_sockets, warnings, info.reported_nodes)
        image, use = None, "STRAIGHT"
        mat_name = mat.name if mat is not None else f"(empty slot {k})"
        if info.image_node is not None:
            image, use, image_warnings = texture_from_image_node(info.image_node, mat_name,
                                                                 alpha_as_opacity=info.alpha_node is not None)
            image = image_with_nodes(image, info)
            warnings.extend(image_warnings)
        if image is not None:
            textured += 1
            uv_names.append(info.uv_map)
        else:
            uv_names.append("")
        if info.color_attribute is not None:
            textured += 1  # coloured by the mesh's corner colours
            color_names.append(info.color_attribute)
        maps = parameter_images(info, mat_name, image is not None, uv_names, warnings)
        normal_image, strength = normal_map_image(info, mat_name, image is not None or bool(maps), uv_names,
                                                  tangent_uvs, warnings)
        materials.append(Material(name=mat_name, base_color=np.array(info.base_color, dtype=np.float64),
                                  image=image, shading=info.shading,
                                  alpha=float(np.clip(info.alpha, 0.0, 1.0)), texture_alpha=use,
                                  color_attribute=info.color_attribute is not None, parameter_images=maps,
                                  normal_map=normal_image, normal_strength=strength,
                                  **{"emission_strength": info.emission_strength, **(info.principled or {})}))
    if len(set(color_names)) > 1:
        raise ExtractionError(f"object {obj.name!r}: its materials read different colour attributes "
                              f"{sorted(set(color_names))}; parasat reads one per object")
    if textured == 0:
        warnings.append(f"object {obj.name!r}: no image texture feeds the surface colour of its material(s); "
                        f"rendering the base colour")
    warnings.extend(modifier_warnings(obj))
    warnings.extend(camera_effect_warnings(scene))
    if len(set(tangent_uvs)) > 1:
        raise ExtractionError(f"object {obj.name!r}: its normal maps use different UV maps {sorted(set(tangent_uvs))}; "
                              f"parasat reads one tangent frame per object")
    mesh, _ = mesh_from_object(obj, depsgraph, uv_names, context, color_names[0] if color_names else None,
                               tangent_uvs[0] if tangent_uvs else False)
    if tangent_uvs and mesh.tangents is None:
        warnings.append(f"object {obj.name!r}: Blender cannot compute the tangents its normal map needs (a face "
                        f"has more than four corners), so the normal map is not applied; add a Triangulate "
                        f"modifier to render it")
        for material in materials:
            material.normal_map = None
    mesh.terminator_offset = float(getattr(obj, "shadow_terminator_geometry_offset", 0.1))
    camera = camera_from_object(cam_obj.evaluated_get(depsgraph), width, height, scene)
    lights = lights_from_scene(scene, depsgraph, warnings)
    world = world_color_of(scene, warnings)
    if getattr(settings, "occluders", "none") == "none":
        warnings.extend(unrendered_objects_warning(context, obj, camera))
    meshes = [mesh] + occluder_meshes(context, obj, depsgraph, getattr(settings, "occluders", "none"), materials,
                                      warnings)
    core_scene = Scene(camera=camera, meshes=meshes, materials=materials, lights=lights, world_color=world,
                       name=f"{scene.name}/{obj.name}", warnings=list(warnings))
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


def unrendered_objects_warning(context, active, camera) -> List[str]:
    """A warning naming the other visible mesh objects in view, which Occluders: None leaves out.

    Each object's world bounding box is projected with the core *camera*; the pixels of
    its projected box inside the frame bound how many pixels it could cover ("up to").
    Objects wholly behind the camera or outside the frame are not named. Empty when none.
    """
    from parasat.camera import project_points

    width, height = int(camera.resolution_x), int(camera.resolution_y)
    shown = []
    for ob in occluder_objects(context, active):
        matrix = _matrix_np(ob.matrix_world)
        corners = np.array([tuple(c) for c in ob.bound_box], dtype=np.float64) @ matrix[:3, :3].T + matrix[:3, 3]
        px = project_points(camera, corners)
        if not (px[:, 2] > 0).any():
            continue  # behind the camera
        if np.isnan(px[:, :2]).any():  # crossing the camera plane: it may cover the whole frame
            x0, x1, y0, y1 = 0.0, float(width), 0.0, float(height)
        else:
            x0, x1 = np.clip([px[:, 0].min(), px[:, 0].max()], 0, width)
            y0, y1 = np.clip([px[:, 1].min(), px[:, 1].max()], 0, height)
        pixels = int(np.ceil((x1 - x0) * (y1 - y0)))
        if pixels > 0:
            shown.append(f"{ob.name!r} (up to {pixels:,} px)")
    if not shown:
        return []
    return [f"{len(shown)} other visible object(s) in view are not rendered (Occluders: None): {', '.join(shown)}; "
            f"set the parasat panel's Occluders to Render to include them, or to Holdout to cut them out"]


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
                use = "TRANSPARENCY"
                if info.image_node is not None:
                    image, use, image_warnings = texture_from_image_node(
                        info.image_node, mat_name, alpha_as_opacity=info.alpha_node is not None)
                    image = image_with_nodes(image, info)
                    warnings.extend(image_warnings)
                uv_names.append(info.uv_map if image is not None else "")
                new_materials.append(Material(name=mat_name, base_color=np.array(info.base_color, dtype=np.float64),
                                              image=image, shading=info.shading,
                                              alpha=float(np.clip(info.alpha, 0.0, 1.0)), texture_alpha=use,
                                              **{"emission_strength": info.emission_strength,
                                                 **(info.principled or {})}))
        try:
            mesh, _ = mesh_from_object(ob, depsgraph, uv_names, context)
        except ExtractionError as exc:
            if "has no faces" in str(exc):
                warnings.append(f"occluder {ob.name!r} has no faces; skipped")
                continue
            raise ExtractionError(f"occluder {ob.name!r} ({mode}): {exc}") from None
        mesh.holdout = holdout
        mesh.terminator_offset = float(getattr(ob, "shadow_terminator_geometry_offset", 0.1))
        if holdout:
            mesh.material_index = np.zeros_like(mesh.material_index)
        else:
            mesh.material_index = mesh.material_index + first
            materials.extend(new_materials)
        out.append(mesh)
    return out
