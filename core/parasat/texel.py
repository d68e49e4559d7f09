"""Texel colour lookup: a material's image texture -> premultiplied surface colour and opacity.

This is the renderer's "texel colour" step, after the footprints are known. It applies
Blender's (Cycles') rules for what an Image Texture node outputs:

* **Alpha** (:attr:`parasat.scene.Material.texture_alpha`). Wherever alpha is involved
  the quantity that is filtered is *premultiplied* colour (colour x alpha), as Cycles
  stores associated images and the film accumulates premultiplied colour: a pixel is
  the area average of colour x alpha, and its opacity the area average of alpha, never
  avg(colour) x avg(alpha). ``TRANSPARENCY``: the texel alpha is opacity.
  ``ASSOCIATED``: the colour is colour x alpha, the surface is opaque. ``STRAIGHT``:
  the stored colour, alpha ignored.
* **Interpolation colour space.** An :class:`~parasat.scene.ImageTexture` with
  ``srgb_encoded`` texels (8-bit sRGB images) is bilinearly interpolated in the encoded
  values and decoded afterwards, as Cycles does ("Linear" interpolation of a magnified
  pixel: interpolate, unassociate alpha if the Alpha output is used, decode). Area
  filters of minified pixels average the *decoded* (linear) texels: Cycles has no area
  filter, its pixel is the average over the pixel of decode(bilinear(encoded)); for a
  footprint of many texels that average tends to the average of the decoded texels
  except for the convexity gap decode(lerp) - lerp(decode) between neighbouring texels,
  which only an encoded bilinear reconstruction would reproduce (measured in
  tests/addon/test_fidelity_cycles.py). Closest interpolation and float images filter
  linear values.
* **UDIM.** With ``udim_tiles`` a footprint inside one tile reads that tile
  (1001 + floor(u) + 10 floor(v)) at the tile-local UV, with the tile's own texture,
  tables and wrap mode, as Cycles' per-sample tile lookup does. A footprint whose
  bounding box crosses a tile border is split into :data:`UDIM_SPLIT` x
  :data:`UDIM_SPLIT` sub-parallelograms, each read in the tile under its own centre
  and averaged (Cycles splits the pixel's samples between the tiles the same way).
  UVs on no tile give transparent black.

Conventions: UVs as :mod:`parasat.texture`; values are linear light in [0, 1] units
(integer textures scaled by :attr:`parasat.texture.Texture.integer_scale`).
"""
from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, replace
from typing import Dict, List, Optional

import numpy as np

from . import combine
from . import filters as filt
from .imageio import linear_to_srgb, srgb_to_linear
from .nodes import apply_color_ops
from .plan import BOX_METHODS
from .texture import Texture


def srgb_decode(values) -> np.ndarray:
    """sRGB-encoded values -> linear light: :func:`parasat.imageio.srgb_to_linear`."""
    return srgb_to_linear(values)


def srgb_encode(values) -> np.ndarray:
    """Linear light -> sRGB-encoded values: :func:`parasat.imageio.linear_to_srgb` (clips to [0, 1])."""
    return linear_to_srgb(values)


def alpha_channel(texture: Texture):
    """Index of the alpha channel (1 for 2 channels, 3 for 4 or more), or None."""
    c = texture.channels
    return 1 if c == 2 else (3 if c >= 4 else None)


def with_color_ops(rgba, image, use: str) -> np.ndarray:
    """RGBA (n, 4) in the filter space of *use* with the image's per-texel nodes applied.

    The ops (:attr:`parasat.scene.ImageTexture.color_ops`, :mod:`parasat.nodes`) act on
    the colour the image's Color output gives: the straight colour where the texel alpha
    is the opacity (TRANSPARENCY: unpremultiplied, the ops, premultiplied again), the
    stored or associated colour otherwise. Alpha is unchanged. No ops: *rgba* itself.
    """
    ops = image.color_ops
    if not ops:
        return rgba
    out = np.array(rgba, dtype=np.float64)
    if use == "TRANSPARENCY":
        a = out[:, 3]
        seen = a > 0.0
        straight = np.where(seen[:, None], out[:, :3] / np.where(seen, a, 1.0)[:, None], 0.0)
        out[:, :3] = apply_color_ops(ops, straight) * a[:, None]
    else:
        out[:, :3] = apply_color_ops(ops, out[:, :3])
    return out


