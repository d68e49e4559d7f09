"""Every render setting, declared once: name, type, default, range or choices, help,
which filters and stages use it, and which entry points offer it.

:data:`SETTINGS` is the one declaration. Each :class:`Setting` holds an
:class:`~parasat.filters.options.Option` (name, default, kind, range, short help: the
same record the filters declare their options with) plus what a render setting adds:
the stages it drives, the filter methods that use it, a longer help text, its
command-line flag and the entry points that leave it out on purpose, with the reason.
The filter options (msat's ``subdivisions``, ``k``, its staircase bound, EWA's
``max_anisotropy`` and ``alpha``, exact's ``max_rows``) are not written here again:
they are derived from each filter module's ``OPTIONS`` (:func:`_filter_settings`).

:func:`validate_settings` checks a mapping (or keyword arguments) of settings and
returns a frozen, typed :class:`RenderSettings` with every field filled in. The rules,
whichever entry point the settings come from (:func:`parasat.plan.make_plan`, the CLI,
render-batch, the add-on, ``blender_scripts/render.py``):

* a default is a value: giving a setting its default behaves exactly as leaving it out;
* a bad value raises :class:`SettingValueError` (a :class:`ValueError`) naming the
  setting, what it accepts and the value given; an unknown name raises
  :class:`UnknownSettingError`;
* a filter option of another method than the chosen one is refused, whatever its value
  (:class:`~parasat.filters.UnknownOptionError`, naming the methods that take it: it
  would do nothing); None stands for "not given" for the filter options (as in
  :func:`parasat.filters.validate_options`);
* the renderer's accuracy knob ``tolerance`` and msat's staircase bound
  ``staircase_tolerance`` are two settings: ``tolerance`` no longer sets msat's
  staircase (it did before, when given explicitly).

:func:`settings_table` writes the Markdown table of ``docs/settings.md``.
"""
from __future__ import annotations

import argparse
from dataclasses import asdict, dataclass, field, make_dataclass, replace
from typing import Mapping, Optional, Tuple

from .filters import METHODS, option_specs
from .filters.options import Option, OptionValueError, UnknownOptionError
from .limits import MAX_TILE_SIZE
from .samples import MAX_FOOTPRINT_UV

#: The entry points that offer render settings: ``parasat render`` (``cli``), ``parasat
#: render-batch`` (``batch``), the add-on's panel (``addon``) and
#: ``blender_scripts/render.py`` (``render_script``).
ENTRY_POINTS = ("cli", "batch", "addon", "render_script")

#: Default accuracy knob, a fraction of the texture's value range. It sets the perspective
#: subdivision (:data:`parasat.subpixel.SPLIT_SCALE`), the share of an edge cell the edge
#: fragments may take cheaply (:data:`parasat.fragments.EDGE_SHARE`) and the fold edges
#: (:data:`parasat.features.FOLD_SCALE`) and area lights' penumbra cells
#: (:func:`parasat.area_lights.penumbra_cells`). 0.06 measured: checker-plane 512 x 384 within
#: RMSE 1e-3 of the screen-space truth (docs/settings.md).
DEFAULT_TOLERANCE = 0.06

JACOBIAN_MODES = ("analytic", "central", "quad")
MAGNIFICATION_MODES = ("filter", "bilinear")

#: The render setting each filter option becomes, where its name alone would be unclear
#: beside the render settings: ``(method, filter option) -> setting name``.
_RENAMED = {("msat", "tolerance"): "staircase_tolerance"}

#: Command-line flags that are not ``--`` + the name with dashes.
_FLAGS = {"method": "--filter", "subdivisions": "--sub", "tile_size": "--tile", "alpha": "--ewa-alpha",
          "edges": "--no-edges", "split": "--no-split"}

_NOT_IN_UI = "a library setting: the numerical clamp of edge-on footprints, not a quality knob"
_MAX_PIXELS_WHY = ("the add-on checks the render size against the default limit (8192 x 8192 pixels) and its "
                   "memory estimate; raise it from the command line or the library")


