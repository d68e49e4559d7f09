"""Nodes that combine several Image Texture nodes, as the core's :mod:`parasat.combine` tree.

A colour socket fed by a Mix / MixRGB of two images, a Combine Color of channels of two
images, a Vector Math or a Math node on two images (with per-texel chains on each image
and colour or float nodes after the combining node) becomes a :class:`parasat.combine.Term`
tree over *layers*: the (Image Texture node, per-texel ops) pairs it reads, each chain found
by :func:`addon.extract.chains.color_source` / :func:`~addon.extract.chains.float_source`.
Every socket walked is marked in the *read* set.
"""
from __future__ import annotations

from dataclasses import dataclass, field

from parasat.combine import VECTOR_OPERATIONS, Term, constant, layer
from parasat.nodes import BLEND_MODES, COMBINE_MODES, MATH_ARITY, MATH_OPERATIONS, ColorOp

from .chains import (_separate_channel, color_node_inputs, color_op_of, color_source, float_op_of, float_source,
                     image_uv_map, scene_luminance)
from .nodes import socket_by_identifier, upstream

#: How deep the tree may nest before the walk gives up (guards against broken trees).
MAX_DEPTH = 32


class _NotCombinable(Exception):
    """Raised inside the walk for a node it cannot turn into a term (the message says which)."""


@dataclass
class _Walk:
    """The layers found so far and the sockets read."""

    material_name: str
    read: set
    layers: list = field(default_factory=list)  # (Image Texture node, ops)
    keys: dict = field(default_factory=dict)

    def register(self, node, ops) -> int:
        """The layer index of (*node*, *ops*), added when new."""
        key = (node.as_pointer(), tuple(repr(op) for op in ops))
        if key not in self.keys:
            self.keys[key] = len(self.layers)
            self.layers.append((node, tuple(ops)))
        return self.keys[key]


def _default(sock):
    value = sock.default_value
    try:
        return tuple(value)[:3]
    except TypeError:
        return float(value)


def _term(sock, want, walk, depth):
    """The term feeding *sock* (*want* "color" or "float"); _NotCombinable when it cannot be read."""
    if depth > MAX_DEPTH:
        raise _NotCombinable("the node chain is too deep")
    walk.read.add(sock.as_pointer())
    node, out = upstream(sock)
    if node is None:
        return constant(_default(sock))
    scratch = []
    image, ops = (float_source if want == "float" else color_source)(sock, walk.material_name, scratch, "", walk.read)
    if image is not None:
        return layer(walk.register(image, ops))
    term = _node_term(node, out, walk, depth)
    if want == "float" and out.type == "RGBA":  # Cycles' colour -> float: the luminance
        term = _after(term, ColorOp("RGB_TO_BW", luminance=scene_luminance()))
    elif want == "float" and out.type == "VECTOR":
        raise _NotCombinable(f"{node.bl_label!r} node {node.name!r} gives a vector where a float is read")
    return term


def _after(term, op):
    return Term(term.kind, term.inputs, term.operation, term.values, term.after + (op,))


def _inputs(node, socks_wants, walk, depth):
    out = []
    for sock, want in socks_wants:
        if sock is None:
            raise _NotCombinable(f"{node.bl_label!r} node {node.name!r} lacks an input parasat reads")
        out.append(_term(sock, want, walk, depth + 1))
    return tuple(out)


