"""Scene model: plain dataclasses that a Blender export and a test can both fill.

Conventions
-----------
* World space is Blender's: right-handed, Z up, metres.
* A camera looks down its local -Z axis with +Y up (Blender's convention);
  ``matrix_world`` maps camera-local to world coordinates.
* Image pixel (i, j) - column i, row j - covers [i, i+1) x [j, j+1) in pixel
  coordinates, its centre is (i + 0.5, j + 0.5), and row 0 is the *bottom* row, as in
  Blender's pixel buffers. Render output arrays are ``(resolution_y, resolution_x, 4)``
  with row 0 at the bottom.
* Per-corner UVs follow the texture convention of :mod:`parasat.texture` (origin at
  the bottom-left of the image, u along the width).

A scene saves to and loads from one ``.npz`` file: arrays plus a JSON header
(``header`` entry) with :data:`FORMAT_VERSION`.

Occluders
---------
``Mesh.holdout`` marks a mesh that only *hides* what is behind it. Where a holdout
mesh is the nearest surface at a pixel, the pixel is a hole: RGBA (0, 0, 0, 0), with an
opaque film as well as a transparent one. This is Blender's object holdout
(Object Properties > Visibility > Holdout), checked against Cycles 4.5. A holdout mesh
needs no materials (its ``material_index`` is not used) and casts no light or shadow.
:func:`apply_occluders` sets the flags of a scene for one of the three
:data:`OCCLUDER_MODES`, counting ``meshes[0]`` as the main (active) mesh.
"""
from __future__ import annotations

import dataclasses
import json
import os
import stat
from dataclasses import dataclass, field
from typing import Dict, List, Optional, Tuple

import numpy as np

from .combine import Combination, Term
from .commit import write_atomic
from .environment import EnvironmentMap
from .nodes import ColorOp, check_uv_transform
from .texture import Texture

FORMAT_VERSION = 6
#: Files without holdout meshes are written as version 1 (readable by older parasat);
#: a file with a holdout mesh is version 2, which older parasat refuses instead of
#: rendering the occluder as a visible surface; a file with node-graph images (a UV
#: transform or colour ops) is version 3, which older parasat refuses instead of
#: rendering the image without its nodes; a file with area lights or ray-visibility
#: flags off (a light's cast shadow, diffuse or glossy; the world's camera, diffuse or
#: glossy) is version 4, which older parasat refuses instead of ignoring them; a file
#: with an environment map (an HDRI world) or a bump map is version 5, which older
#: parasat refuses instead of rendering the uniform world colour or the surface flat; a
#: file with an image combined with others (``ImageTexture.combination``) or a mesh's own
#: ray-visibility flag off (camera, shadow, diffuse or glossy) is version 6, which older
#: parasat refuses instead of rendering the first image alone or the mesh as fully visible.
_FORMAT_VERSION_PLAIN = 1
_FORMAT_VERSION_HOLDOUT = 2
_FORMAT_VERSION_NODES = 3
_FORMAT_VERSION_LIGHTING = 4
_FORMAT_VERSION_ENVIRONMENT = 5
#: The scene's ray-visibility flags (all True by default) and the lights' flags and
#: area-light fields, as written in the header.
_WORLD_FLAGS = ("world_camera", "world_diffuse", "world_glossy")
_LIGHT_FLAGS = ("cast_shadow", "diffuse", "glossy")
#: A mesh's own Cycles ray visibility (Object Properties > Visibility > Ray Visibility),
#: all True by default; written in the header only when False.
MESH_FLAGS = ("visible_camera", "visible_shadow", "visible_diffuse", "visible_glossy")

#: Material parameters that may come from an image (``Material.parameter_images``): the
#: scalar ones (the image's first channel) and the PRINCIPLED emission colour (its RGB).
PARAMETER_MAPS = ("roughness", "metallic", "specular_ior_level", "emission")

#: What happens to the meshes other than the main one (see :func:`apply_occluders`).
OCCLUDER_MODES = ("none", "holdout", "render")

CAMERA_TYPES = ("PERSP", "ORTHO")
SENSOR_FITS = ("AUTO", "HORIZONTAL", "VERTICAL")
SHADING_MODELS = ("EMISSION", "DIFFUSE", "PRINCIPLED")
LIGHT_TYPES = ("SUN", "POINT", "SPOT", "AREA")
#: Shapes of AREA lights (Blender's).
AREA_SHAPES = ("SQUARE", "RECTANGLE", "DISK", "ELLIPSE")
#: Scalar PRINCIPLED parameters of :class:`Material` and their defaults (Blender 4.x).
PRINCIPLED_DEFAULTS = {"metallic": 0.0, "roughness": 0.5, "ior": 1.5, "specular_ior_level": 0.5}
#: How an image texture's colour channels relate to its alpha channel.
ALPHA_MODES = ("STRAIGHT", "PREMULTIPLIED")
#: How a material uses its texture's alpha (see :class:`Material`).
TEXTURE_ALPHA_USES = ("TRANSPARENCY", "ASSOCIATED", "STRAIGHT")
#: Image Texture node interpolations the core models (the add-on maps the others).
INTERPOLATIONS = ("Closest", "Linear")
#: UDIM tile numbers: 1001 + u_tile + 10 v_tile, u_tile in 0..9 (Blender's range).
UDIM_TILE_RANGE = (1001, 2000)


def _check_choice(what: str, value, choices) -> None:
    """Raise ValueError("<what> must be one of <choices>, got <value>") unless *value* is in *choices*."""
    if value not in choices:
        raise ValueError(f"{what} must be one of {choices}, got {value!r}")


