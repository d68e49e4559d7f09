"""Image Texture nodes -> core :class:`parasat.scene.ImageTexture`: texels as Cycles reads them.

Texels are in linear light, row 0 the image's bottom row (texture row 0 is v = 0), one
texture per UDIM tile for tiled images. What Cycles stores and looks up depends on the
image's bit depth, colour space and alpha mode, and on whether the node's Alpha output is
used (:func:`texels_as_cycles`).
"""
from __future__ import annotations

import os
from dataclasses import dataclass

import bpy
import numpy as np
import parasat
from parasat.imageio import srgb_to_linear
from parasat.scene import ImageTexture
from parasat.texture import Texture

from .common import ExtractionError

#: Image Texture node interpolations the core models exactly; others are approximated.
_INTERPOLATION_MAP = {"Closest": "Closest", "Linear": "Linear", "Cubic": "Linear", "Smart": "Linear"}

#: Colour spaces whose values are linear already (Blender 3.4 calls Linear Rec.709 "Linear").
_LINEAR_SPACES = {"Linear", "Linear Rec.709", "Non-Color", "Raw", "Linear CIE-XYZ E", "Linear Rec.2020",
                  "Linear FilmLight E-Gamut", "ACEScg", "scene_linear"}

#: Colour spaces Cycles treats as data: no alpha association, no colour conversion.
_DATA_SPACES = {"Non-Color", "Raw", "Generic Data"}


def tile_path(path, number):
    """*path* with Blender's UDIM tokens replaced for tile *number*.

    Parameters
    ----------
    path : str
        A file path holding ``<UDIM>`` (four digits, 1001 ...) or ``<UVTILE>`` (``u1_v1`` ...).
    number : int
        The UDIM tile number (1001 is u = 0..1, v = 0..1; 1002 the next one in u).

    Returns
    -------
    str
    """
    u, v = (number - 1001) % 10, (number - 1001) // 10
    return path.replace("<UDIM>", f"{number:04d}").replace("<UVTILE>", f"u{u + 1}_v{v + 1}")


