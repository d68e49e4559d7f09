"""Case 13: render sizes 1 x 1, 1 x N, N x 1 and 4096 x 4096.

Orthographic views of a plane facing the camera give every pixel the same analytic
footprint, so small renders are checked pixel by pixel against
parasat.filter_footprints; the 4096 x 4096 render is checked for its memory peak.
"""
import tracemalloc

import numpy as np
import pytest

import stability_scenes as ss
from parasat.scene import Scene
from stability_helpers import random_pixels, texture

#: Peak traced memory allowed for a 4096 x 4096 render (the output image alone is
#: 4096^2 x 4 x float32 = 256 MB).
RENDER_4K_MEMORY_BOUND = 2 * 1024 ** 3


def _facing_plane(res, tex, ortho_scale=1.0):
    """theta = 0: the plane faces the camera; uv = R(0.3) (x, y) + (0.3, 0.1)."""
    return ss.tilted_plane_scene(0.0, 0.3, tex, res=res, ortho_scale=ortho_scale)


@pytest.mark.parametrize("res", [(1, 1), (1, 37), (37, 1), (2, 1)], ids=["1x1", "1x37", "37x1", "2x1"])
@pytest.mark.parametrize("method", ("msat", "sat", "exact", "ewa", "point"))
def test_small_renders(method, res):
    """Case: renders of 1 x 1, 1 x 37 (one column), 37 x 1 (one row) and 2 x 1 pixels of
    a plane facing an orthographic camera (ortho_scale 1 world unit, 16 x 16 x 3
    texture, 1 UV per world unit: a 1 x 1 render's single pixel covers a whole
    texture period, rotated 0.3 rad).

    Property: the image has shape (resolution_y, resolution_x, 4), is finite, fully
    covered, and equals parasat.filter_footprints on the analytic footprint of each
    pixel (uv at the pixel centre, J = R(0.3) * pixel size).

    Bound: 2e-6 absolute (float32 output plus the renderer's uv rounding).
    """
    tex = texture(random_pixels(16, 16, 3, seed=131))
    scene, uv, jac = _facing_plane(res, tex)
    out = ss.render(scene, method)
    img = out.image
    assert img.shape == (res[1], res[0], 4)
    assert np.isfinite(img).all()
    assert out.stats["pixels_covered"] == res[0] * res[1]
    want = ss.expected_image(tex, uv, jac, method)
    err = np.abs(img[..., :3] - want).max()
    assert err <= 2e-6, f"{method} {res}: {err:.3g}"


def test_4096_render_memory():
    """Case: a 4096 x 4096 orthographic render (msat) of a textured plane covering a
    512 x 512-pixel window in the middle of the frame (the rest is world colour),
    so that the suite stays fast while every tile of the full frame is processed.

    Property: the render completes with the correct image size, finite values, the
    plane where it should be, and a traced peak (tracemalloc: numpy allocations are
    traced) below the bound.

    Bound: 2 GiB peak during the render (the output is 256 MB; tiles of 64 x 64 pixels
    keep per-pixel float64 temporaries to O(tile)). Measured: 0.296 GB traced peak,
    8.1 s on the shared 2-core machine (a 2048 x 2048 window: 0.301 GB, 15.0 s).
    """
    import time

    tex = texture(random_pixels(64, 64, 3, seed=132))
    cam = ss.ortho_camera(4096, 4096, 8.0)
    half = 1.0  # 2 world units across = 1024 pixels
    corners = [[-half, -half, -5.0], [half, -half, -5.0], [half, half, -5.0], [-half, half, -5.0]]
    uvs = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    scene = Scene(camera=cam, meshes=[ss.quad("plane", corners, uvs)], materials=[ss.textured(tex)],
                  world_color=np.array([0.25, 0.5, 0.75]))
    tracemalloc.start()
    try:
        t0 = time.perf_counter()
        out = ss.render(scene, "msat")
        seconds = time.perf_counter() - t0
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    img = out.image
    assert img.shape == (4096, 4096, 4)
    assert out.stats["pixels_covered"] == 1024 * 1024
    centre = img[1536:2560, 1536:2560, :3]
    lo, hi = tex.value_range
    assert (centre >= lo - 1e-6).all() and (centre <= hi + 1e-6).all()
    assert np.isfinite(img[::64, ::64]).all() and np.isfinite(centre).all()
    assert peak < RENDER_4K_MEMORY_BOUND, f"peak {peak / 1e9:.2f} GB >= bound ({seconds:.1f} s)"
    print(f"4096x4096 render: peak traced memory {peak / 1e9:.3f} GB, {seconds:.1f} s")
