"""Chains of nodes between an image and the socket it feeds, as the core's per-texel ops.

An Image Texture's colour may pass through per-texel colour nodes (Mix with a constant
colour, Invert, Gamma, Bright/Contrast, Hue/Saturation/Value, RGB to BW, Color Ramp)
and float nodes (Math, Map Range, Clamp, Float Curve) before a shader reads it; its Vector input may
come through Mapping nodes from a UV Map or Texture Coordinate node. This module turns
those chains into :class:`parasat.nodes.ColorOp` lists (image first) and a 2 x 3 affine
UV transform, and marks every socket it reads in a *read* set (``as_pointer()`` values)
so that :func:`addon.extract.materials.unread_inputs` can name what it did not read.
"""
from __future__ import annotations

import bpy  # noqa: F401  (first: with pip bpy, mathutils is importable once bpy is imported)
import mathutils
from parasat.nodes import (COMBINE_MODES, CURVE_TABLE_SIZE, MAP_RANGE_TYPES, MATH_ARITY, MATH_OPERATIONS,
                           RAMP_TABLE_SIZE, ColorOp, compose_uv_transforms, mapping_uv_transform)

from .nodes import socket_by_identifier, upstream

#: How many nodes a chain may hold before the walk gives up (guards against broken trees).
MAX_CHAIN = 64

#: Separate Color (3.3+) and Separate RGB (legacy) outputs -> channel index.
SEPARATE_OUTPUTS = {"Red": 0, "Green": 1, "Blue": 2, "R": 0, "G": 1, "B": 2}


def color_node_inputs(node):
    """``(colour inputs, constant inputs)`` of a per-texel colour node, or None if *node* is not one.

    Parameters
    ----------
    node : bpy.types.Node

    Returns
    -------
    (list of bpy.types.NodeSocket, list of bpy.types.NodeSocket) or None
        The colour inputs are those an image may feed (the op is then a function of
        that image); the constant inputs must be unlinked.
    """
    if node.type == "MIX" and getattr(node, "data_type", "") == "RGBA":
        return ([socket_by_identifier(node, "A_Color"), socket_by_identifier(node, "B_Color")],
                [socket_by_identifier(node, "Factor_Float")])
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
    if node.type == "CURVE_RGB":
        return [node.inputs["Color"]], [node.inputs["Fac"]]
    return None


def scene_luminance() -> tuple:
    """The colour -> float weights Cycles uses in this Blender.

    Returns
    -------
    (float, float, float)
        The Y row of the colour configuration's scene linear -> XYZ (D65) matrix: the
        weights of linear R, G and B (they differ between Blender 4.5 and 5.0).
    """
    return tuple(float(mathutils.Color(c).from_scene_linear_to_xyz_d65()[1])
                 for c in ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0)))


def _mix_op(node, image_input):
    """The MIX ColorOp of a Mix (colour) or legacy MixRGB node whose image arrives on *image_input*."""
    new_mix = node.type == "MIX"
    first, second = color_node_inputs(node)[0]
    const = second if image_input == first else first
    fac = float((socket_by_identifier(node, "Factor_Float") if new_mix else node.inputs["Fac"]).default_value)
    if not new_mix or node.clamp_factor:
        fac = min(max(fac, 0.0), 1.0)
    clamp = bool(node.clamp_result if new_mix else node.use_clamp)
    return ColorOp("MIX", factor=fac, blend=node.blend_type, color=tuple(const.default_value)[:3],
                   image_first=image_input == first, clamp=clamp)