def _ops_key(image) -> str:
    """A cache-name suffix identifying the image's colour ops (textures may be shared)."""
    text = json.dumps([op.to_dict() for op in image.color_ops], sort_keys=True)
    return hashlib.sha1(text.encode("utf-8")).hexdigest()[:12]


def filter_texture(image, use: str) -> Texture:
    """The texture whose area average a pixel shows, for texture-alpha use *use*.

    With colour ops (:mod:`parasat.nodes`) it is the derived texture of ``f(texel)``
    (RGB, plus alpha where the image has it; cached on the image's texture, the cache
    name recording the ops), whose box average is exactly the pixel average of ``f``.
    """
    base = _filter_space_texture(image, use)
    if not image.color_ops:
        return base

    def build(t):
        rgba = with_color_ops(_rgba(t.pixels.reshape(-1, t.channels), t), image, use)
        keep = 4 if alpha_channel(t) is not None else 3
        return Texture(rgba[:, :keep].reshape(t.height, t.width, keep), wrap=t.wrap, name=f"{t.name} (nodes)")

    return base.table(f"nodes-{_ops_key(image)}", build)


def _filter_space_texture(image, use: str) -> Texture:
    """The texture whose area average a pixel shows, before the colour ops.

    TRANSPARENCY and ASSOCIATED filter premultiplied colour (and alpha); STRAIGHT
    filters the straight colour. When the stored ``alpha_mode`` differs, the converted
    texture is made once and cached on the texture (``tables_built`` records
    ``"premultiplied"`` or ``"straight"``); its own filter tables are built lazily.

    Parameters
    ----------
    image : parasat.scene.ImageTexture
    use : {"TRANSPARENCY", "ASSOCIATED", "STRAIGHT"}

    Returns
    -------
    Texture
    """
    tex = image.texture
    ai = alpha_channel(tex)
    if ai is None:
        return tex
    want = "STRAIGHT" if use == "STRAIGHT" else "PREMULTIPLIED"
    if image.alpha_mode == want:
        return tex

    def build(t):
        px = t.pixels * t.integer_scale
        a = px[:, :, ai:ai + 1]
        colour = px[:, :, :ai]
        if want == "PREMULTIPLIED":
            colour = colour * a
        else:
            colour = np.where(a > 0, colour / np.where(a > 0, a, 1.0), 0.0)
        out = np.concatenate([colour, px[:, :, ai:]], axis=2)
        return Texture(out, wrap=t.wrap, name=f"{t.name} ({want.lower()})")

    return tex.table(want.lower(), build)


def _rgba(values, texture: Texture) -> np.ndarray:
    """Filtered values (n, C) of *texture* -> RGBA (n, 4) in [0, 1] units (alpha 1 if none)."""
    v = np.asarray(values, dtype=np.float64) * texture.integer_scale
    n, c = v.shape
    out = np.ones((n, 4))
    if c <= 2:
        out[:, :3] = v[:, :1]
    else:
        out[:, :3] = v[:, :3]
    ai = alpha_channel(texture)
    if ai is not None:
        out[:, 3] = v[:, ai]
    return out


def filtered_rgba(values, texture: Texture, use: str) -> np.ndarray:
    """Filtered values (n, C) of a filter-space *texture* (:func:`filter_texture`) ->
    premultiplied RGBA (n, 4) in [0, 1] units, alpha the texture opacity when the
    material's ``texture_alpha`` *use* is TRANSPARENCY and 1 otherwise (as
    :func:`surface_rgba` returns them)."""
    rgba = _rgba(values, texture)
    if use != "TRANSPARENCY":
        rgba[:, 3] = 1.0
    return rgba


def _decode_scaled(rgba, has_alpha: bool, premultiplied: bool, use: str) -> np.ndarray:
    """Interpolated encoded RGBA (n, 4) in [0, 1] -> linear RGBA in the filter space of *use*.

    Cycles' order: unassociate (divide by an alpha other than 0 and 1) when the Alpha
    output is used, then decode sRGB; TRANSPARENCY then multiplies by alpha again.
    """
    rgb, a = rgba[:, :3], rgba[:, 3]
    partial = (a > 0.0) & (a < 1.0)
    if use == "TRANSPARENCY" or use == "STRAIGHT":
        if premultiplied:
            rgb = np.where(partial[:, None], rgb / np.where(partial, a, 1.0)[:, None], rgb)
        lin = srgb_decode(rgb)
        if use == "TRANSPARENCY" and has_alpha:
            lin = lin * a[:, None]
    else:  # ASSOCIATED: the associated encoded colour, decoded (no unassociation)
        if has_alpha and not premultiplied:
            rgb = rgb * a[:, None]
        lin = srgb_decode(rgb)
    out = np.empty_like(rgba)
    out[:, :3] = lin
    out[:, 3] = a
    return out