@dataclass
class Camera:
    """Blender's camera model.

    Attributes
    ----------
    matrix_world : ndarray (4, 4)
        Camera-to-world transform (camera looks down local -Z, +Y up).
    type : {"PERSP", "ORTHO"}
    lens : float
        Focal length in mm (perspective).
    sensor_width, sensor_height : float
        Sensor size in mm.
    sensor_fit : {"AUTO", "HORIZONTAL", "VERTICAL"}
        As Blender: AUTO fits the sensor width to the larger image dimension.
    shift_x, shift_y : float
        Lens shift in units of the larger image dimension (Blender's convention).
    ortho_scale : float
        Width of the larger view dimension in world units (orthographic).
    clip_start, clip_end : float
        Near and far clip distances along the view axis, world units.
    resolution_x, resolution_y : int
        Image size in pixels (after Blender's resolution percentage).
    pixel_aspect_x, pixel_aspect_y : float
        Blender's pixel aspect ratio.
    """

    matrix_world: np.ndarray = field(default_factory=lambda: np.eye(4))
    type: str = "PERSP"
    lens: float = 50.0
    sensor_width: float = 36.0
    sensor_height: float = 24.0
    sensor_fit: str = "AUTO"
    shift_x: float = 0.0
    shift_y: float = 0.0
    ortho_scale: float = 7.314
    clip_start: float = 0.1
    clip_end: float = 1000.0
    resolution_x: int = 640
    resolution_y: int = 480
    pixel_aspect_x: float = 1.0
    pixel_aspect_y: float = 1.0

    def __post_init__(self):
        self.matrix_world = np.asarray(self.matrix_world, dtype=np.float64).reshape(4, 4)
        _check_choice("camera type", self.type, CAMERA_TYPES)
        _check_choice("camera sensor_fit", self.sensor_fit, SENSOR_FITS)


@dataclass
class ImageTexture:
    """An image texture on a material.

    Attributes
    ----------
    texture : Texture
        Linear-light texels (already decoded from sRGB if the file was sRGB), with
        the wrap mode of the Image Texture node's extension.
    interpolation : {"Closest", "Linear"}
        The node's interpolation; decides the magnification rule (Closest: box
        average of the piecewise-constant texture; Linear: bilinear).
    colorspace : str
        What the source was ("sRGB" or "Non-Color"/"Linear"), for the record only:
        the texels are already linear.
    source : str
        File path or generator name, for messages.
    alpha_mode : {"STRAIGHT", "PREMULTIPLIED"}
        How ``texture``'s colour relates to its alpha channel (4 or 2 channels):
        STRAIGHT colour is not multiplied by alpha, PREMULTIPLIED (associated) colour
        is. Ignored for textures without an alpha channel.
    srgb_encoded : Texture or None
        The same texels sRGB-encoded, as an 8-bit sRGB image is stored (values in
        [0, 1] after the integer scale, e.g. uint8 / 255), with the colour/alpha
        relation ``srgb_encoded_alpha_mode``. When given, Linear interpolation of
        magnified pixels interpolates these encoded values and decodes afterwards
        (as Cycles does for 8-bit sRGB images); area filters still average the linear
        ``texture``. None: everything interpolates ``texture`` (float and linear data).
    srgb_encoded_alpha_mode : {"STRAIGHT", "PREMULTIPLIED"}
    udim_tiles : dict {int: ImageTexture} or None
        A UDIM tiled image: tile number (1001 + u_tile + 10 v_tile, u_tile in 0..9)
        -> that tile's own texture (each with its own tables, colour space and alpha
        mode). UV (u, v) reads tile (floor u, floor v) at (u - floor u, v - floor v);
        UVs on no tile give transparent black. ``texture`` is then the first tile's.
    uv_transform : ndarray (2, 3) or None
        The node graph's affine map from the mesh UV to this image's UV, ``[A | b]``
        (a Mapping node; :func:`parasat.nodes.mapping_uv_transform`): the renderer
        reads the image at ``A uv + b`` with the footprint's Jacobian times A, exactly.
        None: the UV as it is.
    color_ops : tuple of parasat.nodes.ColorOp
        Per-texel nodes between the image's Color and the shader, image first
        (:func:`parasat.nodes.apply_color_ops`); empty: the colour as it is.
    combination : parasat.combine.Combination or None
        The colour is a node combining this image (layer 0, its own ``color_ops``) with
        other images (each with its own Mapping and chain) (:mod:`parasat.combine`); None:
        this image alone. Not with UDIM tiles.
    """

    texture: Texture
    interpolation: str = "Closest"
    colorspace: str = "Non-Color"
    source: str = ""
    alpha_mode: str = "STRAIGHT"
    srgb_encoded: Optional[Texture] = None
    srgb_encoded_alpha_mode: str = "STRAIGHT"
    udim_tiles: Optional[Dict[int, "ImageTexture"]] = None
    uv_transform: Optional[np.ndarray] = None
    color_ops: Tuple[ColorOp, ...] = ()
    combination: Optional[Combination] = None

    def __post_init__(self):
        self.uv_transform = check_uv_transform(self.uv_transform, f"image texture {self.source!r}: uv_transform")
        if self.combination is not None and not isinstance(self.combination, Combination):
            raise ValueError(f"image texture {self.source!r}: combination must be a parasat.combine.Combination")
        if self.combination is not None and self.udim_tiles:
            raise ValueError(f"image texture {self.source!r}: a UDIM image cannot be combined with other images")
        for k, im in enumerate(self.combination.layers if self.combination is not None else (), start=1):
            if not isinstance(im, ImageTexture):
                raise ValueError(f"image texture {self.source!r}: combination layer {k} must be an ImageTexture")
        self.color_ops = tuple(self.color_ops)
        if not all(isinstance(op, ColorOp) for op in self.color_ops):
            raise ValueError(f"image texture {self.source!r}: color_ops must be parasat.nodes.ColorOp values")
        for what, mode in (("alpha_mode", self.alpha_mode), ("srgb_encoded_alpha_mode",
                                                             self.srgb_encoded_alpha_mode)):
            _check_choice(f"image texture {self.source!r}: {what}", mode, ALPHA_MODES)
        _check_choice(f"image texture {self.source!r}: interpolation", self.interpolation, INTERPOLATIONS)
        if self.srgb_encoded is not None and self.srgb_encoded.shape != self.texture.shape:
            raise ValueError(f"image texture {self.source!r}: srgb_encoded has shape {self.srgb_encoded.shape}, "
                             f"the texture {self.texture.shape}")

    def __setattr__(self, name, value):
        if name == "udim_tiles" and value is not None:  # checked whenever set, not only by the constructor
            _check_udim_tiles(value, getattr(self, "source", ""))
        object.__setattr__(self, name, value)


