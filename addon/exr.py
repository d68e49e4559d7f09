"""Atomic OpenEXR output from inside Blender.

The core's :func:`parasat.imageio.write_exr` needs the ``OpenEXR`` Python package,
which Blender's own Python does not ship. When it is missing, the file is written by
Blender's image writer instead: a temporary float image datablock tagged Non-Color (so
Blender writes the values unchanged; a generated float image saved as EXR would
otherwise be re-encoded) saved to a temporary file next to the target, then renamed
over it. The temporary datablock is removed again, so the blend data is unchanged.
Both writers store 32-bit float RGBA, bit-exact.
"""
from __future__ import annotations

import os

import bpy
import numpy as np

from .core_import import ensure_core


def openexr_available() -> bool:
    """True if the ``OpenEXR`` package is importable (then the core writes the file)."""
    try:
        import OpenEXR  # noqa: F401
    except ImportError:
        return False
    return True


def write_exr_blender(path: str, rgba: np.ndarray, outputs=None) -> None:
    """Write *rgba* (H, W, 4) linear float, row 0 bottom, to *path* with Blender's EXR writer, atomically.

    *outputs*: an optional :class:`parasat.commit.OutputSet` to add the file to
    (committed with the run's other outputs) instead of writing it on its own.

    Raises
    ------
    OSError
        :class:`parasat.errors.OutputError` if the file cannot be written (the target
        is left as it was, no temporary remains).
    """
    ensure_core()
    from parasat.commit import write_atomic  # the one home of atomic writes

    rgba = np.ascontiguousarray(rgba, dtype=np.float32)
    h, w = rgba.shape[:2]
    path = os.path.abspath(path)

    def write(tmp):
        image = None
        try:
            image = bpy.data.images.new(".parasat_exr_writer", w, h, alpha=True, float_buffer=True)
            image.colorspace_settings.name = "Non-Color"
            image.pixels.foreach_set(rgba.reshape(-1))
            image.update()
            image.filepath_raw = tmp
            image.file_format = "OPEN_EXR"
            image.save()
        except RuntimeError as exc:  # bpy reports write failures as RuntimeError
            raise OSError(f"Blender's EXR writer failed: {exc}") from None
        finally:
            if image is not None:
                bpy.data.images.remove(image)
        if os.path.getsize(tmp) == 0:
            raise OSError("Blender wrote an empty file")

    if outputs is not None:
        outputs.add(path, write)
    else:
        write_atomic(path, write)


def write_exr(path: str, rgba: np.ndarray, force_blender: bool = False, outputs=None) -> str:
    """Write the render to an OpenEXR file atomically; return which writer was used.

    Parameters
    ----------
    path : str
    rgba : ndarray (H, W, 4) float, linear, row 0 bottom.
    force_blender : bool
        Use Blender's writer even when OpenEXR is installed (tests).

    Returns
    -------
    {"core", "blender"}
    """
    if not force_blender and openexr_available():
        from parasat.imageio import write_exr as core_write

        core_write(path, rgba, outputs=outputs)
        return "core"
    write_exr_blender(path, rgba, outputs=outputs)
    return "blender"