def _decode_encoded(values, image, use: str) -> np.ndarray:
    """Bilinear results of ``image.srgb_encoded`` -> RGBA in the filter space of *use*."""
    enc = image.srgb_encoded
    has_alpha = alpha_channel(enc) is not None
    return _decode_scaled(_rgba(values, enc), has_alpha,
                          has_alpha and image.srgb_encoded_alpha_mode == "PREMULTIPLIED", use)


def _encoded_pixel_average(image, use, uv, jacobian, points: int = 2) -> np.ndarray:
    """Box average over each pixel of Cycles' lookup of an 8-bit sRGB image (Linear).

    decode(bilinear(encoded)) is not linear, so its average over the pixel is not its
    value at the centre (the difference was 4e-3 for a texel over 2 x 2 pixels of a
    random texture): it is integrated with *points* x *points* Gauss-Legendre points of
    the footprint (2 for magnified pixels; more for footprints of a few texels).
    """
    nodes, weights = np.polynomial.legendre.leggauss(points)
    nodes, weights = nodes / 2.0, weights / 2.0
    acc = 0.0
    for sx, wx in zip(nodes, weights):
        for sy, wy in zip(nodes, weights):
            p = uv + jacobian[:, :, 0] * sx + jacobian[:, :, 1] * sy
            acc = acc + wx * wy * with_color_ops(_decode_encoded(filt.filter_footprints(
                image.srgb_encoded, p, jacobian, "bilinear"), image, use), image, use)
    return acc


#: Footprints of an 8-bit sRGB Linear image up to this many texels across (bounding box, per
#: side) are integrated by Gauss points of Cycles' lookup (:func:`_few_texel_average`); larger
#: ones box-filter the table of cell means (:func:`cell_mean_texture`), whose piecewise-constant
#: cells misstate footprints that cover a few cells in part (footprints of 2 to 4 texels on a random
#: 8-bit photo: mean error 1.4e-2 with the cell means, 2.7e-3 with Gauss points; 2 before).
FEW_TEXELS = 4.0


def _texel_extent(tex, jacobian) -> np.ndarray:
    """The larger side (n,) of each footprint's bounding box, in texels of *tex*."""
    return np.abs(jacobian * np.array([tex.width, tex.height], dtype=np.float64)[None, :, None]).sum(axis=2).max(axis=1)


#: Minified footprints of a float Linear image up to this many texels across are the mean of
#: the box averages of the footprint shifted by 2 x 2 Gauss points of one texel
#: (:func:`_shifted_box_average`); larger ones box-filter the cell means.
SHIFTED_TEXELS = 16.0


def reads_bilinear_average(image, rule: str, method: str) -> bool:
    """True when a minified footprint of *image* averages its bilinear interpolation (Cycles'
    Linear lookup) rather than its texels: a float image with Linear interpolation, the
    material's magnification *rule* ``"bilinear"``, and a box filter *method* (the other
    filters have their own reconstruction). 8-bit sRGB Linear images have their own path
    (:func:`cell_mean_texture`, :func:`_few_texel_average`)."""
    return (image.srgb_encoded is None and image.interpolation == "Linear" and rule == "bilinear"
            and method in BOX_METHODS)


def bilinear_offsets(tex) -> np.ndarray:
    """The four UV offsets (4, 2) whose box averages, averaged, give the average of *tex*'s
    bilinear interpolation: bilinear interpolation is the texels' box reconstruction blurred
    by a one-texel box, so its average over a region is the mean, over offsets s in
    [-1/2, 1/2]^2 texels, of the box average over the region moved by s, taken here at
    2 x 2 Gauss-Legendre offsets (exact to third order in the offset)."""
    g = 0.5 / np.sqrt(3.0)
    return np.array([[-g, -g], [-g, g], [g, -g], [g, g]]) / np.array([tex.width, tex.height], dtype=np.float64)