def color_op_of(node, image_input):
    """The core ColorOp of a per-texel colour node whose image arrives on *image_input*.

    Parameters
    ----------
    node : bpy.types.Node
        A node :func:`color_node_inputs` accepts.
    image_input : bpy.types.NodeSocket
        The one linked colour input (the image side of a Mix).

    Returns
    -------
    parasat.nodes.ColorOp
        Constants copied from the node's unlinked inputs (factors clamped to [0, 1] where
        Blender clamps them); a Color Ramp becomes Cycles' table of the ramp at
        ``i / (RAMP_TABLE_SIZE - 1)``, linear RGB.
    """
    if node.type in ("MIX", "MIX_RGB"):
        return _mix_op(node, image_input)
    if node.type == "INVERT":
        return ColorOp("INVERT", factor=float(node.inputs["Fac"].default_value))
    if node.type == "GAMMA":
        return ColorOp("GAMMA", values=(float(node.inputs["Gamma"].default_value),))
    if node.type == "BRIGHTCONTRAST":
        return ColorOp("BRIGHT_CONTRAST", values=(float(node.inputs["Bright"].default_value),
                                                  float(node.inputs["Contrast"].default_value)))
    if node.type == "RGBTOBW":
        return ColorOp("RGB_TO_BW", luminance=scene_luminance())
    if node.type == "CURVE_RGB":
        return curves_op(node)
    if node.type == "VALTORGB":
        ramp = node.color_ramp
        n = RAMP_TABLE_SIZE
        table = [c for i in range(n) for c in tuple(ramp.evaluate(i / (n - 1)))[:3]]
        return ColorOp("RAMP", values=(0.0 if ramp.interpolation == "CONSTANT" else 1.0, *table),
                       luminance=scene_luminance())
    return ColorOp("HUE_SAT", factor=float(node.inputs["Fac"].default_value),
                   values=tuple(float(node.inputs[n].default_value) for n in ("Hue", "Saturation", "Value")))


def curves_op(node, size=CURVE_TABLE_SIZE):
    """The CURVES ColorOp of an RGB Curves node, tabulated as Cycles does.

    Parameters
    ----------
    node : bpy.types.ShaderNodeRGBCurve
    size : int
        Table entries (at least 2).

    Returns
    -------
    parasat.nodes.ColorOp
        x runs from the smallest first point to the largest last point of the four curves;
        entry i holds ``R(C(x)), G(C(x)), B(C(x))`` at ``x = min + i / (size - 1) (max - min)``
        (``CurveMapping.evaluate``, which applies the mapping's clipping and its extension
        beyond a curve's ends); beyond the table the lookup extrapolates when the mapping's
        ``extend`` is EXTRAPOLATED, as Cycles does.
    """
    mapping = node.mapping
    mapping.initialize()
    curves = list(mapping.curves)
    firsts = [c.points[0].location[0] for c in curves if len(c.points)]
    lasts = [c.points[len(c.points) - 1].location[0] for c in curves if len(c.points)]
    lo, hi = (min(firsts), max(lasts)) if firsts else (0.0, 1.0)
    table = []
    for i in range(size):
        x = mapping.evaluate(curves[3], lo + i / (size - 1) * (hi - lo))
        table.extend(float(mapping.evaluate(curves[k], x)) for k in range(3))
    return ColorOp("CURVES", factor=float(node.inputs["Fac"].default_value),
                   values=(float(lo), float(hi), 1.0 if mapping.extend == "EXTRAPOLATED" else 0.0, *table))


def float_curve_op(node, size=CURVE_TABLE_SIZE):
    """The FLOAT_CURVE ColorOp of a Float Curve node, tabulated as Cycles does.

    Parameters
    ----------
    node : bpy.types.ShaderNodeFloatCurve
    size : int
        Table entries (at least 2).

    Returns
    -------
    parasat.nodes.ColorOp
        x from the curve's first to its last point; entry i the curve at ``min + i / (size -
        1) (max - min)`` (``CurveMapping.evaluate``); extrapolated beyond when the mapping's
        ``extend`` is EXTRAPOLATED.
    """
    mapping = node.mapping
    mapping.initialize()
    curve = mapping.curves[0]
    n = len(curve.points)
    lo, hi = (curve.points[0].location[0], curve.points[n - 1].location[0]) if n else (0.0, 1.0)
    table = [float(mapping.evaluate(curve, lo + i / (size - 1) * (hi - lo))) for i in range(size)]
    return ColorOp("FLOAT_CURVE", factor=float(node.inputs["Factor"].default_value),
                   values=(float(lo), float(hi), 1.0 if mapping.extend == "EXTRAPOLATED" else 0.0, *table))


