"""The render settings between Blender and the core: one bridge for the add-on's
properties, its operators and ``blender_scripts/render.py``.

Every render setting the add-on offers comes from the core's declaration
(:data:`parasat.settings.SETTINGS`, entry point ``addon``): :func:`property_definitions`
makes the Blender properties of ``scene.parasat`` from it (default, range, choices,
tooltip), :func:`read_settings` turns the properties back into core settings for the
chosen filter, and :func:`store_settings` writes settings (from ``render.py``'s
command line) onto the properties and checks they hold what was asked.

How a setting becomes properties (:func:`property_names`): ``edges`` is
``exact_edges`` and ``subdivisions`` is ``sub_i``/``sub_j`` (their names from before
the declaration, so saved .blend files keep their values); a setting that may be None
(``tolerance``, ``staircase_tolerance``) is a switch ``use_<name>`` and a number; a
choice that may be None (``magnification``) has an ``AUTO`` item for None; every other
setting is one property of its own name.

Blender stores a FloatProperty as float32: a value is read back as the shortest decimal
that float32 holds it as (0.06 stays 0.06), so the default is the core's default
exactly and no value is compared with it.

bpy is imported only by :func:`property_definitions`, so plain Python (and
``render.py`` before the add-on is enabled) can import this module.
"""
from __future__ import annotations

import numpy as np

# add_arguments / given_settings: the command-line side, re-exported for blender_scripts/render.py
from parasat.settings import (BY_NAME, DEFAULT_TOLERANCE, add_arguments, given_settings,  # noqa: F401
                              settings_for, validate_settings)

#: Settings whose properties have other names than the setting (kept from before the declaration).
RENAMED = {"edges": ("exact_edges",), "subdivisions": ("sub_i", "sub_j")}

#: The enum item standing for None.
AUTO = "AUTO"

#: Item labels and tooltips of the choices (keys: the declared choices; None is :data:`AUTO`).
ITEM_TEXT = {
    "method": {
        "point": ("Point", "One nearest-texel sample per pixel (aliases)"),
        "bilinear": ("Bilinear", "Bilinear interpolation at the pixel centre (aliases)"),
        "mipmap": ("Mip-map", "Williams trilinear mip-map (isotropic, blurs oblique views)"),
        "sat": ("SAT", "Crow summed-area table over the footprint's bounding box"),
        "msat": ("Modified SAT", "Summed-area table corrected by rectangle subdivision of the parallelogram"),
        "ewa": ("EWA", "Heckbert elliptical weighted average on a mip pyramid"),
        "exact": ("Exact", "Exact box-filtered integral over the pixel parallelogram (reference)"),
    },
    "jacobian": {
        "analytic": ("Analytic", "Exact derivative of the projective screen-to-texture map"),
        "central": ("Central differences", "The paper's central differences of the screen-to-texture map"),
        "quad": ("Exact quad", "Filter the exact projective preimage quad of each pixel (exact integral)"),
    },
    "magnification": {
        None: ("Per Material", "Closest materials keep the filter, Linear ones use bilinear interpolation"),
        "filter": ("Filter", "The filter for magnified pixels of every material"),
        "bilinear": ("Bilinear", "Bilinear interpolation for magnified pixels of every material"),
    },
}

#: Property labels that are not the setting's name in title case.
LABELS = {"method": "Filter", "edges": "Exact Edges", "subdivisions": "Sub", "k": "k", "alpha": "EWA Alpha",
          "max_anisotropy": "EWA Max Anisotropy", "max_rows": "Exact Max Rows"}

#: Interface hints (not ranges: the ranges are the declaration's).
UI_HINTS = {"tolerance": {"precision": 4, "step": 0.01}, "staircase_tolerance": {"precision": 4, "step": 0.01},
            "subdivisions": {"soft_max": 64}}

#: Where the number of a setting that may be None starts when its default is None.
START_VALUE = {"staircase_tolerance": DEFAULT_TOLERANCE}

#: Blender's IntProperty holds 32-bit integers.
_INT_MAX = 2 ** 31 - 1


def addon_settings() -> tuple:
    """The declared settings the add-on offers (:func:`parasat.settings.settings_for`)."""
    return settings_for("addon")


def property_names(name: str) -> tuple:
    """The ``scene.parasat`` property names of setting *name* (see the module docstring)."""
    s = BY_NAME[name]
    if name in RENAMED:
        return RENAMED[name]
    if s.kind.startswith("optional_"):
        return (f"use_{name}", name)
    return (name,)