def _check_udim_tiles(tiles, source) -> None:
    """Raise ValueError unless *tiles* is a non-empty dict whose keys are integers in
    :data:`UDIM_TILE_RANGE` (Python or numpy integers; not bools, floats or strings)."""
    lo, hi = UDIM_TILE_RANGE
    if not isinstance(tiles, dict) or not tiles:
        raise ValueError(f"image texture {source!r}: udim_tiles must be a non-empty dict {{tile number: "
                         f"ImageTexture}}, got {tiles!r:.80}")
    bad = [n for n in tiles if isinstance(n, (bool, np.bool_)) or not isinstance(n, (int, np.integer))
           or not lo <= int(n) <= hi]
    if bad:
        raise ValueError(f"image texture {source!r}: UDIM tile numbers must be integers {lo}..{hi}, got "
                         f"{', '.join(repr(n) for n in bad[:8])}")


@dataclass
class Material:
    """A surface material.

    ``shading`` EMISSION (unlit: the pixel is the surface colour), DIFFUSE (Lambert
    from the scene's lights and world) or PRINCIPLED (Blender 4.x Principled BSDF:
    Lambert diffuse under a GGX specular layer, metallic GGX lobe, emission; see
    :mod:`parasat.brdf`). The surface colour (EMISSION colour, DIFFUSE and
    PRINCIPLED base colour) is ``image`` (RGB(A) texels) if present, else
    ``base_color``; ``alpha`` multiplies the texel alpha. ``emission_strength``
    scales EMISSION output; for PRINCIPLED it scales ``emission_color`` (RGB, linear),
    added to the reflected light.

    PRINCIPLED parameters (constant per material, Blender 4.x socket names and
    defaults): ``metallic`` [0, 1], ``roughness`` [0, 1], ``ior`` (> 0),
    ``specular_ior_level`` [0, 1] (0.5 keeps ``ior``; Blender 3.x "Specular" maps to
    it one to one with ior 1.5), ``specular_tint`` (RGB), ``glossy_multiscatter``
    (Blender's default "Multiscatter GGX"; False: single-scattering "GGX").

    ``texture_alpha`` says how the image's alpha channel is used (Blender's rules;
    the colour that is filtered is always premultiplied where alpha is involved):

    * ``"TRANSPARENCY"``: the texel alpha is the surface's opacity (times ``alpha``):
      the image's Alpha output drives a Mix Shader Fac or the Principled Alpha. The
      pixel is the area average of colour x alpha (premultiplied), its opacity the
      average of alpha.
    * ``"ASSOCIATED"``: the surface is opaque (opacity ``alpha``) and its colour is
      the texel colour x texel alpha (associated): Blender's Color output when the
      Alpha output is unused, for images with straight or premultiplied alpha.
    * ``"STRAIGHT"``: the texel alpha is ignored; the colour is the stored (straight)
      colour: channel-packed images, alpha mode None, Non-Color data.
    """

    name: str = "material"
    base_color: np.ndarray = field(default_factory=lambda: np.array([0.8, 0.8, 0.8, 1.0]))
    image: Optional[ImageTexture] = None
    shading: str = "EMISSION"
    alpha: float = 1.0
    emission_strength: float = 1.0
    metallic: float = 0.0
    roughness: float = 0.5
    ior: float = 1.5
    specular_ior_level: float = 0.5
    specular_tint: np.ndarray = field(default_factory=lambda: np.ones(3))
    emission_color: np.ndarray = field(default_factory=lambda: np.zeros(3))
    glossy_multiscatter: bool = True
    texture_alpha: str = "TRANSPARENCY"
    #: The surface colour is the mesh's corner colours (``Mesh.colors``: a Color Attribute
    #: or Attribute node into the colour socket) instead of ``base_color`` (no image).
    color_attribute: bool = False
    #: PRINCIPLED parameters read from images, by name (``"roughness"``, ``"metallic"``,
    #: ``"emission"``): each image (its ``uv_transform`` from the mesh UV, its ``color_ops``,
    #: for the scalars ending in the colour -> float step, e.g. RGB to BW or one channel) is
    #: filtered over the pixel's footprint; a scalar's first channel replaces the constant,
    #: the emission map's RGB replaces ``emission_color`` (:mod:`parasat.parameters`).
    parameter_images: Dict[str, "ImageTexture"] = field(default_factory=dict)
    #: A tangent-space normal map into the shader's Normal (Normal Map node): its linear
    #: colour c gives the normal 2 c - 1 in (T, B, N) of ``Mesh.tangents``, mixed with the
    #: mesh normal by ``normal_strength`` as Cycles does; None: no normal map.
    normal_map: Optional["ImageTexture"] = None
    normal_strength: float = 1.0
    #: A Bump node's height into the shader's Normal: the image's first channel (its
    #: ``color_ops`` ending in the colour -> float step) is the height h; the normal is
    #: Cycles' ``normalize(N - bump_distance grad h)`` (grad h: the surface gradient of h,
    #: world units; ``bump_distance`` is the node's Distance, negated by Invert) mixed with
    #: N by ``bump_strength`` ([0, 1]) (:func:`parasat.parameters.bump_mapped`); None: no bump.
    bump_map: Optional["ImageTexture"] = None
    bump_strength: float = 1.0
    bump_distance: float = 1.0

    def __post_init__(self):
        if not isinstance(self.color_attribute, (bool, np.bool_)):  # "false" must not switch it on
            raise ValueError(f"material {self.name!r}: color_attribute must be True or False, got "
                             f"{self.color_attribute!r:.60}")
        self.color_attribute = bool(self.color_attribute)
        if not (np.isfinite(self.normal_strength) and self.normal_strength >= 0.0):
            raise ValueError(f"material {self.name!r}: normal_strength must be a finite number >= 0, got "
                             f"{self.normal_strength!r}")
        self.normal_strength = float(self.normal_strength)
        if not (np.isfinite(self.bump_strength) and 0.0 <= self.bump_strength <= 1.0):
            raise ValueError(f"material {self.name!r}: bump_strength must be in [0, 1], got {self.bump_strength!r}")
        if not np.isfinite(self.bump_distance):
            raise ValueError(f"material {self.name!r}: bump_distance must be a finite number, got "
                             f"{self.bump_distance!r}")
        self.bump_strength, self.bump_distance = float(self.bump_strength), float(self.bump_distance)
        unknown = sorted(set(self.parameter_images) - set(PARAMETER_MAPS))
        if unknown:
            raise ValueError(f"material {self.name!r}: parameter_images may hold {PARAMETER_MAPS}, got {unknown}")
        _check_choice(f"material {self.name!r}: texture_alpha", self.texture_alpha, TEXTURE_ALPHA_USES)
        if self.image is not None and self.image.combination is not None and self.texture_alpha == "TRANSPARENCY":
            raise ValueError(f"material {self.name!r}: a combination of images gives an opaque colour; its "
                             f"texture_alpha must be ASSOCIATED or STRAIGHT, not TRANSPARENCY")
        self.base_color = np.asarray(self.base_color, dtype=np.float64).reshape(-1)
        if self.base_color.shape[0] == 3:
            self.base_color = np.append(self.base_color, 1.0)
        self.specular_tint = np.asarray(self.specular_tint, dtype=np.float64).reshape(3)
        self.emission_color = np.asarray(self.emission_color, dtype=np.float64).reshape(3)
        for name in ("metallic", "roughness", "specular_ior_level"):
            value = float(getattr(self, name))
            if not (np.isfinite(value) and 0.0 <= value <= 1.0):
                raise ValueError(f"material {self.name!r}: {name} must be in [0, 1], got {value!r}")
            setattr(self, name, value)
        if not (np.isfinite(self.ior) and self.ior > 0):
            raise ValueError(f"material {self.name!r}: ior must be a positive number, got {self.ior!r}")
        self.ior = float(self.ior)
        _check_choice(f"material {self.name!r}: shading", self.shading, SHADING_MODELS)


