"""Case 1: grazing angles, up to the horizon.

A plane seen at theta = 89, 89.9, 89.99, 89.999 (and 89.9999) degrees between the view
ray and its normal has a pixel footprint 1/cos(theta) = 57 .. 5.7e5 times longer than
wide. Further down the same road, the pixels of a ground plane just below the horizon
have footprints that grow without bound and, at the horizon itself, infinite Jacobian
entries. Every method must stay finite and inside the texture's range; the box methods
must keep agreeing with the exact integral, and all area methods must reach the
texture mean once the footprint covers many periods.
"""
import functools

import numpy as np
import pytest

import parasat
import stability_oracle as so
from stability_helpers import (BOX_METHODS, METHODS, check_invariants, grazing_jacobian, ground_plane_jacobian,
                               msat_bound, random_pixels, reference, run, texture)

#: Oracle-agreement bounds on general (non-degenerate) footprints, values in [0, 1].
#: exact/sat: 1e-12, float64 rounding of O(1e5) table terms of magnitude <= W = 16,
#: relative to a footprint area >= 1 texel^2; bilinear: 1e-13, four weights;
#: point: exact (a fetch).
TOL = {"exact": 1e-12, "sat": 1e-12, "bilinear": 1e-13, "point": 0.0}

THETAS = (89.0, 89.9, 89.99, 89.999)
PHIS = (0.0, 0.3, np.pi / 4, 1.2)


@functools.lru_cache(maxsize=None)
def _grazing_case():
    tex = texture(random_pixels(16, 16, 2, seed=11))
    rng = np.random.default_rng(12)
    jacs = [grazing_jacobian(t, p, minor=1.0) for t in THETAS for p in PHIS]
    jacs.append(grazing_jacobian(89.9999, 0.3, minor=1.0))  # anisotropy 5.7e5
    jacs = np.array(jacs)
    centers = rng.uniform(0.0, 16.0, (len(jacs), 2))
    return tex, centers, jacs


@functools.lru_cache(maxsize=None)
def _grazing_reference(method):
    tex, c, j = _grazing_case()
    return reference(method, tex, c, j)


@pytest.mark.parametrize("method", METHODS)
def test_grazing_affine_footprints(method):
    """Case: analytic footprints of a plane at 89 .. 89.9999 degrees (anisotropy 57 ..
    5.7e5, minor axis one texel, four in-plane rotations) on a 16 x 16 repeat texture.

    Property: finite, within [min, max], deterministic, constant reproduced to 1e-12;
    point/bilinear/sat/exact equal their brute-force definitions (exact: the clipped
    cell integral of the parallelogram, up to 1.4e6 cells; sat: its bounding box);
    msat equals the exact integral to within its staircase design error.

    Bound: exact/sat 1e-12 (float64 rounding of O(1e5) table terms <= 16, area >= 1);
    bilinear 1e-13; point exact; msat ``msat_bound`` = (max-min)(T-S)/(4 Sub S) + 1e-12,
    the staircase's mis-assigned area (stability_helpers.msat_bound); mipmap and ewa:
    invariants only (no closed form; their limits are checked in the huge cases).
    Measured: exact 8.9e-14, sat 3.3e-16, msat 0.047 (9% of its bound).
    """
    tex, c, j = _grazing_case()
    got = run(tex, method, c, j)
    ref = _grazing_reference(method if method != "msat" else "exact")
    if method == "msat":
        lo, hi = tex.value_range
        atol = msat_bound(j, float((hi - lo).max()))[:, None]
    else:
        atol = TOL.get(method, 0.0)
    check_invariants(got, tex, rerun=lambda t: run(t, method, c, j), oracle=ref, atol=atol, label=method)


def _horizon_footprints():
    """Ground plane seen by a level camera (h = 1.6, f = 1000 px, texture period 2):
    pixel rows 8 .. 1e-8 px below the horizon, columns 0.3 and 37.1 px off-centre."""
    deltas = (8.0, 2.0, 0.5, 0.1, 1e-2, 1e-4, 1e-8)
    uvs, jacs = [], []
    for x in (0.3, 37.1):
        for d in deltas:
            uv, jac = ground_plane_jacobian(d, x, 1000.0, 1.6, 2.0)
            uvs.append(uv)
            jacs.append(jac)
    return np.array(uvs), np.array(jacs)


