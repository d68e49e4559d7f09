"""Point sampling: the value of the texel that contains the footprint centre.

No area filtering at all; the aliasing baseline. Texel conventions and wrap modes are
those of :mod:`parasat.wrap`.
"""
from __future__ import annotations

import numpy as np

from ..wrap import sample_nearest
from .options import check_options

TABLES = ()
OPTIONS = ()


def filter_texels(texture, center, jacobian, **options) -> np.ndarray:
    """Point-sample the texture at each footprint centre (the Jacobian is ignored).

    Parameters
    ----------
    texture, center, jacobian : Texture, ndarray (N, 2), ndarray (N, 2, 2)
        Footprints in texel units, validated and reduced; the Jacobian is unused.
        (The signature of every filter: see :mod:`parasat.filters`.)
    **options
        None accepted (:class:`~parasat.filters.options.UnknownOptionError`).

    Returns
    -------
    ndarray (N, C) float64
        The texel containing the centre, under the texture's wrap mode.
    """
    check_options("point", OPTIONS, options)
    center = np.asarray(center, dtype=np.float64)
    return sample_nearest(texture.pixels, texture.wrap, center[:, 0], center[:, 1])


def table_reads(jacobian_texels, **options) -> np.ndarray:
    """One texel read per footprint (float64 (N,))."""
    check_options("point", OPTIONS, options)
    return np.ones(np.asarray(jacobian_texels).shape[0])