@dataclass
class Mesh:
    """A triangle mesh in world space.

    Attributes
    ----------
    positions : ndarray (V, 3) float64, world space.
    triangles : ndarray (T, 3) int64, vertex indices, counter-clockwise seen from
        the front.
    uvs : ndarray (T, 3, 2) float64, per-corner UVs.
    material_index : ndarray (T,) int64, index into ``Scene.materials``.
    normals : ndarray (T, 3, 3) float64 or None
        Optional per-corner shading normals in world space (Blender's split
        normals; need not be unit length). When given, DIFFUSE shading interpolates
        them perspective-correctly (smooth shading); when None, the flat geometric
        normal of each triangle is used.
    colors : ndarray (T, 3, 4) float64 or None
        Optional per-corner colours (linear RGBA; Blender's colour attribute read by a
        material's Color Attribute or Attribute node), shown by materials with
        ``color_attribute`` set.
    tangents : ndarray (T, 3, 4) float64 or None
        Optional per-corner tangents for tangent-space normal maps: xyz the world-space
        tangent (Blender's MikkTSpace tangent of the normal map's UV map), w the
        bitangent sign (B = w N x T).
    visible_camera, visible_shadow, visible_diffuse, visible_glossy : bool
        The object's Cycles ray visibility (Object Properties > Visibility > Ray
        Visibility; :data:`MESH_FLAGS`), all True by default. Camera off: the mesh is not
        seen by the camera (not rasterised, no coverage or edges) but still blocks light
        as its other flags say. Shadow off: it blocks no light's shadow ray (lights, area
        lights, an HDRI's key lights). Diffuse off: it does not occlude the world light
        of diffuse reflection (Cycles traces that light with diffuse rays when the world
        is uniform). Glossy off: nothing to simulate beyond that (parasat shows no
        reflections of objects; the specular world term uses the diffuse visibility).
    """

    name: str
    positions: np.ndarray
    triangles: np.ndarray
    uvs: np.ndarray
    material_index: Optional[np.ndarray] = None
    normals: Optional[np.ndarray] = None
    #: Blender's Object > Shading > Shadow Terminator > Geometry Offset (smooth-shaded
    #: triangles' shadow rays near the terminator, see :mod:`parasat.lighting`).
    terminator_offset: float = 0.1
    holdout: bool = False
    colors: Optional[np.ndarray] = None
    tangents: Optional[np.ndarray] = None
    visible_camera: bool = True
    visible_shadow: bool = True
    visible_diffuse: bool = True
    visible_glossy: bool = True

    def __post_init__(self):
        for flag in ("holdout",) + MESH_FLAGS:  # "false" or 0.5 must not make a holdout or hide a mesh
            value = getattr(self, flag)
            if not isinstance(value, (bool, np.bool_)):
                raise ValueError(f"mesh {self.name!r}: {flag} must be True or False, got {value!r:.60}")
            setattr(self, flag, bool(value))
        self.positions = np.asarray(self.positions, dtype=np.float64).reshape(-1, 3)
        self.triangles = np.asarray(self.triangles, dtype=np.int64).reshape(-1, 3)
        self.uvs = np.asarray(self.uvs, dtype=np.float64).reshape(-1, 3, 2)
        t = self.triangles.shape[0]
        if self.material_index is None:
            self.material_index = np.zeros(t, dtype=np.int64)
        self.material_index = np.asarray(self.material_index, dtype=np.int64).reshape(-1)
        if self.uvs.shape[0] != t or self.material_index.shape[0] != t:
            raise ValueError(f"mesh {self.name!r}: {t} triangles but {self.uvs.shape[0]} UV triples and "
                             f"{self.material_index.shape[0]} material indices")
        if self.colors is not None:
            self.colors = np.asarray(self.colors, dtype=np.float64)
            if self.colors.shape != (t, 3, 4) or not np.isfinite(self.colors).all():
                raise ValueError(f"mesh {self.name!r}: colors must be finite, shape ({t}, 3, 4) (RGBA per "
                                 f"triangle corner), got shape {self.colors.shape}")
        if self.tangents is not None:
            self.tangents = np.asarray(self.tangents, dtype=np.float64)
            if self.tangents.shape != (t, 3, 4) or not np.isfinite(self.tangents).all():
                raise ValueError(f"mesh {self.name!r}: tangents must be finite, shape ({t}, 3, 4) (tangent and "
                                 f"bitangent sign per triangle corner), got shape {self.tangents.shape}")
        if self.normals is not None:
            self.normals = np.asarray(self.normals, dtype=np.float64).reshape(-1, 3, 3)
            if self.normals.shape[0] != t:
                raise ValueError(f"mesh {self.name!r}: {t} triangles but {self.normals.shape[0]} normal triples")
        if t and (self.triangles.min() < 0 or self.triangles.max() >= self.positions.shape[0]):
            raise ValueError(f"mesh {self.name!r}: triangle vertex index out of range 0..{self.positions.shape[0] - 1}")