def _shifted_box_average(image, spec, uv, jacobian, corners) -> np.ndarray:
    """The pixel average (n, 4) of the bilinear interpolation of a float image over minified
    footprints: the mean of the box averages over the footprints moved by
    :func:`bilinear_offsets`."""
    tex = filter_texture(image, spec.use)
    shifts = bilinear_offsets(tex)
    n = uv.shape[0]
    if corners is not None:
        vals = filt.filter_quads(tex, (corners[None, :, :, :] - shifts[:, None, None, :]).reshape(4 * n, 4, 2))
    else:  # one call over the four shifted copies
        vals = filt.filter_footprints(tex, (uv[None, :, :] - shifts[:, None, :]).reshape(4 * n, 2),
                                      np.broadcast_to(jacobian, (4,) + jacobian.shape).reshape(4 * n, 2, 2),
                                      spec.method, **spec.options)
    return _rgba(vals, tex).reshape(4, n, 4).mean(axis=0)


def _few_texel_average(image, use, uv, jacobian) -> np.ndarray:
    """:func:`_encoded_pixel_average` with 2 Gauss points per texel across the footprint (at least 3)."""
    extent = _texel_extent(image.srgb_encoded, jacobian)
    points = np.clip(np.ceil(2.0 * extent), 3, 2 * FEW_TEXELS).astype(np.int64)
    out = np.empty((uv.shape[0], 4))
    for k in np.unique(points):
        idx = np.nonzero(points == k)[0]
        out[idx] = _encoded_pixel_average(image, use, uv[idx], jacobian[idx], int(k))
    return out


def _neighbour(values, axis, wrap):
    """values shifted so that entry i holds entry i + 1 along *axis*, by the wrap mode."""
    if wrap == "repeat":
        return np.roll(values, -1, axis=axis)
    n = values.shape[axis]
    idx = np.minimum(np.arange(n) + 1, n - 1)
    out = np.take(values, idx, axis=axis)
    if wrap == "clip":
        last = [slice(None)] * values.ndim
        last[axis] = n - 1
        out[tuple(last)] = 0.0
    return out


#: Gauss-Legendre points per side for the cell means (3 x 3: 1e-4 on random 8-bit texels).
CELL_QUADRATURE = 3


def cell_mean_texture(image, use: str) -> Texture:
    """Texture of the mean of Cycles' Linear lookup over each cell between texel centres.

    Cell (i, j) spans texel centres (i, j) to (i + 1, j + 1), i.e. texel coordinates
    [j + 1/2, j + 3/2) x [i + 1/2, i + 3/2); its value is the average of
    decode(bilinear(encoded)) over the cell (:data:`CELL_QUADRATURE` squared Gauss points), in the
    filter space of *use*. Box-filtering this texture, shifted by half a texel, gives
    the pixel average Cycles converges to for minified 8-bit sRGB images with Linear
    interpolation. Exact for REPEAT; with EXTEND/CLIP/MIRROR the half-texel strip at
    the image's lower/left border reads the first cell. Built once, cached on the
    encoded texture (``tables_built`` records ``"cell-mean-<use>"``).
    """
    enc = image.srgb_encoded
    has_alpha = alpha_channel(enc) is not None
    premultiplied = has_alpha and image.srgb_encoded_alpha_mode == "PREMULTIPLIED"

    def build(t):
        e = t.pixels * t.integer_scale
        h, w, c = e.shape
        rgba = np.ones((h, w, 4))
        rgba[:, :, :3] = e[:, :, :1] if c <= 2 else e[:, :, :3]
        if has_alpha:
            rgba[:, :, 3] = e[:, :, alpha_channel(t)]
        e10 = _neighbour(rgba, 1, t.wrap)
        e01 = _neighbour(rgba, 0, t.wrap)
        e11 = _neighbour(e10, 0, t.wrap)
        nodes, weights = np.polynomial.legendre.leggauss(CELL_QUADRATURE)
        nodes, weights = (nodes + 1.0) / 2.0, weights / 2.0
        acc = np.zeros((h * w, 4))
        for s, ws in zip(nodes, weights):
            for q, wq in zip(nodes, weights):
                v = (1 - s) * (1 - q) * rgba
                v += s * (1 - q) * e10
                v += (1 - s) * q * e01
                v += s * q * e11
                acc += ws * wq * with_color_ops(_decode_scaled(v.reshape(-1, 4), has_alpha, premultiplied, use),
                                                image, use)
        acc = acc.reshape(h, w, 4)
        return Texture(acc if has_alpha else acc[:, :, :3], wrap=t.wrap, name=f"{t.name} (cell means)")

    suffix = f"-nodes-{_ops_key(image)}" if image.color_ops else ""
    return enc.table(f"cell-mean-{use.lower()}{suffix}", build)


