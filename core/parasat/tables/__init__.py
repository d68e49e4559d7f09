"""Per-texture tables, each built once on first use and cached on the
:class:`~parasat.texture.Texture` (``texture.table(name, build)``):

* :mod:`parasat.tables.sat` -- the wrap-aware summed-area table (``sat_for``, table ``"sat"``);
* :mod:`parasat.tables.pyramid` -- the box-filtered mip pyramid (``pyramid_for``, ``"pyramid"``);
* :mod:`parasat.tables.row_integrals` -- per-row prefix integrals F and G for the exact
  filter (``row_integrals_for``, ``column_integrals_for``; ``"row_integrals"``,
  ``"column_integrals"``).
"""
