"""Principled parameters read from images (roughness, metallic, emission maps) at pixel footprints.

A material's ``parameter_images`` (:class:`parasat.scene.Material`) hold one image per
parameter, each with its own Mapping (``uv_transform``, from the mesh UV) and per-texel
chain (``color_ops``, ending in the colour -> float step Cycles applies: RGB to BW's
luminance, or one channel of a packed map). The image is filtered over the pixel's
footprint with the render's filter, like the base colour, and its first channel is the
parameter's pixel mean.

How the mean is used (:func:`parasat.lighting.shade`): the Principled BSDF is affine in
metallic, so a metallic map is exact (the shading at metallic 0 and 1, mixed by the
mean). It is not affine in roughness: the shading is interpolated between the two
neighbouring roughness levels of :data:`ROUGHNESS_LEVELS` around the mean, which stands
for Cycles' average of the shading over the roughness values inside the pixel (equal
where the roughness is constant over the footprint; a minified, varying roughness map
differs by the shading's curvature in roughness).

Conventions: UVs and Jacobians as :mod:`parasat.texel` (UV units, per pixel); points are
pixel coordinates (pixel (i, j) has centre (i + 0.5, j + 0.5)).
"""
from __future__ import annotations

import itertools
from typing import Dict

import numpy as np

from .geometry import corner_tangent_at
from .scene import Material
from .texel import surface_rgba

#: The parameter maps whose first channel is a per-pixel scalar (:func:`parameter_values`).
SCALAR_MAPS = ("roughness", "metallic", "specular_ior_level")

#: Specular IOR Level levels 0, 1/32, ..., 1 between which a per-pixel level is interpolated.
SPECULAR_LEVELS = 32

#: Roughness levels 0, 1/64, ..., 1 between which a per-pixel roughness is interpolated.
ROUGHNESS_LEVELS = 64

#: Sub-footprints per side: each pixel's parameters are read over SUB x SUB parts of its
#: footprint and the shading is the mean over the parts (a roughness or metallic edge
#: inside the pixel is not one mean value: the shading is not linear in roughness).
SUB = 4


def relative_uv_transform(parameter_image, base_image):
    """The map from the geometry's UV (the base image's, after its Mapping) to *parameter_image*'s
    UV: ``T_p o T_base^-1`` as a 2 x 3 ``[A | b]`` (None: the identity)."""
    base = None if base_image is None else base_image.uv_transform
    own = parameter_image.uv_transform
    if base is None:
        return own
    a_inv = np.linalg.inv(base[:, :2])
    inverse = np.concatenate([a_inv, (-a_inv @ base[:, 2])[:, None]], axis=1)
    if own is None:
        return inverse
    return np.concatenate([own[:, :2] @ inverse[:, :2], (own[:, :2] @ inverse[:, 2] + own[:, 2])[:, None]], axis=1)


def parameter_values(setup, samples, footprints, widen: bool = True) -> Dict:
    """Per-point parameter means from the materials' parameter images.

    Parameters
    ----------
    setup : parasat.render_setup.RenderSetup, the scene, the render's filter and options.
    samples : parasat.shading.ShadingSamples (n points; their ``material``).
    footprints : parasat.samples.SurfaceSamples or None, the analytic footprints (``uv``,
        ``jacobian``) of the n points; None when no point's material has maps.
    widen : bool, widen the roughness of normal-mapped PRINCIPLED materials (False: their
        roughness maps unwidened, for :func:`normal_parts`' own widening).

    Returns
    -------
    dict name -> ndarray (n, SUB * SUB)
        For each parameter some material maps: its mean over each of the SUB x SUB parts
        of the pixel's footprint where the point's material has the map, NaN elsewhere.
        A PRINCIPLED material with a normal map has a roughness column too: its roughness
        (map or constant) widened by the map's slope variance over the whole footprint
        (:func:`widened_roughness`, LEAN mapping). Empty when no material has maps.
    """
    mats = samples.material
    materials = setup.scene.materials
    wanted = {int(mi) for mi in np.unique(mats) if set(materials[int(mi)].parameter_images) & set(SCALAR_MAPS)
              or (widen and _widens(materials[int(mi)]))}
    if not wanted:
        return {}
    out: Dict[str, np.ndarray] = {}
    for mi in wanted:
        material = materials[mi]
        loc = np.nonzero(mats == mi)[0]
        sub_uv, sub_jac = _sub_footprints(footprints.uv[loc], footprints.jacobian[loc])
        for name, image in material.parameter_images.items():
            if name not in SCALAR_MAPS:
                continue
            values = out.setdefault(name, np.full((mats.size, SUB * SUB), np.nan))
            rgba = read_image(material, image, sub_uv, sub_jac, setup.method, setup.filter_options)
            values[loc] = np.clip(rgba[:, 0], 0.0, 1.0).reshape(loc.size, SUB * SUB)
        if widen and _widens(material):
            values = out.setdefault("roughness", np.full((mats.size, SUB * SUB), np.nan))
            base = values[loc] if "roughness" in material.parameter_images else np.full((loc.size, SUB * SUB),
                                                                                      material.roughness)
            variance = slope_variance(material, footprints.uv[loc], footprints.jacobian[loc], setup.method,
                                      setup.filter_options)
            values[loc] = widened_roughness(base, variance[:, None])
    return out