def _separate_channel(node, out):
    """The CHANNEL ColorOp of a Separate Color / Separate RGB output, or None (another mode)."""
    mode = getattr(node, "mode", "RGB")
    if out.name not in SEPARATE_OUTPUTS or mode not in COMBINE_MODES:
        return None
    index = float(SEPARATE_OUTPUTS[out.name])
    return ColorOp("CHANNEL", values=(index,) if mode == "RGB" else (index, float(COMBINE_MODES.index(mode))))


def float_source(sock, material_name, warnings, what, read):
    """``(Image Texture node, ops)`` giving a float socket from an image, or ``(None, ())``.

    The float comes through float nodes (:func:`float_chain`) from one channel of a
    Separate Color / Separate RGB node (RGB mode) or from a colour (Cycles' implicit colour
    -> float conversion, the luminance :func:`scene_luminance`), which comes from an image
    through colour nodes (:func:`color_source`, which reports what it cannot read).

    Parameters
    ----------
    sock : bpy.types.NodeSocket
        The float input (a Principled Roughness, a Combine Color input ...).
    material_name, warnings, what, read
        As for :func:`color_source`.

    Returns
    -------
    (bpy.types.ShaderNodeTexImage or None, tuple of parasat.nodes.ColorOp)
        The ops, image first, ending in the colour -> float step and the float nodes'
        ops (their first channel is the float).
    """
    float_ops, sock_in = float_chain(sock, read)
    node, out = upstream(sock_in)
    if node is None:
        return None, ()
    final = ColorOp("RGB_TO_BW", luminance=scene_luminance())
    colour_in = sock_in
    channel = _separate_channel(node, out) if node.type in ("SEPARATE_COLOR", "SEPRGB") else None
    if channel is not None:
        final, colour_in = channel, node.inputs[0]
        read.add(colour_in.as_pointer())
    image_node, ops = color_source(colour_in, material_name, warnings, what, read)
    if image_node is None:
        return None, ()
    return image_node, tuple(ops) + (final,) + float_ops


def combine_source(node, material_name, warnings, what, read):
    """``(Image Texture node, COMBINE ColorOp)`` of a Combine Color / Combine RGB node, or ``(None, None)``.

    Each input is a constant or a float from one and the same image (:func:`float_source`:
    Separate Color channels, float nodes, ...); anything else is reported in *warnings*.

    Parameters
    ----------
    node : bpy.types.ShaderNodeCombineColor or bpy.types.ShaderNodeCombineRGB
    material_name, warnings, what, read
        As for :func:`color_source`.

    Returns
    -------
    (bpy.types.ShaderNodeTexImage, parasat.nodes.ColorOp) or (None, None)
    """
    mode = getattr(node, "mode", "RGB")
    image, branches, constants = None, [], []
    for sock in list(node.inputs)[:3]:
        read.add(sock.as_pointer())
        constants.append(float(sock.default_value))
        if upstream(sock)[0] is None:
            branches.append(())
            continue
        found, ops = float_source(sock, material_name, warnings, what, read)
        if found is None or (image is not None and found.as_pointer() != image.as_pointer()):
            if found is not None:
                warnings.append(f"material {material_name!r}: {what} comes from {node.bl_label!r} node {node.name!r} "
                                f"combining two images; parasat evaluates a Combine Color of one image and "
                                f"constants only; using the socket's colour instead")
            return None, None
        image = found
        branches.append(ops)
    if image is None or mode not in COMBINE_MODES:
        warnings.append(f"material {material_name!r}: {what} comes from {node.bl_label!r} node {node.name!r} "
                        f"{'fed by no image' if image is None else 'in mode ' + mode}, which parasat does not "
                        f"evaluate; using the socket's colour instead")
        return None, None
    return image, ColorOp("COMBINE", values=(float(COMBINE_MODES.index(mode)), *constants), branches=tuple(branches))


