"""Frame ranges and per-frame output paths (no ``bpy``: the headless scripts and the
"Render Animation" operator share it, and plain Python can import it).

Output paths follow Blender's own output setting: the last run of ``#`` in the file
name is replaced by the frame number padded with zeros to the run's length
(``frame_####.exr`` at frame 7 -> ``frame_0007.exr``; ``-0007`` for frame -7); a
path without ``#`` gets the frame number padded to 4 digits before its extension
(``shot.exr`` -> ``shot0007.exr``).

Output paths written as Blender writes them, ``//`` meaning the folder of the .blend file,
are resolved by :func:`output_path`, the one place that refuses ``//`` in an unsaved file
(the panel's EXR and animation paths and ``blender_scripts/render.py --out``).
"""
from __future__ import annotations

import os
import re

_RANGE = re.compile(r"^\s*(-?\d+)(?:\s*-\s*(-?\d+))?(?:\s*:\s*(\d+))?\s*$")
_HASHES = re.compile(r"#+")


def parse_frame_range(text: str):
    """Parse ``"A-B[:STEP]"`` (or ``"A"``) into ``(start, end, step)``, ``end`` inclusive.

    Raises
    ------
    ValueError
        If the text is not of that form, ``B < A`` or ``STEP < 1``.
    """
    m = _RANGE.match(str(text))
    if m is None:
        raise ValueError(f"frame range {text!r} is not of the form A-B or A-B:STEP (e.g. 1-250 or 1-250:10)")
    start = int(m.group(1))
    end = int(m.group(2)) if m.group(2) is not None else start
    step = int(m.group(3)) if m.group(3) is not None else 1
    if end < start:
        raise ValueError(f"frame range {text!r}: the last frame {end} is before the first {start}")
    if step < 1:
        raise ValueError(f"frame range {text!r}: the step must be >= 1, got {step}")
    return start, end, step


def frame_numbers(start: int, end: int, step: int = 1):
    """The frames ``start, start + step, ...`` up to ``end`` inclusive, as a list."""
    if step < 1:
        raise ValueError(f"frame step must be >= 1, got {step}")
    return list(range(int(start), int(end) + 1, int(step)))


def frame_path(template: str, frame: int) -> str:
    """The output path of *frame* for a path *template* with ``#`` placeholders
    (see the module docstring for the rule)."""
    directory, name = os.path.split(template)
    digits = lambda n: ("-" if frame < 0 else "") + str(abs(int(frame))).zfill(n)  # noqa: E731
    runs = list(_HASHES.finditer(name))
    if runs:
        last = runs[-1]
        name = name[:last.start()] + digits(len(last.group())) + name[last.end():]
    else:
        stem, ext = os.path.splitext(name)
        name = stem + digits(4) + ext
    return os.path.join(directory, name)


class OutputPathError(ValueError):
    """An output path cannot be used; the message says what to change."""


def output_path(raw: str, blend_path: str, what: str = "output path") -> str:
    """The absolute path an output path *raw* stands for, as Blender reads it.

    Parameters
    ----------
    raw : str
        The path as the user gave it; ``//`` at its start means the folder of the .blend file.
    blend_path : str
        ``bpy.data.filepath``: the open .blend file, "" when it is not saved.
    what : str, optional
        How the message names the path (``"EXR path"``, ``"--out"`` ...).

    Returns
    -------
    str
        The absolute, normalised path.

    Raises
    ------
    OutputPathError
        If *raw* is empty, or starts with ``//`` while the .blend file is not saved (Blender
        would resolve it against its working directory, which the user did not choose).
    """
    raw = str(raw).strip()
    if not raw:
        raise OutputPathError(f"{what} is empty")
    if raw.startswith("//"):
        if not blend_path:
            raise OutputPathError(f"{what} {raw!r} is relative to the .blend file (//), which is not saved yet: "
                                  f"save the file or give an absolute path")
        return os.path.normpath(os.path.join(os.path.dirname(os.path.abspath(blend_path)), raw[2:]))
    return os.path.abspath(raw)
