"""Frame ranges and per-frame output paths (no ``bpy``: the headless scripts and the
"Render Animation" operator share it, and plain Python can import it).

Output paths follow Blender's own output setting: the last run of ``#`` in the file
name is replaced by the frame number padded with zeros to the run's length
(``frame_####.exr`` at frame 7 -> ``frame_0007.exr``; ``-0007`` for frame -7); a
path without ``#`` gets the frame number padded to 4 digits before its extension
(``shot.exr`` -> ``shot0007.exr``).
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
