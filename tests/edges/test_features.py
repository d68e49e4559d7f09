"""Unit tests of parasat.features: feature-edge kinds and the pixels a segment crosses."""
import numpy as np

from parasat import features as F
from parasat.scene import Camera, Mesh


def _cam():
    return Camera(matrix_world=np.array([[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 5.0], [0, 0, 0, 1]], dtype=float),
                  type="ORTHO", ortho_scale=4.0, resolution_x=16, resolution_y=12)


def test_mark_pixels_lists_exactly_the_pixels_a_segment_passes_through():
    seg = F.Segments(p0=np.array([[0.5, 0.5]]), p1=np.array([[3.5, 1.5]]), inv0=np.zeros(1), inv1=np.zeros(1),
                     kind=np.zeros(1, dtype=np.int64), mesh=np.zeros(1, dtype=np.int64))
    cr = F.mark_pixels(seg, 8, 8)
    got = sorted(set(zip(cr.i.tolist(), cr.j.tolist())))
    # y = 0.5 + (x - 0.5) / 3 crosses y = 1 at x = 2: pixels (0,0), (1,0), (2,1), (3,1)
    assert got == [(0, 0), (1, 0), (2, 1), (3, 1)]
    # the pieces tile the segment
    length = np.hypot(*(cr.p1 - cr.p0).T).sum()
    assert abs(length - np.hypot(3.0, 1.0)) < 1e-12
    # clipped to the frame
    seg2 = F.Segments(p0=np.array([[-10.0, 2.5]]), p1=np.array([[30.0, 2.5]]), inv0=np.zeros(1),
                      inv1=np.zeros(1), kind=np.zeros(1, dtype=np.int64), mesh=np.zeros(1, dtype=np.int64))
    cr2 = F.mark_pixels(seg2, 8, 8)
    assert sorted(cr2.i.tolist()) == list(range(8)) and set(cr2.j.tolist()) == {2}


def test_edge_kinds_boundary_material_seam_and_interior():
    # a 2 x 1 strip of quads (4 triangles); material differs between the quads, UV seam on none
    pos = np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0], [0, 1, 0], [1, 1, 0], [2, 1, 0]], dtype=float)
    tris = np.array([[0, 1, 4], [0, 4, 3], [1, 2, 5], [1, 5, 4]])
    uv = pos[:, :2][tris]
    mesh = Mesh("strip", pos, tris, uv, material_index=np.array([0, 0, 1, 1]))
    a, b, kind = F.mesh_feature_edges(mesh, _cam(), lit=False)
    counts = np.bincount(kind, minlength=len(F.KINDS))
    assert counts[F.SILHOUETTE] == 6  # the outline
    assert counts[F.MATERIAL] == 1  # the shared edge x = 1
    assert counts[F.SEAM] == 0  # diagonals are interior edges: not features
    # cut the UVs of the right quad: the shared edge is also a seam (reported once, as material)
    uv2 = uv.copy()
    uv2[2:] += 0.5
    mesh2 = Mesh("strip", pos, tris, uv2, material_index=np.zeros(4, dtype=np.int64))
    _, _, kind2 = F.mesh_feature_edges(mesh2, _cam(), lit=False)
    assert np.bincount(kind2, minlength=len(F.KINDS))[F.SEAM] == 1
    # unwelded (one vertex per corner) gives the same features
    flat = Mesh("strip", pos[tris].reshape(-1, 3), np.arange(12).reshape(4, 3), uv,
                material_index=np.array([0, 0, 1, 1]))
    _, _, kind3 = F.mesh_feature_edges(flat, _cam(), lit=False)
    assert sorted(kind3.tolist()) == sorted(kind.tolist())


def test_contour_edge_between_front_and_back_facing_triangles_and_crease_when_lit():
    # a fold seen from above (+z): one triangle faces up, the other folds back under it
    pos = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0.5, 0.5, -1.0]], dtype=float)
    tris = np.array([[0, 1, 2], [1, 3, 2]])
    mesh = Mesh("fold", pos, tris, np.zeros((2, 3, 2)))
    _, _, kind = F.mesh_feature_edges(mesh, _cam(), lit=False)
    n = np.bincount(kind, minlength=len(F.KINDS))
    facing = np.cross(pos[1] - pos[0], pos[2] - pos[0])[2], np.cross(pos[3] - pos[1], pos[2] - pos[1])[2]
    assert (facing[0] > 0) != (facing[1] > 0)
    assert n[F.SILHOUETTE] == 5  # 4 boundary edges + the contour
    # a coplanar-but-creased pair when lit: a roof ridge, both facing the camera
    roof = np.array([[0, 0, 0], [1, 0, 0.3], [0, 1, 0], [1, 1, 0.3], [2, 0, 0], [2, 1, 0]], dtype=float)
    rt = np.array([[0, 1, 3], [0, 3, 2], [1, 4, 5], [1, 5, 3]])
    m2 = Mesh("roof", roof, rt, np.zeros((4, 3, 2)))
    _, _, k_unlit = F.mesh_feature_edges(m2, _cam(), lit=False)
    _, _, k_lit = F.mesh_feature_edges(m2, _cam(), lit=True)
    assert np.bincount(k_unlit, minlength=5)[F.CREASE] == 0
    assert np.bincount(k_lit, minlength=5)[F.CREASE] == 1  # the ridge; diagonals are flat