def linear_cell_mean_texture(image, use: str) -> Texture:
    """Texture of the mean of the bilinear interpolation of a float image over each cell
    between texel centres: the mean of the cell's four corner texels of
    :func:`filter_texture` (exact for a linear quantity), cell (i, j) spanning texel
    centres (i, j) to (i + 1, j + 1) as in :func:`cell_mean_texture`. Box-filtering it,
    shifted by half a texel, gives the pixel average of Cycles' Linear lookup of minified
    float images up to the cells a footprint covers in part. Cached on the filter texture
    (``tables_built`` records ``"linear-cell-mean"``)."""
    base = filter_texture(image, use)

    def build(t):
        px = np.asarray(t.pixels, dtype=np.float64)
        right = _neighbour(px, 1, t.wrap)
        mean = 0.25 * (px + right + _neighbour(px, 0, t.wrap) + _neighbour(right, 0, t.wrap))
        return Texture(mean, wrap=t.wrap, name=f"{t.name} (cell means)")

    return base.table("linear-cell-mean", build)


@dataclass(frozen=True)
class _LookupSpec:
    """The per-lookup constants of one :func:`surface_rgba` call.

    Attributes
    ----------
    use : str
        The material's ``texture_alpha`` (selects the filter space).
    method : str
        The filter for minified footprints.
    options : dict
        Options of *method*.
    magnification : {"filter", "bilinear"}
        How magnified footprints are read (see :func:`surface_rgba`).
    stats : dict or None
        Pixel counters to increment, or None.
    """

    use: str
    method: str
    options: dict
    magnification: str
    stats: Optional[dict]


def _lookup_one(image, spec, uv, jacobian, corners, bilinear_mask):
    """RGBA (n, 4) of one (non-tiled) image in the filter space of ``spec.use``.

    Minified footprints are integrated exactly over *corners* when they are given.
    """
    use, method, options, quad = spec.use, spec.method, spec.options, corners is not None
    encoded_linear = image.srgb_encoded is not None and image.interpolation == "Linear"
    float_linear = reads_bilinear_average(image, spec.magnification, method)
    n = uv.shape[0]
    out = np.empty((n, 4))
    b = np.nonzero(bilinear_mask)[0]
    if b.size:
        if encoded_linear:
            out[b] = _encoded_pixel_average(image, use, uv[b], jacobian[b])
        else:  # the nodes act on the interpolated colour, as Cycles' per-sample lookup
            tex = _filter_space_texture(image, use)
            out[b] = with_color_ops(_rgba(filt.filter_footprints(tex, uv[b], jacobian[b], "bilinear"), tex), image, use)
    rest = np.nonzero(~bilinear_mask)[0]
    if rest.size and encoded_linear and spec.magnification == "bilinear":
        few = _texel_extent(image.srgb_encoded, jacobian[rest]) <= FEW_TEXELS
        out[rest[few]] = _few_texel_average(image, use, uv[rest[few]], jacobian[rest[few]])
        rest = rest[~few]
    if rest.size and float_linear:
        mid = _texel_extent(image.texture, jacobian[rest]) <= SHIFTED_TEXELS
        idx = rest[mid]
        out[idx] = _shifted_box_average(image, spec, uv[idx], jacobian[idx], None if corners is None else corners[idx])
        rest = rest[~mid]
    if rest.size:
        if encoded_linear or float_linear:  # area average of the cell means, half a texel off
            tex = cell_mean_texture(image, use) if encoded_linear else linear_cell_mean_texture(image, use)
            shift = 0.5 / np.array([tex.width, tex.height], dtype=np.float64)
        else:
            tex = filter_texture(image, use)
            shift = np.zeros(2)
        if quad:
            vals = filt.filter_quads(tex, corners[rest] - shift)
        else:
            vals = filt.filter_footprints(tex, uv[rest] - shift, jacobian[rest], method, **options)
        out[rest] = _rgba(vals, tex)
    return out


def udim_tile_of(uv) -> np.ndarray:
    """UDIM tile number of each UV: 1001 + floor(u) + 10 floor(v); -1 where u is not in [0, 10) or v < 0."""
    uv = np.asarray(uv, dtype=np.float64)
    fu, fv = np.floor(uv[:, 0]), np.floor(uv[:, 1])
    ok = (fu >= 0) & (fu < 10) & (fv >= 0) & (fv < 99)
    return np.where(ok, 1001 + fu + 10 * fv, -1).astype(np.int64)


