"""Blender materials -> core :class:`parasat.scene.Material`: what the node tree means to Cycles.

:func:`surface_of` reads the shader at the active Material Output (Emission, Principled
BSDF, Diffuse BSDF, optionally mixed with a Transparent BSDF) into a :class:`SurfaceInfo`;
:func:`unread_inputs` reports every linked input it did not read; :func:`slot_materials`
turns an object's material slots into core materials with their images.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import List, Optional

import numpy as np
from parasat.combine import Combination
from parasat.nodes import apply_color_ops
from parasat.scene import ImageTexture, Material
from parasat.texture import Texture

from .chains import color_attribute_of, color_source, float_source, image_uv_map
from .combos import combination_source
from .images import texture_from_image_node
from .nodes import socket_named, upstream
from .principled import (OLD_SOCKET_NAMES, PARAMETER_SOCKETS, bump_source, normal_map_source, parameter_sources,
                         principled_params_of)
from .versions import shader_node_tree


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
    #: The opacity from another image (a float from an Image Texture's Color: luminance, a
    #: Separate Color channel, float nodes): (Image Texture node, ops, UV map, UV transform), or None.
    alpha_map: Optional[tuple] = None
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
    #: A Bump node's Height from an image into the shader's Normal: (Image Texture node, ops,
    #: UV map, UV transform, strength, signed distance) (:func:`bump_source`), or None.
    bump: Optional[tuple] = None
    #: The colour combines several images (:func:`addon.extract.combos.combination_source`):
    #: (layers [(Image Texture node, ops, UV map, UV transform)], parasat.combine.Term); the
    #: first layer is ``image_node`` with ``color_ops``; None: one image at most.
    combination: Optional[tuple] = None
    #: PRINCIPLED parameters whose image is combined with others: name -> combination (as above).
    parameter_combinations: dict = field(default_factory=dict)


#: The opacity of an opaque surface, as :func:`_opacity_of` returns it.
OPAQUE = ("constant", 1.0)


def _fully_transparent(read) -> SurfaceInfo:
    """A surface that shows nothing (a Transparent BSDF alone): black emission, alpha 0."""
    return SurfaceInfo(shading="EMISSION", base_color=(0.0, 0.0, 0.0, 1.0), alpha=0.0, read_sockets=read)


def _warn_tinted_transparency(transparent, name, warnings, read) -> None:
    tcol = transparent.inputs.get("Color")
    if tcol is None:
        return
    read.add(tcol.as_pointer())
    if tcol.is_linked or min(tuple(tcol.default_value)[:3]) < 1.0:
        warnings.append(f"material {name!r}: the Transparent BSDF {transparent.name!r} is tinted or "
                        f"driven by a link; parasat renders it as clear (white) transparency")


def _opacity_of(shader, name, warnings, read):
    """Resolve a Mix Shader with a Transparent BSDF: ``(shader node, opacity)``.

    *opacity* is ``("constant", value)`` or ``("alpha", image node)`` (the node's Alpha
    output is the opacity). A Mix Shader whose Fac is the Alpha output and whose first
    input is the Transparent BSDF (the usual cut-out) gives ``("alpha", node)``; with the
    Transparent BSDF second the opacity would be 1 - alpha, which is reported and read as
    opaque. Other Mix Shaders are returned unchanged (the caller reports them).
    """
    if shader is None or shader.type != "MIX_SHADER":
        return shader, OPAQUE
    fac, first, second = shader.inputs[0], shader.inputs[1], shader.inputs[2]
    a, _ = upstream(first)
    b, _ = upstream(second)
    transparent_first = a is not None and a.type == "BSDF_TRANSPARENT"
    transparent_second = b is not None and b.type == "BSDF_TRANSPARENT"
    if transparent_first == transparent_second:
        return shader, OPAQUE
    transparent, surface = (a, b) if transparent_first else (b, a)
    read.update({fac.as_pointer(), first.as_pointer(), second.as_pointer()})
    _warn_tinted_transparency(transparent, name, warnings, read)
    if surface is None:
        warnings.append(f"material {name!r}: Mix Shader {shader.name!r} mixes a Transparent BSDF with "
                        f"nothing; rendering it as fully transparent")
        return None, ("constant", 0.0)
    src, out = upstream(fac)
    if src is None:
        value = float(fac.default_value)
        return surface, ("constant", value if transparent_first else 1.0 - value)
    if src.type == "TEX_IMAGE" and out.name == "Alpha" and transparent_first:
        return surface, ("alpha", src)
    if transparent_first:
        found = float_source(fac, name, [], f"the Fac of Mix Shader {shader.name!r}", read)
        if found[0] is not None:
            return surface, ("map", found)
    warnings.append(f"material {name!r}: the Fac of Mix Shader {shader.name!r} comes from "
                    f"{'the Alpha of' if out.name == 'Alpha' else 'a'} {src.bl_label!r} node "
                    f"({src.name!r}, output {out.name!r}) in a way parasat does not evaluate (it reads Fac = "
                    f"an Image Texture's Alpha with the Transparent BSDF in the first shader input, or a "
                    f"constant Fac); rendering the surface opaque")
    return surface, OPAQUE


@dataclass
class _SurfaceReader:
    """Reads one material's shader sockets, marking them read and collecting warnings."""

    name: str  # the material's
    warnings: list
    read: set

    def warn(self, message):
        self.warnings.append(f"material {self.name!r}: {message}")

    def colour(self, sock, shading, strength, what, opacity) -> SurfaceInfo:
        """The surface coloured by *sock*: a colour attribute, an image (through colour nodes) or its value.

        *opacity* (from :func:`_opacity_of`) gives ``alpha``, or ``alpha_node`` when it is the
        Alpha of the colour's own image (another image's Alpha is reported and read as opaque).
        """
        self.read.add(sock.as_pointer())
        attribute = color_attribute_of(sock)
        if attribute is not None and opacity[0] == "map":
            self.warn(f"the opacity comes from image {opacity[1][0].name!r} while a colour attribute gives the "
                      f"colour; parasat reads an opacity map with an image or constant colour only, so the surface "
                      f"renders opaque")
            opacity = OPAQUE
        if attribute is not None:
            return SurfaceInfo(shading=shading, base_color=(1.0, 1.0, 1.0, 1.0), emission_strength=strength,
                               read_sockets=self.read, color_attribute=attribute,
                               alpha=float(opacity[1]) if opacity[0] == "constant" else 1.0)
        node, ops, combination = self.image_chain(sock, what)
        if combination is not None and opacity != OPAQUE and opacity[0] != "constant":
            self.warn(f"{what} combines several images while an image gives the opacity; parasat reads the "
                      f"opacity of one image only, so the surface renders opaque")
            opacity = OPAQUE
        color = (1.0, 1.0, 1.0, 1.0) if node is not None else tuple(sock.default_value)
        info = SurfaceInfo(shading=shading, base_color=color, image_node=node, emission_strength=strength,
                           read_sockets=self.read, color_ops=ops, combination=combination)
        if node is not None:
            info.uv_map, info.uv_transform = image_uv_map(node, self.name, self.warnings, self.read)
        kind, value = opacity
        if kind == "constant":
            info.alpha = float(value)
        elif kind == "map":
            map_node, ops = value
            uv_map, transform = image_uv_map(map_node, self.name, self.warnings, self.read)
            info.alpha_map = (map_node, ops, uv_map, transform)
            if node is None:
                info.uv_map = uv_map
        elif node is not None and value == node:
            info.alpha_node = node
        else:
            self.warn(f"the opacity comes from the Alpha of Image Texture node {value.name!r}, which is not the "
                      f"node giving the colour; parasat reads the alpha of the colour's own image only, so the "
                      f"surface renders opaque")
        return info

    def image_chain(self, sock, what):
        """``(host Image Texture node or None, its ops, combination or None)`` feeding the colour *sock*:
        one image through per-texel nodes (:func:`color_source`), else a node combining several
        (:func:`combination_source`), else the reasons in the warnings."""
        scratch = []
        node, ops = color_source(sock, self.name, scratch, what, self.read)
        if node is None and sock.is_linked:
            combination = combination_source(sock, self.name, self.warnings, what, self.read)
            if combination is not None:
                layers, tree = combination
                return layers[0][0], layers[0][1], combination
        self.warnings.extend(scratch)
        return node, ops, None

    def strength(self, sock) -> float:
        """The emission strength of *sock* (1 without one); a linked strength is reported and its value used."""
        if sock is None:
            return 1.0
        self.read.add(sock.as_pointer())
        if sock.is_linked:
            self.warn(f"the emission strength is driven by a node link, which parasat does not evaluate; using "
                      f"its value {sock.default_value:g}")
        return float(sock.default_value)


