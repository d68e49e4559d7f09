"""Filter options: each filter module declares its options once, as :class:`Option` s.

A filter module's ``OPTIONS`` is a tuple of :class:`Option` (name, default, kind and
range, help). :func:`check_options` is the one validation every entry point goes
through (``filter_texels``, ``table_reads``, :func:`parasat.filters.validate_options`,
and so the plan, the renderer, the CLI, the add-on and the bench). Two kinds of mistake,
two exception types, whichever entry point:

* :class:`OptionValueError`: a declared option with a value of the wrong type or out of
  its range (a :class:`ValueError`);
* :class:`UnknownOptionError`: an option the chosen filter does not take (a
  :class:`ValueError` and a :class:`TypeError`, as Python raises for an unexpected
  keyword argument).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Mapping, Optional, Sequence

import numpy as np

from ..errors import ParasatError

#: Option kinds: how a value is checked and normalised (the filters declare the first four;
#: :mod:`parasat.settings` declares the render settings with all of them).
KINDS = ("int_pair", "int", "float", "optional_float", "optional_int", "bool", "choice")


class OptionError(ParasatError, ValueError):
    """A filter option is wrong (base of the two kinds below)."""


class OptionValueError(OptionError):
    """A filter option has a value of the wrong type or outside its declared range."""


class UnknownOptionError(OptionError, TypeError):
    """An option the chosen filter does not take."""


@dataclass(frozen=True)
class Option:
    """One filter option.

    Attributes
    ----------
    name : str
        Keyword name.
    default : object
        Value used when the option is not given (None for ``optional_float``: off).
    kind : one of :data:`KINDS`
        ``int_pair``: two integers (a pair, never a scalar); ``int``: an integer;
        ``float``: a real number; ``optional_float``: None or a real number;
        ``optional_int``: None or an integer; ``bool``: True or False; ``choice``:
        one of :attr:`choices`.
    low, high : float
        Inclusive range of each value (``high`` may be ``math.inf``; unused by
        ``bool`` and ``choice``).
    low_open : bool
        True when ``low`` itself is excluded.
    help : str
        What the option means (used in error messages and user interfaces).
    choices : tuple
        The accepted values of a ``choice`` option (None among them: "not set").
    """

    name: str
    default: object
    kind: str
    low: float = -math.inf
    high: float = math.inf
    low_open: bool = False
    help: str = ""
    choices: tuple = ()

    def _range_text(self) -> str:
        low, high = _number_text(self.low), _number_text(self.high)
        if self.low == -math.inf and self.high == math.inf:
            return "(any)"
        if self.high == math.inf:
            return f"> {low}" if self.low_open else f">= {low}"
        return f"in [{low}, {high}]"

    def _in_range(self, x) -> bool:
        above = x > self.low if self.low_open else x >= self.low
        return bool(above and x <= self.high and math.isfinite(x))

    def accepted(self) -> str:
        """What a value must be, in words (e.g. ``an integer in [1, 65536]``)."""
        if self.kind == "choice":
            return "one of " + ", ".join(map(repr, self.choices))
        return {"int_pair": f"two integers {self._range_text()}", "int": f"an integer {self._range_text()}",
                "float": f"a finite number {self._range_text()}",
                "optional_float": f"None or a finite number {self._range_text()}",
                "optional_int": f"None or an integer {self._range_text()}",
                "bool": "True or False"}[self.kind]

    def check(self, method: str, value):
        """Return *value* normalised (tuple of ints, int, float, bool or one of the
        choices), or raise :class:`OptionValueError` naming the option, what it
        accepts and the value given (*method*: who asks, the message's prefix)."""
        what = self.accepted()
        if self.kind.startswith("optional_") and value is None:
            return None
        try:
            if self.kind in ("bool", "choice"):
                out, ok = _convert_exact(self.kind, value, self.choices)
            else:
                out = _convert(self.kind.replace("optional_", ""), value)
                ok = all(self._in_range(v) for v in (out if isinstance(out, tuple) else (out,)))
        except (TypeError, ValueError, OverflowError):
            ok = False
        if not ok:
            detail = f" ({self.help})" if self.help else ""
            raise OptionValueError(f"{method}: {self.name} must be {what}{detail}, got {value!r}")
        return out


def _number_text(x: float) -> str:
    """*x* for a message: an integer as such (2**62 in full), anything else as ``%g``."""
    return str(int(x)) if math.isfinite(x) and float(x).is_integer() and abs(x) >= 1e6 else f"{x:g}"


def _convert_exact(kind: str, value, choices):
    """``(value, ok)`` of a ``bool`` (a Python or numpy bool only) or ``choice`` option."""
    if kind == "bool":
        ok = isinstance(value, (bool, np.bool_))
        return (bool(value) if ok else value), ok
    ok = any(value is c or (c is not None and isinstance(value, str) and value == c) for c in choices)
    return value, ok


def _convert(kind: str, value):
    """The value as the kind's Python type; raises TypeError/ValueError if it is not one."""
    if isinstance(value, (str, bytes)):
        raise TypeError("text is not a number")
    if kind == "int_pair":
        pair = tuple(value)
        if len(pair) != 2 or any(float(v) != int(v) for v in pair):
            raise ValueError("not two integers")
        return int(pair[0]), int(pair[1])
    if kind == "int":
        if isinstance(value, bool) or not float(value) == int(value) or not hasattr(value, "__index__"):
            raise ValueError("not an integer")
        return int(value)
    return float(value)


def check_options(method: str, declared: Sequence[Option], given: Mapping[str, object],
                  owners: Optional[Mapping[str, Sequence[str]]] = None) -> dict:
    """Validate *given* options against a filter's *declared* ones.

    Parameters
    ----------
    method : str
        The filter's name (for messages).
    declared : sequence of Option
        The filter module's ``OPTIONS``.
    given : mapping
        Keyword options as passed by the caller.
    owners : mapping name -> methods, optional
        Which filters take each option name, to say where an unused option belongs.

    Returns
    -------
    dict
        Every declared option by name: the given value normalised, or the default.

    Raises
    ------
    UnknownOptionError
        If an option is not declared by this filter.
    OptionValueError
        If a value has the wrong type or is out of range.
    """
    names = {o.name: o for o in declared}
    for name, value in given.items():
        if name not in names:
            where = sorted((owners or {}).get(name, ()))
            takes = ", ".join(names) or "no options"
            if where:
                raise UnknownOptionError(f"option {name}={value!r} applies only to filter method(s) "
                                         f"{', '.join(where)}, not {method!r} ({method} takes {takes})")
            raise UnknownOptionError(f"unknown option {name!r} for filter {method!r} ({method} takes {takes})")
    return {o.name: (o.check(method, given[o.name]) if o.name in given else o.default) for o in declared}
