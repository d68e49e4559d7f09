"""Combinations of several images: a node that mixes two Image Texture nodes' colours.

A material's colour may come from a node that reads two (or more) Image Texture nodes, each
with its own Mapping and its own per-texel chain (:mod:`parasat.nodes`): a Mix (MixRGB) of
two photos, a Multiply of a photo by a dirt map, a Combine Color of channels of two packed
maps, a Vector Math Add, a Math node on two images' channels. Such a colour is a tree of
:class:`Term` over the *layers*: layer 0 is the host image (the :class:`~parasat.scene.ImageTexture`
the :class:`Combination` is attached to, its own ``uv_transform`` and ``color_ops``), layer k >= 1
the combination's ``layers[k - 1]``, each the colour its chain gives (per texel, as for one image).

What the filter can do with it (:func:`is_affine`):

* **Affine combinations** (a Mix in blend MIX, ADD, SUBTRACT or LINEAR_LIGHT with a constant
  factor; MULTIPLY or SCREEN with one side constant; Math ADD / SUBTRACT, MULTIPLY or DIVIDE
  by a constant, MULTIPLY ADD with one factor constant; Vector Math ADD / SUBTRACT, MULTIPLY
  or SCALE by a constant; Combine Color in RGB mode; colour chains after them that are
  linear, :func:`parasat.nodes.is_linear_chain`): the pixel average of the combination is
  the combination of the layers' averages, each filtered over its own footprint (its own
  Mapping) with the render's filter. Exact wherever one image is.
* **Other combinations** (a Multiply or Screen of two images, Overlay, a factor from an
  image with the factor clamped, anything after a non-linear node): the average of a
  product is not the product of averages. The layers are read over :data:`SUB` x
  :data:`SUB` parts of the footprint and combined per part, so only the correlation of
  the layers inside each part is lost (the error falls with the parts' size).

Colours are linear RGB (n, 3); a float term's value is its first channel (the three equal).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Sequence, Tuple

import numpy as np

from .nodes import (BLEND_MODES, COMBINE_MODES, MATH_OPERATIONS, ColorOp, _blend, _math, _safe_divide,
                    apply_color_ops, hsl_to_rgb, hsv_to_rgb, is_linear_chain)

#: The kinds of :class:`Term`.
TERM_KINDS = ("LAYER", "CONST", "MIX", "MATH", "VECTOR_MATH", "COMBINE")

#: Vector Math operations simulated on colours (Blender's identifiers).
VECTOR_OPERATIONS = ("ADD", "SUBTRACT", "MULTIPLY", "DIVIDE", "SCALE", "MINIMUM", "MAXIMUM")

#: How many inputs each kind takes (LAYER and CONST none).
ARITY = {"LAYER": 0, "CONST": 0, "MIX": 3, "MATH": 3, "VECTOR_MATH": 3, "COMBINE": 3}

#: Sub-footprints per side for a combination that is not affine in its layers.
SUB = 4

#: Blend modes affine in A and B jointly when the factor is constant.
AFFINE_BLENDS = ("MIX", "ADD", "SUBTRACT", "LINEAR_LIGHT")
#: Blend modes affine in one colour when the other is constant.
BILINEAR_BLENDS = ("MULTIPLY", "SCREEN")


@dataclass(frozen=True)
class Term:
    """One node of a combination tree.

    Attributes
    ----------
    kind : one of :data:`TERM_KINDS`
        LAYER: the colour of layer ``values[0]`` (0: the host image). CONST: the colour
        ``values`` (3 floats). MIX: Cycles' Mix of ``inputs`` (factor, A, B), blend mode
        ``operation``, ``values`` (1 to clamp the factor to [0, 1] else 0, 1 to clamp the
        result else 0). MATH: the Math node ``operation`` (:data:`parasat.nodes.MATH_OPERATIONS`)
        on the inputs' first channels, ``values`` (1 to clamp else 0,); grey. VECTOR_MATH:
        ``operation`` (:data:`VECTOR_OPERATIONS`) on inputs (A, B, scale: its first channel).
        COMBINE: Combine Color of the inputs' first channels in mode ``operation``
        (:data:`parasat.nodes.COMBINE_MODES`).
    inputs : tuple of Term
        As the kind says (constants are CONST terms).
    operation : str
    values : tuple of floats
    after : tuple of parasat.nodes.ColorOp
        Per-value colour and float nodes applied to this term's output (those between it
        and the next combining node), in order.
    """

    kind: str
    inputs: Tuple["Term", ...] = ()
    operation: str = ""
    values: Tuple[float, ...] = ()
    after: Tuple[ColorOp, ...] = field(default_factory=tuple)

    def __post_init__(self):
        if self.kind not in TERM_KINDS:
            raise ValueError(f"combination term kind must be one of {TERM_KINDS}, got {self.kind!r}")
        object.__setattr__(self, "inputs", tuple(self.inputs))
        object.__setattr__(self, "after", tuple(self.after))
        object.__setattr__(self, "values", tuple(float(v) for v in self.values))
        if len(self.inputs) != ARITY[self.kind] or not all(isinstance(t, Term) for t in self.inputs):
            raise ValueError(f"combination term {self.kind} takes {ARITY[self.kind]} Term inputs, got "
                             f"{self.inputs!r:.80}")
        if not all(isinstance(op, ColorOp) for op in self.after):
            raise ValueError(f"combination term {self.kind}: after must hold parasat.nodes.ColorOp values")
        if not all(np.isfinite(v) for v in self.values):
            raise ValueError(f"combination term {self.kind}: values must be finite, got {self.values}")
        self._check_kind()

    def _check_kind(self):
        """ValueError when ``operation`` or ``values`` do not fit the kind."""
        wanted = {"LAYER": 1, "CONST": 3, "MIX": 2, "MATH": 1, "VECTOR_MATH": 0, "COMBINE": 0}[self.kind]
        if len(self.values) != wanted:
            raise ValueError(f"combination term {self.kind} takes {wanted} value(s), got {len(self.values)}")
        choices = {"MIX": BLEND_MODES, "MATH": MATH_OPERATIONS, "VECTOR_MATH": VECTOR_OPERATIONS,
                   "COMBINE": COMBINE_MODES}.get(self.kind)
        if choices is not None and self.operation not in choices:
            raise ValueError(f"combination term {self.kind}: operation must be one of {choices}, got "
                             f"{self.operation!r}")
        if self.kind == "LAYER" and (self.values[0] < 0 or self.values[0] != int(self.values[0])):
            raise ValueError(f"combination term LAYER: the layer must be an integer >= 0, got {self.values[0]!r}")

    def layers(self) -> set:
        """The layer indices the term reads."""
        if self.kind == "LAYER":
            return {int(self.values[0])}
        return set().union(*(t.layers() for t in self.inputs)) if self.inputs else set()

    def to_dict(self) -> dict:
        """A JSON-serialisable description (inverse of :meth:`from_dict`)."""
        out = {"kind": self.kind, "values": list(self.values)}
        if self.inputs:
            out["inputs"] = [t.to_dict() for t in self.inputs]
        if self.operation:
            out["operation"] = self.operation
        if self.after:
            out["after"] = [op.to_dict() for op in self.after]
        return out

    @classmethod
    def from_dict(cls, d: dict) -> "Term":
        """The term a :meth:`to_dict` description gives; ValueError if malformed."""
        if not isinstance(d, dict) or "kind" not in d:
            raise ValueError(f"a combination term must be an object with a 'kind', got {d!r:.80}")
        unknown = set(d) - {"kind", "values", "inputs", "operation", "after"}
        if unknown:
            raise ValueError(f"combination term {d['kind']!r}: unknown field(s) {sorted(unknown)}")
        return cls(kind=d["kind"], values=tuple(d.get("values", ())), operation=str(d.get("operation", "")),
                   inputs=tuple(cls.from_dict(t) for t in d.get("inputs", [])),
                   after=tuple(ColorOp.from_dict(op) for op in d.get("after", [])))

    def describe(self) -> str:
        """Short text for the plan, e.g. ``MIX MULTIPLY(0.5, image 0, image 1)``."""
        if self.kind == "LAYER":
            text = f"image {int(self.values[0])}"
        elif self.kind == "CONST":
            text = "(" + ", ".join(f"{v:.3g}" for v in self.values) + ")"
        else:
            text = f"{self.kind} {self.operation}(" + ", ".join(t.describe() for t in self.inputs) + ")"
        return text + "".join(f" -> {op.describe()}" for op in self.after)


def constant(value) -> Term:
    """A CONST term of a colour (3 floats) or a float (the three channels equal)."""
    v = np.atleast_1d(np.asarray(value, dtype=np.float64)).reshape(-1)
    return Term("CONST", values=tuple(v[:3]) if v.size >= 3 else (float(v[0]),) * 3)


def layer(index: int) -> Term:
    """The LAYER term of layer *index* (0: the host image)."""
    return Term("LAYER", values=(float(index),))


def evaluate(term: Term, colours: Sequence[np.ndarray]) -> np.ndarray:
    """The term's colour (n, 3) from the layers' colours.

    Parameters
    ----------
    term : Term
    colours : sequence of ndarray (n, 3)
        Linear RGB of each layer (index 0 the host image) at the same n points or parts.

    Returns
    -------
    ndarray (n, 3) float64
    """
    n = np.asarray(colours[0]).shape[0]
    if term.kind == "LAYER":
        out = np.array(colours[int(term.values[0])], dtype=np.float64).reshape(n, 3)
    elif term.kind == "CONST":
        out = np.broadcast_to(np.asarray(term.values), (n, 3)).copy()
    else:
        args = [evaluate(t, colours) for t in term.inputs]
        out = _combine(term, args)
    return apply_color_ops(term.after, out) if term.after else out


def _combine(term: Term, args):
    """The MIX, MATH, VECTOR_MATH or COMBINE of the evaluated inputs *args*."""
    if term.kind == "MIX":
        fac = args[0][:, :1]
        if term.values[0]:
            fac = np.clip(fac, 0.0, 1.0)
        out = _blend(term.operation, args[1], args[2], fac)
        return np.clip(out, 0.0, 1.0) if term.values[1] else out
    if term.kind == "MATH":
        v = _math(term.operation, args[0][:, 0], args[1][:, 0], args[2][:, 0])
        if term.values[0]:
            v = np.clip(v, 0.0, 1.0)
        return np.repeat(v[:, None], 3, axis=1)
    if term.kind == "VECTOR_MATH":
        a, b = args[0], args[1]
        return {"ADD": lambda: a + b, "SUBTRACT": lambda: a - b, "MULTIPLY": lambda: a * b,
                "DIVIDE": lambda: _safe_divide(a, b), "SCALE": lambda: a * args[2][:, :1],
                "MINIMUM": lambda: np.minimum(a, b), "MAXIMUM": lambda: np.maximum(a, b)}[term.operation]()
    out = np.stack([a[:, 0] for a in args], axis=1)
    if term.operation == "HSV":
        return hsv_to_rgb(out)
    return hsl_to_rgb(out) if term.operation == "HSL" else out


def is_constant(term: Term) -> bool:
    """True if the term reads no layer."""
    return not term.layers()


def is_affine(term: Term) -> bool:
    """True if the term is affine in its layers' colours, so that its pixel average is the
    term of the layers' pixel averages (see the module notes)."""
    if term.after and not is_linear_chain(term.after):
        return False
    if term.kind in ("LAYER", "CONST"):
        return True
    if not all(is_affine(t) for t in term.inputs):
        return False
    consts = [is_constant(t) for t in term.inputs]
    if term.kind == "MIX":
        if term.values[1] or not consts[0]:
            return False
        return term.operation in AFFINE_BLENDS or (term.operation in BILINEAR_BLENDS and (consts[1] or consts[2]))
    if term.kind == "MATH":
        if term.values[0]:
            return False
        op = term.operation
        return (op in ("ADD", "SUBTRACT") or (op == "MULTIPLY" and (consts[0] or consts[1]))
                or (op == "DIVIDE" and consts[1]) or (op == "MULTIPLY_ADD" and (consts[0] or consts[1])))
    if term.kind == "VECTOR_MATH":
        op = term.operation
        return (op in ("ADD", "SUBTRACT") or (op == "MULTIPLY" and (consts[0] or consts[1]))
                or (op == "DIVIDE" and consts[1]) or (op == "SCALE" and consts[2]))
    return term.operation == "RGB"


