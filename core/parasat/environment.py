"""An HDRI world: an equirectangular (latitude-longitude) environment map and the light it gives.

Blender's World > Surface: Background <- Environment Texture (equirectangular image, its
Vector optionally through a Mapping node), Background Strength. :class:`EnvironmentMap`
is the core's description (filled by the add-on, saved in the scene file), and this
module computes what parasat renders from it:

* **Background** (:func:`background`): a camera ray that hits nothing sees the map. A
  pixel's value is the map averaged over the pixel's footprint on the lat-long image
  (what Cycles' box pixel filter sees): the Jacobian of pixel -> (u, v) by central
  differences of the ray directions (half a pixel either side), the footprint filtered
  by the render's texture filter over a copy of the map that repeats in u and continues
  across the poles (rows beyond a pole are the rows before it turned by half a turn).
* **Diffuse light**: the map's brightest texels (a sun: more than
  :data:`KEY_LIGHT_CONTRAST` x the mean luminance, holding at least
  :data:`KEY_LIGHT_MIN_SHARE` of the power) become up to :data:`KEY_LIGHT_MAX` distant
  *key lights* (:meth:`EnvironmentMap.key_lights`) that the renderer shadows with rays like
  suns; the rest (:attr:`EnvironmentMap.residual`) gives E(n) / pi from a 128 x 64 lat-long
  table of normals (:meth:`EnvironmentMap.diffuse`), each entry a quadrature of the map
  box-resampled to that grid (each cell's exact solid angle) against the clamped cosine,
  looked up bilinearly at the shading normal. Error, on a map with a 6 degree "sun" 200 x
  brighter than the sky, against a quadrature of the full 256 x 128 map at 2 x 2 points per
  texel (``tests/render/test_environment.py``): the table 0.01 %, table plus key lights
  0.06 % of the largest irradiance. The order-2 spherical-harmonic irradiance of the whole
  map (Ramamoorthi and Hanrahan 2001, :func:`sh9_irradiance`, kept for comparison) is off
  by 2.5 % there (the clamped cosine's bands above 2 are lost), which is why the table is used.
* **Glossy light** (:meth:`EnvironmentMap.glossy`): the map pre-convolved with the GGX
  lobe of the material's roughness (normal = view = reflection direction: each direction w
  around the reflection direction r weighted by ``D(h) (r . w)``, h the half vector of r
  and w; Karis 2013's split sum), one table per roughness (up to 512 x 256, made by an FFT
  along u per pair of rows, :func:`_convolve`), looked up at the mirror direction; the
  directional albedo of the lobe comes from :func:`parasat.brdf.principled_world`. Error:
  the tables are within 2 % of a direct quadrature of the same lobe over every texel for
  roughness >= 0.1 (7 % at 0.05, where the lobe is narrower than the table's cells); the
  split sum itself ignores that the lobe stretches at grazing view angles and that its
  Fresnel and masking vary over it (Cycles agreement: ``docs/lighting.md``).

Occlusion (the meshes hiding part of the map) is applied as for the uniform world, with
the same rays: the visible fraction V of :meth:`parasat.lighting.Occlusion.world_visibility`
multiplies the unoccluded directional irradiance of the residual map, ``E(n) V`` (the key
lights have their own shadow rays), but each cosine-distributed ray is weighted by the
map's blurred luminance in its direction (:meth:`EnvironmentMap.sky_weight`): V is the
visible share of the sky's light, not of its solid angle, so a wall hiding the dark ground
from a point costs it little. Exact for a uniform map and for an unoccluded point; an
approximation otherwise (the cosine weights of the visible directions are taken to be the
irradiance's, and flat and convex meshes keep their closed forms).

Conventions: the map's pixels are linear RGB, row 0 at the bottom (v = 0, the nadir),
column 0 at u = 0, as :mod:`parasat.texture`. A world direction d is looked up at the map
direction ``m = rotation @ d`` (the Mapping node), then Cycles' equirectangular mapping
(``kernel/camera/projection.h``, ``direction_to_equirectangular``):
``u = 0.5 - atan2(m.y, m.x) / (2 pi)``, ``v = 0.5 + atan2(m.z, hypot(m.x, m.y)) / pi``: +X is
the centre of the image (u = 0.5), +Y a quarter to the left (u = 0.25), the seam behind
-X. The radiance is the texel value times ``strength``.
"""
from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
from typing import Dict, Optional