def _widens(material) -> bool:
    """True if *material*'s specular lobe is widened by its normal map (PRINCIPLED with a normal map)."""
    return material.shading == "PRINCIPLED" and material.normal_map is not None and material.normal_strength > 0.0


#: Beckmann's slope variance per axis is alpha^2 / 2: a normal map whose slopes vary with variance
#: sigma^2 per axis inside the footprint widens the lobe to alpha'^2 = alpha^2 + LEAN_SCALE sigma^2.
LEAN_SCALE = 2.0

#: Smallest tangent-space normal z whose slopes enter the moments (steeper normals are clamped).
MIN_NORMAL_Z = 0.1


def slope_moments(rgb, strength) -> np.ndarray:
    """Per texel ``(bx, by, bx^2 + by^2)`` of a tangent-space normal map's slopes.

    Parameters
    ----------
    rgb : (n, 3) the map's linear colours c (after its per-texel nodes).
    strength : float, the Normal Map node's strength s.

    Returns
    -------
    ndarray (n, 3)
        With ``m = normalize(2 c - 1)`` and ``n = normalize((0, 0, 1) + s (m - (0, 0, 1)))``
        (Cycles' strength mix in tangent space), the slopes ``b = (n_x, n_y) / n_z`` (n_z at
        least :data:`MIN_NORMAL_Z`) and their squared length.
    """
    m = 2.0 * np.asarray(rgb, dtype=np.float64).reshape(-1, 3) - 1.0
    m /= np.maximum(np.linalg.norm(m, axis=1, keepdims=True), 1e-300)
    up = np.array([0.0, 0.0, 1.0])
    n = up + strength * (m - up)
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)
    b = n[:, :2] / np.maximum(n[:, 2:3], MIN_NORMAL_Z)
    return np.concatenate([b, (b * b).sum(axis=1, keepdims=True)], axis=1)


def slope_variance(material, uv, jacobian, method, options) -> np.ndarray:
    """Per-axis variance (n,) of *material*'s normal-map slopes over each footprint (LEAN mapping).

    The first and second moments of the slopes (:func:`slope_moments`, a derived texture of the
    map's texels cached on its texture) are filtered over the footprint with the render's filter
    (box average of the texels, as a Closest map; a magnified Linear map's variance inside one
    texel is overstated by the texels' steps): ``sigma^2 = (E[|b|^2] - |E[b]|^2) / 2``.

    Parameters
    ----------
    material : parasat.scene.Material with a ``normal_map``.
    uv : (n, 2), jacobian : (n, 2, 2), the geometry's footprints (as :func:`read_image`).
    method, options : the render's filter and its options.

    Returns
    -------
    ndarray (n,), >= 0, slope units squared.
    """
    from .texel import _ops_key, filter_texture
    from .texture import Texture

    image = material.normal_map
    strength = float(material.normal_strength)

    def build(t):
        colours = filter_texture(image, "STRAIGHT")
        px = colours.pixels.reshape(-1, colours.channels)[:, :3] * colours.integer_scale
        return Texture(slope_moments(px, strength).reshape(t.height, t.width, 3), wrap=t.wrap,
                       name=f"{t.name} (slope moments)")

    moments = image.texture.table(f"lean-moments-{strength:.9g}-{_ops_key(image) if image.color_ops else ''}",
                                  build)
    reader = type(image)(texture=moments, interpolation="Closest", source=f"{image.source} slopes",
                         uv_transform=image.uv_transform)
    mean = read_image(material, reader, uv, jacobian, method, options)[:, :3]
    return np.maximum(mean[:, 2] - (mean[:, :2] ** 2).sum(axis=1), 0.0) / 2.0


