"""Helpers of the batch tests: small scene files and a worker plugin that kills its worker."""
from __future__ import annotations

import os
import signal

import numpy as np
from distributed.diagnostics.plugin import WorkerPlugin

from parasat.scenes import builtin
from parasat.texture import Texture

#: Frame size of the batch tests (tiny: the tests measure correctness, not speed).
RES = (32, 24)


def write_frames(directory, count=4, textures=2):
    """Write *count* checker-plane scene files ``frame_0000.npz`` ... into *directory*.

    The camera rises 0.25 m per frame (so every frame differs); frame k uses texture
    ``k % textures`` (different checker texels), so *textures* distinct textures are
    shared by the frames. Returns the list of paths.
    """
    paths = []
    for k in range(count):
        scene = builtin("checker-plane", RES)
        scene.camera.matrix_world[2, 3] += 0.25 * k
        mat = next(m for m in scene.materials if m.image is not None)
        tex = mat.image.texture
        pixels = np.array(tex.integer_pixels if tex.integer_pixels is not None else tex.pixels)
        variant = k % textures
        if variant:
            pixels = np.roll(pixels, variant, axis=1)
        mat.image.texture = Texture(pixels, wrap=tex.wrap, name=tex.name)
        path = os.path.join(str(directory), f"frame_{k:04d}.npz")
        scene.save(path)
        paths.append(path)
    return paths


class KillOnFirstRun(WorkerPlugin):
    """Dask worker plugin: the first time a task whose key contains *name* starts
    executing (on any worker), its worker process is killed with SIGKILL.

    A marker file in *marker_dir* records that the kill happened (the workers share it).
    """

    def __init__(self, name, marker_dir):
        self.name = name
        self.marker = os.path.join(str(marker_dir), f"killed-{name}")

    def transition(self, key, start, finish, **kwargs):
        if finish == "executing" and self.name in str(key):
            try:
                fd = os.open(self.marker, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
            except FileExistsError:
                return
            os.write(fd, str(os.getpid()).encode())
            os.close(fd)
            os.kill(os.getpid(), signal.SIGKILL)
