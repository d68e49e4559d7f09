"""Case 12: geometry that breaks naive renderers.

Triangles crossing the near plane and lying behind the camera (projecting a vertex
with w < 0 mirrors it through the eye), a camera inside a closed mesh, zero-area
triangles, triangles whose three UVs are equal (a zero Jacobian) and mirrored UV
islands (negative Jacobian determinant). Full renders through parasat.render.render.
"""
import numpy as np
import pytest

import parasat
import stability_scenes as ss
from parasat.scene import Mesh, Scene
from stability_helpers import METHODS, random_pixels, texture

WORLD = np.array([0.25, 0.5, 0.75])


def _level_camera(res=(48, 32), clip_start=2.0, lens=20.0):
    """Camera at (0, 0, 1.6) looking along +Y (level), +Z up."""
    m = np.eye(4)
    m[:3, :3] = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
    m[:3, 3] = [0.0, 0.0, 1.6]
    return ss.persp_camera(res[0], res[1], m, lens=lens, clip_start=clip_start, clip_end=500.0)


def _near_plane_meshes(clipped: bool, near: float):
    """Ground z = 0 from y = -30 (behind the camera) to 60, a wall x = 0.6 from y = -10
    to 40 (it crosses the near plane inside the view: rays with camera-space
    x-slope > 0.6 / near meet it in front of the near plane... and behind it), and
    a triangle entirely behind the camera. ``clipped=True`` gives the same surfaces
    cut by hand at depth (world y) = near, the behind-camera triangle removed."""
    y0g = near if clipped else -30.0
    y0w = near if clipped else -10.0
    ground = ss.quad("ground", [[-40, y0g, 0], [40, y0g, 0], [40, 60, 0], [-40, 60, 0]],
                     [[-10, y0g / 4], [10, y0g / 4], [10, 15], [-10, 15]], material=0)
    wall = ss.quad("wall", [[0.6, y0w, -1], [0.6, 40, -1], [0.6, 40, 5], [0.6, y0w, 5]],
                   [[y0w / 3, -1 / 3], [40 / 3, -1 / 3], [40 / 3, 5 / 3], [y0w / 3, 5 / 3]], material=1)
    meshes = [ground, wall]
    if not clipped:
        meshes.append(Mesh(name="behind", positions=[[-3, -5, 3], [3, -5, 3], [0, -8, -2]],
                           triangles=[[0, 1, 2]], uvs=[[[0, 0], [1, 0], [0.5, 1]]], material_index=[1]))
    return meshes


@pytest.mark.parametrize("method", ("msat", "exact", "ewa", "sat", "bilinear"))
def test_near_plane_and_behind_camera(method):
    """Case: 48 x 32 perspective render with clip_start = 2 m of a ground plane and a
    wall that extend behind the camera and cross the near plane inside the view, plus
    a triangle entirely behind the camera.

    Property: identical (to float32 rounding) to the render of the same surfaces cut
    by hand at the near plane with the behind-camera triangle removed: near-plane
    clipping keeps perspective-correct UVs and nothing behind the eye is projected.
    Finite, in range, deterministic.

    Bound: 1e-6 absolute per pixel (float32 output, 6e-8 relative; the two
    triangulations of the same planes give the same projective UV maps up to 1e-12).
    Methods continuous in (uv, J) only: msat runs with subdivisions (8, 8) because its
    default adaptive (I, J) switch at S/T = k = 0.5 is a jump (measured 0.01 with (8, 4)
    on this scene, at pixels where S/T = 0.5 exactly and rounding picks the side), and
    point sampling jumps at texel edges (0.94 at 3 pixels whose uv differ by an ulp).
    """
    tex_g = texture(random_pixels(8, 8, 3, seed=121))
    tex_w = texture(random_pixels(8, 8, 3, seed=122))
    mats = [ss.textured(tex_g, "ground"), ss.textured(tex_w, "wall")]
    a = Scene(camera=_level_camera(), meshes=_near_plane_meshes(False, 2.0), materials=mats, world_color=WORLD)
    b = Scene(camera=_level_camera(), meshes=_near_plane_meshes(True, 2.0), materials=mats, world_color=WORLD)
    opts = {"subdivisions": (8, 8)} if method == "msat" else {}
    # the clipping itself, on the per-pixel path (one coverage sample, one footprint)
    per_pixel = dict(opts, edges=False, split=False, tolerance=None)
    err = np.abs(ss.render(a, method, **per_pixel).image - ss.render(b, method, **per_pixel).image)
    assert err.max() <= 1e-6, f"{method}: near-plane clipping differs from hand clipping by {err.max():.3g}"
    # the default path resolves the pixels on the near-plane cut exactly in both (near-clip
    # against boundary features); their fragments are triangulated differently, and the
    # fragment rules other than the exact polygon integral (moment-matched footprints of
    # huge horizon footprints) depend on that at the 1e-2 level on a few pixels
    ra = ss.render(a, method, **opts)
    rb = ss.render(b, method, **opts)
    assert np.isfinite(ra.image).all()
    assert ra.stats["edge_pixels_by_reason"]["near-clip"] > 0
    err = np.abs(ra.image - rb.image)
    if method != "bilinear":  # a point filter at each fragment's centroid aliases there (0.23 measured)
        assert err.mean() <= 1e-4 and err.max() <= 0.05, (method, err.mean(), err.max())
    lo = np.minimum(np.minimum(tex_g.value_range[0], tex_w.value_range[0]), WORLD)
    hi = np.maximum(np.maximum(tex_g.value_range[1], tex_w.value_range[1]), WORLD)
    assert (ra.image[..., :3] >= lo - 1e-6).all() and (ra.image[..., :3] <= hi + 1e-6).all()
    assert np.array_equal(ss.render(a, method, **opts).image, ra.image)
    assert ra.plan.geometry.counts.clipped_near > 0 and ra.plan.geometry.counts.dropped_behind == 1