class SettingValueError(OptionValueError):
    """A render setting has a value of the wrong type or outside its range (``setting``: its name)."""

    def __init__(self, message: str, setting: str = ""):
        super().__init__(message)
        self.setting = setting


class UnknownSettingError(UnknownOptionError):
    """A name that is no render setting (a :class:`ValueError` and a :class:`TypeError`)."""


@dataclass(frozen=True)
class Setting:
    """One render setting.

    Attributes
    ----------
    option : Option
        Name, default, kind, range or choices and the short help.
    stages : tuple of str
        What it drives (e.g. ``("split", "edges", "folds")``, ``("filter",)``).
    methods : tuple of str
        The filter methods that use it; empty: every method.
    details : str
        More help (command-line help, tooltips and docs/settings.md add it to the short help).
    flag : str
        The command-line flag (``--`` + the name with dashes unless :data:`_FLAGS` says otherwise).
    filter_name : str
        The filter's own keyword when the setting is a filter option, else "".
    not_in : tuple of (entry point, reason)
        The entry points of :data:`ENTRY_POINTS` that leave it out on purpose, and why.
    """

    option: Option
    stages: tuple
    methods: tuple = ()
    details: str = ""
    flag: str = ""
    filter_name: str = ""
    not_in: tuple = ()

    @property
    def name(self) -> str:
        """The setting's keyword name."""
        return self.option.name

    @property
    def default(self):
        """The value used when the setting is not given."""
        return self.option.default

    @property
    def kind(self) -> str:
        """The option kind (:data:`parasat.filters.options.KINDS`)."""
        return self.option.kind

    def help_text(self) -> str:
        """The short help and the details, as one text."""
        if not self.details:
            return self.option.help
        return f"{self.option.help}. {self.details[:1].upper()}{self.details[1:]}"

    def check(self, value):
        """*value* normalised, or :class:`SettingValueError` naming the setting, what it accepts and *value*."""
        try:
            return self.option.check("/".join(self.methods) or "render setting", value)
        except OptionValueError as exc:
            raise SettingValueError(str(exc), self.name) from None

    def offered_by(self, entry_point: str) -> bool:
        """True if *entry_point* (one of :data:`ENTRY_POINTS`) offers this setting."""
        return entry_point not in dict(self.not_in)