def surface_rgba(material, uv, jacobian, corners=None, *, method="msat", options=None, magnification="filter",
                 stats=None) -> np.ndarray:
    """Premultiplied texture colour and texture opacity of *material* at pixel footprints.

    Parameters
    ----------
    material : parasat.scene.Material, with an image.
    uv : (n, 2) footprint centres, UV units.
    jacobian : (n, 2, 2) UV per pixel ``[[du/dx, du/dy], [dv/dx, dv/dy]]``.
    corners : (n, 4, 2) or None
        Exact preimage quads (when given, minified footprints are integrated
        exactly with :func:`parasat.filter_quads` instead of *method*).
    method : str, the filter for minified footprints; options : dict of its options.
    magnification : {"filter", "bilinear"}
        "bilinear": magnified footprints (within one texel) are bilinearly
        interpolated (encoded values for 8-bit sRGB images, see the module notes).
    stats : dict or None
        Incremented: ``pixels_magnified``, ``pixels_bilinear``, ``pixels_filtered``,
        and ``pixels_udim_split`` (footprints split at a UDIM tile border).

    Returns
    -------
    ndarray (n, 4)
        Columns 0-2: the colour the surface shows, already multiplied by the texture
        opacity (premultiplied); column 3: the texture opacity (1 unless
        ``texture_alpha`` is TRANSPARENCY). The material's constant ``alpha``
        multiplies both afterwards.
    """
    image = material.image
    use = material.texture_alpha
    options = options or {}
    uv = np.asarray(uv, dtype=np.float64)
    jacobian = np.asarray(jacobian, dtype=np.float64)
    n = uv.shape[0]
    spec = _LookupSpec(use, method, options, magnification, stats)
    if image.combination is not None:
        return _combined_rgba(material, spec, uv, jacobian, corners)
    if not image.udim_tiles:
        return _lookup_tile(image, spec, uv, jacobian, corners)
    out = np.zeros((n, 4))
    straddle = _straddles_tile_border(uv, jacobian)
    whole = np.nonzero(~straddle)[0]
    if whole.size:
        out[whole] = _lookup_udim(image, spec, uv[whole], jacobian[whole],
                                  None if corners is None else corners[whole])
    split = np.nonzero(straddle)[0]
    if split.size:
        # k x k sub-footprints, each read in the tile under its own centre (exact filter in quad mode)
        k = UDIM_SPLIT
        offsets = (np.arange(k) + 0.5) / k - 0.5
        ox, oy = [a.ravel() for a in np.meshgrid(offsets, offsets)]
        jac = jacobian[split]
        sub_uv = (uv[split][:, None, :] + jac[:, None, :, 0] * ox[None, :, None]
                  + jac[:, None, :, 1] * oy[None, :, None]).reshape(-1, 2)
        sub_jac = np.repeat(jac / k, k * k, axis=0)
        sub_method = "exact" if corners is not None else method
        sub_options = {} if corners is not None else options
        sub_spec = replace(spec, method=sub_method, options=sub_options, stats=None)
        vals = _lookup_udim(image, sub_spec, sub_uv, sub_jac, None)
        out[split] = vals.reshape(split.size, k * k, 4).mean(axis=1)
        if stats is not None:
            stats["pixels_udim_split"] = stats.get("pixels_udim_split", 0) + int(split.size)
            stats["pixels_filtered"] = stats.get("pixels_filtered", 0) + int(split.size)
    return out


def _layer_readers(material):
    """Per layer of the material's combined image: ``(reader material, 2 x 3 map from the host
    image's UV to the layer's, or None)``; layer 0 is the host image without its combination."""
    host = material.image
    comb = host.combination
    out = [(replace(material, image=replace(host, combination=None)), None)]
    base = host.uv_transform
    inverse = None
    if base is not None:
        a_inv = np.linalg.inv(base[:, :2])
        inverse = np.concatenate([a_inv, (-a_inv @ base[:, 2])[:, None]], axis=1)
    for im, use in zip(comb.layers, comb.uses):
        own = im.uv_transform
        if inverse is None:
            rel = own
        elif own is None:
            rel = inverse
        else:
            rel = np.concatenate([own[:, :2] @ inverse[:, :2], (own[:, :2] @ inverse[:, 2] + own[:, 2])[:, None]],
                                 axis=1)
        reader = type(material)(name=f"{material.name} {im.source or im.texture.name}", image=im, texture_alpha=use)
        out.append((reader, rel))
    return out


