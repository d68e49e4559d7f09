"""The built-in knot scenes (parasat.scenes.knot): a closed, UV-seamed, self-shadowing mesh."""
import numpy as np

from parasat.plan import make_plan
from parasat.render import render
from parasat.scenes import KNOTS, NAMES, builtin
from parasat.scenes.knot import knot_mesh
from parasat.shadows import _closed


def test_the_knot_is_closed_by_index_with_uv_seams_and_outward_normals():
    mesh = knot_mesh(48, 8)
    assert mesh.triangles.shape == (2 * 48 * 8, 3)
    assert _closed(mesh.triangles)
    # a UV seam: one vertex index seen with two different UVs
    tri, corner = np.nonzero(mesh.triangles == 0)
    assert np.unique(mesh.uvs[tri, corner], axis=0).shape[0] > 1
    p = mesh.positions[mesh.triangles]
    geo = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    assert ((geo * mesh.normals.mean(axis=1)).sum(axis=1) > 0).all()  # winding agrees with the normals


def test_knot_scenes_are_built_in_and_shadow_themselves():
    assert {"torus-knot", "dense-knot"} <= set(NAMES) and set(KNOTS) == {"torus-knot", "dense-knot"}
    assert 2 * KNOTS["dense-knot"][0] * KNOTS["dense-knot"][1] >= 200_000
    scene = builtin("torus-knot", (32, 24))
    plan = make_plan(scene, "msat")
    assert plan.lighting and plan.shadows["mode"] == "traced" and plan.shadows["closed"]
    res = render(scene, "msat", processes=1)
    covered = res.stats["pixels_covered"]
    assert 0.2 * 32 * 24 < covered < 0.9 * 32 * 24 and res.stats["edge_pixels"] > 0
    assert np.isfinite(res.image).all() and res.image[..., :3].max() > 0.05