def _same_image(found, image, node, material_name, warnings, what):
    """*found* (an Image Texture node or None) when it is *image* or *image* is None; else a warning
    naming *node* and None."""
    if found is None or image is None or found.as_pointer() == image.as_pointer():
        return found
    warnings.append(f"material {material_name!r}: {what} comes from {node.bl_label!r} node {node.name!r} "
                    f"combining two images; parasat evaluates such a node on one image and constants only; "
                    f"using the socket's colour instead")
    return None


def mix_of_source(node, material_name, warnings, what, read):
    """``(Image Texture node, MIX_OF ColorOp)`` of a Mix / MixRGB node whose factor or both colours
    come from one image, or ``(None, None)`` (reported in *warnings*).

    Parameters
    ----------
    node : bpy.types.ShaderNodeMix (RGBA) or bpy.types.ShaderNodeMixRGB
    material_name, warnings, what, read
        As for :func:`color_source`.

    Returns
    -------
    (bpy.types.ShaderNodeTexImage, parasat.nodes.ColorOp) or (None, None)
        Each of the factor (:func:`float_source`), A and B (:func:`color_source`) is a
        constant or comes from the same image.
    """
    (a, b), (fac,) = color_node_inputs(node)
    new_mix = node.type == "MIX"
    image, branches = None, []
    for sock, source in ((fac, float_source), (a, color_source), (b, color_source)):
        read.add(sock.as_pointer())
        if upstream(sock)[0] is None:
            branches.append(())
            continue
        found, ops = source(sock, material_name, warnings, what, read)
        found = _same_image(found, image, node, material_name, warnings, what)
        if found is None:
            return None, None
        image = found
        branches.append(tuple(ops) or (ColorOp("IMAGE"),))  # () would be the constant
    if image is None:
        return None, None
    clamp_factor = (not new_mix) or bool(node.clamp_factor)
    values = (1.0 if clamp_factor else 0.0, *tuple(a.default_value)[:3], *tuple(b.default_value)[:3])
    return image, ColorOp("MIX_OF", factor=float(fac.default_value), blend=node.blend_type, values=values,
                          clamp=bool(node.clamp_result if new_mix else node.use_clamp), branches=tuple(branches))


def color_source(socket, material_name, warnings, what, read):
    """``(Image Texture node, colour ops)`` feeding a colour socket, or ``(None, ())``.

    Walks back through per-texel colour nodes (:func:`color_node_inputs`) to an Image
    Texture's Color output. Anything else is reported in *warnings* and the socket's own
    colour is used (node None).

    Parameters
    ----------
    socket : bpy.types.NodeSocket
        The colour input (a shader's Base Color, a Normal Map's Color ...).
    material_name : str
        Named in the warnings.
    warnings : list of str
        Extended with what is not evaluated.
    what : str
        The socket as the warnings name it ("the Base Color").
    read : set of int
        Extended with the ``as_pointer()`` of the colour nodes' inputs.

    Returns
    -------
    (bpy.types.ShaderNodeTexImage or None, tuple of parasat.nodes.ColorOp)
        The ops in evaluation order, image first.
    """
    ops = []
    for _ in range(MAX_CHAIN):
        node, out = upstream(socket)
        if node is None:
            if ops:
                warnings.append(f"material {material_name!r}: {what} goes through colour nodes fed by no image; "
                                f"parasat evaluates such chains on an image only; using the socket's colour")
            return None, ()
        if node.type == "TEX_IMAGE" and out.name == "Color":
            return node, tuple(reversed(ops))
        if node.type in ("COMBINE_COLOR", "COMBRGB"):
            image, op = combine_source(node, material_name, warnings, what, read)
            return (image, (op,) + tuple(reversed(ops))) if image is not None else (None, ())
        if (node.type in ("SEPARATE_COLOR", "SEPRGB") and _separate_channel(node, out) is not None) \
                or float_op_of(node) is not None:  # a float into a colour: grey
            image, float_ops = float_source(socket, material_name, warnings, what, read)
            return (image, float_ops + tuple(reversed(ops))) if image is not None else (None, ())
        io = color_node_inputs(node)
        if io is None or (node.type == "VALTORGB" and out.name != "Color"):
            break
        colour_inputs, constants = io
        linked = [sock for sock in colour_inputs if sock is not None and sock.is_linked]
        if node.type in ("MIX", "MIX_RGB") and (len(linked) == 2 or any(c.is_linked for c in constants)):
            image, op = mix_of_source(node, material_name, warnings, what, read)
            return (image, (op,) + tuple(reversed(ops))) if image is not None else (None, ())
        if len(linked) != 1 or any(sock is not None and sock.is_linked for sock in constants):
            warnings.append(f"material {material_name!r}: {what} comes from {node.bl_label!r} node {node.name!r} "
                            f"with {'several linked colours' if len(linked) > 1 else 'a linked factor or value'}; "
                            f"parasat evaluates a colour node on one image and constants only; using the "
                            f"socket's colour instead")
            return None, ()
        ops.append(color_op_of(node, linked[0]))
        read.update(sock.as_pointer() for sock in node.inputs)
        socket = linked[0]
    warnings.append(f"material {material_name!r}: {what} comes from a {node.bl_label!r} node, which parasat "
                    f"does not evaluate; using the socket's colour instead")
    return None, ()


