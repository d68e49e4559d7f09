"""The cluster-free parts of :mod:`parasat.batch`: hashing, splitting and re-attaching
shared arrays, output paths, the completeness rule, the read-ahead order."""
import os

import numpy as np
import pytest

from parasat import batch
from parasat.scene import Scene

from batch_helpers import RES, write_frames

SETTINGS = {"method": "msat", "tile_size": 16}


def test_array_key_depends_on_dtype_shape_and_bytes():
    a = np.arange(12, dtype=np.float64)
    assert batch.array_key(a) == batch.array_key(a.copy())
    assert batch.array_key(a) != batch.array_key(a.reshape(3, 4))
    assert batch.array_key(a) != batch.array_key(a.astype(np.float32))
    b = a.copy()
    b[5] = np.nextafter(b[5], 10)
    assert batch.array_key(a) != batch.array_key(b)
    assert batch.array_key(a[::2]) == batch.array_key(np.ascontiguousarray(a[::2]))


def test_split_and_attach_shared_round_trip_renders_identically(tmp_path):
    (path,) = write_frames(tmp_path, count=1)
    want = batch.render_scene(Scene.load(path), SETTINGS).image
    scene = Scene.load(path)
    textures, meshes, arrays = batch.split_shared(scene, min_bytes=2048)
    assert len(textures) == 1 and scene.materials[textures[0].material_index].image is None
    assert {r.attribute for r in meshes} == {"triangles", "uvs"} and scene.meshes[0].uvs is None
    assert set(arrays) == {r.key for r in textures} | {r.key for r in meshes}
    task = batch.FrameTask("f", scene, textures, SETTINGS, None, meshes=meshes)
    assert task.keys == list(dict.fromkeys([r.key for r in textures] + [r.key for r in meshes]))
    got = batch.run_frame_task(task, *[arrays[k] for k in task.keys])
    assert got["status"] == "done" and got["cpu_seconds"] > 0
    assert np.array_equal(got["image"].view(np.uint32), want.view(np.uint32))
    assert not scene.meshes[0].uvs.flags.writeable  # shared between frames on a worker: read-only


def test_a_scene_that_cannot_be_rendered_is_a_failed_result_not_an_exception(tmp_path):
    (path,) = write_frames(tmp_path, count=1)
    scene = Scene.load(path)
    scene.camera.clip_start = -1.0
    textures, meshes, arrays = batch.split_shared(scene)
    task = batch.FrameTask("f", scene, textures, SETTINGS, None, meshes=meshes)
    got = batch.run_frame_task(task, *[arrays[k] for k in task.keys])
    assert got["status"] == "failed" and "clip" in got["message"].lower()


def test_outputs_resolution_and_completeness(tmp_path):
    pytest.importorskip("OpenEXR")
    from parasat.imageio import write_exr

    (path,) = write_frames(tmp_path, count=1)
    assert batch.output_path(path, tmp_path / "out") == os.path.join(str(tmp_path / "out"), "frame_0000.exr")
    assert batch.scene_resolution(path) == RES
    with pytest.raises(ValueError, match="scene header"):
        batch.scene_resolution(tmp_path / "nothing.npz")
    exr = tmp_path / "x.exr"
    assert not batch.output_is_complete(exr, RES)
    write_exr(exr, np.zeros((RES[1], RES[0], 4), np.float32))
    assert batch.output_is_complete(exr, RES)
    assert not batch.output_is_complete(exr, (RES[0] + 1, RES[1]))
    write_exr(exr, np.zeros((RES[1], RES[0], 2), np.float32))  # grey + alpha is written as RGBA too
    assert batch.output_is_complete(exr, RES)
    exr.write_bytes(exr.read_bytes()[:-64])
    assert not batch.output_is_complete(exr, RES)


def test_read_ahead_keeps_the_order_and_reports_errors_per_item():
    def read(i):
        if i == 3:
            raise ValueError("bad 3")
        return i * i

    seen = [(i, fut.exception() is None and fut.result()) for i, fut in batch._read_ahead(range(7), read,
                                                                                         threads=2, ahead=3)]
    assert [i for i, _ in seen] == list(range(7))
    assert [r for i, r in seen if i != 3] == [0, 1, 4, 16, 25, 36] and seen[3][1] is False