@dataclass
class Light:
    """A light. Direction of SUN, SPOT and AREA is the local -Z of ``matrix_world``.

    ``power`` is Blender's: watts for POINT, SPOT and AREA, irradiance strength (W/m^2)
    for SUN. ``spot_size`` (radians, full cone angle) and ``spot_blend`` for SPOT.
    AREA: ``shape`` (:data:`AREA_SHAPES`), ``size`` (world units along the local X axis;
    both ways for SQUARE and DISK) and ``size_y`` (along Y for RECTANGLE and ELLIPSE), times
    the object's scale (:mod:`parasat.area_lights`).
    """

    type: str = "SUN"
    color: np.ndarray = field(default_factory=lambda: np.ones(3))
    power: float = 1.0
    matrix_world: np.ndarray = field(default_factory=lambda: np.eye(4))
    spot_size: float = np.pi / 4
    spot_blend: float = 0.15
    shape: str = "SQUARE"
    size: float = 1.0
    size_y: float = 1.0
    #: Cycles' ray visibility of the light: it casts shadows, lights diffuse and glossy
    #: reflection.
    cast_shadow: bool = True
    diffuse: bool = True
    glossy: bool = True

    def __post_init__(self):
        self.color = np.asarray(self.color, dtype=np.float64).reshape(3)
        self.matrix_world = np.asarray(self.matrix_world, dtype=np.float64).reshape(4, 4)
        _check_choice("light type", self.type, LIGHT_TYPES)
        _check_choice("area light shape", self.shape, AREA_SHAPES)
        for name in ("cast_shadow", "diffuse", "glossy"):
            if not isinstance(getattr(self, name), (bool, np.bool_)):
                raise ValueError(f"light {name} must be True or False, got {getattr(self, name)!r:.60}")
        for name in ("size", "size_y"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float, np.integer, np.floating)) and np.isfinite(value) and value > 0):
                raise ValueError(f"light {name} must be a positive number of world units, got {value!r}")


@dataclass
class Scene:
    """A camera, meshes, their materials, optional lights and a world: a uniform colour
    (``world_color``) or an HDRI (``environment``)."""

    camera: Camera
    meshes: List[Mesh] = field(default_factory=list)
    materials: List[Material] = field(default_factory=list)
    lights: List[Light] = field(default_factory=list)
    world_color: np.ndarray = field(default_factory=lambda: np.zeros(3))
    name: str = "scene"
    #: Blender's Film > Transparent: uncovered pixels get alpha 0 (and RGB 0) instead
    #: of the opaque world colour; covered pixels are premultiplied by their alpha.
    film_transparent: bool = False
    #: What the exporter found that parasat does not simulate (node, light, modifier ...):
    #: carried into every render plan's warnings.
    warnings: List[str] = field(default_factory=list)
    #: The world's Cycles ray visibility: seen by the camera (else black behind every
    #: surface, alpha 1 with an opaque film), lighting diffuse and glossy reflection.
    world_camera: bool = True
    world_diffuse: bool = True
    world_glossy: bool = True
    #: An equirectangular environment map (Environment Texture into the World's
    #: Background, :mod:`parasat.environment`): when set, the world is the map (seen by
    #: the camera, lighting diffuse and glossy reflection, with the flags above) and
    #: ``world_color`` is only its average radiance (what the plan and limits read).
    environment: Optional[EnvironmentMap] = None

    def __post_init__(self):
        self.world_color = np.asarray(self.world_color, dtype=np.float64).reshape(3)
        if self.environment is not None and not isinstance(self.environment, EnvironmentMap):
            raise ValueError(f"scene environment must be a parasat.environment.EnvironmentMap or None, got "
                             f"{type(self.environment).__name__}")
        for name in ("world_camera", "world_diffuse", "world_glossy"):
            if not isinstance(getattr(self, name), (bool, np.bool_)):
                raise ValueError(f"scene {name} must be True or False, got {getattr(self, name)!r:.60}")

    # ------------------------------------------------------------ persistence
    def save(self, path) -> None:
        """Write the scene to one ``.npz`` file, atomically (temporary file + rename)."""
        save_scene(self, path)

    @staticmethod
    def load(path) -> "Scene":
        """Read a scene written by :meth:`save`."""
        return load_scene(path)


def _camera_header(cam: Camera) -> dict:
    d = {k: getattr(cam, k) for k in ("type", "lens", "sensor_width", "sensor_height", "sensor_fit", "shift_x",
                                       "shift_y", "ortho_scale", "clip_start", "clip_end", "resolution_x",
                                       "resolution_y", "pixel_aspect_x", "pixel_aspect_y")}
    return {k: (v.item() if hasattr(v, "item") else v) for k, v in d.items()}


def _image_header(image: ImageTexture, prefix: str, arrays: dict) -> dict:
    tex = image.texture
    arrays[f"{prefix}_pixels"] = tex.stored_pixels
    entry = {"wrap": tex.wrap, "name": tex.name, "interpolation": image.interpolation,
             "colorspace": image.colorspace, "source": image.source, "alpha_mode": image.alpha_mode}
    if image.srgb_encoded is not None:
        arrays[f"{prefix}_srgb_encoded"] = image.srgb_encoded.stored_pixels
        entry["srgb_encoded_alpha_mode"] = image.srgb_encoded_alpha_mode
    if image.uv_transform is not None:
        entry["uv_transform"] = image.uv_transform.tolist()
    if image.color_ops:
        entry["color_ops"] = [op.to_dict() for op in image.color_ops]
    if image.combination is not None:
        comb = image.combination
        entry["combination"] = {"tree": comb.tree.to_dict(), "uses": list(comb.uses),
                                "layers": [_image_header(im, f"{prefix}_layer{k}", arrays)
                                           for k, im in enumerate(comb.layers, start=1)]}
    return entry


def _combines(image: Optional[ImageTexture]) -> bool:
    return image is not None and image.combination is not None


def _uses_nodes(image: Optional[ImageTexture]) -> bool:
    return image is not None and (image.uv_transform is not None or bool(image.color_ops))


