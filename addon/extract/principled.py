"""What parasat reads off a Principled BSDF (and a Diffuse BSDF's Normal input).

Blender 4.x socket names are tried first, then 3.x's (:func:`addon.extract.nodes.socket_named`).
Every function extends a *read* set with the ``as_pointer()`` of the sockets it reads, and
a *warnings* list with what it does not simulate.
"""
from __future__ import annotations

from .chains import color_source, float_source, image_uv_map
from .combos import combination_source
from .nodes import socket_named, upstream

#: Principled inputs that may come from an image: (Blender 4.x socket name, core parameter name).
PARAMETER_SOCKETS = (("Roughness", "roughness"), ("Metallic", "metallic"),
                     ("Specular IOR Level", "specular_ior_level"), ("Emission Color", "emission"))

#: Parameters read as a colour (the image through colour nodes), not a float.
COLOUR_PARAMETERS = ("emission",)

#: Blender 3.x names of the sockets of :data:`PARAMETER_SOCKETS` where they differ.
OLD_SOCKET_NAMES = {"Emission Color": ("Emission",), "Specular IOR Level": ("Specular",)}

#: Principled BSDF inputs that change the surface when non-zero but are not simulated:
#: what -> (Blender 4.x name, Blender 3.x name or None), in the order they are reported.
_PRINCIPLED_UNSIMULATED = {
    "coat": ("Coat Weight", "Clearcoat"),
    "sheen": ("Sheen Weight", "Sheen"),
    "subsurface scattering": ("Subsurface Weight", "Subsurface"),
    "transmission": ("Transmission Weight", "Transmission"),
    "anisotropy": ("Anisotropic", "Anisotropic"),
    "thin film": ("Thin Film Thickness", None),
    "diffuse roughness": ("Diffuse Roughness", None),
}


def _clamp01(value: float) -> float:
    return min(max(value, 0.0), 1.0)


def parameter_sources(shader, material_name, warnings, read, combinations=None) -> dict:
    """The Principled float inputs fed by an image.

    Accepted for the Emission Color: an Image Texture's Color through per-texel colour
    nodes. For the floats: an Image Texture's Color through per-texel colour nodes, then either one
    channel of a Separate Color / Separate RGB node (RGB mode) or Cycles' implicit colour
    -> float conversion (the luminance, :func:`addon.extract.chains.scene_luminance`),
    then float nodes (Math, Map Range, Clamp). Either may instead be a node combining several
    images (:func:`addon.extract.combos.combination_source`: Mix, Math, Combine ...). Anything
    else keeps the socket's value (:func:`principled_params_of` reports it).

    Parameters
    ----------
    shader : bpy.types.ShaderNodeBsdfPrincipled
    material_name : str
    warnings : list of str
        Extended with UV-mapping problems of the images found.
    read : set of int
        Extended with the sockets read.
    combinations : dict or None
        Filled with parameter name -> combination (:func:`addon.extract.combos.combination_source`)
        for an input that combines several images (its first image is the one returned; a float's
        tree gives the value in its first channel).

    Returns
    -------
    dict
        Core parameter name (``roughness``, ``metallic``, ``emission``) -> ``(Image
        Texture node, colour ops (for the scalars ending in the colour -> float step and
        the float ops), UV map name or None, UV transform or None)``.
    """
    found = {}
    for socket_name, name in PARAMETER_SOCKETS:
        sock = socket_named(shader, socket_name, *OLD_SOCKET_NAMES.get(socket_name, ()))
        if sock is None or not sock.is_linked:
            continue
        what = f"the Principled {sock.name}"
        if name in COLOUR_PARAMETERS:  # principled_params_of names what feeds the socket when None
            image_node, ops = color_source(sock, material_name, [], what, read)
            combination = None if image_node is not None else combination_source(sock, material_name, warnings,
                                                                                  what, read)
            if combination is not None and combinations is not None:
                (image_node, ops, _uv, _t), combinations[name] = combination[0][0], combination
        else:
            image_node, ops = float_source(sock, material_name, [], what, read)
            combination = None if image_node is not None else combination_source(sock, material_name, warnings,
                                                                                  what, read, want="float")
            if combination is not None and combinations is not None:
                (image_node, ops, _uv, _t), combinations[name] = combination[0][0], combination
        if image_node is None:
            continue
        uv_map, transform = image_uv_map(image_node, material_name, warnings, read)
        read.add(sock.as_pointer())
        found[name] = (image_node, ops, uv_map, transform)
    return found