def _read_pixels(image, label, material_name):
    """``image.pixels`` as float32 (H, W, C), row 0 bottom; None when the image has no data."""
    width, height = image.size[:]  # reading the size loads the image
    if width == 0 or height == 0 or not image.has_data:
        return None
    n = width * height
    flat = np.empty(len(image.pixels), dtype=np.float32)
    if flat.size == 0 or flat.size % n:
        raise ExtractionError(f"{label} (material {material_name!r}) has no readable pixels")
    image.pixels.foreach_get(flat)
    return flat.reshape(height, width, flat.size // n)


def _split_channels(raw, alpha_mode):
    """``(rgb (H, W, 3), alpha (H, W, 1) or None)`` of Blender's pixels.

    Grey images repeat their one channel; grey + alpha their first. The alpha is None when
    there is none, the alpha mode is None (ignored), or it is 1 everywhere.
    """
    channels = raw.shape[2]
    if channels == 1:
        rgb, alpha = np.repeat(raw, 3, axis=2), None
    elif channels == 2:
        rgb, alpha = np.repeat(raw[:, :, :1], 3, axis=2), raw[:, :, 1:2]
    else:
        rgb, alpha = raw[:, :, :3], (raw[:, :, 3:4] if channels >= 4 else None)
    if alpha is not None and (alpha_mode == "NONE" or float(alpha.min()) >= 1.0):
        alpha = None  # alpha ignored, or opaque everywhere: nothing to associate
    return rgb, alpha


@dataclass(frozen=True)
class _Storage:
    """How Cycles stores and looks up one image: alpha handling, decoding, and the alpha use."""

    associate: bool  # colour stored multiplied by alpha
    srgb: bool  # 8-bit values decoded from sRGB after the lookup
    use: str  # the material's texture_alpha: TRANSPARENCY, ASSOCIATED or STRAIGHT
    keep_encoded: bool  # the encoded bytes go along for interpolation before decoding


def _storage_of(image, alpha, alpha_as_opacity, linear_interpolation, label, warnings) -> _Storage:
    space = image.colorspace_settings.name
    data = space in _DATA_SPACES
    associate = alpha is not None and not data and image.alpha_mode != "CHANNEL_PACKED"
    srgb = not image.is_float and not data and space not in _LINEAR_SPACES
    if srgb and space != "sRGB":
        warnings.append(f"{label}: colour space {space!r} is not supported for 8-bit images; decoding it as sRGB")
    use = "TRANSPARENCY" if (alpha_as_opacity and alpha is not None) else ("ASSOCIATED" if associate
                                                                           else "STRAIGHT")
    return _Storage(associate=associate, srgb=srgb, use=use, keep_encoded=srgb and linear_interpolation)


def _float_texels(rgb, alpha, storage, out):
    """Texels of a float image (Blender's float buffers are associated already, Channel Packed ones are not)."""
    colour = rgb.astype(np.float64)
    if storage.use != "TRANSPARENCY":
        out["pixels"] = colour
        return out
    a = alpha.astype(np.float64)
    if storage.associate:  # Cycles: colour / alpha (not for alpha 0), x alpha by the Mix: alpha 0 shows nothing
        colour = np.where(a > 0.0, colour, 0.0)
    out["pixels"] = np.concatenate([colour, a], axis=2)
    out["alpha_mode"] = "PREMULTIPLIED" if storage.associate else "STRAIGHT"
    return out


def _byte_texels(rgb, alpha, storage, out):
    """Texels of an 8-bit image from the bytes Cycles stores (associated by ``c * a // 255``)."""
    e = np.rint(rgb.astype(np.float64) * 255.0).astype(np.int64)
    if alpha is not None:
        ea = np.rint(alpha.astype(np.float64) * 255.0).astype(np.int64)
        if storage.associate:
            e = (e * ea) // 255
    decode = srgb_to_linear if storage.srgb else (lambda v: np.asarray(v, dtype=np.float64))
    if storage.use == "TRANSPARENCY":
        a = ea / 255.0
        v = e / 255.0
        if storage.associate:  # per texel: unassociate (Cycles skips alpha 0 and 1), decode, x alpha
            partial = (a > 0.0) & (a < 1.0)
            v = np.where(partial, v / np.where(partial, a, 1.0), v)
        out["pixels"] = np.concatenate([decode(v) * a, a], axis=2)
        out["alpha_mode"] = "PREMULTIPLIED"
        stored = np.concatenate([e, ea], axis=2)
        out["srgb_encoded_alpha_mode"] = "PREMULTIPLIED" if storage.associate else "STRAIGHT"
    else:
        out["pixels"] = decode(e / 255.0)
        stored = e
    if storage.keep_encoded:
        out["srgb_encoded"] = stored.astype(np.uint8)
    return out


def texels_as_cycles(raw, image, alpha_as_opacity, linear_interpolation, label, warnings):
    """Texels of one image as Cycles looks them up.

    Cycles stores 8-bit images with their alpha associated, by its integer rule
    ``c * a // 255`` on the encoded bytes, unless the colour space is data or the alpha
    mode is Channel Packed (None drops the alpha); float images come premultiplied from
    Blender. A lookup interpolates the stored values, divides by alpha when the node's
    Alpha output is used, then decodes sRGB. Colour-only wiring therefore shows the
    associated colour (``ASSOCIATED``); Alpha used as opacity gives straight colour x
    alpha (``TRANSPARENCY``, filtered premultiplied).

    Parameters
    ----------
    raw : numpy.ndarray
        float32 (H, W, C) as ``Image.pixels`` holds it (8-bit images encoded, 0..1), row 0 bottom.
    image : bpy.types.Image
        For its colour space, alpha mode and bit depth.
    alpha_as_opacity : bool
        The node's Alpha output is the surface's opacity.
    linear_interpolation : bool
        The texture is interpolated (then 8-bit sRGB images keep their encoded bytes).
    label : str
        Names the image in warnings.
    warnings : list of str
        Extended when an 8-bit colour space is decoded as sRGB.

    Returns
    -------
    (dict, str)
        Texture keywords (``pixels`` float64 linear (H, W, 3 or 4), ``alpha_mode``,
        ``srgb_encoded`` uint8 or None, ``srgb_encoded_alpha_mode``) and the material's
        ``texture_alpha`` use.
    """
    rgb, alpha = _split_channels(raw, image.alpha_mode)
    storage = _storage_of(image, alpha, alpha_as_opacity, linear_interpolation, label, warnings)
    out = {"alpha_mode": "STRAIGHT", "srgb_encoded": None, "srgb_encoded_alpha_mode": "STRAIGHT"}
    texels = _float_texels if image.is_float else _byte_texels
    return texels(rgb, alpha, storage, out), storage.use


@dataclass
class _TextureMaker:
    """Builds core ImageTextures from one node's pixel arrays (one call per image or UDIM tile)."""

    image: object  # bpy.types.Image
    alpha_as_opacity: bool
    interpolation: str  # the core's: Closest or Linear
    wrap: str  # the core's wrap mode
    label: str
    warnings: list

    def texture(self, raw, name, source):
        """``(ImageTexture, texture_alpha use)`` of pixels *raw* (see :func:`texels_as_cycles`)."""
        kwargs, use = texels_as_cycles(raw, self.image, self.alpha_as_opacity, self.interpolation == "Linear",
                                       self.label, self.warnings)
        pixels = kwargs.pop("pixels")
        enc = kwargs.pop("srgb_encoded")
        return ImageTexture(texture=Texture(pixels, wrap=self.wrap, name=name), interpolation=self.interpolation,
                            colorspace=self.image.colorspace_settings.name, source=source,
                            srgb_encoded=None if enc is None else Texture(enc, wrap=self.wrap, name=name),
                            **kwargs), use


def _texture_maker(node, image, material_name, alpha_as_opacity, warnings) -> _TextureMaker:
    """Check the node's settings (reporting approximations) and return the texture maker."""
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
    if wrap not in parasat.WRAP_MODES:
        raise ExtractionError(f"{label}: extension {node.extension!r} is not supported")
    return _TextureMaker(image=image, alpha_as_opacity=alpha_as_opacity, interpolation=interpolation, wrap=wrap,
                         label=label, warnings=warnings)


def texture_from_image_node(node, material_name, alpha_as_opacity=False):
    """Core :class:`parasat.scene.ImageTexture` from a Blender Image Texture node.

    Texels are what Cycles looks up, in linear light: 8-bit sRGB images decoded,
    Non-Color/linear data left alone, float images as Blender holds them; the alpha
    rules of :func:`texels_as_cycles`. For 8-bit sRGB images with Linear (or Cubic,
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
    warnings = []
    image = node.image
    if image is None:
        warnings.append(f"material {material_name!r}: the Image Texture node {node.name!r} has no image; "
                        f"rendering the base colour")
        return None, "STRAIGHT", warnings
    maker = _texture_maker(node, image, material_name, alpha_as_opacity, warnings)
    if image.source == "TILED":
        return _udim_texture(image, material_name, maker) + (warnings,)
    return _still_texture(image, material_name, maker) + (warnings,)


def _still_texture(image, material_name, maker):
    """(ImageTexture, use) of a still image: a file (which must exist), packed or generated."""
    label = maker.label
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
    return maker.texture(raw, image.name, source)


def _udim_pattern(image, label, material_name):
    """The absolute tile file pattern of a UDIM image (with its ``<UDIM>`` or ``<UVTILE>`` token)."""
    if image.packed_file is not None or len(getattr(image, "packed_files", [])) > 0:
        raise ExtractionError(f"{label} (material {material_name!r}) is a packed UDIM image; parasat reads UDIM "
                              f"tiles from their files: unpack it (File > External Data > Unpack Resources)")
    pattern = bpy.path.abspath(image.filepath, library=image.library)
    if not pattern or ("<UDIM>" not in pattern and "<UVTILE>" not in pattern):
        raise ExtractionError(f"{label} (material {material_name!r}) is a UDIM image without tile files "
                              f"(file path {image.filepath!r} has no <UDIM> token); save its tiles "
                              f"(Image > Save) first")
    return pattern


def _udim_tile(image, number, path, material_name, maker):
    """(ImageTexture, use) of one UDIM tile, loaded from *path* into a temporary image (removed after)."""
    label = maker.label
    if not os.path.isfile(path):
        raise ExtractionError(f"{label} (material {material_name!r}): UDIM tile {number} file {path!r} is missing")
    tmp = bpy.data.images.load(path, check_existing=False)
    try:
        tmp.colorspace_settings.name = image.colorspace_settings.name
        tmp.alpha_mode = image.alpha_mode
        raw = _read_pixels(tmp, f"{label} tile {number}", material_name)
        if raw is None:
            raise ExtractionError(f"{label} (material {material_name!r}): UDIM tile {number} could not "
                                  f"be loaded from {path!r}")
        if tmp.is_float != image.is_float:
            raise ExtractionError(f"{label} (material {material_name!r}): UDIM tile {number} is "
                                  f"{'float' if tmp.is_float else '8-bit'} unlike the image; parasat needs "
                                  f"all tiles of one kind")
        return maker.texture(raw, f"{image.name}.{number}", path)
    finally:
        bpy.data.images.remove(tmp)


def _udim_texture(image, material_name, maker):
    """(ImageTexture with ``udim_tiles``, use) of a tiled image, one texture per tile file."""
    label = maker.label
    pattern = _udim_pattern(image, label, material_name)
    tiles, use = {}, "STRAIGHT"
    for tile in image.tiles:
        tiles[int(tile.number)], use = _udim_tile(image, tile.number, tile_path(pattern, tile.number),
                                                  material_name, maker)
    if not tiles:
        raise ExtractionError(f"{label} (material {material_name!r}) is a UDIM image with no tiles")
    first = tiles[min(tiles)]
    top = ImageTexture(texture=first.texture, interpolation=first.interpolation, colorspace=first.colorspace,
                       source=pattern, alpha_mode=first.alpha_mode, srgb_encoded=first.srgb_encoded,
                       srgb_encoded_alpha_mode=first.srgb_encoded_alpha_mode, udim_tiles=tiles)
    return top, use