def _render_settings() -> tuple:
    """The settings of the renderer itself (not of one filter)."""
    return (
        Setting(Option("method", "msat", "choice", choices=METHODS, help="texture filter over each pixel's footprint"),
                ("filter",), details="point, bilinear, mipmap, sat, msat (modified SAT), ewa, exact"),
        Setting(Option("tolerance", DEFAULT_TOLERANCE, "optional_float", 1e-6, 1.0,
                       help="the accuracy knob, a fraction of the texture's value range"),
                ("split", "edges", "folds", "shadows"),
                details="Smaller is more accurate and slower. It sets the perspective pixel split (box filters "
                        "sat, msat, exact), the share of an edge pixel resolved cheaply, which bends of faceted "
                        "surfaces count as fold edges, from 0.2 one colour per smooth surface in an edge "
                        "pixel, and an area light's penumbra cells (8 x 8 from 0.06, 16 x 16 from 0.015, else "
                        "32 x 32). None: no split, no folds, every edge fragment exact, 32 x 32 penumbra "
                        "cells. It does not set msat's "
                        "staircase bound (staircase_tolerance; before, an explicit tolerance did)"),
        Setting(Option("edges", True, "bool", help="resolve pixels crossed by feature edges exactly"),
                ("edges",), details="silhouettes, occlusion, material borders, UV seams, creases and folds; "
                                    "off: one coverage sample per pixel"),
        Setting(Option("split", True, "bool", help="split pixels where perspective makes one footprint inaccurate"),
                ("split",), details="box filters sat, msat and exact only; off: one footprint per pixel"),
        Setting(Option("jacobian", "analytic", "choice", choices=JACOBIAN_MODES,
                       help="how each pixel's footprint is linearised"),
                ("linearise",), details="analytic: exact derivative of the screen-to-texture map; central: "
                                        "central differences (central_step); quad: the exact preimage quad, "
                                        "filtered with the exact integrator"),
        Setting(Option("central_step", 0.5, "float", 0.0, low_open=True,
                       help="central-difference step in pixels"), ("linearise",),
                details="used with jacobian central only"),
        Setting(Option("magnification", None, "choice", choices=(None,) + MAGNIFICATION_MODES,
                       help="rule for magnified pixels"), ("filter",),
                details="None: per material (Closest: the filter, Linear: bilinear); filter or bilinear: forced "
                        "for every material"),
        Setting(Option("tile_size", 128, "int", 1, MAX_TILE_SIZE, help="tile side in pixels"),
                ("rasterise", "edges"), details="bounds the memory of one tile; the image does not depend on it"),
        Setting(Option("max_pixels", None, "optional_int", 1, 2 ** 62,
                       help="render size limit in pixels"), ("geometry",),
                details="None: 67108864 (8192 x 8192), checked with the memory estimate before anything is "
                        "allocated", not_in=(("addon", _MAX_PIXELS_WHY), ("render_script", _MAX_PIXELS_WHY))),
        Setting(Option("max_footprint", MAX_FOOTPRINT_UV, "float", 0.0, low_open=True,
                       help="Jacobian clamp in UV units per pixel"), ("linearise",),
                not_in=tuple((e, _NOT_IN_UI) for e in ENTRY_POINTS)),
    )


def _filter_settings() -> tuple:
    """One setting per filter option, derived from each filter module's ``OPTIONS``."""
    out = {}
    for method in METHODS:
        try:
            declared = option_specs(method)
        except ImportError:  # a filter module that is not installed declares nothing
            continue
        for opt in declared:
            name = _RENAMED.get((method, opt.name), opt.name)
            if name in out:  # one option name in two filters: one setting used by both
                out[name] = replace(out[name], methods=out[name].methods + (method,))
                continue
            out[name] = Setting(replace(opt, name=name), ("filter",), methods=(method,), filter_name=opt.name)
    staircase = out.get("staircase_tolerance")
    if staircase is not None:
        out["staircase_tolerance"] = replace(staircase, details="the error-bounded rule: Sub chosen per footprint, "
                                          "capped at I of subdivisions. Separate from tolerance, which does not "
                                          "set it (an explicit tolerance did before the two were split)")
    return tuple(out.values())


def _with_flags(settings) -> tuple:
    return tuple(replace(s, flag=_FLAGS.get(s.name, "--" + s.name.replace("_", "-"))) for s in settings)


#: Every render setting, in the order of the docs, the CLI help and the panel.
SETTINGS: Tuple[Setting, ...] = _with_flags(_render_settings() + _filter_settings())
BY_NAME = {s.name: s for s in SETTINGS}

_TYPES = {"int_pair": Tuple[int, int], "int": int, "float": float, "optional_float": Optional[float],
          "optional_int": Optional[int], "bool": bool}


def _field_type(s: Setting):
    if s.kind == "choice":
        return Optional[str] if None in s.option.choices else str
    return _TYPES[s.kind]


def _filter_options(self) -> dict:
    """The filter options of this record's method, by the filter's own names (what
    :func:`parasat.filters.validate_options` returns for them)."""
    return {s.filter_name: getattr(self, s.name) for s in SETTINGS if s.filter_name and self.method in s.methods}


def _changed(self) -> dict:
    """The settings whose value differs from the default, by name."""
    return {s.name: getattr(self, s.name) for s in SETTINGS if getattr(self, s.name) != s.default}


