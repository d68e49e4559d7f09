"""The "rock-terrain" built-in scene: procedural ground texture, heightfield mesh, renders.

One module-scoped scene (the 1024 x 1024 texture takes about a second to generate)
rendered once per method at 64 x 48 with a transparent film (alpha = coverage).
Bounds are set from measured figures (quoted in each test) with a safety margin.
"""
import dataclasses

import numpy as np
import pytest

from parasat import geometry, raster, samples
from parasat.render import render
from parasat.scenes import NAMES, builtin, ground_texture
from render_helpers import need

RES = (64, 48)


@pytest.fixture(scope="module")
def scene():
    return builtin("rock-terrain", RES)


@pytest.fixture(scope="module")
def renders(scene):
    need("point", "msat", "exact")
    sc = dataclasses.replace(scene, film_transparent=True)
    return {m: render(sc, m).image.astype(np.float64) for m in ("point", "msat", "exact")}


def _seam_ratio(t, axis, index=-1):
    """Mean |t[0] - t[index]| along *axis* over the mean neighbour step along it."""
    step = np.abs(np.diff(t, axis=axis)).mean()
    return np.abs(np.take(t, 0, axis=axis) - np.take(t, index, axis=axis)).mean() / step


def test_scene_is_listed_and_configured(scene):
    assert "rock-terrain" in NAMES
    default = builtin("rock-terrain")
    assert (default.camera.resolution_x, default.camera.resolution_y) == (512, 384)
    assert (scene.camera.resolution_x, scene.camera.resolution_y) == RES
    assert scene.name == "rock-terrain" and scene.camera.type == "PERSP"
    (mat,) = scene.materials
    assert mat.shading == "DIFFUSE"
    img = mat.image
    assert (img.interpolation, img.colorspace, img.source) == ("Closest", "sRGB", "builtin:rock-terrain")
    assert img.texture.wrap == "repeat"
    assert [light.type for light in scene.lights] == ["SUN"]
    # deterministic: the same texels for another resolution
    np.testing.assert_array_equal(img.texture.pixels, default.materials[0].image.texture.pixels)


def test_ground_texture_deterministic_dtype_range():
    a, b, c = ground_texture(256, seed=3), ground_texture(256, seed=3), ground_texture(256, seed=4)
    assert a.shape == (256, 256, 3) and a.dtype == np.float64
    assert np.array_equal(a, b) and not np.array_equal(a, c)
    assert np.isfinite(a).all() and a.min() > 0.0 and a.max() < 1.0
    with pytest.raises(ValueError, match="size"):
        ground_texture(8)


def test_ground_texture_is_periodic_and_detailed(scene):
    t = scene.materials[0].image.texture.pixels
    assert t.shape == (1024, 1024, 3) and t.dtype == np.float64
    assert 0.0 < t.min() and t.max() < 1.0
    # Wrap-around step vs the typical neighbour step (measured 0.99 across rows, 0.68
    # across columns), and the same measure across a non-seam (row 0 vs the middle
    # row: 2.3-2.4) to show it tells a seam from a cut.
    for axis in (0, 1):
        assert _seam_ratio(t, axis) < 1.25
        assert _seam_ratio(t, axis, index=512) > 1.8
    # the large-scale structure also wraps: 8 x 8 block means (measured 0.84 / 0.48,
    # non-seam 3.1 / 3.9)
    blocks = t.reshape(128, 8, 128, 8, 3).mean(axis=(1, 3))
    for axis in (0, 1):
        assert _seam_ratio(blocks, axis) < 1.25
        assert _seam_ratio(blocks, axis, index=64) > 2.0
    # high-frequency detail: the mean neighbour step is a sizeable fraction of the
    # mean value (per-texel grain, cracks, pebble edges: aliasing material)
    assert np.abs(np.diff(t, axis=1)).mean() > 0.1 * t.mean()


def test_heightfield_is_curved_with_unit_smooth_normals(scene):
    (mesh,) = scene.meshes
    assert mesh.triangles.shape == (2 * 96 * 96, 3)
    p = mesh.positions
    # not a plane: least-squares plane residual (measured rms 6.9 m), hills
    a = np.c_[p[:, 0], p[:, 1], np.ones(len(p))]
    coef = np.linalg.lstsq(a, p[:, 2], rcond=None)[0]
    assert np.sqrt(np.mean((p[:, 2] - a @ coef) ** 2)) > 3.0
    assert p[:, 1].max() - p[:, 1].min() > 300.0 and p[:, 2].max() - p[:, 2].min() > 20.0
    n = mesh.normals
    assert n.shape == (mesh.triangles.shape[0], 3, 3)
    np.testing.assert_allclose(np.linalg.norm(n, axis=2), 1.0, atol=1e-12)
    assert (n[..., 2] > 0).all()
    # the smooth normals follow the surface: dot with each triangle's face normal
    # (measured mean 0.996, 1st percentile 0.944)
    c = p[mesh.triangles]
    fn = np.cross(c[:, 1] - c[:, 0], c[:, 2] - c[:, 0])
    fn /= np.linalg.norm(fn, axis=1, keepdims=True)
    assert (fn[:, 2] > 0).all()  # counter-clockwise seen from above
    dots = np.einsum("tcj,tj->tc", n, fn)
    assert dots.mean() > 0.99 and np.percentile(dots, 1) > 0.9
    # the normals vary over the surface (they are not one constant vector)
    assert n.reshape(-1, 3).std(axis=0).max() > 0.05
    # texture repeats along the depth: the middle column (x = 0) crosses 52.5 periods
    mid = np.arange(97) * 97 + 48
    assert np.allclose(p[mid, 0], 0.0)
    uv = np.zeros((len(p), 2))
    uv[mesh.triangles.ravel()] = mesh.uvs.reshape(-1, 2)
    assert 40 <= np.linalg.norm(uv[mid[-1]] - uv[mid[0]]) <= 60


