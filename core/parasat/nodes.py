"""Texture-space node chains: what a material's nodes do to an image between its UV and the shader.

Two kinds of node are simulated exactly, as the filter allows:

* **Coordinates.** A Mapping node (types POINT, TEXTURE, VECTOR; location, rotation in
  radians XYZ Euler, scale) between the UV and an Image Texture's Vector is an affine
  map of the UV (the UV's third coordinate is 0 and the image reads x and y), stored
  as a 2 x 3 matrix ``[A | b]``: ``image_uv = A uv + b`` (:func:`mapping_uv_transform`).
  An affine map of the UV is affine across every triangle, so the footprint's centre
  and Jacobian transform with it and the filtered average is exactly the same
  integral: the renderer applies it to the material's corner UVs
  (:func:`transform_uvs`).
* **Per-texel colour chains.** Nodes between the Image Texture's Color and the shader
  that depend on that image and constants only (Mix with a constant colour and factor,
  every blend mode; Invert; Gamma; Bright/Contrast; Hue/Saturation/Value; RGB to BW; Color
  Ramp, as Cycles' 257-entry table) are a
  function ``f`` of the texel colour, described by a tuple of :class:`ColorOp` and
  evaluated by :func:`apply_color_ops` (vectorised over (n, 3) linear RGB, Cycles'
  formulas). The renderer filters ``f(texel)`` (a derived table), which is exactly
  Cycles' pixel average of ``f`` for Closest interpolation; for Linear interpolation
  of magnified pixels ``f`` is applied after the bilinear lookup, as Cycles does; for
  minified Linear pixels the average of ``f(texel)`` stands for the average of
  ``f(bilinear)``, which differs by the convexity of ``f`` between neighbouring texels
  (0 for the linear ops: MIX, ADD, MULTIPLY, SUBTRACT, SCREEN, LINEAR_LIGHT, Invert,
  Bright/Contrast without clamping at 0).

Colours are linear RGB; alpha is not changed by the ops. Where the image's alpha is the
surface's opacity the ops act on the straight colour (Cycles' Color output when the Alpha
output is used), otherwise on the colour the Color output gives.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Optional, Sequence, Tuple

import numpy as np

#: Blend modes of the Mix (colour) / MixRGB node, Blender's identifiers.
BLEND_MODES = ("MIX", "DARKEN", "MULTIPLY", "BURN", "LIGHTEN", "SCREEN", "DODGE", "ADD", "OVERLAY", "SOFT_LIGHT",
               "LINEAR_LIGHT", "DIFFERENCE", "EXCLUSION", "SUBTRACT", "DIVIDE", "HUE", "SATURATION", "COLOR", "VALUE")

#: The per-texel operations :class:`ColorOp` describes.
OP_KINDS = ("MIX", "INVERT", "GAMMA", "BRIGHT_CONTRAST", "HUE_SAT", "RGB_TO_BW", "RAMP", "CHANNEL", "MATH",
            "MAP_RANGE", "CLAMP", "CURVES", "COMBINE", "FLOAT_CURVE", "MIX_OF", "IMAGE")

#: The op kinds with branches (:attr:`ColorOp.branches`).
BRANCHED_KINDS = ("COMBINE", "MIX_OF")

#: Map Range interpolations on a float (Blender's identifiers).
MAP_RANGE_TYPES = ("LINEAR", "STEPPED", "SMOOTHSTEP", "SMOOTHERSTEP")

#: Math node operations simulated on a float (Blender's identifiers). The order is part of the
#: scene format (:attr:`ColorOp.values` holds the index): new operations are appended.
MATH_OPERATIONS = ("ADD", "SUBTRACT", "MULTIPLY", "DIVIDE", "POWER", "MINIMUM", "MAXIMUM",
                   "MULTIPLY_ADD", "LOGARITHM", "SQRT", "INVERSE_SQRT", "ABSOLUTE", "EXPONENT", "RADIANS", "DEGREES",
                   "LESS_THAN", "GREATER_THAN", "SIGN", "COMPARE", "SMOOTH_MIN", "SMOOTH_MAX",
                   "ROUND", "FLOOR", "CEIL", "TRUNC", "FRACT", "MODULO", "FLOORED_MODULO", "WRAP", "SNAP", "PINGPONG",
                   "SINE", "COSINE", "TANGENT", "ARCSINE", "ARCCOSINE", "ARCTANGENT", "ARCTAN2", "SINH", "COSH", "TANH")

#: How many of the Math node's three inputs each operation reads (the others are unused).
MATH_ARITY = {**{name: 1 for name in ("SQRT", "INVERSE_SQRT", "ABSOLUTE", "EXPONENT", "RADIANS", "DEGREES", "SIGN",
                                      "ROUND", "FLOOR", "CEIL", "TRUNC", "FRACT", "SINE", "COSINE", "TANGENT",
                                      "ARCSINE", "ARCCOSINE", "ARCTANGENT", "SINH", "COSH", "TANH")},
              **{name: 3 for name in ("MULTIPLY_ADD", "COMPARE", "SMOOTH_MIN", "SMOOTH_MAX", "WRAP")}}

#: Combine Color modes (Blender's identifiers; Combine RGB is RGB).
COMBINE_MODES = ("RGB", "HSV", "HSL")

#: Entries of the RGB Curves table the add-on samples (``i / (n - 1)`` across the curves' x
#: range, as Cycles tabulates the node): any size of at least 2 is accepted.
CURVE_TABLE_SIZE = 257

#: Scene-linear (Rec.709) luminance weights: Cycles' colour -> float conversion (a Color
#: output into a float input, RGB to BW), the Y row of the colour configuration's scene
#: linear -> XYZ matrix. These are Blender 3.4's and 4.5's (measured against Cycles 4.5 to
#: 1.4e-6); Blender 5.0's configuration gives (0.2126390, 0.7151691, 0.0721927): the add-on
#: passes the running Blender's own (:attr:`ColorOp.luminance`).
LUMINANCE = (0.2126729, 0.7151522, 0.0721750)

#: Entries of Cycles' Color Ramp table (the ramp evaluated at i / 256, i = 0 .. 256): the size
#: that reproduces Cycles 4.5 to 3e-6 (256 entries differ by 3.5e-4, the exact ramp by 3.6e-4).
RAMP_TABLE_SIZE = 257

#: Mapping node vector types that are affine in the UV.
MAPPING_TYPES = ("POINT", "TEXTURE", "VECTOR")


@dataclass(frozen=True)
class ColorOp:
    """One per-texel colour operation (a node with the image colour on one input).

    Attributes
    ----------
    kind : {"MIX", "INVERT", "GAMMA", "BRIGHT_CONTRAST", "HUE_SAT"}
    factor : float
        The node's Fac / Factor (MIX, INVERT, HUE_SAT). INVERT and HUE_SAT clamp it to
        [0, 1]; MIX uses it as given (the translator clamps it where the node's
        ``clamp_factor`` is on).
    blend : str
        MIX only: one of :data:`BLEND_MODES`.
    color : tuple of 3 floats
        MIX only: the constant colour on the input that is not the image (linear RGB).
    image_first : bool
        MIX only: True if the image is the first input (A / Color1), False if the second.
    clamp : bool
        MIX only: clamp the result to [0, 1] (``clamp_result`` / ``use_clamp``).
    values : tuple of floats
        GAMMA: (gamma,); BRIGHT_CONTRAST: (bright, contrast); HUE_SAT: (hue, saturation, value);
        RAMP: (interpolate, then the RGB of :data:`RAMP_TABLE_SIZE` entries): the Color
        Ramp as Cycles tabulates it (``color_ramp.evaluate(i / 256)``), read at the
        luminance of the incoming colour, linearly between entries unless the ramp is
        CONSTANT (interpolate 0). RGB_TO_BW: none. CHANNEL: (index,), one channel of
        the colour (Separate Color's Red, Green or Blue) on all three. On a float (the
        three channels equal, after RGB_TO_BW or CHANNEL): MATH (operation index in
        :data:`MATH_OPERATIONS`, the constant operand, 1 if the float is the first
        operand else 0, 1 to clamp to [0, 1] else 0; or, for every operation, the index,
        the three inputs' constants, the index 0 .. 2 of the input the float arrives on and
        the clamp flag: 6 values, the form the op keeps); MAP_RANGE (from min, from max, to
        min, to max, 1 to clamp else 0; linear; or 7 values: then the interpolation index in
        :data:`MAP_RANGE_TYPES` and the steps); CLAMP (min, max; min-max; or 3 values: then 1
        for the RANGE type, which swaps min > max). FLOAT_CURVE (Float Curve, ``factor`` its
        Fac): as CURVES with a table of floats. CHANNEL may take a second value, the
        Separate Color mode's index in :data:`COMBINE_MODES` (HSV, HSL channels). CURVES (RGB
        Curves, ``factor`` its Fac): (min x, max x, 1 to extrapolate beyond the curves' ends
        else 0, then the RGB of n >= 2 table entries ``R(C(x)), G(C(x)), B(C(x))`` at ``x =
        min x + i / (n - 1) (max x - min x)``), each channel looked up in its own column as
        Cycles does. COMBINE (Combine Color): (mode index in :data:`COMBINE_MODES`, then the
        three inputs' constants); see ``branches``.
        MIX_OF (a Mix whose factor or both colours come from the image; ``factor``, ``blend``
        and ``clamp`` as MIX): (1 to clamp the factor to [0, 1] else 0, the constant A
        colour's RGB, the constant B colour's RGB); see ``branches``.
    branches : tuple of 3 tuples of ColorOp
        COMBINE: per input (R/H, G/S, B/L), the ops that give it from the incoming colour
        (e.g. CHANNEL then MATH; their first channel is used), or () for the constant.
        MIX_OF: the ops giving the factor (first channel), A and B from the incoming
        colour, or () for the constant; IMAGE (no values) is the incoming colour as it is.
    luminance : tuple of 3 floats
        RGB_TO_BW and RAMP: the colour -> float weights (default :data:`LUMINANCE`).
    """

    kind: str
    factor: float = 1.0
    blend: str = "MIX"
    color: Tuple[float, float, float] = (0.0, 0.0, 0.0)
    image_first: bool = True
    clamp: bool = False
    values: Tuple[float, ...] = field(default_factory=tuple)
    luminance: Tuple[float, float, float] = LUMINANCE
    branches: Tuple[Tuple["ColorOp", ...], ...] = ()

    def __post_init__(self):
        if self.kind not in OP_KINDS:
            raise ValueError(f"colour op kind must be one of {OP_KINDS}, got {self.kind!r}")
        if self.blend not in BLEND_MODES:
            raise ValueError(f"Mix blend mode must be one of {BLEND_MODES}, got {self.blend!r}")
        if len(tuple(self.luminance)) != 3:
            raise ValueError(f"colour op {self.kind}: luminance must have 3 weights, got {self.luminance!r}")
        numbers = (self.factor, *self.color, *self.values, *self.luminance)
        if not all(np.isfinite(float(v)) for v in numbers):
            raise ValueError(f"colour op {self.kind}: every value must be a finite number, got {numbers}")
        self._check_counts()
        object.__setattr__(self, "color", tuple(float(c) for c in self.color))
        object.__setattr__(self, "values", tuple(float(v) for v in self.values))
        object.__setattr__(self, "luminance", tuple(float(v) for v in self.luminance))
        if self.kind == "CHANNEL" and self.values[0] not in (0.0, 1.0, 2.0):
            raise ValueError(f"colour op CHANNEL: the channel must be 0, 1 or 2, got {self.values[0]!r}")
        if self.kind == "CHANNEL" and len(self.values) == 2 and self.values[1] not in (0.0, 1.0, 2.0):
            raise ValueError(f"colour op CHANNEL: the mode must index {COMBINE_MODES}, got {self.values[1]!r}")
        if self.kind == "MAP_RANGE" and len(self.values) == 7 and self.values[5] not in range(len(MAP_RANGE_TYPES)):
            raise ValueError(f"colour op MAP_RANGE: the interpolation must index {MAP_RANGE_TYPES}, got "
                             f"{self.values[5]!r}")
        if self.kind == "MATH":
            self._check_math()
        if self.kind in BRANCHED_KINDS:
            self._check_branches()
        elif self.branches:
            raise ValueError(f"colour op {self.kind}: only {' and '.join(BRANCHED_KINDS)} have branches")

    def _check_counts(self):
        """ValueError unless ``values`` has the kind's number of entries."""
        n = len(self.values)
        if self.kind == "CURVES":
            if n < 3 + 6 or (n - 3) % 3:
                raise ValueError(f"colour op CURVES takes 3 values and an RGB table of at least 2 entries, got {n}")
            return
        if self.kind == "FLOAT_CURVE":
            if n < 3 + 2:
                raise ValueError(f"colour op FLOAT_CURVE takes 3 values and a table of at least 2 entries, got {n}")
            return
        if (self.kind, n) in (("MATH", 4), ("MATH", 6), ("MAP_RANGE", 7), ("CLAMP", 3), ("CHANNEL", 2)):
            return
        wanted = {"GAMMA": 1, "BRIGHT_CONTRAST": 2, "HUE_SAT": 3, "RAMP": 1 + 3 * RAMP_TABLE_SIZE,
                  "CHANNEL": 1, "MATH": 6, "MAP_RANGE": 5, "CLAMP": 2, "COMBINE": 4, "MIX_OF": 7}.get(self.kind, 0)
        if n != wanted:
            raise ValueError(f"colour op {self.kind} takes {wanted} value(s), got {n}")

    def _check_math(self):
        """ValueError on a bad operation or input index; the 4-value form becomes the 6-value one."""
        if self.values[0] not in range(len(MATH_OPERATIONS)):
            raise ValueError(f"colour op MATH: the operation must index {MATH_OPERATIONS}, got {self.values[0]!r}")
        if len(self.values) == 4:  # (operation, other, float first, clamp)
            operation, other, first, clamp = self.values
            object.__setattr__(self, "values", (operation, other, other, 0.0, 0.0 if first else 1.0, clamp))
        if self.values[4] not in (0.0, 1.0, 2.0):
            raise ValueError(f"colour op MATH: the float's input must be 0, 1 or 2, got {self.values[4]!r}")

    def _check_branches(self):
        """ValueError on a bad Combine Color mode or branches."""
        if self.kind == "COMBINE" and self.values[0] not in range(len(COMBINE_MODES)):
            raise ValueError(f"colour op COMBINE: the mode must index {COMBINE_MODES}, got {self.values[0]!r}")
        branches = tuple(tuple(b) for b in self.branches) if self.branches else ((), (), ())
        if len(branches) != 3 or not all(isinstance(op, ColorOp) for b in branches for op in b):
            raise ValueError(f"colour op {self.kind}: branches must be 3 sequences of ColorOp, got "
                             f"{self.branches!r:.80}")
        object.__setattr__(self, "branches", branches)

    def to_dict(self) -> dict:
        """A JSON-serialisable description (inverse of :meth:`from_dict`)."""
        out = {"kind": self.kind, "factor": float(self.factor), "blend": self.blend, "color": list(self.color),
               "image_first": bool(self.image_first), "clamp": bool(self.clamp), "values": list(self.values),
               "luminance": list(self.luminance)}
        if self.kind in BRANCHED_KINDS:
            out["branches"] = [[op.to_dict() for op in branch] for branch in self.branches]
        return out

    @classmethod
    def from_dict(cls, d: dict) -> "ColorOp":
        """The op a :meth:`to_dict` description (e.g. from a scene file) gives; ValueError if malformed."""
        if not isinstance(d, dict) or "kind" not in d:
            raise ValueError(f"a colour op must be an object with a 'kind', got {d!r}")
        unknown = set(d) - {"kind", "factor", "blend", "color", "image_first", "clamp", "values", "luminance",
                            "branches"}
        if unknown:
            raise ValueError(f"colour op {d.get('kind')!r}: unknown field(s) {sorted(unknown)}")
        for name in ("image_first", "clamp"):
            if name in d and not isinstance(d[name], bool):
                raise ValueError(f"colour op {d['kind']!r}: {name} must be true or false, got {d[name]!r}")
        color = tuple(d.get("color", (0.0, 0.0, 0.0)))
        if len(color) != 3:
            raise ValueError(f"colour op {d['kind']!r}: color must have 3 components, got {color!r}")
        branches = d.get("branches", [])
        if not isinstance(branches, list) or not all(isinstance(b, list) for b in branches):
            raise ValueError(f"colour op {d['kind']!r}: branches must be a list of lists, got {branches!r:.80}")
        return cls(kind=d["kind"], factor=float(d.get("factor", 1.0)), blend=d.get("blend", "MIX"), color=color,
                   image_first=d.get("image_first", True), clamp=d.get("clamp", False),
                   values=tuple(d.get("values", ())), luminance=tuple(d.get("luminance", LUMINANCE)),
                   branches=tuple(tuple(cls.from_dict(op) for op in b) for b in branches))

    def describe(self) -> str:
        """A short name for plans and messages, e.g. ``Mix MULTIPLY (0.6)``."""
        if self.kind == "MIX":
            return f"Mix {self.blend} ({self.factor:g})"
        names = {"INVERT": "Invert", "GAMMA": "Gamma", "BRIGHT_CONTRAST": "Bright/Contrast", "HUE_SAT": "Hue/Sat/Value",
                 "RGB_TO_BW": "RGB to BW", "RAMP": "Color Ramp", "CHANNEL": "Separate Color", "MAP_RANGE": "Map Range",
                 "CLAMP": "Clamp", "CURVES": "RGB Curves", "FLOAT_CURVE": "Float Curve", "IMAGE": "image"}
        if self.kind == "MATH":
            return f"Math {MATH_OPERATIONS[int(self.values[0])]}"
        if self.kind == "COMBINE":
            parts = [" -> ".join(op.describe() for op in b) if b else f"{self.values[1 + k]:g}"
                     for k, b in enumerate(self.branches)]
            return f"Combine {COMBINE_MODES[int(self.values[0])]} ({'; '.join(parts)})"
        if self.kind == "MIX_OF":
            parts = [" -> ".join(op.describe() for op in b) if b else const
                     for b, const in zip(self.branches, (f"{self.factor:g}", "colour", "colour"))]
            return f"Mix {self.blend} (factor {parts[0]}; A {parts[1]}; B {parts[2]})"
        return names[self.kind]


# --- colour helpers (Cycles' conventions) ---------------------------------------------------

def rgb_to_hsv(rgb) -> np.ndarray:
    """Linear RGB (n, 3) -> HSV (n, 3), hue in [0, 1), as Cycles' ``rgb_to_hsv``."""
    rgb = np.asarray(rgb, dtype=np.float64)
    cmax, cmin = rgb.max(axis=1), rgb.min(axis=1)
    delta = cmax - cmin
    v = cmax
    s = np.where(cmax != 0.0, delta / np.where(cmax != 0.0, cmax, 1.0), 0.0)
    safe = np.where(delta != 0.0, delta, 1.0)
    c = (cmax[:, None] - rgb) / safe[:, None]
    r, g = rgb[:, 0], rgb[:, 1]
    h = np.where(r == cmax, c[:, 2] - c[:, 1], np.where(g == cmax, 2.0 + c[:, 0] - c[:, 2], 4.0 + c[:, 1] - c[:, 0]))
    h = h / 6.0
    h = np.where(h < 0.0, h + 1.0, h)
    h = np.where(s != 0.0, h, 0.0)
    return np.stack([h, s, v], axis=1)


def hsv_to_rgb(hsv) -> np.ndarray:
    """HSV (n, 3) -> linear RGB (n, 3), as Cycles' ``hsv_to_rgb``."""
    hsv = np.asarray(hsv, dtype=np.float64)
    h, s, v = hsv[:, 0], hsv[:, 1], hsv[:, 2]
    h6 = np.where(h == 1.0, 0.0, h) * 6.0
    i = np.floor(h6)
    f = h6 - i
    p, q, t = v * (1.0 - s), v * (1.0 - s * f), v * (1.0 - s * (1.0 - f))
    i = np.where((i >= 0.0) & (i <= 4.0), i, 5.0).astype(np.int64)  # Cycles: any other sextant is the sixth
    table = np.stack([np.stack([v, t, p], 1), np.stack([q, v, p], 1), np.stack([p, v, t], 1),
                      np.stack([p, q, v], 1), np.stack([t, p, v], 1), np.stack([v, p, q], 1)], axis=0)
    out = table[i, np.arange(h.size)]
    return np.where((s == 0.0)[:, None], v[:, None], out)


def _lerp(a, b, t):
    return (1.0 - t) * a + t * b


def _hsv_blend(c1, c2, t, mode):
    """Cycles' HUE, SATURATION, COLOR and VALUE mixes; *t* (n, 1)."""
    hsv1, hsv2 = rgb_to_hsv(c1), rgb_to_hsv(c2)
    if mode == "VALUE":
        hsv1[:, 2] = _lerp(hsv1[:, 2], hsv2[:, 2], t[:, 0])
        return hsv_to_rgb(hsv1)
    if mode == "SATURATION":
        grey = hsv1[:, 1] == 0.0
        hsv1[:, 1] = _lerp(hsv1[:, 1], hsv2[:, 1], t[:, 0])
        return np.where(grey[:, None], c1, hsv_to_rgb(hsv1))
    coloured = hsv2[:, 1] != 0.0  # HUE, COLOR: nothing happens where the constant is grey
    hsv1[:, 0] = hsv2[:, 0]
    if mode == "COLOR":
        hsv1[:, 1] = hsv2[:, 1]
    return np.where(coloured[:, None], _lerp(c1, hsv_to_rgb(hsv1), t), c1)


def _dodge(c1, c2, t):
    tmp = 1.0 - t * c2
    quotient = c1 / np.where(tmp > 0.0, tmp, 1.0)
    out = np.where(tmp <= 0.0, 1.0, np.minimum(quotient, 1.0))
    return np.where(c1 != 0.0, out, c1)


def _burn(c1, c2, t):
    tmp = (1.0 - t) + t * c2
    value = 1.0 - (1.0 - c1) / np.where(tmp > 0.0, tmp, 1.0)
    return np.where(tmp <= 0.0, 0.0, np.clip(value, 0.0, 1.0))


def _blend(mode, c1, c2, t):
    """Cycles' ``svm_mix`` of colours c1 (A) and c2 (B), factor t (n, 1): (n, 3)."""
    tm = 1.0 - t
    simple = {
        "MIX": lambda: _lerp(c1, c2, t),
        "ADD": lambda: _lerp(c1, c1 + c2, t),
        "MULTIPLY": lambda: _lerp(c1, c1 * c2, t),
        "SUBTRACT": lambda: _lerp(c1, c1 - c2, t),
        "SCREEN": lambda: 1.0 - (tm + t * (1.0 - c2)) * (1.0 - c1),
        "DIFFERENCE": lambda: _lerp(c1, np.abs(c1 - c2), t),
        "EXCLUSION": lambda: np.maximum(_lerp(c1, c1 + c2 - 2.0 * c1 * c2, t), 0.0),
        "DARKEN": lambda: _lerp(c1, np.minimum(c1, c2), t),
        "LIGHTEN": lambda: _lerp(c1, np.maximum(c1, c2), t),
        "LINEAR_LIGHT": lambda: c1 + t * (2.0 * c2 - 1.0),
        "DIVIDE": lambda: np.where(c2 != 0.0, tm * c1 + t * c1 / np.where(c2 != 0.0, c2, 1.0), c1),
        "OVERLAY": lambda: np.where(c1 < 0.5, c1 * (tm + 2.0 * t * c2), 1.0 - (tm + 2.0 * t * (1.0 - c2)) * (1.0 - c1)),
        "SOFT_LIGHT": lambda: tm * c1 + t * ((1.0 - c1) * c2 * c1 + c1 * (1.0 - (1.0 - c2) * (1.0 - c1))),
        "DODGE": lambda: _dodge(c1, c2, t),
        "BURN": lambda: _burn(c1, c2, t),
    }
    if mode in simple:
        return simple[mode]()
    return _hsv_blend(c1, c2, t, mode)


def _apply_one(op: ColorOp, rgb: np.ndarray) -> np.ndarray:
    fac = op.factor if op.kind == "MIX" else min(max(op.factor, 0.0), 1.0)  # Mix: clamped by the node's setting
    if op.kind == "MIX":
        const = np.broadcast_to(np.asarray(op.color, dtype=np.float64), rgb.shape)
        c1, c2 = (rgb, const) if op.image_first else (const, rgb)
        out = _blend(op.blend, c1, c2, np.full((rgb.shape[0], 1), fac))
        return np.clip(out, 0.0, 1.0) if op.clamp else out
    if op.kind == "INVERT":
        return _lerp(rgb, 1.0 - rgb, fac)
    if op.kind == "GAMMA":
        gamma = op.values[0]
        positive = rgb > 0.0
        return np.where(positive, np.power(np.where(positive, rgb, 1.0), gamma), rgb)
    if op.kind == "BRIGHT_CONTRAST":
        bright, contrast = op.values
        return np.maximum((1.0 + contrast) * rgb + (bright - 0.5 * contrast), 0.0)
    if op.kind == "RGB_TO_BW":
        return np.repeat((rgb @ np.asarray(op.luminance))[:, None], 3, axis=1)
    if op.kind == "RAMP":
        return _ramp_lookup(op.values, rgb @ np.asarray(op.luminance))
    if op.kind == "CHANNEL":
        mode = COMBINE_MODES[int(op.values[1])] if len(op.values) == 2 else "RGB"
        space = rgb_to_hsv(rgb) if mode == "HSV" else rgb_to_hsl(rgb) if mode == "HSL" else rgb
        return np.repeat(space[:, int(op.values[0])][:, None], 3, axis=1)
    if op.kind == "FLOAT_CURVE":
        v = rgb[:, 0]
        curve = _curves_lookup(op.values, np.repeat(v[:, None], 3, axis=1), columns=1)[:, 0]
        return np.repeat(_lerp(v, curve, fac)[:, None], 3, axis=1)
    if op.kind in ("MATH", "MAP_RANGE", "CLAMP"):
        return np.repeat(_float_op(op, rgb[:, 0])[:, None], 3, axis=1)
    if op.kind == "CURVES":
        return _lerp(rgb, _curves_lookup(op.values, rgb), fac)
    if op.kind == "COMBINE":
        return _combine(op, rgb)
    if op.kind == "MIX_OF":
        return _mix_of(op, rgb)
    if op.kind == "IMAGE":
        return rgb
    hue, saturation, value = op.values  # HUE_SAT
    hsv = rgb_to_hsv(rgb)
    hsv[:, 0] = np.mod(hsv[:, 0] + hue + 0.5, 1.0)
    hsv[:, 1] = np.clip(hsv[:, 1] * saturation, 0.0, 1.0)
    hsv[:, 2] = hsv[:, 2] * value
    return np.maximum(_lerp(rgb, hsv_to_rgb(hsv), fac), 0.0)


def _safe_divide(a, b):
    return np.where(b != 0.0, a / np.where(b != 0.0, b, 1.0), 0.0)


def _float_op(op: ColorOp, v) -> np.ndarray:
    """Cycles' Math (svm_math), Map Range (linear) and Clamp (min-max) on floats *v* (n,)."""
    if op.kind == "CLAMP":
        lo, hi = op.values[:2]
        if len(op.values) == 3 and op.values[2] and lo > hi:  # RANGE: the ends in either order
            lo, hi = hi, lo
        return np.minimum(np.maximum(v, lo), hi)
    if op.kind == "MAP_RANGE":
        return _map_range(op.values, v)
    operation, x, y, z, slot, clamp = op.values
    inputs = [np.full_like(v, x), np.full_like(v, y), np.full_like(v, z)]
    inputs[int(slot)] = v
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        out = _math(MATH_OPERATIONS[int(operation)], *inputs)
    return np.clip(out, 0.0, 1.0) if clamp else out


def _map_range(values, v) -> np.ndarray:
    """Cycles' Map Range on floats *v* (n,): 0 where from min = from max; the clamp to the target
    range (either order) when asked."""
    from_min, from_max, to_min, to_max, clamp = values[:5]
    kind, steps = (MAP_RANGE_TYPES[int(values[5])], values[6]) if len(values) == 7 else ("LINEAR", 0.0)
    span = from_max - from_min
    if span == 0.0:
        return np.zeros_like(v)
    factor = (v - from_min) / span
    if kind == "STEPPED":
        factor = np.floor(factor * (steps + 1.0)) / steps if steps > 0.0 else np.zeros_like(v)
    elif kind in ("SMOOTHSTEP", "SMOOTHERSTEP"):
        t = np.clip((v - min(from_min, from_max)) / abs(span), 0.0, 1.0)
        smooth = (3.0 - 2.0 * t) * t * t if kind == "SMOOTHSTEP" else t ** 3 * (t * (t * 6.0 - 15.0) + 10.0)
        factor = 1.0 - smooth if from_min > from_max else smooth
    out = to_min + factor * (to_max - to_min)
    return np.clip(out, min(to_min, to_max), max(to_min, to_max)) if clamp else out


def _safe_power(a, b):
    """Cycles' ``safe_powf``: 0 for a negative base with a non-integer exponent, ``x^0 = 1``, ``0^y = 0``."""
    ok = (a >= 0.0) | (b == np.trunc(b))
    out = np.where(ok, np.power(np.where(ok, a, 1.0), b), 0.0)
    return np.where(b == 0.0, 1.0, np.where(a == 0.0, 0.0, out))


def _smooth_min(a, b, k):
    h = np.maximum(k - np.abs(a - b), 0.0) / np.where(k != 0.0, k, 1.0)
    return np.where(k != 0.0, np.minimum(a, b) - h ** 3 * k / 6.0, np.minimum(a, b))


def _math(name, a, b, c):
    """Cycles' ``svm_math`` of the three inputs (n,) each, Blender's operation *name*."""
    table = {
        "ADD": lambda: a + b, "SUBTRACT": lambda: a - b, "MULTIPLY": lambda: a * b,
        "DIVIDE": lambda: _safe_divide(a, b), "POWER": lambda: _safe_power(a, b),
        "MINIMUM": lambda: np.minimum(a, b), "MAXIMUM": lambda: np.maximum(a, b),
        "MULTIPLY_ADD": lambda: a * b + c,
        "LOGARITHM": lambda: np.where((a > 0) & (b > 0), _safe_divide(np.log(np.where(a > 0, a, 1.0)),
                                                                       np.log(np.where(b > 0, b, 2.0))), 0.0),
        "SQRT": lambda: np.sqrt(np.maximum(a, 0.0)), "INVERSE_SQRT": lambda: np.where(a > 0, 1.0 / np.sqrt(a), 0.0),
        "ABSOLUTE": lambda: np.abs(a), "EXPONENT": lambda: np.exp(a),
        "RADIANS": lambda: a * (np.pi / 180.0), "DEGREES": lambda: a * (180.0 / np.pi),
        "LESS_THAN": lambda: (a < b).astype(np.float64), "GREATER_THAN": lambda: (a > b).astype(np.float64),
        "SIGN": lambda: np.sign(a),
        "COMPARE": lambda: ((a == b) | (np.abs(a - b) <= np.maximum(c, np.finfo(np.float32).eps))).astype(np.float64),
        "SMOOTH_MIN": lambda: _smooth_min(a, b, c), "SMOOTH_MAX": lambda: -_smooth_min(-a, -b, c),
        "ROUND": lambda: np.floor(a + 0.5), "FLOOR": lambda: np.floor(a), "CEIL": lambda: np.ceil(a),
        "TRUNC": lambda: np.trunc(a), "FRACT": lambda: a - np.floor(a),
        "MODULO": lambda: np.where(b != 0.0, np.fmod(a, np.where(b != 0.0, b, 1.0)), 0.0),
        "FLOORED_MODULO": lambda: np.where(b != 0.0, a - np.floor(_safe_divide(a, b)) * b, 0.0),
        "WRAP": lambda: np.where(b - c != 0.0, a - (b - c) * np.floor(_safe_divide(a - c, b - c)), c),
        "SNAP": lambda: np.floor(_safe_divide(a, b)) * b,
        "PINGPONG": lambda: np.where(b != 0.0, np.abs(_fract(_safe_divide(a - b, 2.0 * b)) * 2.0 * b - b), 0.0),
        "SINE": lambda: np.sin(a), "COSINE": lambda: np.cos(a), "TANGENT": lambda: np.tan(a),
        "ARCSINE": lambda: np.arcsin(np.clip(a, -1.0, 1.0)), "ARCCOSINE": lambda: np.arccos(np.clip(a, -1.0, 1.0)),
        "ARCTANGENT": lambda: np.arctan(a), "ARCTAN2": lambda: np.where((a == 0) & (b == 0), 0.0, np.arctan2(a, b)),
        "SINH": lambda: np.sinh(a), "COSH": lambda: np.cosh(a), "TANH": lambda: np.tanh(a),
    }
    return table[name]()


def _fract(x):
    return x - np.floor(x)


def _curves_lookup(values, rgb, columns=3) -> np.ndarray:
    """Cycles' RGB Curves lookup: each channel at its relative position in its table column,
    linear between entries, extrapolated from the end entries' slope when asked (else clamped);
    *columns* 1: one table (a Float Curve) for every channel."""
    min_x, max_x, extrapolate = values[:3]
    table = np.asarray(values[3:], dtype=np.float64).reshape(-1, columns)
    if columns == 1:
        table = np.repeat(table, 3, axis=1)
    n = table.shape[0]
    span = max_x - min_x
    rel = (rgb - min_x) / (span if span != 0.0 else 1.0)
    f = np.clip(np.nan_to_num(rel, nan=0.0), 0.0, 1.0) * (n - 1)
    i = np.clip(f.astype(np.int64), 0, n - 2)
    t = f - i
    cols = np.arange(3)[None, :]
    out = (1.0 - t) * table[i, cols] + t * table[i + 1, cols]
    if extrapolate:
        low, high = rel < 0.0, rel > 1.0
        below = table[0] + (table[0] - table[1]) * (-rel) * (n - 1)
        above = table[-1] + (table[-1] - table[-2]) * (rel - 1.0) * (n - 1)
        out = np.where(low, below, np.where(high, above, out))
    return out


def rgb_to_hsl(rgb) -> np.ndarray:
    """RGB (n, 3) -> HSL (n, 3), as Cycles' ``rgb_to_hsl`` (lightness at most 1)."""
    rgb = np.asarray(rgb, dtype=np.float64)
    cmax, cmin = rgb.max(axis=1), rgb.min(axis=1)
    light = np.minimum(1.0, (cmax + cmin) / 2.0)
    delta = cmax - cmin
    grey = delta == 0.0
    safe = np.where(grey, 1.0, delta)
    denominator = np.where(light > 0.5, 2.0 - cmax - cmin, cmax + cmin)
    s = np.where(grey, 0.0, delta / np.where(denominator != 0.0, denominator, 1.0))
    r, g, b = rgb[:, 0], rgb[:, 1], rgb[:, 2]
    h = np.where(cmax == r, (g - b) / safe + np.where(g < b, 6.0, 0.0),
                 np.where(cmax == g, (b - r) / safe + 2.0, (r - g) / safe + 4.0))
    h = np.where(grey, 0.0, h) / 6.0
    return np.stack([h, s, light], axis=1)


def hsl_to_rgb(hsl) -> np.ndarray:
    """HSL (n, 3) -> RGB (n, 3), as Cycles' ``hsl_to_rgb`` (hue in [0, 1])."""
    hsl = np.asarray(hsl, dtype=np.float64)
    h, s, lum = hsl[:, 0], hsl[:, 1], hsl[:, 2]
    nrgb = np.clip(np.stack([np.abs(h * 6.0 - 3.0) - 1.0, 2.0 - np.abs(h * 6.0 - 2.0),
                             2.0 - np.abs(h * 6.0 - 4.0)], axis=1), 0.0, 1.0)
    chroma = (1.0 - np.abs(2.0 * lum - 1.0)) * s
    return (nrgb - 0.5) * chroma[:, None] + lum[:, None]


def _mix_of(op: ColorOp, rgb) -> np.ndarray:
    """A Mix of the op's branches (factor, A, B from *rgb*) and constants, Cycles' blend."""
    fac_branch, a_branch, b_branch = op.branches
    n = rgb.shape[0]
    t = apply_color_ops(fac_branch, rgb)[:, 0] if fac_branch else np.full(n, op.factor)
    if op.values[0]:
        t = np.clip(t, 0.0, 1.0)
    c1 = apply_color_ops(a_branch, rgb) if a_branch else np.broadcast_to(np.asarray(op.values[1:4]), (n, 3))
    c2 = apply_color_ops(b_branch, rgb) if b_branch else np.broadcast_to(np.asarray(op.values[4:7]), (n, 3))
    out = _blend(op.blend, c1, c2, t[:, None])
    return np.clip(out, 0.0, 1.0) if op.clamp else out


def _combine(op: ColorOp, rgb) -> np.ndarray:
    """Combine Color of the op's branches (each a float from *rgb*) and constants, in its mode."""
    channels = [apply_color_ops(branch, rgb)[:, 0] if branch else np.full(rgb.shape[0], op.values[1 + k])
                for k, branch in enumerate(op.branches)]
    out = np.stack(channels, axis=1)
    mode = COMBINE_MODES[int(op.values[0])]
    if mode == "HSV":
        return hsv_to_rgb(out)
    return hsl_to_rgb(out) if mode == "HSL" else out


def _ramp_lookup(values, fac) -> np.ndarray:
    """Cycles' ``rgb_ramp_lookup``: the table at ``clamp(fac, 0, 1) * 256``, linear between entries."""
    interpolate = values[0] != 0.0
    table = np.asarray(values[1:], dtype=np.float64).reshape(RAMP_TABLE_SIZE, 3)
    f = np.clip(np.nan_to_num(fac, nan=0.0), 0.0, 1.0) * (RAMP_TABLE_SIZE - 1)
    i = np.clip(f.astype(np.int64), 0, RAMP_TABLE_SIZE - 1)
    t = f - i
    out = table[i]
    if interpolate:
        nxt = table[np.minimum(i + 1, RAMP_TABLE_SIZE - 1)]
        out = np.where((t > 0.0)[:, None], (1.0 - t)[:, None] * out + t[:, None] * nxt, out)
    return out


def apply_color_ops(ops: Sequence[ColorOp], rgb) -> np.ndarray:
    """Apply *ops* in order (image first) to linear RGB colours.

    Parameters
    ----------
    ops : sequence of ColorOp
    rgb : array_like (n, 3), linear RGB

    Returns
    -------
    ndarray (n, 3) float64
    """
    out = np.array(rgb, dtype=np.float64).reshape(-1, 3)
    for op in ops:
        out = _apply_one(op, out)
    return out


def is_linear_chain(ops: Sequence[ColorOp]) -> bool:
    """True if the chain is affine in the colour (its pixel average commutes with interpolation)."""
    affine_mixes = {"MIX", "ADD", "MULTIPLY", "SUBTRACT", "SCREEN", "LINEAR_LIGHT"}
    return all((op.kind == "MIX" and op.blend in affine_mixes and not op.clamp)
               or op.kind in ("INVERT", "RGB_TO_BW", "CHANNEL", "IMAGE")
               or (op.kind == "COMBINE" and op.values[0] == 0.0 and all(is_linear_chain(b) for b in op.branches))
               or (op.kind == "MIX_OF" and not op.branches[0] and op.blend in ("MIX", "ADD", "SUBTRACT")
                   and not op.clamp and all(is_linear_chain(b) for b in op.branches))
               for op in ops)


# --- coordinates --------------------------------------------------------------------------------

def _euler_xyz(rotation) -> np.ndarray:
    rx, ry, rz = (float(a) for a in rotation)
    cx, sx, cy, sy, cz, sz = np.cos(rx), np.sin(rx), np.cos(ry), np.sin(ry), np.cos(rz), np.sin(rz)
    mx = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    my = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    mz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    return mz @ my @ mx


def mapping_uv_transform(vector_type: str, location=(0, 0, 0), rotation=(0, 0, 0), scale=(1, 1, 1)) -> np.ndarray:
    """The 2 x 3 affine UV map ``[A | b]`` of a Blender Mapping node fed by a UV.

    Parameters
    ----------
    vector_type : {"POINT", "TEXTURE", "VECTOR"}
        POINT: ``R (S v) + L``; TEXTURE: its inverse, ``S^-1 R^-1 (v - L)``; VECTOR:
        ``R (S v)`` (no location). R is the XYZ Euler rotation (radians), S the scale.
    location, rotation, scale : 3 floats each.

    Returns
    -------
    ndarray (2, 3)
        ``image_uv = A @ uv + b`` with ``A = M[:2, :2]`` and ``b = M[:2, 3]`` of the node's
        4 x 4 affine map M (the UV's z is 0; the image reads x and y).

    Raises
    ------
    ValueError
        On an unknown type, non-finite values, or a TEXTURE mapping with a zero scale.
    """
    if vector_type not in MAPPING_TYPES:
        raise ValueError(f"Mapping vector type must be one of {MAPPING_TYPES}, got {vector_type!r}")
    loc, rot, scl = (np.asarray(a, dtype=np.float64).reshape(3) for a in (location, rotation, scale))
    if not (np.isfinite(loc).all() and np.isfinite(rot).all() and np.isfinite(scl).all()):
        raise ValueError("Mapping location, rotation and scale must be finite")
    r = _euler_xyz(rot)
    if vector_type == "TEXTURE":
        if np.any(scl == 0.0):
            raise ValueError(f"a TEXTURE Mapping with a zero scale {tuple(scl)} has no inverse")
        m = np.diag(1.0 / scl) @ r.T
        shift = -m @ loc
    else:
        m = r @ np.diag(scl)
        shift = loc if vector_type == "POINT" else np.zeros(3)
    return np.concatenate([m[:2, :2], shift[:2, None]], axis=1)


def compose_uv_transforms(outer: Optional[np.ndarray], inner: Optional[np.ndarray]) -> Optional[np.ndarray]:
    """``outer o inner`` of two 2 x 3 affine UV maps (None is the identity)."""
    if outer is None:
        return inner
    if inner is None:
        return outer
    a = outer[:, :2] @ inner[:, :2]
    b = outer[:, :2] @ inner[:, 2] + outer[:, 2]
    return np.concatenate([a, b[:, None]], axis=1)


def check_uv_transform(transform, what: str = "uv_transform") -> Optional[np.ndarray]:
    """*transform* as a finite float64 (2, 3) array, or None; ValueError naming *what* otherwise."""
    if transform is None:
        return None
    m = np.asarray(transform, dtype=np.float64)
    if m.shape != (2, 3) or not np.isfinite(m).all():
        raise ValueError(f"{what} must be a finite 2 x 3 affine matrix [A | b], got shape {m.shape}")
    return m


def transform_uvs(uvs, transform) -> np.ndarray:
    """Apply a 2 x 3 affine map to UVs of any leading shape (..., 2); None returns them unchanged."""
    uvs = np.asarray(uvs, dtype=np.float64)
    if transform is None:
        return uvs
    return uvs @ transform[:, :2].T + transform[:, 2]


def describe_image_nodes(image) -> str:
    """What the node graph does between the UV and the shader for *image*, for the plan
    ("" when nothing): the Mapping (exact) and the per-texel chain, with what is exact."""
    parts = []
    if image.uv_transform is not None:
        a, b = image.uv_transform[:, :2], image.uv_transform[:, 2]
        parts.append(f"UV mapped by A = {np.round(a, 4).tolist()}, b = {np.round(b, 4).tolist()} (exact: the "
                     f"footprint moves with the UV)")
    if image.color_ops:
        chain = " -> ".join(op.describe() for op in image.color_ops)
        if image.interpolation == "Closest" or is_linear_chain(image.color_ops):
            exact = "exact: the filter averages f(texel)"
        else:
            exact = ("exact for magnified pixels (f after the bilinear lookup); minified pixels average f(texel) "
                     "for f(bilinear): the convexity gap of f between neighbouring texels")
        parts.append(f"per texel {chain} ({exact})")
    if getattr(image, "combination", None) is not None:
        parts.append(image.combination.describe(image))
    return "; ".join(parts)


def describe_parameter_maps(material) -> str:
    """The material's parameters and normal map read from images, for the plan ("" when none)."""
    parts = []
    for name, image in sorted(getattr(material, "parameter_images", {}).items()):
        chain = " -> ".join(op.describe() for op in image.color_ops)
        tex = image.texture
        parts.append(f"{name} from {tex.name} {tex.width}x{tex.height}{' via ' + chain if chain else ''}"
                     + {"metallic": " (metallic: exact mix of 0 and 1)",
                        "emission": " (emission colour: the mean over the footprint, exact: emission is linear)",
                        "specular_ior_level": " (mean over 4 x 4 parts of the footprint, between 1/32 levels)"}.get(
                         name, " (mean over 4 x 4 parts of the footprint, between 1/64 roughness levels)"))
        if getattr(image, "combination", None) is not None:
            parts[-1] += f": {name} {image.combination.describe(image)}"
    normal_map = getattr(material, "normal_map", None)
    if normal_map is not None:
        tex = normal_map.texture
        parts.append(f"normal map from {tex.name} {tex.width}x{tex.height}, strength {material.normal_strength:g} "
                     f"(tangent space; the mean colour over the footprint: exact for diffuse"
                     + ("; specular: 2 x 2 parts of the footprint shaded at their mean normals, each lobe widened "
                        "by the map's slope variance inside the part (LEAN), approximated"
                        if material.shading == "PRINCIPLED" else "") + ")")
    bump = getattr(material, "bump_map", None)
    if bump is not None:
        tex = bump.texture
        chain = " -> ".join(op.describe() for op in bump.color_ops)
        parts.append(f"bump height from {tex.name} {tex.width}x{tex.height}{' via ' + chain if chain else ''}, "
                     f"strength {material.bump_strength:g}, distance {material.bump_distance:g} (the mean height "
                     f"gradient over the footprint: exact for the unnormalised normal)")
    return "; ".join(parts)