@pytest.mark.parametrize("method", ("msat", "sat", "exact", "mipmap"))
def test_camera_inside_a_cube(method):
    """Case: 40 x 30 perspective render (lens 12 mm: wide) from inside a textured cube
    of side 4 m around the camera, camera rotated off every axis.

    Property: every pixel is covered (stats and no world colour), with a constant
    0.37 texture every pixel is 0.37 (the faces seen from inside are rendered, as
    Blender renders both sides); with a random texture, finite, in range,
    deterministic.

    Bound: 1e-6 (float32) on the constant; range exact to 1e-6.
    """
    v = np.array([[x, y, z] for x in (-2, 2) for y in (-2, 2) for z in (-2, 2)], dtype=float)
    faces = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    tris, uvs = [], []
    for f in faces:
        tris += [[f[0], f[1], f[2]], [f[0], f[2], f[3]]]
        q = np.array([[0.1, 0.1], [0.9, 0.1], [0.9, 0.9], [0.1, 0.9]])
        uvs += [q[[0, 1, 2]], q[[0, 2, 3]]]
    cube = Mesh(name="cube", positions=v, triangles=tris, uvs=np.array(uvs))
    ang = (0.3, 0.7, 1.1)
    cx, sx = np.cos(ang[0]), np.sin(ang[0])
    cy, sy = np.cos(ang[1]), np.sin(ang[1])
    cz, sz = np.cos(ang[2]), np.sin(ang[2])
    rx = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    ry = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    rz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    m = np.eye(4)
    m[:3, :3] = rz @ ry @ rx
    m[:3, 3] = [0.2, -0.3, 0.1]
    cam = ss.persp_camera(40, 30, m, lens=12.0, clip_start=0.05, clip_end=100.0)
    for tex, constant in ((texture(np.full((16, 16, 3), 0.37)), True), (texture(random_pixels(16, 16, 3, 123)), False)):
        scene = Scene(camera=cam, meshes=[cube], materials=[ss.textured(tex)], world_color=WORLD)
        res = ss.render(scene, method)
        img = res.image
        assert res.stats["pixels_covered"] == 40 * 30
        assert np.isfinite(img).all()
        if constant:
            assert np.abs(img[..., :3] - 0.37).max() <= 1e-6
        else:
            lo, hi = tex.value_range
            assert (img[..., :3] >= lo - 1e-6).all() and (img[..., :3] <= hi + 1e-6).all()
            assert np.array_equal(ss.render(scene, method).image, img)


def _facing_quad_scene(tex, uvs, res=(32, 24)):
    """A quad facing an oblique perspective camera (footprints vary per pixel)."""
    m = np.eye(4)
    a = 0.5
    m[:3, :3] = np.array([[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]])
    m[:3, 3] = [1.5, 0.2, 3.0]
    cam = ss.persp_camera(res[0], res[1], m, lens=35.0)
    corners = [[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]]
    return Scene(camera=cam, meshes=[ss.quad("q", corners, uvs)], materials=[ss.textured(tex)], world_color=WORLD)