def _layer_rule(host, layer, magnification):
    """The magnification rule of a layer: the material's where the interpolations agree, else the layer's own."""
    if layer.interpolation == host.interpolation:
        return magnification
    return "bilinear" if layer.interpolation == "Linear" else "filter"


def _combined_rgba(material, spec, uv, jacobian, corners):
    """RGBA (n, 4), opaque, of a material whose image is combined with others (:mod:`parasat.combine`).

    Each layer is read at its own footprint (the host's through the layer's Mapping relative
    to the host's, an exact affine map of the footprint and its corners) with the render's
    filter. An affine tree combines the footprint averages (exact), as does any tree where
    every layer is constant over the footprint (:func:`_constant_layers`); any other tree
    combines the layers' averages over :data:`parasat.combine.SUB` x SUB parts of the
    footprint and averages the parts."""
    comb = material.image.combination
    readers = _layer_readers(material)
    n = uv.shape[0]
    rule = [_layer_rule(material.image, reader.image, spec.magnification) for reader, _ in readers]
    split = np.zeros(n, dtype=bool) if comb.exact else ~_constant_layers(readers, rule, uv, jacobian)
    out = np.ones((n, 4))
    whole = np.nonzero(~split)[0]
    if whole.size:
        colours = _layer_colours(readers, rule, spec, uv[whole], jacobian[whole],
                                 None if corners is None else corners[whole], spec.stats)
        out[whole, :3] = combine.evaluate(comb.tree, colours)
    parts = np.nonzero(split)[0]
    if parts.size:
        k = combine.SUB
        offsets = (np.arange(k) + 0.5) / k - 0.5
        ox, oy = (a.ravel() for a in np.meshgrid(offsets, offsets))
        jac = jacobian[parts]
        parts_uv = (uv[parts][:, None, :] + jac[:, None, :, 0] * ox[None, :, None]
                    + jac[:, None, :, 1] * oy[None, :, None]).reshape(-1, 2)
        sub_spec = replace(spec, method="exact", options={}) if corners is not None else spec
        colours = _layer_colours(readers, rule, sub_spec, parts_uv, np.repeat(jac / k, k * k, axis=0), None, None,
                                 points=True)
        out[parts, :3] = combine.evaluate(comb.tree, colours).reshape(parts.size, k * k, 3).mean(axis=1)
        if spec.stats is not None:  # the pixels count as the host's one-footprint lookup would
            _lookup_counts(material.image, spec, jac)
            spec.stats["pixels_combined_split"] = spec.stats.get("pixels_combined_split", 0) + int(parts.size)
    return out


def _layer_colours(readers, rule, spec, uv, jacobian, corners, stats, points=False):
    """Each layer's colour (n, 3) at the host-UV footprints (*uv*, *jacobian*, *corners*); *stats*
    counts the host's lookups. *points*: footprints inside one texel of a layer (read as texel
    boxes) read that texel directly (the same value, without the filter's polygon clipping)."""
    colours = []
    for index, (reader, rel) in enumerate(readers):
        u, j, c = uv, jacobian, corners
        if rel is not None:
            u = u @ rel[:, :2].T + rel[:, 2]
            j = np.einsum("ij,njk->nik", rel[:, :2], j)
            c = None if c is None else c @ rel[:, :2].T + rel[:, 2]
        inside = _inside_one_texel(reader.image, rule[index], u, j) if points else np.zeros(u.shape[0], dtype=bool)
        out = np.empty((u.shape[0], 3))
        for mask, method, options in ((inside, "point", {}), (~inside, spec.method, spec.options)):
            sel = np.nonzero(mask)[0]
            if sel.size:
                out[sel] = surface_rgba(reader, u[sel], j[sel], None if c is None else c[sel], method=method,
                                        options=options, magnification=rule[index],
                                        stats=stats if index == 0 else None)[:, :3]
        colours.append(out)
    return colours


def _inside_one_texel(image, how, uv, jacobian) -> np.ndarray:
    """True (n,) where the footprint's bounding box lies inside one texel of *image* read as texel
    boxes (Closest, or the "filter" rule): the image is constant over it. False for bilinear reads."""
    if image.interpolation == "Linear" and how == "bilinear":
        return np.zeros(uv.shape[0], dtype=bool)
    size = np.array([image.texture.width, image.texture.height], dtype=np.float64)
    centre, half = uv * size, 0.5 * (np.abs(jacobian[:, :, 0]) + np.abs(jacobian[:, :, 1])) * size
    return (np.floor(centre - half) == np.floor(centre + half)).all(axis=1)