def _principled_opacity(shader, opacity, reader):
    """*opacity* combined with the Principled BSDF's Alpha: a constant multiplies a constant
    opacity; an Image Texture's Alpha is the opacity of an otherwise opaque surface."""
    alpha_sock = socket_named(shader, "Alpha")
    if alpha_sock is None:
        return opacity
    reader.read.add(alpha_sock.as_pointer())
    src, out = upstream(alpha_sock)
    if src is None:
        return ("constant", opacity[1] * float(alpha_sock.default_value)) if opacity[0] == "constant" else opacity
    if src.type == "TEX_IMAGE" and out.name == "Alpha" and opacity == OPAQUE:
        return "alpha", src
    if opacity == OPAQUE:
        found = float_source(alpha_sock, reader.name, [], "the Principled BSDF's Alpha", reader.read)
        if found[0] is not None:
            return "map", found
    reader.warn(f"the Principled BSDF's Alpha comes from a {src.bl_label!r} node ({src.name!r}, output "
                f"{out.name!r}), which parasat does not evaluate; rendering the surface opaque")
    return opacity


def _principled_surface(shader, opacity, reader) -> SurfaceInfo:
    """EMISSION for a Principled BSDF with a black unlinked base colour that emits, else PRINCIPLED."""
    base = socket_named(shader, "Base Color")
    emission = socket_named(shader, "Emission Color", "Emission")
    strength_sock = socket_named(shader, "Emission Strength")
    strength = float(strength_sock.default_value) if strength_sock is not None else 1.0
    base_black = not base.is_linked and max(tuple(base.default_value)[:3]) <= 0.0
    emits = (emission is not None and strength > 0.0
             and (emission.is_linked or max(tuple(emission.default_value)[:3]) > 0.0))
    opacity = _principled_opacity(shader, opacity, reader)
    if emits and base_black:
        if not emission.is_linked:
            reader.read.add(base.as_pointer())
        return reader.colour(emission, "EMISSION", reader.strength(strength_sock), "the Emission Color", opacity)
    if strength_sock is not None:
        reader.read.add(strength_sock.as_pointer())
    if emission is not None and not emission.is_linked:
        reader.read.add(emission.as_pointer())
    info = reader.colour(base, "PRINCIPLED", 1.0, "the Base Color", opacity)
    info.normal_map = normal_map_source(shader, reader.name, reader.warnings, reader.read)
    info.bump = bump_source(shader, reader.name, reader.warnings, reader.read)
    info.parameter_sources = parameter_sources(shader, reader.name, reader.warnings, reader.read,
                                               combinations=info.parameter_combinations)
    handled = {name for sock, key in PARAMETER_SOCKETS if key in info.parameter_sources
               for name in (sock, *OLD_SOCKET_NAMES.get(sock, ()))}
    info.principled = principled_params_of(shader, reader.name, reader.warnings, reader.read, from_images=handled)
    return info