def test_renders_cover_most_of_the_frame_with_sky(renders):
    for method, img in renders.items():
        assert np.isfinite(img).all() and img.min() >= 0.0, method
        alpha = img[..., 3]
        # opaque ground, empty sky; the horizon's edge pixels carry their exact coverage
        assert ((alpha >= -1e-6) & (alpha <= 1.0 + 1e-6)).all(), method
        assert (~np.isin(alpha, (0.0, 1.0))).mean() < 0.25, method
        cov = alpha == 1.0
        # measured 0.84 at 64 x 48
        assert 0.65 < cov.mean() < 0.95, method
        assert cov[0].all() and not cov[-1].any(), method  # ground at the bottom, sky at the top
    same = [np.array_equal(renders["exact"][..., 3], renders[m][..., 3]) for m in ("point", "msat")]
    assert all(same)


def test_point_aliases_in_the_far_region_and_msat_matches_exact(scene, renders):
    """Far region = covered pixels in the top 35 % of the rows, away from edge pixels
    (exact edge coverage evaluates every method per visible fragment of split cells, so
    point sampling there is no longer one sample per pixel; measured at 64 x 48 on the
    205 non-edge far pixels: mean |point - exact| / mean(exact) = 0.42, msat 3.5e-4;
    over all covered pixels msat 2.7e-4)."""
    ex = renders["exact"]
    cov = ex[..., 3] == 1.0
    far = cov.copy()
    far[: int(0.65 * RES[1])] = False
    per_pixel = render(dataclasses.replace(scene, film_transparent=True), "point", edges=False).image
    far &= ~np.any(renders["point"] != per_pixel, axis=2)  # pixels the edge pass did not change
    assert far.sum() > 150

    def rel(method, mask):
        return np.abs(renders[method][mask, :3] - ex[mask, :3]).mean() / ex[mask, :3].mean()

    assert rel("point", far) > 0.25
    assert rel("msat", far) < 0.01
    assert rel("msat", far) * 30 < rel("point", far)
    assert rel("msat", cov) < 0.006


def test_footprints_near_one_texel_in_front_and_huge_far_away(scene):
    """At the default 512 x 384: median footprint area (|det J| in texels) in the bottom
    16 rows measured 1.8; pixels more than 200 m away median 13000 (about 100 texels
    across, several hundred along); 29 % of covered pixels above 100 texels."""
    cam = dataclasses.replace(scene.camera, resolution_x=512, resolution_y=384)
    sc = dataclasses.replace(scene, camera=cam)
    geom = geometry.prepare_geometry(sc)
    area, row, depth = [], [], []
    for tile, tris in zip(raster.make_tiles(512, 384, 64), raster.bin_triangles(geom, 64)):
        tri, dep = raster.rasterize_tile(geom, tile, tris)
        jj, ii = np.nonzero(tri >= 0)
        if jj.size:
            s = samples.surface_samples(geom, tri[jj, ii], tile.x0 + ii + 0.5, tile.y0 + jj + 0.5)
            area.append(np.abs(np.linalg.det(s.jacobian)) * 1024.0 ** 2)
            row.append(tile.y0 + jj)
            depth.append(dep[jj, ii])
    area, row, depth = np.concatenate(area), np.concatenate(row), np.concatenate(depth)
    assert 0.5 < np.median(area[row < 16]) < 4.0
    assert np.median(area[depth > 200.0]) > 2000.0
    assert (area > 100.0).mean() > 0.15


def test_fbm_equals_summed_periodic_noise_octaves():
    """The separable (matrix) fractal sum reproduces _periodic_noise octave by octave."""
    from parasat.scenes import _fbm, _periodic_noise
    got = _fbm(np.random.default_rng(9), 64, 3, 4, gain=0.6)
    rng = np.random.default_rng(9)
    amps = 0.6 ** np.arange(4)
    want = sum(_periodic_noise(rng, 64, (c, c)) * a for c, a in zip((3, 6, 12, 24), amps)) / amps.sum()
    np.testing.assert_allclose(got, want, atol=1e-12)


def test_periodic_cells_match_brute_force():
    """Nearest / second-nearest feature distances against all points and their
    periodic images (float32 inside: 1e-5 cell units)."""
    from parasat.scenes import _periodic_cells
    size, n = 40, 5
    f1, f2, cell = _periodic_cells(np.random.default_rng(4), size, n)
    jit = np.random.default_rng(4).random((2, n * n)).astype(np.float32).astype(np.float64)
    k = np.arange(n * n)
    py, px = k // n + jit[0], k % n + jit[1]
    t = (np.arange(size) + 0.5) / size * n
    dy = np.abs(t[:, None, None] - py[None, None, :])
    dx = np.abs(t[None, :, None] - px[None, None, :])
    d = np.hypot(np.minimum(dy, n - dy), np.minimum(dx, n - dx))  # (size, size, n*n)
    srt = np.sort(d, axis=2)
    np.testing.assert_allclose(f1, srt[..., 0], atol=1e-5)
    np.testing.assert_allclose(f2, srt[..., 1], atol=1e-5)
    assert (cell == d.argmin(axis=2)).mean() > 0.999