def _items(s) -> list:
    text = ITEM_TEXT.get(s.name, {})
    return [(AUTO if c is None else c, *text.get(c, (str(c).title(), f"{s.name} {c}"))) for c in s.option.choices]


def _number_kwargs(s, cast) -> dict:
    """Default, range and hints of a numeric property."""
    opt = s.option
    kw = {"description": s.help_text()}
    kw.update({k: v for k, v in UI_HINTS.get(s.name, {}).items()})
    if np.isfinite(opt.low):
        kw["min"] = cast(opt.low)
    if np.isfinite(opt.high):
        kw["max"] = cast(min(opt.high, _INT_MAX) if cast is int else opt.high)
    return kw


def _definitions(s, props) -> dict:
    """``{property name: bpy.props definition}`` of setting *s*."""
    names, label = property_names(s.name), LABELS.get(s.name, s.name.replace("_", " ").title())
    if s.kind == "choice":
        default = AUTO if s.default is None else s.default
        return {names[0]: props.EnumProperty(name=label, items=_items(s), default=default,
                                             description=s.help_text())}
    if s.kind == "bool":
        return {names[0]: props.BoolProperty(name=label, default=s.default, description=s.help_text())}
    if s.kind == "int_pair":
        kw = _number_kwargs(s, int)
        return {n: props.IntProperty(name=f"{label} {n[-1].upper()}", default=int(d), **kw)
                for n, d in zip(names, s.default)}
    cast = int if "int" in s.kind else float
    prop = props.IntProperty if cast is int else props.FloatProperty
    out = {}
    if s.kind.startswith("optional_"):
        out[names[0]] = props.BoolProperty(name=f"Use {label}", default=s.default is not None,
                                           description=f"{s.option.help}; off: None")
    start = s.default if s.default is not None else START_VALUE.get(s.name, s.option.low)
    out[names[-1]] = prop(name=label, default=cast(start), **_number_kwargs(s, cast))
    return out


def property_definitions() -> dict:
    """Every ``scene.parasat`` property of a render setting, by property name, in declaration order."""
    import bpy

    out = {}
    for s in addon_settings():
        out.update(_definitions(s, bpy.props))
    return out


def float32_value(value) -> float:
    """The float a float32 property holds, as the shortest decimal that float32 stores it as."""
    return float(np.format_float_positional(np.float32(value), unique=True, trim="-"))


def _read(s, props):
    names = property_names(s.name)
    if s.kind == "choice":
        value = getattr(props, names[0])
        return None if value == AUTO else value
    if s.kind == "int_pair":
        return tuple(int(getattr(props, n)) for n in names)
    if s.kind.startswith("optional_") and not getattr(props, names[0]):
        return None
    value = getattr(props, names[-1])
    if s.kind == "bool":
        return bool(value)
    return int(value) if "int" in s.kind else float32_value(value)


def used_by(s, method: str) -> bool:
    """True if setting *s* matters for filter *method* (its ``methods`` empty or naming it)."""
    return not s.methods or method in s.methods


def read_settings(props) -> dict:
    """The render settings ``scene.parasat`` (*props*) holds, for its chosen filter:
    every offered setting that filter uses (another filter's options are left out, so
    switching filters never trips on them), validated by the core.

    Raises
    ------
    ValueError
        If a value is outside the declared range (e.g. ``central_step`` 0).
    """
    method = props.method
    values = {s.name: _read(s, props) for s in addon_settings() if used_by(s, method)}
    validate_settings(values)
    return values


def store_settings(props, given: dict) -> None:
    """Write the settings *given* (name -> validated value) onto ``scene.parasat`` and
    check each property holds what was asked (Blender clamps silently).

    Raises
    ------
    ValueError
        Naming the setting, the value asked and what the property holds.
    """
    for name, value in given.items():
        s = BY_NAME[name]
        names = property_names(name)
        if s.kind == "choice":
            setattr(props, names[0], AUTO if value is None else value)
        elif s.kind == "int_pair":
            for n, v in zip(names, value):
                setattr(props, n, int(v))
        elif s.kind.startswith("optional_"):
            setattr(props, names[0], value is not None)
            if value is not None:
                setattr(props, names[1], value)
        else:
            setattr(props, names[0], value)
        held = _read(s, props)
        same = held == value or (isinstance(value, float) and held is not None
                                 and abs(held - value) <= 1e-6 * max(1.0, abs(value)))
        if not same:
            raise ValueError(f"{name} {value!r} cannot be honoured: the scene setting holds {held!r}")