def _shader_surface(shader, opacity, reader, fallback) -> SurfaceInfo:
    """The SurfaceInfo of the surface shader node (Emission, Principled, Diffuse; others reported)."""
    if shader.type == "EMISSION":
        strength = reader.strength(socket_named(shader, "Strength"))
        return reader.colour(shader.inputs["Color"], "EMISSION", strength, "the Emission colour", opacity)
    if shader.type == "BSDF_PRINCIPLED":
        return _principled_surface(shader, opacity, reader)
    if shader.type == "BSDF_DIFFUSE":
        info = reader.colour(shader.inputs["Color"], "DIFFUSE", 1.0, "the Diffuse colour", opacity)
        info.normal_map = normal_map_source(shader, reader.name, reader.warnings, reader.read)
        info.bump = bump_source(shader, reader.name, reader.warnings, reader.read)
        return info
    reader.warn(f"surface shader {shader.bl_label!r} ({shader.name!r}) is not supported (Emission, Principled "
                f"BSDF, Diffuse BSDF, and a Mix Shader of one of them with a Transparent BSDF are); shading it "
                f"diffuse with its viewport colour")
    fallback.read_sockets = reader.read
    fallback.reported_nodes = {shader.as_pointer()}
    return fallback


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

    Parameters
    ----------
    material : bpy.types.Material or None
        None (an empty slot) gives the default diffuse grey.
    warnings : list of str
        Extended with what parasat does not evaluate.

    Returns
    -------
    SurfaceInfo
        Without a node tree, an active Material Output or a surface shader: DIFFUSE with
        the material's viewport colour (``diffuse_color``).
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
    shader, _ = upstream(out_node.inputs["Surface"])
    if shader is None:
        warnings.append(f"material {name!r}: nothing is connected to the Material Output's Surface; "
                        f"using its viewport colour")
        return fallback
    if shader.type == "BSDF_TRANSPARENT":
        read.update(s.as_pointer() for s in shader.inputs)
        return _fully_transparent(read)
    shader, opacity = _opacity_of(shader, name, warnings, read)
    if shader is None:
        return _fully_transparent(read)
    return _shader_surface(shader, opacity, _SurfaceReader(name, warnings, read), fallback)