def _image_from_header(im: dict, prefix: str, data) -> ImageTexture:
    tex = Texture(data[f"{prefix}_pixels"], wrap=im["wrap"], name=im["name"])
    encoded = None
    if f"{prefix}_srgb_encoded" in data:
        encoded = Texture(data[f"{prefix}_srgb_encoded"], wrap=im["wrap"], name=im["name"])
    ops = im.get("color_ops", [])
    if not isinstance(ops, list):
        raise ValueError(f"image {im['name']!r}: color_ops must be a list, got {ops!r}")
    combination = None
    if im.get("combination") is not None:
        comb = im["combination"]
        if not isinstance(comb, dict) or not isinstance(comb.get("layers"), list):
            raise ValueError(f"image {im['name']!r}: combination must be an object with a list of layers")
        combination = Combination(layers=tuple(_image_from_header(layer, f"{prefix}_layer{k}", data)
                                               for k, layer in enumerate(comb["layers"], start=1)),
                                  uses=tuple(comb.get("uses", ())), tree=Term.from_dict(comb.get("tree")))
    return ImageTexture(texture=tex, interpolation=im["interpolation"], colorspace=im["colorspace"],
                        source=im["source"], alpha_mode=im.get("alpha_mode", "STRAIGHT"), srgb_encoded=encoded,
                        srgb_encoded_alpha_mode=im.get("srgb_encoded_alpha_mode", "STRAIGHT"),
                        uv_transform=im.get("uv_transform"), color_ops=tuple(ColorOp.from_dict(d) for d in ops),
                        combination=combination)


def _mesh_header(k: int, mesh: Mesh, arrays: dict) -> dict:
    """Header entry of mesh *k*; its arrays go into *arrays* as ``mesh<k>_<field>``."""
    entry = {"name": mesh.name, "terminator_offset": float(getattr(mesh, "terminator_offset", 0.1))}
    if getattr(mesh, "holdout", False):
        entry["holdout"] = True
    entry.update({flag: False for flag in MESH_FLAGS if not getattr(mesh, flag, True)})
    arrays[f"mesh{k}_positions"] = mesh.positions
    arrays[f"mesh{k}_triangles"] = mesh.triangles
    arrays[f"mesh{k}_uvs"] = mesh.uvs
    arrays[f"mesh{k}_material_index"] = mesh.material_index
    for name in ("normals", "colors", "tangents"):
        if getattr(mesh, name, None) is not None:
            arrays[f"mesh{k}_{name}"] = getattr(mesh, name)
    return entry


def _material_header(k: int, mat: Material, arrays: dict) -> dict:
    """Header entry of material *k*; its arrays and images go into *arrays* as
    ``material<k>_<field>``."""
    entry = {"name": mat.name, "shading": mat.shading, "alpha": float(mat.alpha),
             "emission_strength": float(mat.emission_strength), "image": None,
             "texture_alpha": mat.texture_alpha}
    entry.update({name: float(getattr(mat, name, default)) for name, default in PRINCIPLED_DEFAULTS.items()})
    entry["glossy_multiscatter"] = bool(getattr(mat, "glossy_multiscatter", True))
    if getattr(mat, "color_attribute", False):
        entry["color_attribute"] = True
    if getattr(mat, "normal_map", None) is not None:
        entry["normal_map"] = _image_header(mat.normal_map, f"material{k}_normal_map", arrays)
        entry["normal_strength"] = float(mat.normal_strength)
    if getattr(mat, "bump_map", None) is not None:
        entry["bump_map"] = _image_header(mat.bump_map, f"material{k}_bump_map", arrays)
        entry["bump_strength"], entry["bump_distance"] = float(mat.bump_strength), float(mat.bump_distance)
    maps = getattr(mat, "parameter_images", {})
    if maps:
        entry["parameter_images"] = {name: _image_header(im, f"material{k}_{name}", arrays)
                                     for name, im in sorted(maps.items())}
    arrays[f"material{k}_base_color"] = mat.base_color
    arrays[f"material{k}_specular_tint"] = getattr(mat, "specular_tint", np.ones(3))
    arrays[f"material{k}_emission_color"] = getattr(mat, "emission_color", np.zeros(3))
    if mat.image is not None:
        entry["image"] = _image_header(mat.image, f"material{k}", arrays)
        if mat.image.udim_tiles is not None:
            entry["image"]["udim_tiles"] = {str(n): _image_header(t, f"material{k}_tile{n}", arrays)
                                            for n, t in sorted(mat.image.udim_tiles.items())}
    return entry


def save_scene(scene: Scene, path) -> None:
    """Write *scene* to *path* (``.npz``) atomically. See :class:`Scene`."""
    arrays = {"camera_matrix": scene.camera.matrix_world, "world_color": scene.world_color}
    any_holdout = any(getattr(m, "holdout", False) for m in scene.meshes)
    any_nodes = any(_uses_nodes(m.image) or getattr(m, "color_attribute", False)
                    or bool(getattr(m, "parameter_images", {})) or getattr(m, "normal_map", None) is not None
                    for m in scene.materials)
    any_lighting = any(light.type == "AREA" or not all(getattr(light, f) for f in _LIGHT_FLAGS)
                       for light in scene.lights) or not all(getattr(scene, f) for f in _WORLD_FLAGS)
    env = getattr(scene, "environment", None)
    any_bump = any(getattr(m, "bump_map", None) is not None for m in scene.materials)
    any_combination = any(_combines(m.image) or any(map(_combines, getattr(m, "parameter_images", {}).values()))
                          for m in scene.materials)
    any_hidden = any(not getattr(m, flag, True) for m in scene.meshes for flag in MESH_FLAGS)
    version = (FORMAT_VERSION if any_combination or any_hidden
               else _FORMAT_VERSION_ENVIRONMENT if env is not None or any_bump
               else _FORMAT_VERSION_LIGHTING if any_lighting
               else _FORMAT_VERSION_NODES if any_nodes else _FORMAT_VERSION_HOLDOUT if any_holdout
               else _FORMAT_VERSION_PLAIN)
    header = {"format": "parasat-scene", "version": version, "name": scene.name,
              "camera": _camera_header(scene.camera), "meshes": [], "materials": [], "lights": [],
              "film_transparent": bool(getattr(scene, "film_transparent", False)),
              "warnings": [str(w) for w in getattr(scene, "warnings", [])]}
    header.update({f: bool(getattr(scene, f)) for f in _WORLD_FLAGS})
    header["meshes"] = [_mesh_header(k, mesh, arrays) for k, mesh in enumerate(scene.meshes)]
    header["materials"] = [_material_header(k, mat, arrays) for k, mat in enumerate(scene.materials)]
    if env is not None:
        header["environment"] = {"strength": env.strength, "interpolation": env.interpolation, "name": env.name}
        arrays["environment_pixels"] = env.pixels
        arrays["environment_rotation"] = env.rotation
    for k, light in enumerate(scene.lights):
        header["lights"].append({"type": light.type, "power": float(light.power),
                                 "spot_size": float(light.spot_size), "spot_blend": float(light.spot_blend),
                                 "shape": light.shape, "size": float(light.size), "size_y": float(light.size_y),
                                 **{f: bool(getattr(light, f)) for f in _LIGHT_FLAGS}})
        arrays[f"light{k}_color"] = light.color
        arrays[f"light{k}_matrix"] = light.matrix_world
    arrays["header"] = np.frombuffer(json.dumps(header).encode("utf-8"), dtype=np.uint8)

    def write(tmp):
        with open(tmp, "wb") as fh:
            np.savez_compressed(fh, **arrays)

    write_atomic(path, write)