@pytest.mark.parametrize("method", METHODS)
def test_horizon_sequence(method):
    """Case: exact Jacobians of ground-plane pixels 8 .. 1e-8 px below the horizon
    (footprints 0.8 texel .. 1e12-period clamps) and the horizon pixel itself
    (J = [[inf, +-inf], [0, inf]]), 16 x 16 repeat texture.

    Property: finite, within [min, max], deterministic; point/bilinear equal their
    sample at the (period-reduced) centre; for footprints small enough for the oracle
    (< 3e5 cells) the box methods match it; for larger ones every area method
    (sat, msat, exact, mipmap, ewa) gives the texture mean.

    Bound: oracle cases as in test_grazing_affine_footprints; mean cases
    ``periodic_mean_bound`` (only period cells crossed by the boundary can deviate:
    (sum of edge extents + 8) * max|texel - mean| / area, in periods) + 1e-12 rounding;
    for mipmap/ewa, 1e-12 once the footprint's LOD reaches the 1 x 1 top level (the
    top level is the exact mean up to log2(16) roundings), invariants otherwise.
    """
    tex = texture(random_pixels(16, 16, 1, seed=13))
    uv, jac_uv = _horizon_footprints()
    horizon = np.array([[[np.inf, np.inf], [0.0, np.inf]], [[np.inf, -np.inf], [0.0, np.inf]]])
    uv = np.concatenate([uv, uv[-2:]])
    jac_uv = np.concatenate([jac_uv, horizon])
    got = parasat.filter_footprints(tex, uv, jac_uv, method=method)
    # what the method sees: centres reduced into the first period, texel units
    center_tx = (uv - np.floor(uv)) * 16
    jac_tx = np.clip(np.nan_to_num(jac_uv, posinf=1e12, neginf=-1e12), -1e12, 1e12) * 16
    mean = tex.mean
    spread = np.abs(tex.pixels - mean).max()
    ref = np.empty_like(got)
    atol = np.empty(got.shape[0])
    for k in range(got.shape[0]):
        jp = jac_tx[k] / 16.0
        area_tx = abs(np.linalg.det(jac_tx[k]))
        small = area_tx + 4 * np.abs(jac_tx[k]).sum() < 3e5
        if method in ("point", "bilinear"):
            ref[k] = reference(method, tex, center_tx[k:k + 1], jac_tx[k:k + 1])[0]
            atol[k] = TOL[method]
        elif method in BOX_METHODS and small:
            ref[k] = reference("exact" if method == "msat" else method, tex, center_tx[k:k + 1],
                               jac_tx[k:k + 1])[0]
            atol[k] = (msat_bound(jac_tx[k], float(np.ptp(tex.pixels)))[0] if method == "msat"
                       else TOL[method])
        elif method in BOX_METHODS:
            if method == "sat":
                ex, ey = np.abs(jp).sum(axis=1)
                jp = np.diag([ex, ey])
            ref[k] = mean
            atol[k] = so.periodic_mean_bound(jp, spread) + 1e-12
        else:
            rho = np.hypot(jac_tx[k][:, 0], jac_tx[k][:, 1])
            lod_size = rho.max() if method == "mipmap" else max(rho.min(), rho.max() / 8.0)
            ref[k] = mean if lod_size >= 16 else np.nan
            atol[k] = 1e-12 if lod_size >= 16 else np.inf
    known = np.isfinite(ref[:, 0])
    err = np.abs(got - np.where(known[:, None], ref, 0.0))[known].max(axis=1)
    assert (err <= atol[known]).all(), f"{method}: errors {err} exceed bounds {atol[known]}"
    check_invariants(got, tex, rerun=lambda t: parasat.filter_footprints(t, uv, jac_uv, method=method),
                     label=method)


RENDER_THETAS = (89.0, 89.9, 89.99)