def widened_roughness(roughness, variance) -> np.ndarray:
    """Blender roughness r (alpha = r^2) widened by a slope variance: ``(r^4 + LEAN_SCALE sigma^2)^(1/4)``, at most 1."""
    r = np.asarray(roughness, dtype=np.float64)
    return np.minimum((r ** 4 + LEAN_SCALE * np.asarray(variance, dtype=np.float64)) ** 0.25, 1.0)


def emission_from_maps(setup, samples, footprints) -> np.ndarray:
    """What the materials' emission maps add to the shading computed with ``emission_color``.

    The PRINCIPLED emission is linear in its colour, so the map's RGB filtered over the
    whole footprint (the render's filter, like the base colour) is exactly the pixel's
    mean emission colour; it is returned as ``(mean - emission_color) x emission_strength``
    (the shading already holds the constant's term).

    Parameters
    ----------
    setup : parasat.render_setup.RenderSetup, the scene, the render's filter and options.
    samples : parasat.shading.ShadingSamples (n points; their ``material``).
    footprints : parasat.samples.SurfaceSamples or None, the analytic footprints of the n
        points; None when no point's material has maps.

    Returns
    -------
    ndarray (n, 3), linear RGB radiance, 0 where the point's material has no emission map.
    """
    out = np.zeros((samples.material.size, 3))
    materials = setup.scene.materials
    for mi in np.unique(samples.material):
        material = materials[int(mi)]
        image = material.parameter_images.get("emission")
        if image is None or material.shading != "PRINCIPLED":
            continue
        loc = np.nonzero(samples.material == mi)[0]
        rgb = read_image(material, image, footprints.uv[loc], footprints.jacobian[loc], setup.method,
                         setup.filter_options)[:, :3]
        out[loc] = (rgb - np.asarray(material.emission_color, dtype=np.float64)) * float(material.emission_strength)
    return out


def read_image(material, image, uv, jacobian, method, options) -> np.ndarray:
    """RGBA (n, 4) of one of *material*'s extra images (a parameter or normal map) at footprints of
    the geometry's UV (*uv*, *jacobian*): through its Mapping relative to the base image's, with
    the render's filter, bilinear for magnified pixels of Linear images, straight colour."""
    transform = relative_uv_transform(image, material.image)
    if transform is not None:
        uv = uv @ transform[:, :2].T + transform[:, 2]
        jacobian = np.einsum("ij,njk->nik", transform[:, :2], jacobian)
    reader = Material(name=f"{material.name} {image.source or image.texture.name}", image=image,
                      texture_alpha="STRAIGHT")
    rule = "bilinear" if image.interpolation == "Linear" else "filter"
    return surface_rgba(reader, uv, jacobian, method=method, options=options or {}, magnification=rule)


def _sub_footprints(uv, jacobian):
    """The SUB x SUB parts of each footprint: centres (n SUB^2, 2) and Jacobians (n SUB^2, 2, 2)."""
    offsets = (np.arange(SUB) + 0.5) / SUB - 0.5
    ox, oy = (a.ravel() for a in np.meshgrid(offsets, offsets))
    centres = (uv[:, None, :] + jacobian[:, None, :, 0] * ox[None, :, None]
               + jacobian[:, None, :, 1] * oy[None, :, None]).reshape(-1, 2)
    return centres, np.repeat(jacobian / SUB, SUB * SUB, axis=0)


def parameter_terms(roughness, metallic, levels: int = ROUGHNESS_LEVELS):
    """The (roughness, metallic) shadings whose weighted sum is each point's mean shading.

    Parameters
    ----------
    roughness, metallic : ndarray (n, S)
        Each point's values at S sub-footprints (a column of constants where the
        parameter has no map).
    levels : int, roughness levels k / *levels* between which a value is interpolated.

    Returns
    -------
    list of (roughness, metallic, point indices, weights)
        Per point the weights sum to 1: each sub-footprint weighs 1 / S, its roughness
        splits between the two neighbouring levels and its metallic between 0 and 1
        (the BSDF is affine in metallic; constant columns keep their own value).
    """
    return [(v[0], v[1], idx, w) for v, idx, w in mixed_terms([(roughness, levels), (metallic, 1)])]


