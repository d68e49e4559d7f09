"""The error every extraction step raises, and the matrix conversion they share."""
from __future__ import annotations

import numpy as np


class ExtractionError(ValueError):
    """The Blender scene cannot be rendered; the message says what to fix."""


def matrix_to_numpy(matrix) -> np.ndarray:
    """A Blender matrix (``mathutils.Matrix``, e.g. ``Object.matrix_world``) as a float64 array.

    Parameters
    ----------
    matrix : mathutils.Matrix
        Row-major, as Blender indexes it (``matrix[row][column]``).

    Returns
    -------
    numpy.ndarray
        The same rows (4 x 4 for a world matrix): ``out @ (x, y, z, 1)`` transforms a point.
    """
    return np.array([list(row) for row in matrix], dtype=np.float64)