def color_attribute_of(socket):
    """The colour attribute a Color Attribute or Attribute node feeds *socket* with, or None.

    Parameters
    ----------
    socket : bpy.types.NodeSocket

    Returns
    -------
    str or None
        The attribute's name; ``""`` for the Color Attribute node's default (the mesh's
        render colour attribute); None when no such node feeds the socket.
    """
    node, out = upstream(socket)
    if node is None:
        return None
    if node.type == "VERTEX_COLOR" and out.name == "Color":
        return node.layer_name or ""
    if node.type == "ATTRIBUTE" and out.name == "Color" and getattr(node, "attribute_type", "GEOMETRY") == "GEOMETRY":
        return node.attribute_name
    return None


def float_op_of(node):
    """``(ColorOp, the input carrying the value)`` of a float node, or None.

    Parameters
    ----------
    node : bpy.types.Node
        Any node feeding a float input.

    Returns
    -------
    (parasat.nodes.ColorOp, bpy.types.NodeSocket) or None
        For a Math node (an operation in :data:`parasat.nodes.MATH_OPERATIONS`) with
        exactly one linked input among those its operation uses, a linear float Map Range or a Min Max Clamp with
        constant ends; None for anything else.
    """
    if node.type == "MATH" and node.operation in MATH_OPERATIONS:
        used = list(node.inputs)[:MATH_ARITY.get(node.operation, 2)]
        linked = [k for k, sock in enumerate(used) if upstream(sock)[0] is not None]
        if len(linked) != 1:
            return None
        consts = [float(sock.default_value) for sock in node.inputs][:3] + [0.0] * (3 - len(node.inputs))
        return ColorOp("MATH", values=(float(MATH_OPERATIONS.index(node.operation)), *consts, float(linked[0]),
                                       1.0 if node.use_clamp else 0.0)), used[linked[0]]
    if node.type == "MAP_RANGE" and getattr(node, "data_type", "FLOAT") == "FLOAT" \
            and node.interpolation_type in MAP_RANGE_TYPES:
        value = node.inputs["Value"]
        ends = [node.inputs[n] for n in ("From Min", "From Max", "To Min", "To Max")]
        steps = node.inputs.get("Steps")
        if any(sock.is_linked for sock in ends) or (steps is not None and steps.is_linked):
            return None
        return ColorOp("MAP_RANGE", values=tuple(float(sock.default_value) for sock in ends)
                       + (1.0 if node.clamp else 0.0, float(MAP_RANGE_TYPES.index(node.interpolation_type)),
                          float(steps.default_value) if steps is not None else 4.0)), value
    if node.type == "CLAMP" and node.clamp_type in ("MINMAX", "RANGE"):
        lo, hi = node.inputs["Min"], node.inputs["Max"]
        if lo.is_linked or hi.is_linked:
            return None
        return ColorOp("CLAMP", values=(float(lo.default_value), float(hi.default_value),
                                        1.0 if node.clamp_type == "RANGE" else 0.0)), node.inputs["Value"]
    if node.type == "CURVE_FLOAT" and not node.inputs["Factor"].is_linked:
        return float_curve_op(node), node.inputs["Value"]
    return None