def _level_split(values, levels):
    """``(level values, lower level index (m,), upper weight (m,))`` of one parameter's flattened
    values: its own value where it is one constant (weight 0), else each value split between
    the neighbouring levels k / *levels* (1: between 0 and 1)."""
    flat = values.ravel()
    if np.unique(flat).size == 1:
        return np.array([float(flat[0])]), np.zeros(flat.size, dtype=np.int64), np.zeros(flat.size)
    q = np.clip(flat, 0.0, 1.0) * levels
    lo = np.minimum(np.floor(q), levels - 1).astype(np.int64)
    return np.arange(levels + 1) / levels, lo, q - lo


def mixed_terms(columns):
    """The parameter combinations whose weighted shadings add up to each point's mean shading.

    Parameters
    ----------
    columns : list of (ndarray (n, S), int)
        Per parameter, each point's values at S sub-footprints (a column of constants where
        it has no map) and the levels k / L between which its values are interpolated (L = 1
        for a parameter the BSDF is affine in: metallic).

    Returns
    -------
    list of (tuple of floats, point indices, weights)
        One value per parameter, the points using the combination and their weights
        (per point they sum to 1: each sub-footprint weighs 1 / S), in increasing order of
        the first parameter's level, then the second's ...
    """
    n, s = columns[0][0].shape
    splits = [_level_split(values, levels) for values, levels in columns]
    point = np.repeat(np.arange(n), s)
    sizes = [table.size for table, _, _ in splits]
    keys, points, weights = [], [], []
    for corner in itertools.product((0, 1), repeat=len(splits)):
        key, w = np.zeros(point.size, dtype=np.int64), np.full(point.size, 1.0 / s)
        for (table, lo, up), size, b in zip(splits, sizes, corner):
            key = key * (size + 1) + lo + b
            w = w * (up if b else 1.0 - up)
        keep = w > 0.0
        keys.append(key[keep])
        points.append(point[keep])
        weights.append(w[keep])
    pair, inverse = np.unique(np.concatenate(keys) * n + np.concatenate(points), return_inverse=True)
    total = np.bincount(inverse.ravel(), weights=np.concatenate(weights))
    key_of, point_of = pair // n, pair % n
    bounds = np.flatnonzero(np.diff(key_of)) + 1
    terms = []
    for start, stop in zip(np.concatenate([[0], bounds]), np.concatenate([bounds, [pair.size]])):
        code, values = int(key_of[start]), []
        for (table, _, _), size in zip(reversed(splits), reversed(sizes)):
            code, index = divmod(code, size + 1)
            values.append(float(table[index]))
        terms.append((tuple(reversed(values)), point_of[start:stop], total[start:stop]))
    return terms


def normal_mapped(setup, samples, normals, footprints):
    """Shading normals (n, 3) with the materials' tangent-space normal maps applied, as Cycles.

    The map's linear colour c is filtered over the pixel's footprint (the filter's mean,
    like the base colour) and read as ``m = 2 c - 1`` in the frame of the interpolated
    corner tangent T, bitangent ``B = sign N x T`` and normal N (*normals*, unit, world
    space): ``N' = normalize(m_x T + m_y B + m_z N)``, then mixed with N by the
    material's ``normal_strength`` (``normalize(N + s (N' - N))``). The mean of the map
    stands for the mean of the normals it gives: exact for diffuse light while the
    normals stay on the lit side (Lambert is linear in the normal), an approximation
    for the specular lobe (which :func:`parameter_values` widens by the map's slope
    variance over the footprint, :func:`slope_variance`).
    Points whose material has no map, or whose mesh has no tangents, keep *normals*.

    Parameters
    ----------
    setup : parasat.render_setup.RenderSetup, the scene, geometry, filter and options.
    samples : parasat.shading.ShadingSamples (n points: triangle, x, y, material).
    normals : (n, 3) unit shading normals, world space.
    footprints : parasat.samples.SurfaceSamples or None, the analytic footprints of the
        n points (None when no point's material has maps).

    Returns
    -------
    ndarray (n, 3)
    """
    out = np.array(normals, dtype=np.float64)
    mats, materials = samples.material, setup.scene.materials
    wanted = [int(mi) for mi in np.unique(mats) if materials[int(mi)].normal_map is not None]
    if not wanted:
        return out
    sel = np.nonzero(np.isin(mats, wanted))[0]
    tangent = corner_tangent_at(setup.geometry, samples.triangle[sel], samples.x[sel], samples.y[sel])
    uv, jac = footprints.uv[sel], footprints.jacobian[sel]
    for mi in wanted:
        material = materials[mi]
        loc = np.nonzero(mats[sel] == mi)[0]
        has_tangent = np.linalg.norm(tangent[loc, :3], axis=1) > 0
        loc = loc[has_tangent]
        if loc.size == 0:
            continue
        colour = read_image(material, material.normal_map, uv[loc], jac[loc], setup.method, setup.filter_options)
        out[sel[loc]] = _tangent_normals(colour[:, :3], out[sel[loc]], tangent[loc], material.normal_strength)
    return out