def _constant_layers(readers, rule, uv, jacobian) -> np.ndarray:
    """True (n,) where every layer is constant over the footprint (:func:`_inside_one_texel`), so
    that any combination of the layers' averages is the average of the combination."""
    out = np.ones(uv.shape[0], dtype=bool)
    for (reader, rel), how in zip(readers, rule):
        u, j = uv, jacobian
        if rel is not None:
            u = u @ rel[:, :2].T + rel[:, 2]
            j = np.einsum("ij,njk->nik", rel[:, :2], j)
        out &= _inside_one_texel(reader.image, how, u, j)
    return out


def _lookup_counts(image, spec, jacobian):
    """Increment the magnified / bilinear / filtered pixel counters as :func:`_lookup_tile` does."""
    tex, stats = image.texture, spec.stats
    mag = filt.is_magnified(jacobian * np.array([tex.width, tex.height], dtype=np.float64)[None, :, None])
    bil = int(mag.sum()) if spec.magnification == "bilinear" else 0
    stats["pixels_magnified"] = stats.get("pixels_magnified", 0) + int(mag.sum())
    stats["pixels_bilinear"] = stats.get("pixels_bilinear", 0) + bil
    stats["pixels_filtered"] = stats.get("pixels_filtered", 0) + int(mag.size - bil)


#: Sub-footprints per side for a footprint that straddles a UDIM tile border.
UDIM_SPLIT = 4


def _straddles_tile_border(uv, jacobian):
    """True where a footprint's bounding box crosses an integer u or v (a UDIM tile border)."""
    hx = 0.5 * (np.abs(jacobian[:, 0, 0]) + np.abs(jacobian[:, 0, 1]))
    hy = 0.5 * (np.abs(jacobian[:, 1, 0]) + np.abs(jacobian[:, 1, 1]))
    return (np.floor(uv[:, 0] - hx) != np.floor(uv[:, 0] + hx)) | (np.floor(uv[:, 1] - hy) != np.floor(uv[:, 1] + hy))


def _lookup_udim(image, spec, uv, jacobian, corners):
    """Per-footprint tile lookup: each footprint in the tile under its centre, at the tile-local UV."""
    n = uv.shape[0]
    out = np.zeros((n, 4))
    tiles = udim_tile_of(uv)
    offsets = np.stack([(tiles - 1001) % 10, (tiles - 1001) // 10], axis=1).astype(np.float64)
    local = uv - offsets
    local_corners = None if corners is None else corners - offsets[:, None, :]
    for t in np.unique(tiles):
        if t not in image.udim_tiles:
            continue  # no tile: transparent black
        idx = np.nonzero(tiles == t)[0]
        out[idx] = _lookup_tile(image.udim_tiles[t], spec, local[idx], jacobian[idx],
                                None if local_corners is None else local_corners[idx])
    return out


def _lookup_tile(tile_image, spec, uv, jacobian, corners):
    use, stats = spec.use, spec.stats
    tex = tile_image.texture
    jac_tex = jacobian * np.array([tex.width, tex.height], dtype=np.float64)[None, :, None]
    mag = filt.is_magnified(jac_tex)
    bil = mag if spec.magnification == "bilinear" else np.zeros(uv.shape[0], dtype=bool)
    rgba = _lookup_one(tile_image, spec, uv, jacobian, corners, bil)
    if use != "TRANSPARENCY":
        rgba[:, 3] = 1.0
    if stats is not None:
        stats["pixels_magnified"] = stats.get("pixels_magnified", 0) + int(mag.sum())
        stats["pixels_bilinear"] = stats.get("pixels_bilinear", 0) + int(bil.sum())
        stats["pixels_filtered"] = stats.get("pixels_filtered", 0) + int((~bil).sum())
    return rgba


def textures_of(material) -> List[Texture]:
    """Every texture a lookup of *material* may filter (per UDIM tile, in filter space)."""
    image = material.image
    if image is None:
        return []
    images = list(image.udim_tiles.values()) if image.udim_tiles else [image]
    uses = [material.texture_alpha] * len(images)
    if image.combination is not None:
        images += list(image.combination.layers)
        uses += list(image.combination.uses)
    seen: Dict[int, Texture] = {}
    for im, use in zip(images, uses):
        for t in (im.texture, filter_texture(im, use)):
            seen.setdefault(id(t), t)
        if im.srgb_encoded is not None and im.interpolation == "Linear":
            seen.setdefault(id(im.srgb_encoded), im.srgb_encoded)
    return list(seen.values())