@pytest.mark.parametrize("theta", RENDER_THETAS)
@pytest.mark.parametrize("method", METHODS)
def test_render_grazing_plane(method, theta):
    """Case: full render (parasat.render.render, 32 x 24, orthographic) of a textured
    plane at 89, 89.9 and 89.99 degrees between the view axis and its normal, texture
    rotated 0.3 rad in the plane, 32 x 32 x 3 repeat texture, one texel per pixel
    across, 57 / 573 / 5730 texels along.

    Property: under an orthographic camera every pixel's footprint is the same
    analytic parallelogram J = R(0.3) diag(1, 1/cos theta) / 32 UV (clamped as the
    renderer documents: columns scaled to <= 64 UV per pixel), so the image must equal
    parasat.filter_footprints on (analytic uv, J) pixel by pixel; finite, every pixel
    covered, within the texture's range, deterministic.

    Bound: 2e-6 absolute (float32 output: 6e-8 relative, plus the renderer's
    plane-coefficient rounding of uv, ~1e-11 texel).
    """
    import stability_scenes as ss

    tex = texture(random_pixels(32, 32, 3, seed=14))
    scene, uv, jac = ss.tilted_plane_scene(theta, 0.3, tex)
    res = ss.render(scene, method)
    img = res.image
    assert img.shape == (24, 32, 4) and img.dtype == np.float32
    assert np.isfinite(img).all()
    assert res.stats["pixels_covered"] == 32 * 24
    lo, hi = tex.value_range
    assert (img[..., :3] >= lo - 1e-6).all() and (img[..., :3] <= hi + 1e-6).all()
    want = ss.expected_image(tex, uv, jac, method)
    err = np.abs(img[..., :3] - want)
    assert err.max() <= 2e-6, f"{method} at {theta} deg: render differs from the analytic footprint by {err.max():.3g}"
    again = ss.render(scene, method).image
    assert np.array_equal(again, img)


@pytest.mark.parametrize("method", ("msat", "sat", "exact", "ewa", "mipmap"))
def test_render_ground_to_the_horizon(method):
    """Case: full render (64 x 48, perspective, lens 35 mm, camera 1.6 m above a ground
    plane 2e6 m deep, looking level): rows run up to the horizon, where footprints
    grow without bound and are clamped by the renderer (64 UV per pixel); texture
    8 x 8 random, repeat, 1 period per 2 m.

    Property: finite everywhere; ground pixels within [min, max]; sky pixels the world
    colour exactly; the row just below the horizon, whose footprints cover >= 64
    periods after the clamp, is within the mean bound of the texture mean.

    Bound: 0.05 absolute on the mean of the row just below the horizon: after the
    clamp its footprints span 64 periods along the view and >= 1 across, which
    averages an 8 x 8 random texture to within ~spread/8 per pixel, and the 64
    pixels of the row (different offsets) to within ~spread/64 ~ 0.015; 0.05 leaves
    3x head-room. Ground pixels: the range invariant (1e-6, float32). Sky: exact.
    """
    import stability_scenes as ss
    from parasat.scene import Scene

    tex = texture(random_pixels(8, 8, 3, seed=15))
    m = np.eye(4)
    m[:3, :3] = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
    m[:3, 3] = [0.0, 0.0, 1.6]
    cam = ss.persp_camera(64, 48, m, clip_start=0.1, clip_end=1e7)
    size = 2e6
    corners = [[-size, 0.5, 0.0], [size, 0.5, 0.0], [size, size, 0.0], [-size, size, 0.0]]
    uvs = np.array(corners)[:, :2] / 2.0
    world = np.array([0.25, 0.5, 0.75])
    scene = Scene(camera=cam, meshes=[ss.quad("ground", corners, uvs)], materials=[ss.textured(tex)],
                  world_color=world)
    res = ss.render(scene, method)
    img = res.image
    assert np.isfinite(img).all()
    sky = img[24:, :, :3]
    assert np.array_equal(sky, np.broadcast_to(world.astype(np.float32), sky.shape))
    ground = img[:24, :, :3]
    lo, hi = tex.value_range
    assert (ground >= lo - 1e-6).all() and (ground <= hi + 1e-6).all()
    top_row = ground[23].mean(axis=0)
    assert np.abs(top_row - tex.mean).max() <= 0.05, f"{method}: horizon row mean {top_row} vs {tex.mean}"
    assert res.stats["pixels_clamped"] > 0