def _tangent_normals(colour, n, tangent, strength) -> np.ndarray:
    """Unit normals (k, 3) of normal-map colours (k, 3) in the frame of unit normals *n* (k, 3) and
    tangents (k, 4: T and the bitangent sign), Cycles' strength mix."""
    m = 2.0 * colour - 1.0
    t = tangent[:, :3]
    b = tangent[:, 3:4] * np.cross(n, t)
    mapped = m[:, :1] * t + m[:, 1:2] * b + m[:, 2:3] * n
    mapped /= np.maximum(np.linalg.norm(mapped, axis=1, keepdims=True), 1e-300)
    if strength != 1.0:
        mapped = n + (mapped - n) * strength
        mapped /= np.maximum(np.linalg.norm(mapped, axis=1, keepdims=True), 1e-300)
    return mapped


#: Parts per side of a footprint whose own mean normals shade a normal-mapped Principled pixel.
NORMAL_PARTS = 2


def normal_parts(setup, samples, normals, footprints):
    """The normals and slope variances of the NORMAL_PARTS x NORMAL_PARTS parts of each footprint
    of a PRINCIPLED material with a normal map (and no bump), for :func:`parasat.shading` to shade
    each part with its own mean normal and its own widened roughness.

    A highlight under a minified normal map is Cycles' average of the lobes of the normals inside
    the pixel; the parts' normals keep the coarse shape of that distribution (a ring of highlights
    where the bumps' slopes cluster at their extremes), the variance inside each part widens its
    lobe (:func:`widened_roughness`).

    Parameters
    ----------
    setup : parasat.render_setup.RenderSetup
    samples : parasat.shading.ShadingSamples (n points).
    normals : (n, 3) unit shading normals before normal mapping (interpolated, view-facing).
    footprints : parasat.samples.SurfaceSamples or None.

    Returns
    -------
    (ndarray (m,) point indices, ndarray (m, P, 3) unit part normals, ndarray (m, P) part slope
    variances) or None when no point needs it; P = NORMAL_PARTS^2.
    """
    mats, materials = samples.material, setup.scene.materials
    wanted = [int(mi) for mi in np.unique(mats) if _widens(materials[int(mi)])
              and materials[int(mi)].bump_map is None]
    if not wanted or footprints is None:
        return None
    sel = np.nonzero(np.isin(mats, wanted))[0]
    tangent = corner_tangent_at(setup.geometry, samples.triangle[sel], samples.x[sel], samples.y[sel])
    keep = np.linalg.norm(tangent[:, :3], axis=1) > 0
    sel, tangent = sel[keep], tangent[keep]
    if sel.size == 0:
        return None
    k = NORMAL_PARTS
    offsets = (np.arange(k) + 0.5) / k - 0.5
    ox, oy = (a.ravel() for a in np.meshgrid(offsets, offsets))
    parts_n, parts_var = np.empty((sel.size, k * k, 3)), np.empty((sel.size, k * k))
    for mi in wanted:
        material = materials[mi]
        loc = np.nonzero(mats[sel] == mi)[0]
        uv, jac = footprints.uv[sel[loc]], footprints.jacobian[sel[loc]]
        sub_uv = (uv[:, None, :] + jac[:, None, :, 0] * ox[None, :, None]
                  + jac[:, None, :, 1] * oy[None, :, None]).reshape(-1, 2)
        sub_jac = np.repeat(jac / k, k * k, axis=0)
        colour = read_image(material, material.normal_map, sub_uv, sub_jac, setup.method, setup.filter_options)
        rep = np.repeat(loc, k * k)
        parts_n[loc] = _tangent_normals(colour[:, :3], normals[sel[rep]], tangent[rep],
                                        material.normal_strength).reshape(loc.size, k * k, 3)
        parts_var[loc] = slope_variance(material, sub_uv, sub_jac, setup.method,
                                        setup.filter_options).reshape(loc.size, k * k)
    return sel, parts_n, parts_var


#: Width of the strips whose mean heights give a bump map's mean gradient, in pixels
#: (:func:`bump_gradients`).
BUMP_STRIP = 0.25


