"""Per-texture tables, each built once on first use and cached on the
:class:`~parasat.texture.Texture` (``texture.table(name, build)``):

* :mod:`parasat.tables.sat` -- the wrap-aware summed-area table (``sat_for``, table ``"sat"``);
* :mod:`parasat.tables.pyramid` -- the box-filtered mip pyramid (``pyramid_for``, ``"pyramid"``);
* :mod:`parasat.tables.row_integrals` -- per-row prefix integrals F and G for the exact
  filter (``row_integrals_for``, ``column_integrals_for``; ``"row_integrals"``,
  ``"column_integrals"``).
"""
from typing import Iterable

from .pyramid import pyramid_for
from .row_integrals import column_integrals_for, row_integrals_for
from .sat import TABLE_NAME as SAT_TABLE, sat_for

#: Table name -> the function that returns it (building and caching it on first use).
BUILDERS = {SAT_TABLE: sat_for, "pyramid": pyramid_for, "row_integrals": row_integrals_for,
            "column_integrals": column_integrals_for}


def build_tables(texture, names: Iterable[str]) -> None:
    """Build (or find cached) the tables *names* of *texture* now.

    Parameters
    ----------
    texture : parasat.texture.Texture
    names : iterable of str, keys of :data:`BUILDERS` (e.g. ``parasat.tables_needed(method)``).

    Raises
    ------
    KeyError
        If a name is not a table of this package.
    """
    for name in names:
        if name not in BUILDERS:
            raise KeyError(f"no texture table called {name!r} (known: {', '.join(sorted(BUILDERS))})")
        BUILDERS[name](texture)