def _header_bool(value, what, path) -> bool:
    """A scene header flag: JSON ``true`` or ``false`` only (no strings, numbers or lists)."""
    if not isinstance(value, bool):
        raise ValueError(f"{path}: {what} must be true or false, got {value!r:.60}")
    return value


def _header_choice(value, choices, what, path) -> str:
    """A scene header enumeration: one of *choices*, exactly (a string)."""
    if not isinstance(value, str) or value not in choices:
        raise ValueError(f"{path}: {what} must be one of {', '.join(choices)}, got {value!r:.60}")
    return value


def _header_udim_number(text, what, path) -> int:
    """A UDIM tile number from a header key: a decimal integer in :data:`UDIM_TILE_RANGE`."""
    lo, hi = UDIM_TILE_RANGE
    if not (isinstance(text, str) and text.isdigit() and lo <= int(text) <= hi):
        raise ValueError(f"{path}: {what}: UDIM tile numbers must be integers {lo}..{hi}, got {text!r:.60}")
    return int(text)


def _check_header_types(header, path) -> None:
    """Refuse scene-header flags and enumerations of the wrong type or value (a string
    ``"false"`` would otherwise turn a mesh into a holdout)."""
    _header_bool(header.get("film_transparent", False), "film_transparent", path)
    _header_choice(header["camera"].get("type", "PERSP"), CAMERA_TYPES, "camera type", path)
    _header_choice(header["camera"].get("sensor_fit", "AUTO"), SENSOR_FITS, "camera sensor_fit", path)
    for k, m in enumerate(header["meshes"]):
        _header_bool(m.get("holdout", False), f"mesh {k} holdout", path)
        for flag in MESH_FLAGS:
            _header_bool(m.get(flag, True), f"mesh {k} {flag}", path)
    for k, m in enumerate(header["materials"]):
        _header_choice(m["shading"], SHADING_MODELS, f"material {k} shading", path)
        _header_choice(m.get("texture_alpha", "TRANSPARENCY"), TEXTURE_ALPHA_USES, f"material {k} texture_alpha",
                       path)
        _header_bool(m.get("glossy_multiscatter", True), f"material {k} glossy_multiscatter", path)
        images = [("image", m["image"])] if m["image"] is not None else []
        if images and images[0][1].get("udim_tiles"):
            for n, tile in images[0][1]["udim_tiles"].items():
                _header_udim_number(n, f"material {k} image", path)
                images.append((f"image tile {n}", tile))
        for label, im in images:
            _header_choice(im["interpolation"], INTERPOLATIONS, f"material {k} {label} interpolation", path)
            _header_choice(im.get("alpha_mode", "STRAIGHT"), ALPHA_MODES, f"material {k} {label} alpha_mode", path)
    for k, li in enumerate(header["lights"]):
        _header_choice(li["type"], LIGHT_TYPES, f"light {k} type", path)
        _header_choice(li.get("shape", "SQUARE"), AREA_SHAPES, f"light {k} shape", path)
        for flag in _LIGHT_FLAGS:
            _header_bool(li.get(flag, True), f"light {k} {flag}", path)
    for flag in _WORLD_FLAGS:
        _header_bool(header.get(flag, True), flag, path)


def _mesh_from_header(k: int, m: dict, data) -> Mesh:
    """Mesh *k* from its header entry *m* and the ``mesh<k>_<field>`` arrays of *data*."""
    mesh = Mesh(name=m["name"], positions=data[f"mesh{k}_positions"], triangles=data[f"mesh{k}_triangles"],
                uvs=data[f"mesh{k}_uvs"], material_index=data[f"mesh{k}_material_index"],
                normals=data[f"mesh{k}_normals"] if f"mesh{k}_normals" in data else None,
                terminator_offset=m.get("terminator_offset", 0.1), holdout=bool(m.get("holdout", False)),
                **{flag: m.get(flag, True) for flag in MESH_FLAGS})
    if f"mesh{k}_colors" in data or f"mesh{k}_tangents" in data:
        mesh.colors = data[f"mesh{k}_colors"] if f"mesh{k}_colors" in data else None
        mesh.tangents = data[f"mesh{k}_tangents"] if f"mesh{k}_tangents" in data else None
        mesh.__post_init__()
    return mesh