def normal_map_source(shader, material_name, warnings, read):
    """A tangent-space Normal Map node fed by an image into *shader*'s Normal, or None.

    Parameters
    ----------
    shader : bpy.types.Node
        A Principled or Diffuse BSDF.
    material_name : str
    warnings : list of str
        Extended with UV-mapping problems of the image.
    read : set of int
        Extended with the sockets read.

    Returns
    -------
    tuple or None
        The Normal Map may feed the shader's Normal directly or through a Bump node's Normal
        (:func:`bump_source`).
        ``(image node, colour ops, image UV map, UV transform, strength, tangent UV map)``
        (UV map names None for the active-render map); None when the Normal input is not
        an image through a tangent-space Normal Map with a constant Strength (other
        Normal links are left to :func:`addon.extract.materials.unread_inputs`, which names them).
    """
    sock = socket_named(shader, "Normal")
    if sock is None or not sock.is_linked:
        return None
    node, _out = upstream(sock)
    if node is not None and node.type == "BUMP" and node.inputs.get("Normal") is not None:
        sock = node.inputs["Normal"]  # a Normal Map under a Bump: the bump perturbs the mapped normal
        node, _out = upstream(sock)
    if node is None or node.type != "NORMAL_MAP" or node.space != "TANGENT":
        return None
    strength = node.inputs.get("Strength")
    if strength is not None and strength.is_linked:
        return None
    image_node, ops = color_source(node.inputs["Color"], material_name, [], "the Normal Map's Color", read)
    if image_node is None:
        return None
    uv_map, transform = image_uv_map(image_node, material_name, warnings, read)
    read.update({sock.as_pointer(), node.inputs["Color"].as_pointer()})
    if strength is not None:
        read.add(strength.as_pointer())
    return (image_node, tuple(ops), uv_map, transform, float(strength.default_value) if strength is not None else 1.0,
            node.uv_map or None)


def bump_source(shader, material_name, warnings, read):
    """A Bump node whose Height comes from an image into *shader*'s Normal, or None.

    Parameters
    ----------
    shader : bpy.types.Node
        A Principled or Diffuse BSDF.
    material_name : str
    warnings : list of str
        Extended with UV-mapping problems of the image.
    read : set of int
        Extended with the sockets read.

    Returns
    -------
    tuple or None
        ``(image node, ops ending in the colour -> float step, image UV map, UV transform,
        strength in [0, 1], signed distance (negated by Invert))``; None when the Normal is
        not a Bump node with constant Strength, Distance and Filter Width, nothing or a
        tangent-space Normal Map (:func:`normal_map_source`) on its own Normal and its
        Height from an image (:func:`addon.extract.chains.float_source`);
        :func:`addon.extract.materials.unread_inputs` names other Normal links.
    """
    sock = socket_named(shader, "Normal")
    if sock is None or not sock.is_linked:
        return None
    node, _out = upstream(sock)
    if node is None or node.type != "BUMP":
        return None
    constants = [node.inputs.get(name) for name in ("Strength", "Distance", "Filter Width")]
    normal_in = node.inputs.get("Normal")
    if any(c is not None and c.is_linked for c in constants):
        return None
    if normal_in is not None and normal_in.is_linked and normal_map_source(shader, material_name, [], set()) is None:
        return None  # only a tangent-space Normal Map (read by normal_map_source) under the bump
    image_node, ops = float_source(node.inputs["Height"], material_name, [], "the Bump node's Height", read)
    if image_node is None:
        return None
    uv_map, transform = image_uv_map(image_node, material_name, warnings, read)
    read.update({sock.as_pointer(), node.inputs["Height"].as_pointer()})
    read.update(c.as_pointer() for c in constants if c is not None)
    strength, distance = (float(c.default_value) if c is not None else 1.0 for c in constants[:2])
    return (image_node, tuple(ops), uv_map, transform, _clamp01(strength),
            -distance if getattr(node, "invert", False) else distance)


class _PrincipledReader:
    """Reads a Principled BSDF's input values, marking them read and reporting linked ones."""

    def __init__(self, shader, material_name, warnings, read, from_images):
        self.shader, self.material_name, self.warnings = shader, material_name, warnings
        self.read, self.from_images = read, from_images

    def warn(self, message):
        self.warnings.append(f"material {self.material_name!r}: {message}")

    def value(self, *names, default=0.0):
        """``(value, socket)`` of the first input called one of *names*; ``(default, None)`` without one.

        Colours come back as RGB tuples, other values as floats. A linked input (not read
        from an image) is reported and its own value used.
        """
        sock = socket_named(self.shader, *names)
        if sock is None:
            return default, None
        self.read.add(sock.as_pointer())
        v = sock.default_value
        v = tuple(v)[:3] if hasattr(v, "__len__") else float(v)
        if sock.is_linked and sock.name not in self.from_images:
            shown = ", ".join(f"{c:g}" for c in v) if isinstance(v, tuple) else f"{v:g}"
            src, _out = upstream(sock)
            what = f"a {src.bl_label!r} node ({src.name!r})" if src is not None else "a node link"
            self.warn(f"the Principled BSDF's {sock.name} comes from {what}, which parasat does not evaluate; "
                      f"using its value {shown}")
        return v, sock