def bump_gradients(material, uv, jacobian, method, options) -> np.ndarray:
    """Mean derivatives (n, 2) of *material*'s bump height along the pixel's x and y axes.

    The mean of dh/ds over the footprint (s, t in [-1/2, 1/2] along the Jacobian's columns)
    is the mean height on its far side minus that on its near side; each side's mean is
    read as a strip :data:`BUMP_STRIP` pixels wide centred on it, with the render's filter
    (bilinear for magnified pixels of Linear images, the heights' own interpolation).

    Parameters
    ----------
    material : parasat.scene.Material with a ``bump_map``.
    uv : (n, 2) footprint centres; jacobian : (n, 2, 2) UV per pixel (columns x, y), the
        geometry's UV as :func:`read_image` takes them.
    method, options : the render's filter and its options.

    Returns
    -------
    ndarray (n, 2), height units per pixel.
    """
    out = np.empty((uv.shape[0], 2))
    for axis in range(2):
        strip = jacobian.copy()
        strip[:, :, axis] *= BUMP_STRIP
        half = jacobian[:, :, axis] * 0.5
        far = read_image(material, material.bump_map, uv + half, strip, method, options)[:, 0]
        near = read_image(material, material.bump_map, uv - half, strip, method, options)[:, 0]
        out[:, axis] = far - near
    return out


def bump_mapped(setup, samples, normals, footprints, points_at):
    """Shading normals (n, 3) with the materials' Bump nodes applied, as Cycles does.

    Cycles' bump: with the surface differentials dPdx, dPdy (world units per pixel step),
    ``Rx = dPdy x N``, ``Ry = N x dPdx``, ``det = dPdx . Rx`` and the height's derivatives
    (gx, gy) per pixel step, ``N' = normalize(|det| N - d sign(det) (gx Rx + gy Ry))`` (d the
    signed distance), mixed with N by the strength: ``normalize(s N' + (1 - s) N)``. Here
    (gx, gy) are the height's mean derivatives over the pixel footprint
    (:func:`bump_gradients`) and dPdx, dPdy the differences of the triangle-plane points
    half a footprint either side (half a pixel; less for an edge fragment, whose footprint
    is scaled to its visible area). The unnormalised N' is linear in (gx, gy), so its pixel mean
    is exact; the pixel's shading uses the normalised mean, which is Cycles' mean of the
    normalised normals where the slope varies little inside the pixel (diffuse light under
    a sun is linear in the unnormalised normal only up to that normalisation, while n.l > 0).

    Parameters
    ----------
    setup : parasat.render_setup.RenderSetup
    samples : parasat.shading.ShadingSamples (n points).
    normals : (n, 3) unit shading normals, world space.
    footprints : parasat.samples.SurfaceSamples or None (None: no point's material has maps).
    points_at : callable ``(indices, dx, dy) -> (k, 3)`` world points of the points
        *indices* at pixel offsets (dx, dy) on their triangles' planes.

    Returns
    -------
    ndarray (n, 3)
    """
    out = np.array(normals, dtype=np.float64)
    mats, materials = samples.material, setup.scene.materials
    for mi in np.unique(mats):
        material = materials[int(mi)]
        if material.bump_map is None:
            continue
        loc = np.nonzero(mats == mi)[0]
        g = bump_gradients(material, footprints.uv[loc], footprints.jacobian[loc], setup.method,
                           setup.filter_options)
        # the footprint's own axes: an edge fragment's is scaled to its visible area (samples.area)
        half = 0.5 * (np.ones(loc.size) if samples.area is None else np.sqrt(np.clip(samples.area[loc], 1e-6, 1.0)))
        dpdx = points_at(loc, half, 0.0) - points_at(loc, -half, 0.0)
        dpdy = points_at(loc, 0.0, half) - points_at(loc, 0.0, -half)
        n = out[loc]
        rx, ry = np.cross(dpdy, n), np.cross(n, dpdx)
        det = (dpdx * rx).sum(axis=1, keepdims=True)
        bumped = np.abs(det) * n - material.bump_distance * np.sign(det) * (g[:, :1] * rx + g[:, 1:] * ry)
        length = np.linalg.norm(bumped, axis=1, keepdims=True)
        bumped = np.where(length > 0.0, bumped / np.maximum(length, 1e-300), n)
        mixed = material.bump_strength * bumped + (1.0 - material.bump_strength) * n
        out[loc] = mixed / np.maximum(np.linalg.norm(mixed, axis=1, keepdims=True), 1e-300)
    return out