def _describe(self) -> str:
    """The settings this record's method uses, one ``name=value`` each (for the plan's printout)."""
    used = [s for s in SETTINGS if (not s.methods or self.method in s.methods) and s.name != "method"]
    return " ".join(f"{s.name}={getattr(self, s.name)}" for s in used)


#: A frozen, typed record of every render setting (fields from :data:`SETTINGS`, with
#: their defaults); made by :func:`validate_settings`. ``filter_options()``: the chosen
#: filter's options by its own keywords; ``changed()``: the non-default settings;
#: ``describe()``: one line for the plan; ``as_dict()``: every field by name.
RenderSettings = make_dataclass(
    "RenderSettings", [(s.name, _field_type(s), field(default=s.default)) for s in SETTINGS], frozen=True,
    namespace={"filter_options": _filter_options, "changed": _changed, "describe": _describe,
               "as_dict": lambda self: asdict(self),
               "__doc__": "Every render setting of one render, validated (see :func:`validate_settings`)."})
RenderSettings.__module__ = __name__


def validate_settings(given: Optional[Mapping] = None, **kwargs) -> "RenderSettings":
    """Check render settings and fill in the defaults.

    Parameters
    ----------
    given : mapping, optional
        Setting name -> value.
    **kwargs
        More settings (they win over *given*).

    Returns
    -------
    RenderSettings
        Every setting: the given value normalised, or its default.

    Raises
    ------
    UnknownSettingError
        For a name that is not in :data:`SETTINGS`.
    SettingValueError
        For a value of the wrong type or out of range (the message names the setting,
        what it accepts and the value).
    UnknownOptionError
        For a filter option (not None) the chosen method does not take.
    """
    values = {**dict(given or {}), **kwargs}
    unknown = sorted(set(values) - set(BY_NAME))
    if unknown:
        raise UnknownSettingError(f"unknown render setting(s) {', '.join(map(repr, unknown))}; the settings are "
                                  f"{', '.join(BY_NAME)} (see docs/settings.md)")
    method = BY_NAME["method"].check(values.get("method", "msat"))
    out = {}
    for s in SETTINGS:
        if s.name not in values or (s.filter_name and values[s.name] is None):
            out[s.name] = s.default
            continue
        value = s.check(values[s.name])
        if s.methods and method not in s.methods:
            takes = ", ".join(x.name for x in SETTINGS if x.filter_name and method in x.methods) or "no options"
            exc = UnknownOptionError(f"option {s.name}={values[s.name]!r} applies only to filter method(s) "
                                     f"{', '.join(s.methods)}, not {method!r} ({method} takes {takes})")
            exc.setting = s.name
            raise exc
        out[s.name] = value
    return RenderSettings(**out)


def settings_for(entry_point: str) -> tuple:
    """The settings *entry_point* (one of :data:`ENTRY_POINTS`) offers, in declaration order."""
    if entry_point not in ENTRY_POINTS:
        raise ValueError(f"unknown entry point {entry_point!r}; expected one of {', '.join(ENTRY_POINTS)}")
    return tuple(s for s in SETTINGS if s.offered_by(entry_point))


def _optional_number(cast):
    """argparse type: a number, or ``none`` for None."""
    def parse(text):
        return None if text.strip().lower() == "none" else cast(text)
    parse.__name__ = cast.__name__
    return parse


def _argument(s: Setting) -> dict:
    """argparse keywords of setting *s*: no default (a flag not given sets no attribute:
    the declared default applies)."""
    default = "None" if s.default is None else s.default
    kw = {"dest": s.name, "default": argparse.SUPPRESS, "help": f"{s.help_text()} (default {default})".replace("%", "%%")}
    if s.kind == "bool":  # on by default: the flag turns it off
        kw["help"] = f"turn {s.name} off (on by default: {s.help_text()})".replace("%", "%%")
        return dict(kw, action="store_const", const=not s.default)
    if s.kind == "choice":
        return dict(kw, choices=[c for c in s.option.choices if c is not None])
    if s.kind == "int_pair":
        return dict(kw, nargs=2, type=int, metavar=("I", "J"))
    cast = int if "int" in s.kind else float
    if s.kind.startswith("optional_"):
        kw["help"] = kw["help"][:-1] + "; 'none' gives None)"
        return dict(kw, type=_optional_number(cast), metavar="N|none")
    return dict(kw, type=cast, metavar="N")