@pytest.mark.parametrize("method", METHODS)
def test_zero_area_triangles_change_nothing(method):
    """Case: the scene of test_near_plane_and_behind_camera plus zero-area triangles
    (three collinear vertices, a repeated vertex, all three vertices equal) lying
    inside the view, including on the ground plane.

    Property: the image is bit-identical to the render without them (they cover no
    area, so no pixel centre can be inside them) and finite.

    Bound: exact (np.array_equal).
    """
    tex_g = texture(random_pixels(8, 8, 3, seed=124))
    mats = [ss.textured(tex_g, "ground"), ss.textured(texture(random_pixels(8, 8, 3, seed=125)), "wall")]
    base = _near_plane_meshes(False, 2.0)
    deg = Mesh(name="degenerate",
               positions=[[-1, 10, 0.0], [0, 10, 1.0], [1, 10, 2.0], [2, 12, 0.5], [2, 12, 0.5], [3, 14, 1.0],
                          [0, 8, 0.0]],
               triangles=[[0, 1, 2], [3, 4, 5], [6, 6, 6], [0, 0, 1]],
               uvs=np.zeros((4, 3, 2)) + 0.5, material_index=[0, 1, 0, 1])
    a = Scene(camera=_level_camera(), meshes=base, materials=mats, world_color=WORLD)
    b = Scene(camera=_level_camera(), meshes=base + [deg], materials=mats, world_color=WORLD)
    ia = ss.render(a, method).image
    ib = ss.render(b, method).image
    assert np.isfinite(ib).all()
    assert np.array_equal(ia, ib), f"{method}: zero-area triangles changed {int((ia != ib).any(axis=2).sum())} pixels"


@pytest.mark.parametrize("method", METHODS)
def test_uv_degenerate_triangles(method):
    """Case: a quad whose four corners all carry UV (0.3, 0.6) seen by an oblique
    perspective camera (32 x 24): the screen-to-UV Jacobian is exactly zero.

    Property: every covered pixel equals the method's point limit at uv (0.3, 0.6):
    parasat.filter_footprints with J = 0 (the texel for the box methods and point,
    bilinear interpolation for bilinear/mipmap, ewa's own J = 0 value). Finite.

    Bound: 1e-6 absolute (float32 output).
    """
    tex = texture(random_pixels(16, 16, 3, seed=126))
    scene = _facing_quad_scene(tex, np.full((4, 2), [0.3, 0.6]))
    res = ss.render(scene, method)
    img = res.image
    assert np.isfinite(img).all()
    want = parasat.filter_footprints(tex, np.array([[0.3, 0.6]]), np.zeros((1, 2, 2)), method=method)[0]
    covered = np.any(img[..., :3] != WORLD.astype(np.float32), axis=2)
    assert covered.sum() >= res.stats["pixels_covered"] * 0.99 > 0
    # the quad's outline pixels are partly covered (exact edge coverage mixes in the world)
    inner = covered.copy()
    for dy in (-1, 0, 1):
        for dx in (-1, 0, 1):
            inner &= np.pad(covered, 1)[1 + dy:1 + dy + covered.shape[0], 1 + dx:1 + dx + covered.shape[1]]
    assert inner.sum() > 0.5 * covered.sum()
    err = np.abs(img[inner][:, :3] - want).max()
    assert err <= 1e-6, f"{method}: UV-degenerate pixels differ from the point limit by {err:.3g}"


@pytest.mark.parametrize("method", METHODS)
def test_mirrored_uv_island(method):
    """Case: the same oblique quad twice: UVs mirrored in u (u -> 1 - u, negative
    Jacobian determinant) on texture T, and the unmirrored UVs on T mirrored
    (pixels[:, ::-1]); 32 x 24; repeat.

    Property: the two renders show the same texture values at the same points, so the
    images agree: every method is symmetric under reflecting footprint and texture
    together, whatever the sign of det J.

    Bound: 1e-6 absolute (float32 output; the two paths differ only in the order of
    float64 operations).
    """
    pix = random_pixels(16, 16, 3, seed=127)
    uv = np.array([[0.1, 0.1], [0.9, 0.1], [0.9, 0.9], [0.1, 0.9]])
    mirrored = uv.copy()
    mirrored[:, 0] = 1.0 - mirrored[:, 0]
    ia = ss.render(_facing_quad_scene(texture(pix), mirrored), method).image
    ib = ss.render(_facing_quad_scene(texture(pix[:, ::-1].copy()), uv), method).image
    assert np.isfinite(ia).all()
    err = np.abs(ia - ib).max()
    assert err <= 1e-6, f"{method}: mirrored UV island differs by {err:.3g}"


def test_bad_texels_through_the_renderer():
    """Case: a render (msat) of a quad whose texture holds NaN and +-Inf texels.

    Property: the Texture warns and counts (3), the rendered image has no NaN/Inf.
    Bound: exact.
    """
    pix = random_pixels(16, 16, 3, seed=128)
    pix[2, 3, 0] = np.nan
    pix[8, 8, 1] = np.inf
    pix[15, 0, 2] = -np.inf
    with pytest.warns(parasat.BadTexelWarning):
        tex = parasat.Texture(pix)
    assert tex.bad_texel_count == 3
    img = ss.render(_facing_quad_scene(tex, np.array([[0, 0], [1, 0], [1, 1], [0, 1]], float)), "msat").image
    assert np.isfinite(img).all()