import numpy as np

from . import filters as filt
from .filters.bilinear import bilinear_sample
from .texture import Texture

#: Interpolations of the Environment Texture node the core models.
ENVIRONMENT_INTERPOLATIONS = ("Closest", "Linear")
#: Roughness levels of the glossy pre-convolution (0: the map itself, box-resampled).
#: Glossy tables are made per roughness rounded to this step (one per material roughness).
GLOSSY_ROUGHNESS_STEP = 1e-3
#: (largest roughness, table width) of the glossy tables (at most the map's width; height
#: half the width): about four cells across the lobe's half width.
_GLOSSY_WIDTHS = ((0.2, 512), (0.35, 256), (0.65, 128), (1.0, 64))
#: Key lights (:meth:`EnvironmentMap.key_lights`): texels brighter than this many times the
#: map's mean luminance, if they carry at least this share of its power, become at most
#: this many distant lights with shadow rays.
KEY_LIGHT_CONTRAST = 8.0
KEY_LIGHT_MIN_SHARE = 0.05
KEY_LIGHT_MAX = 4
#: Half-angle (degrees) of the cone the world-visibility rays' weights are blurred over.
SKY_WEIGHT_DEGREES = 15.0
#: Rec. 709 luminance weights.
_LUMINANCE = np.array([0.2126, 0.7152, 0.0722])
#: Glossy tables kept per map (enough for every level a roughness image mixes,
#: :data:`parasat.parameters.ROUGHNESS_LEVELS`; about 60 MB at most).
_GLOSSY_CACHE = 80
#: Irradiance table width (normals; at most the map's), its height half that.
IRRADIANCE_TABLE_WIDTH = 128
#: Sub-pixel points per side averaging the bilinear reconstruction of magnified background pixels.
BILINEAR_BOX_SAMPLES = 4
#: Rows added beyond each pole of the background texture (the map continued over the pole).
_POLE_ROWS_MIN = 4


# ----------------------------------------------------------------- conventions
def direction_to_equirect(directions) -> np.ndarray:
    """Cycles' equirectangular (u, v) of map directions.

    Parameters
    ----------
    directions : array_like (..., 3)
        Map-space directions (any non-zero length).

    Returns
    -------
    ndarray (..., 2) float64
        ``u = 0.5 - atan2(y, x) / (2 pi)`` in [0, 1], ``v = 0.5 + atan2(z, hypot(x, y)) / pi``
        in [0, 1] (0 at the nadir -Z, 1 at the zenith +Z).
    """
    d = np.asarray(directions, dtype=np.float64)
    u = 0.5 - np.arctan2(d[..., 1], d[..., 0]) / (2.0 * np.pi)
    v = 0.5 + np.arctan2(d[..., 2], np.hypot(d[..., 0], d[..., 1])) / np.pi
    return np.stack([u, v], axis=-1)


def equirect_to_direction(uv) -> np.ndarray:
    """Unit map directions (..., 3) of equirectangular coordinates *uv* (..., 2): the
    inverse of :func:`direction_to_equirect` (u any real, periodic; v in [0, 1])."""
    uv = np.asarray(uv, dtype=np.float64)
    phi = (0.5 - uv[..., 0]) * 2.0 * np.pi
    lat = (uv[..., 1] - 0.5) * np.pi
    c = np.cos(lat)
    return np.stack([c * np.cos(phi), c * np.sin(phi), np.sin(lat)], axis=-1)


def _cell_solid_angles(h: int, w: int) -> np.ndarray:
    """(h,) solid angle (sr) of one cell in each row of an h x w lat-long grid (row 0 at the nadir)."""
    lat = (np.arange(h + 1) / h - 0.5) * np.pi
    return (2.0 * np.pi / w) * np.diff(np.sin(lat))


