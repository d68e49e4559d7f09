"""Occluders in the core: ``Mesh.holdout``, :func:`parasat.scene.apply_occluders`, the plan and the render."""
from __future__ import annotations

import json

import numpy as np
import pytest

from parasat.plan import make_plan
from parasat.render import render
from parasat.scene import Camera, Material, Mesh, Scene, apply_occluders, load_scene, save_scene
from render_helpers import look_at, quad_mesh, textured


def _box(center, half, name="box", material=0) -> Mesh:
    """An axis-aligned box (12 triangles) with zero UVs."""
    c = np.asarray(center, dtype=float)
    h = np.asarray(half, dtype=float)
    pos = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], dtype=float) * h + c
    quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    tris = np.array([t for a, b, cc, d in quads for t in ((a, b, cc), (a, cc, d))])
    return Mesh(name, pos, tris, np.zeros((tris.shape[0], 3, 2)), material_index=np.full(tris.shape[0], material))


def occluded_scene(transparent=False) -> Scene:
    """A checker plane z = 0 seen from above, a box between it and the camera, a grey box material."""
    corners = np.array([[-2, -2, 0], [2, -2, 0], [2, 2, 0], [-2, 2, 0]], dtype=float)
    plane = quad_mesh(corners, (corners[:, :2] + 2) / 4, name="plane")
    tex = (np.indices((8, 8)).sum(axis=0) % 2) * 0.8 + 0.1
    cam = Camera(matrix_world=look_at((0.0, 0.0, 6.0), (0.0, 0.0, 0.0), up=(0, 1, 0)), lens=50.0,
                 resolution_x=40, resolution_y=40, clip_start=0.1, clip_end=100.0)
    scene = Scene(camera=cam, meshes=[plane, _box((0.3, 0.0, 1.0), (0.4, 0.3, 0.3), material=1)],
                  materials=[textured(tex), Material(name="grey", base_color=np.array([0.5, 0.25, 0.125]))],
                  world_color=np.array([0.2, 0.3, 0.4]), name="occluded")
    scene.film_transparent = transparent
    return scene


def test_apply_occluders_modes():
    scene = occluded_scene()
    none = apply_occluders(scene, "none")
    assert [m.name for m in none.meshes] == ["plane"]
    hold = apply_occluders(scene, "holdout")
    assert [m.holdout for m in hold.meshes] == [False, True]
    rend = apply_occluders(hold, "render")
    assert [m.holdout for m in rend.meshes] == [False, False]
    assert scene.meshes[1].holdout is False  # the input is not changed
    with pytest.raises(ValueError, match="occluders must be one of none, holdout, render"):
        apply_occluders(scene, "hide")


@pytest.mark.parametrize("transparent", [False, True])
def test_holdout_makes_a_hole_and_render_shows_the_occluder(transparent):
    scene = occluded_scene(transparent)
    # the per-pixel holdout stage (one coverage sample per pixel): with exact edge
    # coverage the box's outline pixels are partly hole, partly plane (checked below)
    alone = render(apply_occluders(scene, "none"), "exact", edges=False).image
    held = render(apply_occluders(scene, "holdout"), "exact", edges=False)
    shown = render(apply_occluders(scene, "render"), "exact", edges=False)
    exact = render(apply_occluders(scene, "holdout"), "exact")
    full = np.all(exact.image == 0.0, axis=2) & ~np.all(alone == 0.0, axis=2)
    assert full.sum() > 20 and np.all(np.all(held.image == 0.0, axis=2)[full])
    hole = np.all(held.image == 0.0, axis=2) & ~np.all(alone == 0.0, axis=2)  # not the transparent world
    grey = np.all(np.abs(shown.image[..., :3] - [0.5, 0.25, 0.125]) < 1e-6, axis=2)
    assert hole.sum() > 40 and held.stats["pixels_holdout"] == hole.sum()
    # the same pixels: the box is nearest there (it is above the plane and inside the frame)
    assert np.array_equal(hole, grey)
    # elsewhere holdout and render agree with the plane alone
    assert np.array_equal(held.image[~hole], alone[~hole])
    assert np.array_equal(shown.image[~grey], alone[~grey])
    assert not np.array_equal(alone[hole], held.image[hole])  # the plane was really hidden there
    assert "holdout" in held.stats["stages_run"] and "holdout" not in shown.stats["stages_run"]
    assert held.stats["pixels_world"] + held.stats["pixels_covered"] + hole.sum() == 40 * 40


def test_plan_lists_the_holdout_mesh_and_needs_no_material_for_it():
    scene = apply_occluders(occluded_scene(), "holdout")
    scene.meshes[1].material_index[:] = 7  # out of range: not used by a holdout mesh
    plan = make_plan(scene, "msat")
    assert "holdout" in plan.stages
    assert [m["holdout"] for m in plan.meshes] == [False, True]
    assert [m["name"] for m in plan.materials] == ["m"]  # the box's material is not visible
    assert "holdout (hides what is behind it" in str(plan)
    assert plan.to_dict()["meshes"][1]["holdout"] is True
    render(scene, "msat", plan=plan)  # renders without the box's material
    scene.meshes[1].holdout = False
    from parasat.errors import SceneError
    with pytest.raises(SceneError, match="material index out of range"):
        make_plan(scene, "msat")


def test_holdout_flag_round_trips_and_old_files_load(tmp_path):
    scene = apply_occluders(occluded_scene(), "holdout")
    path = tmp_path / "s.npz"
    save_scene(scene, path)
    back = load_scene(path)
    assert [m.holdout for m in back.meshes] == [False, True]
    with np.load(path) as data:
        assert json.loads(bytes(data["header"]))["version"] == 2
    # without holdout meshes the file stays version 1, without the key (older parasat reads it)
    plain = tmp_path / "p.npz"
    save_scene(apply_occluders(scene, "render"), plain)
    with np.load(plain) as data:
        header = json.loads(bytes(data["header"]))
    assert header["version"] == 1 and all("holdout" not in m for m in header["meshes"])
    assert [m.holdout for m in load_scene(plain).meshes] == [False, False]
    np.testing.assert_array_equal(render(back, "exact").image, render(scene, "exact").image)


def test_cli_uses_the_stored_flags_and_occluders_overrides_them(tmp_path, capsys):
    from parasat.cli import main
    from parasat.imageio import _read_exr as read_exr

    path = tmp_path / "s.npz"
    save_scene(apply_occluders(occluded_scene(), "holdout"), path)
    images = {}
    for opt in (None, "none", "holdout", "render"):
        out = tmp_path / f"{opt}.exr"
        argv = ["render", str(path), "--filter", "exact", "--out", str(out), "--quiet"]
        if opt:
            argv += ["--occluders", opt]
        assert main(argv) == 0, capsys.readouterr().err
        images[opt] = read_exr(str(out))
    np.testing.assert_array_equal(images[None], images["holdout"])  # the file stores the holdout flag
    assert not np.array_equal(images["none"], images["holdout"])
    assert not np.array_equal(images["render"], images["holdout"])
    assert main(["render", str(path), "--plan", "--occluders", "render"]) == 0
    assert "holdout (hides" not in capsys.readouterr().out
    assert main(["render", str(path), "--plan"]) == 0
    assert "holdout (hides" in capsys.readouterr().out
    assert main(["render", str(path), "--occluders", "hide"]) == 2
