"""parasat: anti-aliased texture filtering over pixel footprints.

The public API: :class:`Texture`, :func:`filter_footprints`, :func:`filter_quads`
and the scene/renderer entry points. Conventions are stated in
:mod:`parasat.texture` (texture orientation, UV units, wrap modes) and
:mod:`parasat.scene` (pixel grid, camera).
"""
from .texture import Texture, WRAP_MODES, BadTexelWarning, BAD_TEXEL_REPLACEMENT
from .filters import METHODS, filter_footprints, filter_quads, tables_needed, is_magnified

__version__ = "0.1.0"

__all__ = ["Texture", "WRAP_MODES", "BadTexelWarning", "BAD_TEXEL_REPLACEMENT", "METHODS",
           "filter_footprints", "filter_quads", "tables_needed", "is_magnified"]