def _material_from_header(k: int, m: dict, data, path) -> Material:
    """Material *k* from its header entry *m* and the ``material<k>_<field>`` arrays and
    images of *data* (a ValueError naming *path* for a malformed entry)."""
    image = None
    if m["image"] is not None:
        im = m["image"]
        image = _image_from_header(im, f"material{k}", data)
        if im.get("udim_tiles"):
            image.udim_tiles = {int(n): _image_from_header(t, f"material{k}_tile{n}", data)
                                for n, t in im["udim_tiles"].items()}
    # PRINCIPLED parameters: absent from files written before they existed (defaults)
    extra = {name: m.get(name, default) for name, default in PRINCIPLED_DEFAULTS.items()}
    extra["glossy_multiscatter"] = bool(m.get("glossy_multiscatter", True))
    if m.get("color_attribute", False) is not False:
        if m["color_attribute"] is not True:
            raise ValueError(f"{path}: material {m['name']!r}: color_attribute must be true or false, "
                             f"got {m['color_attribute']!r}")
        extra["color_attribute"] = True
    if m.get("normal_map") is not None:
        extra["normal_map"] = _image_from_header(m["normal_map"], f"material{k}_normal_map", data)
        extra["normal_strength"] = float(m.get("normal_strength", 1.0))
    if m.get("bump_map") is not None:
        extra["bump_map"] = _image_from_header(m["bump_map"], f"material{k}_bump_map", data)
        extra["bump_strength"] = float(m.get("bump_strength", 1.0))
        extra["bump_distance"] = float(m.get("bump_distance", 1.0))
    maps = m.get("parameter_images", {})
    if not isinstance(maps, dict):
        raise ValueError(f"{path}: material {m['name']!r}: parameter_images must be an object, got {maps!r}")
    if maps:
        extra["parameter_images"] = {name: _image_from_header(im, f"material{k}_{name}", data)
                                     for name, im in maps.items()}
    for name, default in (("specular_tint", np.ones(3)), ("emission_color", np.zeros(3))):
        extra[name] = data[f"material{k}_{name}"] if f"material{k}_{name}" in data else default
    return Material(name=m["name"], base_color=data[f"material{k}_base_color"], image=image, shading=m["shading"],
                    alpha=m["alpha"], emission_strength=m["emission_strength"],
                    texture_alpha=m.get("texture_alpha", "TRANSPARENCY"), **extra)


def load_scene(path) -> Scene:
    """Read a ``.npz`` scene written by :func:`save_scene`.

    Flags (``holdout``, ``film_transparent``, ``glossy_multiscatter``) must be JSON
    booleans and enumerations (camera type and sensor fit, shading, texture alpha,
    interpolation, alpha mode, light type) one of their values exactly; UDIM tile
    numbers integers 1001..2000.

    Raises
    ------
    ValueError
        If the file is not a regular file or not a parasat scene, its format
        version is newer than this parasat understands, or a header value has the
        wrong type or is out of its range (the message names it).
    """
    try:
        mode = os.stat(os.fspath(path)).st_mode
    except FileNotFoundError:
        raise FileNotFoundError(f"scene file not found: {path}") from None
    if not stat.S_ISREG(mode):  # np.load would block on a FIFO
        raise ValueError(f"{path}: not a regular file (a directory, FIFO or device)")
    with np.load(os.fspath(path), allow_pickle=False) as data:
        if "header" not in data:
            raise ValueError(f"{path}: not a parasat scene (no header entry)")
        header = json.loads(bytes(data["header"]).decode("utf-8"))
        if header.get("format") != "parasat-scene":
            raise ValueError(f"{path}: not a parasat scene")
        if header.get("version", 0) > FORMAT_VERSION:
            raise ValueError(f"{path}: scene format version {header['version']} is newer than this parasat "
                             f"supports ({FORMAT_VERSION}); upgrade parasat")
        _check_header_types(header, path)
        camera = Camera(matrix_world=data["camera_matrix"], **header["camera"])
        meshes = [_mesh_from_header(k, m, data) for k, m in enumerate(header["meshes"])]
        materials = [_material_from_header(k, m, data, path) for k, m in enumerate(header["materials"])]
        lights = [Light(type=li["type"], color=data[f"light{k}_color"], power=li["power"],
                        matrix_world=data[f"light{k}_matrix"], spot_size=li["spot_size"],
                        spot_blend=li["spot_blend"], shape=li.get("shape", "SQUARE"), size=li.get("size", 1.0),
                        size_y=li.get("size_y", 1.0), **{f: li.get(f, True) for f in _LIGHT_FLAGS})
                  for k, li in enumerate(header["lights"])]
        return Scene(camera=camera, meshes=meshes, materials=materials, lights=lights,
                     world_color=data["world_color"], name=header.get("name", "scene"),
                     film_transparent=bool(header.get("film_transparent", False)),
                     **{f: header.get(f, True) for f in _WORLD_FLAGS},
                     warnings=[str(w) for w in header.get("warnings", [])],
                     environment=_environment_from_header(header, data, path))


def _environment_from_header(header, data, path) -> Optional[EnvironmentMap]:
    """The scene's environment map (None when the header has none); a ValueError naming
    *path* for a malformed entry."""
    entry = header.get("environment")
    if entry is None:
        return None
    if not isinstance(entry, dict) or "environment_pixels" not in data or "environment_rotation" not in data:
        raise ValueError(f"{path}: the environment entry is malformed (an object with its pixels and rotation)")
    strength = entry.get("strength", 1.0)
    if isinstance(strength, bool) or not isinstance(strength, (int, float)):
        raise ValueError(f"{path}: environment strength must be a number, got {strength!r:.60}")
    try:
        return EnvironmentMap(pixels=data["environment_pixels"], rotation=data["environment_rotation"],
                              strength=float(strength), interpolation=entry.get("interpolation", "Linear"),
                              name=str(entry.get("name", "environment")))
    except ValueError as exc:
        raise ValueError(f"{path}: {exc}") from None


def apply_occluders(scene: Scene, mode: str) -> Scene:
    """A copy of *scene* with its other meshes set up for occluder *mode*.

    ``meshes[0]`` is the main mesh (the add-on puts the active object there) and is
    always rendered. The other meshes:

    * ``"none"``: dropped (the main mesh alone, as before occluders existed);
    * ``"holdout"``: kept with ``holdout=True`` (they hide what is behind them and
      leave a hole, RGBA 0, where they are the nearest surface);
    * ``"render"``: kept with ``holdout=False`` (rendered with their own materials).

    Parameters
    ----------
    scene : Scene
    mode : {"none", "holdout", "render"}

    Returns
    -------
    Scene
        A shallow copy (meshes are new :class:`Mesh` objects sharing the arrays).

    Raises
    ------
    ValueError
        On an unknown mode, or a scene without meshes.
    """
    if mode not in OCCLUDER_MODES:
        raise ValueError(f"occluders must be one of {', '.join(OCCLUDER_MODES)}, got {mode!r}")
    if not scene.meshes:
        raise ValueError("occluders: the scene has no mesh")
    main = dataclasses.replace(scene.meshes[0], holdout=False)
    others = [] if mode == "none" else [dataclasses.replace(m, holdout=(mode == "holdout"))
                                        for m in scene.meshes[1:]]
    return dataclasses.replace(scene, meshes=[main] + others)