def add_arguments(parser, entry_point: str) -> None:
    """Add the flags of the settings *entry_point* offers (:func:`settings_for`) to an
    argparse *parser*; read them back with :func:`given_settings`."""
    group = parser.add_argument_group("render settings (docs/settings.md)")
    for s in settings_for(entry_point):
        group.add_argument(s.flag, **_argument(s))


def given_settings(args, entry_point: str) -> dict:
    """The settings given on the command line (parsed *args* of :func:`add_arguments`), by name."""
    given = vars(args)
    return {s.name: tuple(given[s.name]) if s.kind == "int_pair" else given[s.name]
            for s in settings_for(entry_point) if s.name in given}


def flag_message(exc: Exception) -> str:
    """The message of a settings error with the command-line flag of its setting first."""
    name = getattr(exc, "setting", "")
    return f"{BY_NAME[name].flag}: {exc}" if name in BY_NAME else str(exc)


def _cell(text: str) -> str:
    return str(text).replace("|", "\\|").replace("\n", " ")


def _range_cell(s: Setting) -> str:
    if s.kind == "choice":
        return ", ".join("None" if c is None else f"`{c}`" for c in s.option.choices)
    return s.option.accepted()


def settings_table() -> str:
    """The Markdown table of every setting (the body of docs/settings.md, generated here)."""
    rows = ["| setting | CLI flag | default | accepts | filters | stages | help | left out of |",
            "| --- | --- | --- | --- | --- | --- | --- | --- |"]
    for s in SETTINGS:
        reasons = {}
        for entry, why in s.not_in:
            reasons.setdefault(why, []).append(entry)
        left = "; ".join(f"{', '.join(entries)}: {why}" for why, entries in reasons.items()) or "-"
        default = "None" if s.default is None else f"`{s.default}`"
        cells = (f"`{s.name}`", f"`{s.flag}`", default, _range_cell(s), ", ".join(s.methods) or "all",
                 ", ".join(s.stages), s.help_text(), left)
        rows.append("| " + " | ".join(_cell(x) for x in cells) + " |")
    return "\n".join(rows) + "\n"


#: The header of docs/settings.md above the generated table.
DOC_HEADER = """# Render settings

Every render setting, as `parasat.settings.SETTINGS` declares it (this table is generated
by `parasat.settings.settings_document()`; `tests/core/test_settings.py` checks the file
matches). The same names are the keyword arguments of `parasat.plan.make_plan` and
`parasat.render.render`, the keys of `parasat render-batch`'s settings, the add-on's
properties (`scene.parasat`; `edges` is `exact_edges`, `subdivisions` is `sub_i`/`sub_j`,
a setting that may be None has a "use" switch) and the flags of `parasat render`,
`parasat render-batch` and `blender_scripts/render.py`.

Rules, whichever entry point:

- A default is a value: giving a setting its default renders exactly as leaving it out.
- A bad value is refused with a message naming the setting, what it accepts and the value
  (`parasat render` exits 2, the add-on reports an error, render.py exits 2).
- A filter option of another filter than the chosen one is refused (it would do nothing), whatever its value.
- `tolerance` is the renderer's accuracy knob; msat's staircase bound is
  `staircase_tolerance`. **Change:** `--tolerance X` no longer sets msat's staircase bound
  (an explicit tolerance used to); pass `--staircase-tolerance X` as well for the old
  meaning. The bench's viewer rows at other tolerances pass both.

"""


def settings_document() -> str:
    """The whole text of docs/settings.md: :data:`DOC_HEADER` and :func:`settings_table`."""
    return DOC_HEADER + settings_table()
