"""The texture container shared by every filter.

Conventions (the same everywhere in parasat)
--------------------------------------------
* Pixels are an array ``(H, W)`` or ``(H, W, C)``. Row 0 is v = 0 (the bottom of the
  image), column 0 is u = 0: the orientation of Blender's ``image.pixels``.
* UV units: u in [0, 1) spans the width once, v in [0, 1) the height once. Texel
  ``(i, j)`` (row i, column j) covers u in [j/W, (j+1)/W), v in [i/H, (i+1)/H); its
  centre is at ((j + 0.5)/W, (i + 0.5)/H).
* "Texel units" are UV times (W, H): x = u W, y = v H.
* The reconstruction that box filters integrate is the piecewise-constant
  (nearest-texel) texture.
* Wrap modes use the names of Blender's Image Texture node: ``"repeat"``,
  ``"extend"`` (clamp to the edge texel), ``"clip"`` (zero outside [0, 1)^2) and
  ``"mirror"`` (period 2, reflected on every odd period).
"""
from __future__ import annotations

import warnings
from typing import Callable, Dict, List

import numpy as np

from .limits import check_texel_range
from .wrap import WRAP_MODES

#: Value that replaces NaN, +Inf and -Inf texels on load.
BAD_TEXEL_REPLACEMENT = 0.0

_INTEGER_KINDS = {np.dtype(np.uint8), np.dtype(np.uint16), np.dtype(np.int8), np.dtype(np.int16)}


class BadTexelWarning(UserWarning):
    """Emitted once per :class:`Texture` whose pixels held NaN or Inf values."""


class Texture:
    """A texture image plus its lazily built lookup tables.

    Parameters
    ----------
    pixels : array_like, shape (H, W) or (H, W, C)
        Texel values, any real dtype. Row 0 is v = 0 (bottom), column 0 is u = 0.
        8- and 16-bit integer data are kept as integers so that summed-area tables
        built from them are exact (int64); values are *not* rescaled (a uint8 texel
        of 255 filters to 255.0). Other dtypes are converted to float64.
    wrap : {"repeat", "extend", "clip", "mirror"}
        What the texture is outside [0, 1)^2 in UV.
    name : str, optional
        Used in messages.

    Attributes
    ----------
    pixels : ndarray, float64, shape (H, W, C)
        The sanitised texels as float64 (always 3-D).
    integer_pixels : ndarray or None
        The original integer texels (H, W, C) for 8/16-bit input, else None.
    bad_texel_count : int
        How many texel values (counting channels separately) were NaN or +-Inf and
        were replaced by :data:`BAD_TEXEL_REPLACEMENT` (0.0). Reported once by a
        :class:`BadTexelWarning`.
    tables_built : list of str
        Names of the tables built so far, in build order (e.g. ``["sat"]``). Each
        table is built at most once, on first use; the render plan and the tests
        read this list to prove that unused tables are never built.

    Raises
    ------
    ValueError
        If the array is not 2-D or 3-D, is empty, has no channels, is not real
        numeric data, or the wrap mode is unknown; a
        :class:`parasat.limits.LimitError` if a finite texel's magnitude exceeds
        :data:`parasat.limits.MAX_TEXEL_MAGNITUDE` (1e30).
    """

    def __init__(self, pixels, wrap: str = "repeat", name: str = "texture"):
        if wrap not in WRAP_MODES:
            raise ValueError(f"texture {name!r}: unknown wrap mode {wrap!r}; expected one of {WRAP_MODES}")
        arr = np.asarray(pixels)
        if arr.dtype == object or not (np.issubdtype(arr.dtype, np.number) or arr.dtype == bool):
            raise ValueError(f"texture {name!r}: pixels must be real numbers, got dtype {arr.dtype}")
        if np.iscomplexobj(arr):
            raise ValueError(f"texture {name!r}: pixels must be real, got complex dtype {arr.dtype}")
        if arr.ndim == 2:
            arr = arr[:, :, None]
        if arr.ndim != 3:
            raise ValueError(f"texture {name!r}: pixels must have shape (H, W) or (H, W, C), got {arr.shape}")
        h, w, c = arr.shape
        if h < 1 or w < 1 or c < 1:
            raise ValueError(f"texture {name!r}: pixels must be non-empty, got shape {arr.shape}")
        self.name = name
        self.wrap = wrap
        self.bad_texel_count = 0
        if arr.dtype in _INTEGER_KINDS:
            self.integer_pixels = np.ascontiguousarray(arr)
            self.pixels = arr.astype(np.float64)
        else:
            self.integer_pixels = None
            values = np.array(arr, dtype=np.float64, copy=True)
            bad = ~np.isfinite(values)
            count = int(bad.sum())
            if count:
                values[bad] = BAD_TEXEL_REPLACEMENT
                self.bad_texel_count = count
                warnings.warn(
                    f"texture {name!r}: replaced {count} NaN/Inf texel value(s) with {BAD_TEXEL_REPLACEMENT}",
                    BadTexelWarning,
                    stacklevel=2,
                )
            check_texel_range(values, name)  # |texel| <= MAX_TEXEL_MAGNITUDE, else a clear error (not Inf/NaN)
            self.pixels = values
        self.pixels.setflags(write=False)
        self.tables_built: List[str] = []
        self._tables: Dict[str, object] = {}

    # ------------------------------------------------------------------ shape
    @property
    def height(self) -> int:
        """Number of texel rows H (along v)."""
        return self.pixels.shape[0]

    @property
    def width(self) -> int:
        """Number of texel columns W (along u)."""
        return self.pixels.shape[1]

    @property
    def channels(self) -> int:
        """Number of channels C."""
        return self.pixels.shape[2]

    @property
    def shape(self):
        """``(H, W, C)``."""
        return self.pixels.shape

    @property
    def integer_scale(self) -> float:
        """Factor that maps the stored values to [0, 1]: 1/255 for uint8, 1/65535 for
        uint16, 1/127 and 1/32767 for int8/int16, 1.0 for float data (kept as given)."""
        if self.integer_pixels is None:
            return 1.0
        return 1.0 / float(np.iinfo(self.integer_pixels.dtype).max)

    @property
    def stored_pixels(self) -> np.ndarray:
        """The texels as stored: :attr:`integer_pixels` for 8/16-bit input, else
        :attr:`pixels` (what a scene file or a fresh copy of the texture keeps)."""
        return self.integer_pixels if self.integer_pixels is not None else self.pixels

    @property
    def mean(self) -> np.ndarray:
        """Per-channel mean of the texels, float64, shape (C,)."""
        return self.pixels.mean(axis=(0, 1))

    @property
    def value_range(self):
        """Per-channel ``(min, max)`` of the texels as two float64 arrays of shape (C,)."""
        return self.pixels.min(axis=(0, 1)), self.pixels.max(axis=(0, 1))

    # ----------------------------------------------------------------- tables
    def table(self, name: str, build: Callable[["Texture"], object]):
        """Return the table called *name*, building it with ``build(self)`` on first use.

        Every table a filter needs goes through here, so each is built once and
        recorded in :attr:`tables_built`.
        """
        if name not in self._tables:
            self._tables[name] = build(self)
            self.tables_built.append(name)
        return self._tables[name]

    def built_tables(self) -> Dict[str, object]:
        """The tables built so far, by name (a new dict; the tables themselves are shared)."""
        return dict(self._tables)

    def __repr__(self) -> str:
        h, w, c = self.shape
        return f"Texture(name={self.name!r}, {w}x{h}x{c}, wrap={self.wrap!r})"