def _cell_directions(h: int, w: int) -> np.ndarray:
    """(h, w, 3) unit directions of the cell centres of an h x w lat-long grid."""
    v = (np.arange(h) + 0.5) / h
    u = (np.arange(w) + 0.5) / w
    return equirect_to_direction(np.stack(np.meshgrid(u, v), axis=-1))


def _box_matrix(n_out: int, n_in: int) -> np.ndarray:
    """(n_out, n_in) weights averaging n_in unit cells into n_out equal ones (exact overlaps)."""
    edges_out = np.arange(n_out + 1) * (n_in / n_out)
    lo = np.maximum(edges_out[:-1, None], np.arange(n_in)[None, :])
    hi = np.minimum(edges_out[1:, None], np.arange(n_in)[None, :] + 1.0)
    return np.maximum(hi - lo, 0.0) / (n_in / n_out)


def resample_latlong(pixels, h: int, w: int) -> np.ndarray:
    """Box-resample a lat-long image (H, W, C) to (h, w, C).

    Each output cell is the solid-angle-weighted average of the input over its area
    (exact for the piecewise-constant image: rows weighted by their solid angle), so
    the integral of the image over the sphere is kept. An output larger than the input
    repeats texels (no interpolation).
    """
    p = np.asarray(pixels, dtype=np.float64)
    hin, win = p.shape[:2]
    rows = _box_matrix(h, hin) * _cell_solid_angles(hin, 1)[None, :]
    rows /= rows.sum(axis=1, keepdims=True)
    cols = _box_matrix(w, win)
    return np.einsum("ai,ijc,bj->abc", rows, p, cols, optimize=True)