def _specular_params(reader, params) -> tuple:
    """Set ``ior``, ``specular_ior_level`` and ``specular_tint``; return the emission colour.

    Blender 4.x (a "Specular IOR Level" input) is read as it is. Blender 3.x "Specular" s
    gives normal-incidence reflectance 0.08 s, which is 4.x's IOR 1.5 with Specular IOR
    Level s; 3.x's float "Specular Tint" (towards the base colour's hue) is not simulated
    (reported when non-zero).
    """
    level, level_sock = reader.value("Specular IOR Level", default=None)
    if level_sock is not None:  # Blender 4.x
        params["ior"] = max(reader.value("IOR", default=1.5)[0], 1e-3)
        params["specular_ior_level"] = _clamp01(level)
        tint, _ = reader.value("Specular Tint", default=(1.0, 1.0, 1.0))
        params["specular_tint"] = tuple(max(c, 0.0) for c in tint)
        return reader.value("Emission Color", default=(0.0, 0.0, 0.0))[0]
    spec, _ = reader.value("Specular", default=0.5)  # Blender 3.x: F0 = 0.08 x Specular
    params["ior"] = 1.5
    params["specular_ior_level"] = _clamp01(spec)
    tint, _ = reader.value("Specular Tint", default=0.0)
    if isinstance(tint, float) and tint > 0:
        reader.warn(f"the Principled BSDF's Specular Tint {tint:g} (Blender 3.x, towards the base colour's hue) "
                    f"is not simulated; the specular reflection is untinted")
    params["specular_tint"] = (1.0, 1.0, 1.0)
    return reader.value("Emission", default=(0.0, 0.0, 0.0))[0]


def _report_unsimulated(reader) -> None:
    """Report the non-zero or linked lobes parasat does not simulate (coat, sheen, ...)."""
    for what, (new, old) in _PRINCIPLED_UNSIMULATED.items():
        if socket_named(reader.shader, new) is not None:
            v, sock = reader.value(new)
        else:
            v, sock = reader.value(old) if old else (0.0, None)
        if sock is not None and (sock.is_linked or (not isinstance(v, tuple) and v != 0.0)):
            reader.warn(f"the Principled BSDF's {sock.name} ({v if isinstance(v, tuple) else format(v, 'g')}) is "
                        f"not simulated: parasat renders its {what} as absent")


def _glossy_multiscatter(reader) -> bool:
    """True for multiscatter GGX (and unsupported distributions, reported), False for GGX."""
    distribution = getattr(reader.shader, "distribution", "MULTI_GGX")
    if distribution not in ("GGX", "MULTI_GGX"):
        reader.warn(f"the Principled BSDF's {distribution} distribution is not simulated; using multiscatter GGX")
        return True
    return distribution == "MULTI_GGX"


def principled_params_of(shader, material_name, warnings, read, from_images=()) -> dict:
    """The PRINCIPLED parameters of a Principled BSDF node, as :class:`parasat.scene.Material` keywords.

    Linked sockets use their own value with a warning; non-zero coat, sheen,
    subsurface, transmission, anisotropy, thin film and diffuse roughness are reported
    (not simulated); Blender 3.x's Specular is converted (:func:`_specular_params`).

    Parameters
    ----------
    shader : bpy.types.ShaderNodeBsdfPrincipled
    material_name : str
    warnings : list of str
        Extended with what is not simulated.
    read : set of int
        Extended with the ``as_pointer()`` of every socket read.
    from_images : collection of str
        Socket names read from images (:func:`parameter_sources`), not reported as linked.

    Returns
    -------
    dict
        ``metallic`` and ``roughness`` (clamped to [0, 1]), ``ior`` (at least 1e-3),
        ``specular_ior_level`` ([0, 1]), ``specular_tint`` (linear RGB, >= 0),
        ``emission_color`` (linear RGB, >= 0), ``emission_strength`` (>= 0),
        ``glossy_multiscatter`` (bool).
    """
    reader = _PrincipledReader(shader, material_name, warnings, read, from_images)
    params = {"metallic": _clamp01(reader.value("Metallic")[0]),
              "roughness": _clamp01(reader.value("Roughness", default=0.5)[0])}
    color = _specular_params(reader, params)
    params["emission_color"] = tuple(max(c, 0.0) for c in color)
    params["emission_strength"] = max(reader.value("Emission Strength", default=1.0)[0], 0.0)
    _report_unsimulated(reader)
    params["glossy_multiscatter"] = _glossy_multiscatter(reader)
    return params