def float_chain(sock, read):
    """The float nodes (Math, Map Range, Clamp, Float Curve) feeding *sock*, and the socket above them.

    Parameters
    ----------
    sock : bpy.types.NodeSocket
        A float input (the Principled Roughness ...).
    read : set of int
        Extended with the ``as_pointer()`` of the float nodes' inputs.

    Returns
    -------
    (tuple of parasat.nodes.ColorOp, bpy.types.NodeSocket)
        The ops in evaluation order (the one nearest the image first) and the input of
        the topmost float node (*sock* itself when no float node feeds it).
    """
    ops = []
    for _ in range(MAX_CHAIN):
        node, _out = upstream(sock)
        found = None if node is None else float_op_of(node)
        if found is None:
            break
        op, value_input = found
        ops.append(op)
        read.update(s.as_pointer() for s in node.inputs)
        sock = value_input
    return tuple(reversed(ops)), sock


def mapping_transform(node):
    """The 2 x 3 UV transform of a Mapping node, or None if any of its inputs is linked.

    Parameters
    ----------
    node : bpy.types.ShaderNodeMapping

    Returns
    -------
    numpy.ndarray or None
        :func:`parasat.nodes.mapping_uv_transform` of the node's vector type, location,
        rotation (radians) and scale.
    """
    values = {}
    for name, default in (("Location", (0.0, 0.0, 0.0)), ("Rotation", (0.0, 0.0, 0.0)), ("Scale", (1.0, 1.0, 1.0))):
        sock = node.inputs.get(name)
        if sock is not None and sock.is_linked:
            return None
        values[name] = tuple(sock.default_value) if sock is not None else default
    return mapping_uv_transform(node.vector_type, values["Location"], values["Rotation"], values["Scale"])


def image_uv_map(image_node, material_name, warnings, read):
    """``(UV map name, UV transform)`` an Image Texture node reads.

    Parameters
    ----------
    image_node : bpy.types.ShaderNodeTexImage
    material_name : str
        Named in the warnings.
    warnings : list of str
        Extended when the Vector input comes from something parasat does not evaluate
        (then the mesh's UV map is read unchanged).
    read : set of int
        Extended with the ``as_pointer()`` of the Vector input and the Mapping nodes' inputs.

    Returns
    -------
    (str or None, numpy.ndarray or None)
        The UV map's name (None: the active-render map) and the composed 2 x 3 affine map
        of the Mapping nodes between the UV and the image (None: none).
    """
    vec = image_node.inputs.get("Vector")
    transform = None
    for _ in range(MAX_CHAIN):
        if vec is None:
            return None, transform
        read.add(vec.as_pointer())
        node, out = upstream(vec)
        if node is None:
            return None, transform
        if node.type == "UVMAP":
            return node.uv_map or None, transform
        if node.type == "TEX_COORD" and out.name == "UV":
            return None, transform
        if node.type == "MAPPING" and node.vector_type in ("POINT", "TEXTURE", "VECTOR"):
            inner = mapping_transform(node)
            if inner is not None and not node.inputs["Vector"].is_linked:
                warnings.append(f"material {material_name!r}: Mapping node {node.name!r} has nothing on its Vector "
                                f"input, so Cycles reads the image at one constant point; parasat does not evaluate "
                                f"that and reads the mesh's UV map unchanged")
                return None, None
            if inner is not None:
                transform = compose_uv_transforms(transform, inner)
                read.update(sock.as_pointer() for sock in node.inputs)
                vec = node.inputs.get("Vector")
                continue
        break
    warnings.append(f"material {material_name!r}: the image's Vector input comes from a {node.bl_label!r} node "
                    f"({out.name}), which parasat does not evaluate; using the mesh's UV map unchanged")
    return None, None