def _pole_padded(pixels, pad: int) -> np.ndarray:
    """*pixels* (H, W, C) with *pad* rows added beyond each pole: the rows before the
    pole, in reverse order, turned by half a turn in u (W even; odd W rounds)."""
    p = np.asarray(pixels, dtype=np.float64)
    w = p.shape[1]
    top = np.roll(p[::-1][:pad], w // 2, axis=1)
    bottom = np.roll(p[:pad], w // 2, axis=1)[::-1]
    return np.concatenate([bottom, p, top], axis=0)


def _latlong_lookup(padded, pad: int, directions) -> np.ndarray:
    """Bilinear lookup (n, C) of a pole-padded lat-long table at unit map *directions*."""
    h = padded.shape[0] - 2 * pad
    w = padded.shape[1]
    uv = direction_to_equirect(directions)
    x = np.mod(uv[:, 0], 1.0) * w
    y = np.clip(uv[:, 1], 0.0, 1.0) * h + pad
    return bilinear_sample(padded, "repeat", x, y)


def _glossy_weights(alpha: float, cos_rw) -> np.ndarray:
    """GGX pre-convolution weights ``D(h) (r . w)`` for cosines *cos_rw* between the
    reflection direction r and directions w (normal = view = r, so n . h = cos(angle / 2))."""
    c = np.clip(cos_rw, -1.0, 1.0)
    cos_h2 = 0.5 * (1.0 + c)  # cos^2 of the half angle
    a2 = max(alpha * alpha, 1e-12)
    den = cos_h2 * (a2 - 1.0) + 1.0
    return np.where(c > 0.0, c * a2 / (np.pi * den * den), 0.0)


@dataclass
class EnvironmentMap:
    """An equirectangular environment map lighting the scene (Blender's Environment
    Texture into the World's Background).

    Attributes
    ----------
    pixels : ndarray (H, W, 3) float64
        Linear RGB radiance of the image (before ``strength``), row 0 at the bottom
        (v = 0, the nadir), column 0 at u = 0 (see the module docstring).
    rotation : ndarray (3, 3) float64
        World direction d -> map direction ``rotation @ d`` (the Mapping node's
        rotation, or its inverse for a TEXTURE-type Mapping); the identity without one.
    strength : float
        The Background node's Strength (>= 0): radiance = texel x strength.
    interpolation : {"Closest", "Linear"}
        The node's interpolation: Linear interpolates magnified background footprints
        bilinearly, Closest takes the box average of the piecewise-constant image.
    name : str
        The image's name, for messages.
    """

    pixels: np.ndarray
    rotation: np.ndarray = field(default_factory=lambda: np.eye(3))
    strength: float = 1.0
    interpolation: str = "Linear"
    name: str = "environment"
    _cache: Dict[object, object] = field(default_factory=dict, init=False, repr=False, compare=False)

    def __post_init__(self):
        p = np.asarray(self.pixels, dtype=np.float64)
        if p.ndim == 2:
            p = np.repeat(p[:, :, None], 3, axis=2)
        if p.ndim != 3 or p.shape[2] < 3 or p.shape[0] < 2 or p.shape[1] < 2:
            raise ValueError(f"environment {self.name!r}: pixels must have shape (H, W, 3) with H, W >= 2, got "
                             f"{np.shape(self.pixels)}")
        p = p[:, :, :3]
        if not np.all(np.isfinite(p)) or p.min() < 0.0:
            raise ValueError(f"environment {self.name!r}: pixels must be finite and >= 0 (linear radiance)")
        self.pixels = np.ascontiguousarray(p)
        r = np.asarray(self.rotation, dtype=np.float64).reshape(3, 3)
        if not (np.all(np.isfinite(r)) and np.allclose(r @ r.T, np.eye(3), atol=1e-6)):
            raise ValueError(f"environment {self.name!r}: rotation must be a 3 x 3 rotation matrix")
        self.rotation = r
        if not (np.isfinite(self.strength) and self.strength >= 0.0):
            raise ValueError(f"environment {self.name!r}: strength must be a finite number >= 0, got "
                             f"{self.strength!r}")
        self.strength = float(self.strength)
        if self.interpolation not in ENVIRONMENT_INTERPOLATIONS:
            raise ValueError(f"environment {self.name!r}: interpolation must be one of "
                             f"{ENVIRONMENT_INTERPOLATIONS}, got {self.interpolation!r}")

    # ------------------------------------------------------------ basics
    @property
    def digest(self) -> str:
        """A hash of the pixels, for caches keyed by content."""
        if "digest" not in self._cache:
            self._cache["digest"] = hashlib.blake2b(self.pixels.tobytes(), digest_size=16).hexdigest()
        return self._cache["digest"]

    def mean_radiance(self) -> np.ndarray:
        """(3,) the radiance averaged over the sphere (solid-angle weighted), times strength."""
        w = _cell_solid_angles(self.pixels.shape[0], 1)
        return (self.pixels.mean(axis=1) * w[:, None]).sum(axis=0) / (4.0 * np.pi) * self.strength

    def map_directions(self, world_directions) -> np.ndarray:
        """Unit map directions (n, 3) of world directions (n, 3)."""
        d = np.asarray(world_directions, dtype=np.float64) @ self.rotation.T
        return d / np.maximum(np.linalg.norm(d, axis=-1, keepdims=True), 1e-300)

    def radiance(self, world_directions) -> np.ndarray:
        """Radiance (n, 3) seen along world directions, bilinear (or nearest for Closest)
        in the image, times strength (one point per direction: no footprint)."""
        uv = direction_to_equirect(self.map_directions(world_directions))
        return filt.filter_footprints(self.background_texture(), self.texture_uv(uv),
                                      np.zeros((uv.shape[0], 2, 2)), "point" if self.interpolation == "Closest"
                                      else "bilinear") * self.strength

    # ------------------------------------------------------------ background
    @property
    def pole_rows(self) -> int:
        """Rows of the background texture beyond each pole."""
        return max(_POLE_ROWS_MIN, self.pixels.shape[0] // 8)

    def background_texture(self) -> Texture:
        """The map with :attr:`pole_rows` rows continued over each pole, repeating (u periodic)."""
        if "texture" not in self._cache:
            self._cache["texture"] = Texture(_pole_padded(self.pixels, self.pole_rows), wrap="repeat",
                                             name=f"{self.name} (environment)")
        return self._cache["texture"]

    def texture_uv(self, uv) -> np.ndarray:
        """(n, 2) coordinates in :meth:`background_texture` of map (u, v)."""
        h, pad = self.pixels.shape[0], self.pole_rows
        return np.stack([uv[:, 0], (uv[:, 1] * h + pad) / (h + 2 * pad)], axis=1)

    # ------------------------------------------------------------ diffuse
    def key_lights(self):
        """The map's brightest texels (a sun) as at most :data:`KEY_LIGHT_MAX` distant lights.

        Texels brighter than :data:`KEY_LIGHT_CONTRAST` x the mean luminance, when they
        hold at least :data:`KEY_LIGHT_MIN_SHARE` of the map's power, are grouped around
        the brightest (a few power-weighted k-means steps on their directions); each group
        is a light from its power-weighted mean direction with its total irradiance
        ``sum L dw`` (W/m^2 perpendicular, before strength). Their diffuse light is then
        shadowed by rays like a sun's, and the rest of the map (:attr:`residual`) is lit
        with the world visibility.

        Returns
        -------
        (directions, irradiance) : ndarray (k, 3) unit world directions and (k, 3), k >= 0.
        """
        if "keys" not in self._cache:
            self._cache["keys"] = _key_lights(self.pixels)
        mdirs, power, _ = self._cache["keys"]
        return mdirs @ self.rotation, power  # map direction m = R d, so d = R^T m

    @property
    def residual(self) -> np.ndarray:
        """The pixels without the key lights' texels (zero there), (H, W, 3)."""
        self.key_lights()
        return self._cache["keys"][2]

    def sky_weight(self, world_directions) -> np.ndarray:
        """(n,) luminance of the residual map (without the key lights) blurred over a cone of
        :data:`SKY_WEIGHT_DEGREES` half-angle, along world directions: the weights of the
        world-visibility rays (:meth:`parasat.lighting.Occlusion.world_visibility`), so that
        the visible share of the sky's light replaces its visible solid angle (a ray spans
        about that cone)."""
        if "sky_weight" not in self._cache:
            c0 = np.cos(np.radians(SKY_WEIGHT_DEGREES))
            blurred = _convolve(self.residual, (32, 64), lambda c: np.maximum(c - c0, 0.0)) @ _LUMINANCE
            self._cache["sky_weight"] = _pole_padded(blurred[:, :, None], 1)
        return _latlong_lookup(self._cache["sky_weight"], 1, self.map_directions(world_directions))[:, 0]

    def diffuse(self, normals) -> np.ndarray:
        """E(n) / pi (n, 3): the radiance a white Lambert surface with unit world
        *normals* reflects, unoccluded, from the map without its key lights
        (:meth:`key_lights`, :attr:`residual`; the irradiance table, see the module docstring)."""
        if "irradiance" not in self._cache:
            w = min(IRRADIANCE_TABLE_WIDTH, self.pixels.shape[1] + self.pixels.shape[1] % 2)
            self._cache["irradiance"] = _pole_padded(irradiance_table(self.residual, w // 2, w), 1)
        return _latlong_lookup(self._cache["irradiance"], 1, self.map_directions(normals)) / np.pi * self.strength

    # ------------------------------------------------------------ glossy
    def glossy(self, reflect, roughness: float) -> np.ndarray:
        """The map pre-convolved with the GGX lobe of *roughness* (Principled roughness in
        [0, 1], alpha = roughness^2), looked up at unit world reflection directions (n, 3),
        times strength: (n, 3) radiance (see the module docstring). The table is made for
        the roughness rounded to :data:`GLOSSY_ROUGHNESS_STEP` and kept."""
        r = round(float(np.clip(roughness, 0.0, 1.0)) / GLOSSY_ROUGHNESS_STEP) * GLOSSY_ROUGHNESS_STEP
        return _latlong_lookup(self._glossy_level(r), 1, self.map_directions(reflect)) * self.strength

    def prepare(self, roughnesses=()) -> None:
        """Build the key lights, the irradiance table and the glossy tables of *roughnesses*
        now (before a render forks its workers, so that they share them)."""
        self.key_lights()
        self.diffuse(np.array([[0.0, 0.0, 1.0]]))
        self.sky_weight(np.array([[0.0, 0.0, 1.0]]))
        for r in roughnesses:
            self.glossy(np.array([[0.0, 0.0, 1.0]]), r)

    def _glossy_level(self, roughness: float) -> np.ndarray:
        key = ("glossy", round(roughness, 6))
        if key not in self._cache:
            width = next(wd for limit, wd in _GLOSSY_WIDTHS if roughness <= limit)
            w = min(width, self.pixels.shape[1] + self.pixels.shape[1] % 2)
            if roughness == 0.0:
                table = resample_latlong(self.pixels, w // 2, w)
            else:
                table = glossy_table(self.pixels, roughness ** 2, w // 2, w)
            levels = [k for k in self._cache if isinstance(k, tuple) and k[0] == "glossy"]
            if len(levels) >= _GLOSSY_CACHE:
                self._cache.pop(levels[0])
            self._cache[key] = _pole_padded(table, 1)
        return self._cache[key]


def _key_lights(pixels):
    """(map directions (k, 3), irradiance (k, 3), residual pixels) of :meth:`EnvironmentMap.key_lights`."""
    h, w = pixels.shape[:2]
    lum = pixels @ _LUMINANCE
    dw = _cell_solid_angles(h, w)[:, None] * np.ones((1, w))
    total = float((lum * dw).sum())
    mean = total / (4.0 * np.pi)
    bright = lum > KEY_LIGHT_CONTRAST * max(mean, 1e-300)
    none = (np.zeros((0, 3)), np.zeros((0, 3)), pixels)
    if not bright.any() or (lum * dw)[bright].sum() < KEY_LIGHT_MIN_SHARE * total:
        return none
    dirs = _cell_directions(h, w)[bright]
    power = pixels[bright] * dw[bright][:, None]
    weight = power @ _LUMINANCE
    seeds = dirs[np.argsort(-weight)[:1]]
    for _ in range(KEY_LIGHT_MAX):  # farthest-point seeding, then a few k-means steps
        if seeds.shape[0] >= KEY_LIGHT_MAX:
            break
        far = np.argmin((dirs @ seeds.T).max(axis=1))
        if (dirs[far] @ seeds.T).max() > np.cos(np.radians(0.5)):
            break
        seeds = np.vstack([seeds, dirs[far]])
    for _ in range(4):
        label = np.argmax(dirs @ seeds.T, axis=1)
        sums = np.zeros_like(seeds)
        np.add.at(sums, label, dirs * weight[:, None])
        seeds = np.where(np.linalg.norm(sums, axis=1)[:, None] > 0, sums, seeds)
        seeds /= np.linalg.norm(seeds, axis=1)[:, None]
    label = np.argmax(dirs @ seeds.T, axis=1)
    irradiance = np.zeros((seeds.shape[0], 3))
    np.add.at(irradiance, label, power)
    keep = irradiance.sum(axis=1) > 0
    residual = pixels.copy()
    residual[bright] = 0.0
    return seeds[keep], irradiance[keep], residual


# ----------------------------------------------------------------- tables
def _convolve(pixels, size, weight) -> np.ndarray:
    """``out[r] = sum_w weight(r . w) L(w) dw / sum_w weight(r . w) dw`` for r and w the cell
    centres of one h x w lat-long grid (*size*), *pixels* box-resampled to it: a normalised
    zonal (rotationally symmetric) kernel ``weight(cos)``.

    Exact for the resampled map, fast: the kernel between an output row and an input row
    depends only on the longitude difference, so each pair of rows is a circular
    correlation along u, done by FFT (cost h^2 w log w, not (h w)^2).
    """
    h, w = size
    src = resample_latlong(pixels, h, w)
    lat = ((np.arange(h) + 0.5) / h - 0.5) * np.pi
    cos_dlon = np.cos(2.0 * np.pi * np.arange(w) / w)
    dw = _cell_solid_angles(h, w)
    spectrum = np.fft.rfft(src, axis=1)  # (h, w // 2 + 1, 3)
    out = np.empty((h, w, 3))
    for o in range(h):
        cos = np.sin(lat[o]) * np.sin(lat)[:, None] + np.cos(lat[o]) * np.cos(lat)[:, None] * cos_dlon[None, :]
        k = weight(cos) * dw[:, None]  # (input rows, longitude offsets)
        kernel = np.conj(np.fft.rfft(k, axis=1))
        row = np.fft.irfft(np.einsum("ik,ikc->kc", kernel, spectrum), n=w, axis=0)
        out[o] = row / max(float(k.sum()), 1e-300)
    return out


def irradiance_table(pixels, h: int, w: int) -> np.ndarray:
    """Irradiance E(n) (h, w, 3) (W/m^2 per unit radiance of the texels) for normals at the
    cell centres of an h x w lat-long grid: the quadrature of the map box-resampled to that
    grid (each cell's exact solid angle) against max(n . w, 0) (:func:`_convolve`)."""
    return _convolve(pixels, (h, w), lambda c: np.maximum(c, 0.0)) * np.pi  # normalised x int max(cos, 0) dw


def glossy_table(pixels, alpha: float, h: int, w: int) -> np.ndarray:
    """The map (h, w, 3) pre-convolved with the GGX lobe of width *alpha* (normalised
    weights ``D(h) (r . w)``, see :func:`_glossy_weights`), for reflection directions at the
    cell centres of an h x w lat-long grid (the map box-resampled to it)."""
    return _convolve(pixels, (h, w), lambda c: _glossy_weights(alpha, c))


def irradiance_quadrature(pixels, normals, supersample: int = 1) -> np.ndarray:
    """Reference irradiance E(n) (n, 3) of the full-resolution map at unit map *normals*,
    by the midpoint rule at *supersample*^2 points per texel (nearest-texel radiance)."""
    p = np.asarray(pixels, dtype=np.float64)
    h, w = p.shape[:2]
    s = int(supersample)
    src = np.repeat(np.repeat(p, s, axis=0), s, axis=1).reshape(-1, 3)
    dirs = _cell_directions(h * s, w * s).reshape(-1, 3)
    dw = np.repeat(_cell_solid_angles(h * s, w * s), w * s)
    normals = np.asarray(normals, dtype=np.float64)
    out = np.empty((normals.shape[0], 3))
    step = max(1, 4_000_000 // dirs.shape[0])
    for k in range(0, normals.shape[0], step):
        out[k:k + step] = (np.maximum(normals[k:k + step] @ dirs.T, 0.0) * dw[None, :]) @ src
    return out


def sh9_coefficients(pixels) -> np.ndarray:
    """The order-2 real spherical-harmonic coefficients (9, 3) of the map's radiance
    (quadrature over its texels, each texel's exact solid angle); basis order
    Y00, Y1-1, Y10, Y11, Y2-2, Y2-1, Y20, Y21, Y22 in map directions."""
    p = np.asarray(pixels, dtype=np.float64)
    h, w = p.shape[:2]
    dirs = _cell_directions(h, w).reshape(-1, 3)
    dw = np.repeat(_cell_solid_angles(h, w), w)
    return (_sh9_basis(dirs) * dw[:, None]).T @ p.reshape(-1, 3)


def _sh9_basis(d) -> np.ndarray:
    x, y, z = d[:, 0], d[:, 1], d[:, 2]
    return np.stack([np.full_like(x, 0.282095), 0.488603 * y, 0.488603 * z, 0.488603 * x, 1.092548 * x * y,
                     1.092548 * y * z, 0.315392 * (3.0 * z * z - 1.0), 1.092548 * x * z,
                     0.546274 * (x * x - y * y)], axis=1)


def sh9_irradiance(coefficients, normals) -> np.ndarray:
    """Irradiance E(n) (n, 3) at unit map *normals* from :func:`sh9_coefficients`
    (Ramamoorthi and Hanrahan 2001: band l scaled by A0 = pi, A1 = 2 pi / 3, A2 = pi / 4)."""
    bands = np.array([np.pi] + [2.0 * np.pi / 3.0] * 3 + [np.pi / 4.0] * 5)
    return _sh9_basis(np.asarray(normals, dtype=np.float64)) @ (coefficients * bands[:, None])


# ----------------------------------------------------------------- background
def background(env: EnvironmentMap, directions_at, method: str = "msat", options: Optional[dict] = None,
               step: float = 0.5) -> np.ndarray:
    """The map seen through n pixels: (n, 3) radiance averaged over each pixel's footprint.

    Parameters
    ----------
    env : EnvironmentMap
    directions_at : callable ``(dx, dy) -> (n, 3)``
        World directions of the camera rays through the pixels' centres offset by
        (dx, dy) pixels (e.g. :func:`parasat.camera.pixel_rays` at ``x + dx, y + dy``).
    method : str, the texture filter (:data:`parasat.filters.METHODS`); options its options.
    step : float, the central-difference step (pixels) of the Jacobian of pixel -> (u, v).

    Returns
    -------
    ndarray (n, 3)
        Under the Linear interpolation, magnified footprints (smaller than a texel) are
        the box average of the bilinear reconstruction (:func:`_bilinear_box`), as Cycles
        interpolates the image; larger ones the filter's average of the texels.
    """
    def uv_at(dx, dy):
        return direction_to_equirect(env.map_directions(directions_at(dx, dy)))

    uv = uv_at(0.0, 0.0)
    cols = []
    for dx, dy in ((step, 0.0), (0.0, step)):
        diff = uv_at(dx, dy) - uv_at(-dx, -dy)
        diff[:, 0] -= np.round(diff[:, 0])  # across the seam: the short way round
        cols.append(diff / (2.0 * step))
    jac = np.stack(cols, axis=2)
    h, pad = env.pixels.shape[0], env.pole_rows
    jac[:, 1, :] *= h / (h + 2 * pad)
    # a footprint taller than the pole continuation would wrap onto the other pole
    limit = 0.5 * pad / (h + 2 * pad)
    tall = np.abs(jac[:, 1, :]).sum(axis=1)
    jac[:, 1, :] *= np.minimum(1.0, limit / np.maximum(tall, 1e-300))[:, None]
    tex, tuv = env.background_texture(), env.texture_uv(uv)
    out = np.empty((uv.shape[0], tex.channels))
    mag = np.zeros(uv.shape[0], dtype=bool)
    if env.interpolation == "Linear":
        mag = filt.is_magnified(jac * np.array([tex.width, tex.height], dtype=np.float64)[None, :, None])
    if mag.any():
        out[mag] = _bilinear_box(tex, tuv[mag], jac[mag])
    if (~mag).any():
        out[~mag] = filt.filter_footprints(tex, tuv[~mag], jac[~mag], method, **(options or {}))
    return out[:, :3] * env.strength


def _bilinear_box(tex: Texture, uv, jac, k: int = BILINEAR_BOX_SAMPLES) -> np.ndarray:
    """The box average over footprints (uv (n, 2), jac (n, 2, 2), UV units) of the bilinear
    reconstruction of *tex*, as Cycles' box pixel filter averages its interpolated lookups.

    Inside one cell between texel centres the reconstruction is bilinear, whose average over
    a centred rectangle is its centre value: footprints whose bounding box crosses no line of
    texel centres take the centre lookup; the others (where the reconstruction has a kink)
    the mean of k x k lookups over the pixel (midpoint rule). The centre value alone is off by
    up to an eighth of a step's height times the footprint's width in texels there.
    """
    size = np.array([tex.width, tex.height], dtype=np.float64)
    centre = uv * size[None, :] - 0.5
    half = 0.5 * np.abs(jac).sum(axis=2) * size[None, :]
    kink = np.any(np.floor(centre - half) != np.floor(centre + half), axis=1)
    out = filt.filter_footprints(tex, uv, np.zeros_like(jac), "bilinear")
    if kink.any():
        offs = (np.arange(k) + 0.5) / k - 0.5
        u, j = uv[kink], jac[kink]
        acc = np.zeros((u.shape[0], tex.channels))
        for s in offs:
            for t in offs:
                acc += filt.filter_footprints(tex, u + j[:, :, 0] * s + j[:, :, 1] * t, np.zeros_like(j), "bilinear")
        out[kink] = acc / (k * k)
    return out