#: Inputs whose links never change what parasat renders (they are not sockets a shader reads).
_IGNORED_INPUTS = {"Weight"}

#: Nodes whose read inputs :func:`unread_inputs` follows further upstream (other nodes were
#: already reported where they are used).
_READ_NODES = {"OUTPUT_MATERIAL", "MIX_SHADER", "BSDF_TRANSPARENT", "EMISSION", "BSDF_PRINCIPLED", "BSDF_DIFFUSE",
               "TEX_IMAGE", "UVMAP", "TEX_COORD", "MIX", "MIX_RGB", "INVERT", "GAMMA", "BRIGHTCONTRAST", "HUE_SAT",
               "MAPPING", "VERTEX_COLOR", "ATTRIBUTE", "RGBTOBW", "VALTORGB", "SEPARATE_COLOR", "SEPRGB", "NORMAL_MAP",
               "MATH", "MAP_RANGE", "CLAMP", "CURVE_RGB", "COMBINE_COLOR", "COMBRGB", "BUMP",
               "CURVE_FLOAT", "VECT_MATH"}


def unread_inputs(material, read_sockets, warnings, reported_nodes=()) -> None:
    """Report every linked input upstream of the Material Output that parasat does not read.

    Walks the node tree from the active Material Output (Surface, Volume, Displacement
    and any further input) and, for each linked input socket that is not in
    *read_sockets*, appends a warning naming the node and input and the node feeding it
    (a Normal Map into the Principled Normal, a Noise Texture into Roughness, a Volume
    shader ...).

    Parameters
    ----------
    material : bpy.types.Material or None
    read_sockets : set of int
        ``as_pointer()`` values of the sockets :func:`surface_of` read.
    warnings : list of str
        Extended with one warning per unread linked input.
    reported_nodes : collection of int
        ``as_pointer()`` of nodes reported already: not walked.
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
            src, out = upstream(sock)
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


def image_with_nodes(image, info):
    """*image* with the node graph's UV transform and colour ops of *info*.

    Parameters
    ----------
    image : parasat.scene.ImageTexture or None
        Changed in place (its UDIM tiles too).
    info : SurfaceInfo

    Returns
    -------
    parasat.scene.ImageTexture or None
        *image*.
    """
    if image is None:
        return None
    image.uv_transform = info.uv_transform
    image.color_ops = tuple(info.color_ops)
    for tile in (image.udim_tiles or {}).values():
        tile.color_ops = tuple(info.color_ops)
    return image


def with_combination(image, combination, mat_name, warnings):
    """*image* (the host, layer 0) with the other layers of *combination* attached.

    Parameters
    ----------
    image : parasat.scene.ImageTexture or None
        Changed in place.
    combination : tuple or None
        :attr:`SurfaceInfo.combination`.
    mat_name : str
    warnings : list of str
        Extended with the layers' image warnings, and when a layer cannot be combined (no
        image, UDIM tiles: the host image is then used alone).

    Returns
    -------
    parasat.scene.ImageTexture or None
    """
    if image is None or combination is None:
        return image
    layers, tree = combination
    images, uses = [], []
    for node, ops, _uv_map, transform in layers[1:]:
        layer, use, image_warnings = texture_from_image_node(node, mat_name)
        warnings.extend(image_warnings)
        if layer is None or layer.udim_tiles or image.udim_tiles:
            warnings.append(f"material {mat_name!r}: the colour combines image node {node.name!r}, which "
                            f"{'has no image' if layer is None else 'is part of a UDIM set'}; parasat combines plain "
                            f"images only, so image node {layers[0][0].name!r} is used alone")
            return image
        layer.uv_transform, layer.color_ops = transform, tuple(ops)
        images.append(layer)
        uses.append(use if use in ("ASSOCIATED", "STRAIGHT") else "ASSOCIATED")
    image.combination = Combination(tuple(images), tuple(uses), tree)
    return image


def _image_with_ops(node, mat_name, transform, ops, warnings):
    """The core ImageTexture of a parameter or normal-map image node, with its UV transform and ops."""
    image, _use, image_warnings = texture_from_image_node(node, mat_name)
    warnings.extend(image_warnings)
    image.uv_transform = transform
    image.color_ops = ops
    return image


def parameter_images(info, mat_name, has_image, uv_names, warnings) -> dict:
    """Core parameter images of *info*'s sources (:func:`parameter_sources`).

    Parameters
    ----------
    info : SurfaceInfo
    mat_name : str
    has_image : bool
        The colour has an image (then its UV map is the slot's).
    uv_names : list
        Per slot so far, the UV map read (:func:`addon.extract.mesh.mesh_from_object`); the
        last entry is this slot's and is set to the maps' UV map when the colour needs none.
    warnings : list of str
        Extended when a map reads another UV map than the slot's (it is left out: the
        triangles carry one UV map per slot).

    Returns
    -------
    dict
        Core parameter name -> parasat.scene.ImageTexture.
    """
    maps = {}
    for name, (node, ops, uv_map, transform) in sorted(info.parameter_sources.items()):
        if not has_image and uv_names[-1] == "":
            uv_names[-1] = uv_map
        if uv_map != uv_names[-1]:
            warnings.append(f"material {mat_name!r}: the {name} image {node.name!r} reads UV map {uv_map!r}, the "
                            f"colour {uv_names[-1]!r}; parasat reads one UV map per material, so the {name} keeps "
                            f"its socket value")
            continue
        maps[name] = with_combination(_image_with_ops(node, mat_name, transform, ops, warnings),
                                      info.parameter_combinations.get(name), mat_name, warnings)
    return maps


def normal_map_image(info, mat_name, has_uvs, uv_names, tangent_uvs, warnings):
    """The core normal-map image of *info* and its strength.

    Parameters
    ----------
    info : SurfaceInfo
    mat_name : str
    has_uvs : bool
        The slot reads a UV map already (colour or parameter images).
    uv_names : list
        As for :func:`parameter_images`; the last entry is set when the slot had none.
    tangent_uvs : list
        Extended with the normal map's UV map (its tangents' frame).
    warnings : list of str
        Extended when the image or its tangents use another UV map than the slot's (the
        normal map is then left out).

    Returns
    -------
    (parasat.scene.ImageTexture or None, float)
        The image (None without a usable normal map) and the Normal Map node's strength (1 without).
    """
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
    image = _image_with_ops(node, mat_name, transform, ops, warnings)
    tangent_uvs.append(uv_map)
    return image, strength


def bump_map_image(info, mat_name, has_uvs, uv_names, warnings):
    """The core bump height image of *info*, its strength and signed distance.

    Parameters
    ----------
    info : SurfaceInfo
    mat_name : str
    has_uvs : bool
        The slot reads a UV map already (colour, parameter or normal-map images).
    uv_names : list
        As for :func:`parameter_images`; the last entry is set when the slot had none.
    warnings : list of str
        Extended when the image reads another UV map than the slot's (the bump is then
        left out).

    Returns
    -------
    (parasat.scene.ImageTexture or None, float, float)
        The image (None without a usable Bump node), the strength and the signed distance.
    """
    if info.bump is None:
        return None, 1.0, 1.0
    node, ops, uv_map, transform, strength, distance = info.bump
    if not has_uvs and uv_names[-1] == "":
        uv_names[-1] = uv_map
    if uv_map != uv_names[-1]:
        warnings.append(f"material {mat_name!r}: the bump height image {node.name!r} reads UV map {uv_map!r}, the "
                        f"material {uv_names[-1]!r}; parasat reads one UV map per material, so the bump is left out")
        return None, 1.0, 1.0
    return _image_with_ops(node, mat_name, transform, ops, warnings), strength, distance


def slot_texture(info, mat_name, warnings, no_image_use):
    """The colour image of a material slot and the material's ``texture_alpha`` use.

    Parameters
    ----------
    info : SurfaceInfo
    mat_name : str
    warnings : list of str
        Extended with the image's warnings.
    no_image_use : str
        The ``texture_alpha`` use when no Image Texture node gives the colour.

    Returns
    -------
    (parasat.scene.ImageTexture or None, str)
        The image with its UV transform and colour ops (:func:`image_with_nodes`), None
        when no node gives one or the node has no image.
    """
    if info.alpha_map is not None:
        return _with_opacity_map(info, mat_name, warnings, no_image_use)
    if info.image_node is None:
        return None, no_image_use
    image, use, image_warnings = texture_from_image_node(info.image_node, mat_name,
                                                         alpha_as_opacity=info.alpha_node is not None)
    warnings.extend(image_warnings)
    return with_combination(image_with_nodes(image, info), info.combination, mat_name, warnings), use


def _texel_rgba(image, use):
    """The texels (h, w, 4) of a core ImageTexture as its Color output gives them (associated
    where *use* is ASSOCIATED), alpha its own (1 without)."""
    t = image.texture
    px = t.pixels.reshape(t.height, t.width, t.channels) * t.integer_scale
    out = np.ones((t.height, t.width, 4))
    out[..., :3] = px[..., :1] if t.channels <= 2 else px[..., :3]
    if t.channels in (2, 4):
        out[..., 3] = px[..., -1]
        if use == "ASSOCIATED" and image.alpha_mode == "STRAIGHT":
            out[..., :3] *= out[..., 3:]
    return out


def _opacity_map_mismatch(colour, opacity, info):
    """Why an opacity map cannot be merged with the colour image (None: it can)."""
    if colour.udim_tiles or opacity.udim_tiles:
        return "one of them is a UDIM image"
    if (colour.texture.width, colour.texture.height) != (opacity.texture.width, opacity.texture.height):
        return "their sizes differ"
    same_map = (info.uv_transform is None and info.alpha_map[3] is None) or (
        info.uv_transform is not None and info.alpha_map[3] is not None
        and np.allclose(info.uv_transform, info.alpha_map[3]))
    if not same_map or info.uv_map != info.alpha_map[2]:
        return "they read different UV maps or Mappings"
    if (colour.texture.wrap, colour.interpolation) != (opacity.texture.wrap, opacity.interpolation):
        return "their extensions or interpolations differ"
    return None


def _with_opacity_map(info, mat_name, warnings, no_image_use):
    """``(ImageTexture, "TRANSPARENCY")``: the colour (image or constant) with the opacity map's
    f(texel) as its alpha, texel by texel, so colour and opacity filter premultiplied as Cycles'
    pixel average of colour x opacity; ``(colour image, its use)`` with a warning when the two
    images cannot be merged (the surface then renders opaque)."""
    map_node, ops, _uv_map, transform = info.alpha_map
    opacity, opacity_use, image_warnings = texture_from_image_node(map_node, mat_name)
    warnings.extend(image_warnings)
    colour, use = None, no_image_use
    if info.image_node is not None:
        colour, use, image_warnings = texture_from_image_node(info.image_node, mat_name)
        warnings.extend(image_warnings)
        colour = image_with_nodes(colour, info)
    if opacity is None:
        return colour, use
    base = colour if colour is not None else opacity
    problem = None if colour is None else _opacity_map_mismatch(colour, opacity, info)
    if problem is not None:
        warnings.append(f"material {mat_name!r}: the opacity comes from image node {map_node.name!r}, which parasat "
                        f"merges with the colour image texel by texel, but {problem}; the surface renders opaque")
        return colour, use
    t = opacity.texture
    alpha = np.clip(apply_color_ops(ops, _texel_rgba(opacity, opacity_use)[..., :3].reshape(-1, 3))[:, 0], 0.0, 1.0)
    rgb = (_texel_rgba(colour, use)[..., :3] if colour is not None
           else np.broadcast_to(np.asarray(info.base_color[:3], dtype=np.float64), (t.height, t.width, 3)))
    texels = np.concatenate([rgb, alpha.reshape(t.height, t.width, 1)], axis=2)
    if base.srgb_encoded is not None:
        warnings.append(f"material {mat_name!r}: with its opacity from image node {map_node.name!r}, the colour "
                        f"image is interpolated in linear values, not in its sRGB bytes as Cycles does")
    merged = ImageTexture(texture=Texture(texels, wrap=base.texture.wrap, name=base.texture.name),
                          interpolation=base.interpolation, colorspace=base.colorspace, source=base.source,
                          uv_transform=colour.uv_transform if colour is not None else transform,
                          color_ops=colour.color_ops if colour is not None else ())
    return merged, "TRANSPARENCY"


def core_material(info, mat_name, image, use, **extra) -> Material:
    """The core :class:`parasat.scene.Material` of *info*.

    Parameters
    ----------
    info : SurfaceInfo
    mat_name : str
    image : parasat.scene.ImageTexture or None
        The colour image (:func:`slot_texture`).
    use : str
        Its ``texture_alpha`` use.
    **extra
        Further Material keywords (colour attribute, parameter images, normal map).

    Returns
    -------
    parasat.scene.Material
        Alpha clamped to [0, 1]; the PRINCIPLED parameters of *info* when it has them.
    """
    keywords = {"emission_strength": info.emission_strength, **(info.principled or {}), **extra}
    return Material(name=mat_name, base_color=np.array(info.base_color, dtype=np.float64), image=image,
                    shading=info.shading, alpha=float(np.clip(info.alpha, 0.0, 1.0)), texture_alpha=use, **keywords)


@dataclass
class SlotMaterials:
    """The core materials of one object's material slots and what they need from its mesh."""

    #: One core material per slot.
    materials: List[Material] = field(default_factory=list)
    #: Per slot, the UV map its images read (None: the active-render map; "": no UVs needed).
    uv_names: list = field(default_factory=list)
    #: The colour attributes the slots read (one per slot coloured by one; "" the render one).
    color_names: List[str] = field(default_factory=list)
    #: The UV maps whose tangents the slots' normal maps need.
    tangent_uvs: list = field(default_factory=list)
    #: How many slots are coloured by an image or a colour attribute (a slot with both counts twice).
    textured: int = 0


