"""Write docs/edges.md's silhouette crop: wood-cylinder at 512 x 384, one coverage sample
per pixel (before) against exact edge coverage (after), enlarged 8x with nearest
neighbour, sRGB.

    PYTHONPATH=core .venv/bin/python tests/bench/edge_images.py docs/images/silhouette-crop.png
"""
import sys

import numpy as np

from parasat.imageio import write_png
from parasat.render import render
from parasat.scenes import builtin


def crop_pair(name="wood-cylinder", window=(192, 240, 64, 40), scale=6):
    sc = builtin(name)
    before = render(sc, "msat", tolerance=None, edges=False, split=False).image
    after = render(sc, "msat").image
    x0, y0, w, h = window
    a = before[y0:y0 + h, x0:x0 + w]
    b = after[y0:y0 + h, x0:x0 + w]
    gap = np.ones((h, 2, 4), dtype=np.float32)
    pair = np.concatenate([a, gap, b], axis=1)
    return np.repeat(np.repeat(pair, scale, axis=0), scale, axis=1)


if __name__ == "__main__":
    write_png(sys.argv[1], crop_pair())