def _node_term(node, out, walk, depth):
    """The term of *node*'s output *out* (a combining node or a per-value node on a combination)."""
    if node.type == "MIX" and getattr(node, "data_type", "") == "FLOAT":  # a float lerp
        socks = {s.identifier: s for s in node.inputs}
        return Term("MIX", _inputs(node, ((socks.get("Factor_Float"), "float"), (socks.get("A_Float"), "float"),
                                          (socks.get("B_Float"), "float")), walk, depth),
                    "MIX", (1.0 if node.clamp_factor else 0.0, 0.0))
    if node.type in ("MIX", "MIX_RGB") and (node.type == "MIX_RGB" or getattr(node, "data_type", "") == "RGBA") \
            and node.blend_type in BLEND_MODES:
        (a, b), (fac,) = color_node_inputs(node)
        clamp_factor = node.type == "MIX_RGB" or bool(node.clamp_factor)
        clamp = bool(node.clamp_result if node.type == "MIX" else node.use_clamp)
        return Term("MIX", _inputs(node, ((fac, "float"), (a, "color"), (b, "color")), walk, depth),
                    node.blend_type, (1.0 if clamp_factor else 0.0, 1.0 if clamp else 0.0))
    if node.type == "MATH" and node.operation in MATH_OPERATIONS:
        socks = list(node.inputs)[:3]
        used = MATH_ARITY.get(node.operation, 2)
        inputs = _inputs(node, [(s, "float") for s in socks[:used]], walk, depth)
        inputs += tuple(constant(float(s.default_value)) for s in socks[used:3])
        inputs += (constant(0.0),) * (3 - len(inputs))
        return Term("MATH", inputs, node.operation, (1.0 if node.use_clamp else 0.0,))
    if node.type == "VECT_MATH" and node.operation in VECTOR_OPERATIONS and out.name == "Vector":
        scale = socket_by_identifier(node, "Scale")
        return Term("VECTOR_MATH", _inputs(node, ((node.inputs[0], "color"), (node.inputs[1], "color"),
                                                  (scale, "float")), walk, depth), node.operation, ())
    if node.type in ("COMBINE_COLOR", "COMBRGB") and getattr(node, "mode", "RGB") in COMBINE_MODES:
        return Term("COMBINE", _inputs(node, [(s, "float") for s in list(node.inputs)[:3]], walk, depth),
                    getattr(node, "mode", "RGB"), ())
    if node.type in ("SEPARATE_COLOR", "SEPRGB") and _separate_channel(node, out) is not None:
        return _after(_term(node.inputs[0], "color", walk, depth + 1), _separate_channel(node, out))
    found = float_op_of(node)
    if found is not None:
        op, value_input = found
        walk.read.update(s.as_pointer() for s in node.inputs)
        return _after(_term(value_input, "float", walk, depth + 1), op)
    io = color_node_inputs(node)
    if io is not None and not (node.type == "VALTORGB" and out.name != "Color"):
        colours, constants = io
        linked = [s for s in colours if s is not None and upstream(s)[0] is not None]
        if len(linked) == 1 and not any(s is not None and upstream(s)[0] is not None for s in constants):
            walk.read.update(s.as_pointer() for s in node.inputs)
            want = "float" if node.type == "VALTORGB" else "color"
            return _after(_term(linked[0], want, walk, depth + 1), color_op_of(node, linked[0]))
    raise _NotCombinable(f"{node.bl_label!r} node {node.name!r} (output {out.name!r})")


def combination_source(sock, material_name, warnings, what, read, want="color"):
    """The images and tree feeding a colour socket through a node that combines images, or None.

    Parameters
    ----------
    sock : bpy.types.NodeSocket
        A colour input (a shader's Base Color, Emission Color ...) that no single image
        chain feeds (:func:`addon.extract.chains.color_source` gave none).
    material_name : str
    warnings : list of str
        Extended when the images read different UV maps (then None is returned).
    what : str
        The socket as the warnings name it.
    read : set of int
        Extended with the sockets read.
    want : {"color", "float"}
        What the socket reads: a float (a Principled Roughness ...) gets Cycles' colour -> float
        conversion (the luminance) after a colour, and the tree's first channel is the value.

    Returns
    -------
    (list of (Image Texture node, ops, UV map name or None, UV transform or None), parasat.combine.Term) or None
        The layers (the first is the host image) and the tree; None when the socket is not
        such a combination (the caller reports what feeds it) or its images use different UV maps.
    """
    walk = _Walk(material_name, read)
    try:
        tree = _term(sock, want, walk, 0)
    except _NotCombinable:
        return None
    if not walk.layers or tree.kind == "LAYER":
        return None
    layers = []
    for node, ops in walk.layers:
        uv_map, transform = image_uv_map(node, material_name, warnings, read)
        layers.append((node, ops, uv_map, transform))
    maps = {uv for _n, _o, uv, _t in layers}
    if len(maps) > 1:
        warnings.append(f"material {material_name!r}: {what} combines images on different UV maps "
                        f"({', '.join(repr(m) for m in sorted(maps, key=str))}: "
                        f"{', '.join(repr(n.name) for n, *_ in layers)}); parasat reads one UV map per material; "
                        f"using the socket's colour instead")
        return None
    return layers, tree