@dataclass(frozen=True)
class Combination:
    """The images an :class:`~parasat.scene.ImageTexture` (the host, layer 0) is combined with.

    Attributes
    ----------
    layers : tuple of parasat.scene.ImageTexture
        Layers 1, 2, ...: each with its own ``uv_transform`` (from the mesh UV, like the
        host's) and per-texel ``color_ops``; no UDIM tiles, no combination of their own.
    uses : tuple of str
        Per layer, how its alpha enters its Color output (``"ASSOCIATED"`` or ``"STRAIGHT"``,
        as :attr:`parasat.scene.Material.texture_alpha`).
    tree : Term
        The colour, over layers 0 .. len(layers).
    """

    layers: tuple
    uses: Tuple[str, ...]
    tree: Term

    def __post_init__(self):
        object.__setattr__(self, "layers", tuple(self.layers))
        object.__setattr__(self, "uses", tuple(self.uses))
        if len(self.uses) != len(self.layers) or not all(u in ("ASSOCIATED", "STRAIGHT") for u in self.uses):
            raise ValueError(f"combination: uses must give ASSOCIATED or STRAIGHT for each of the "
                             f"{len(self.layers)} layers, got {self.uses!r}")
        if not isinstance(self.tree, Term):
            raise ValueError(f"combination: tree must be a parasat.combine.Term, got {type(self.tree).__name__}")
        bad = sorted(k for k in self.tree.layers() if k > len(self.layers))
        if bad:
            raise ValueError(f"combination: the tree reads layer(s) {bad} of {len(self.layers) + 1} (0 .. "
                             f"{len(self.layers)})")
        for k, im in enumerate(self.layers, start=1):
            if getattr(im, "udim_tiles", None) or getattr(im, "combination", None) is not None:
                raise ValueError(f"combination: layer {k} ({getattr(im, 'source', '')!r}) must be a plain image "
                                 f"(no UDIM tiles, no combination of its own)")

    @property
    def exact(self) -> bool:
        """True when the tree is affine in the layers (:func:`is_affine`)."""
        return is_affine(self.tree)

    def describe(self, host) -> str:
        """What the combination does, for the plan: its images, tree and what is exact."""
        names = [host] + list(self.layers)
        images = ", ".join(f"image {k} = {im.texture.name} {im.texture.width}x{im.texture.height}"
                           + (" via " + " -> ".join(op.describe() for op in im.color_ops) if im.color_ops else "")
                           + (" (own Mapping)" if k and im.uv_transform is not None else "")
                           for k, im in enumerate(names))
        if self.exact:
            how = ("exact: affine in the images, each filtered over its own footprint and the averages combined")
        else:
            how = (f"approximated: not affine in the images, combined on {SUB} x {SUB} parts of the footprint "
                   f"(each image filtered over each part; the images' correlation inside a part is lost)")
        return f"combines {len(names)} images: {images}; colour {self.tree.describe()} ({how})"