def _add_slot(k, mat, out: SlotMaterials, warnings) -> None:
    """Append slot *k*'s core material (colour, parameter and normal-map images) to *out*."""
    info = surface_of(mat, warnings)
    unread_inputs(mat, info.read_sockets, warnings, info.reported_nodes)
    mat_name = mat.name if mat is not None else f"(empty slot {k})"
    image, use = slot_texture(info, mat_name, warnings, no_image_use="STRAIGHT")
    out.uv_names.append(info.uv_map if image is not None else "")
    out.textured += int(image is not None)
    if info.color_attribute is not None:
        out.textured += 1  # coloured by the mesh's corner colours
        out.color_names.append(info.color_attribute)
    maps = parameter_images(info, mat_name, image is not None, out.uv_names, warnings)
    normal_image, strength = normal_map_image(info, mat_name, image is not None or bool(maps), out.uv_names,
                                              out.tangent_uvs, warnings)
    bump, bump_strength, bump_distance = bump_map_image(info, mat_name, image is not None or bool(maps)
                                                        or normal_image is not None, out.uv_names, warnings)
    out.materials.append(core_material(info, mat_name, image, use, color_attribute=info.color_attribute is not None,
                                       parameter_images=maps, normal_map=normal_image, normal_strength=strength,
                                       bump_map=bump, bump_strength=bump_strength, bump_distance=bump_distance))


def slot_materials(materials, warnings) -> SlotMaterials:
    """The core materials of the rendered object's material slots.

    Parameters
    ----------
    materials : list of bpy.types.Material or None
        One per slot (None: an empty slot); ``[None]`` for an object without slots.
    warnings : list of str
        Extended with what parasat does not evaluate in them.

    Returns
    -------
    SlotMaterials
    """
    out = SlotMaterials()
    for k, mat in enumerate(materials):
        _add_slot(k, mat, out, warnings)
    return out
