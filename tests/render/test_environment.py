"""The HDRI world (parasat.environment): Cycles' equirectangular convention, the irradiance
table and the glossy pre-convolution against direct quadratures, the background filtered
over each pixel, the scene file, and renders lit by a map."""
import json
import math

import numpy as np
import pytest

from parasat import environment as env_mod
from parasat.camera import pixel_rays
from parasat.environment import EnvironmentMap, direction_to_equirect, equirect_to_direction
from parasat.render import render
from parasat.scene import Camera, Material, Mesh, Scene, load_scene

from render_helpers import look_at

SUN = np.array([-0.45, -0.55, 0.70]) / np.linalg.norm([-0.45, -0.55, 0.70])


def sky_with_sun(h=64, w=128, sun_radiance=120.0, sun_degrees=6.0):
    """(h, w, 3) lat-long map: sky brightening to the zenith and towards +X, dark ground, a
    round sun of *sun_radiance* (about 200 x the sky) at :data:`SUN`."""
    v = (np.arange(h) + 0.5) / h
    u = (np.arange(w) + 0.5) / w
    d = equirect_to_direction(np.stack(np.meshgrid(u, v), axis=-1))
    z = np.clip(d[..., 2], 0.0, 1.0)[..., None]
    sky = (np.array([0.25, 0.35, 0.55]) + z * np.array([0.1, 0.25, 0.5])) * (1.0 + 0.3 * np.cos(2 * np.pi * u))[
        None, :, None]
    rgb = np.where(d[..., 2:3] < 0.0, np.array([0.18, 0.13, 0.09]), sky)
    rgb[(d @ SUN) > math.cos(math.radians(sun_degrees / 2.0))] = sun_radiance * np.array([1.0, 0.92, 0.8])
    return rgb


def _random_directions(n, seed=1):
    d = np.random.default_rng(seed).normal(size=(n, 3))
    return d / np.linalg.norm(d, axis=1)[:, None]


# ----------------------------------------------------------------- convention
def test_the_equirectangular_mapping_is_cycles():
    # Cycles' direction_to_equirectangular: +X at the image centre, +Y a quarter to the left, zenith on top
    uv = direction_to_equirect(np.array([[1.0, 0, 0], [0, 1.0, 0], [0, -1.0, 0], [0, 0, 1.0], [0, 0, -1.0]]))
    np.testing.assert_allclose(uv[:3], [[0.5, 0.5], [0.25, 0.5], [0.75, 0.5]], atol=1e-12)
    np.testing.assert_allclose(uv[3:, 1], [1.0, 0.0], atol=1e-12)
    d = _random_directions(500)
    np.testing.assert_allclose(equirect_to_direction(direction_to_equirect(d)), d, atol=1e-12)


def test_the_rotation_turns_the_lookup():
    p = sky_with_sun(32, 64)
    c, s = math.cos(0.7), math.sin(0.7)
    rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    d = _random_directions(50)
    turned = EnvironmentMap(p, rotation=rz, strength=2.0)
    np.testing.assert_allclose(turned.radiance(d), 2.0 * EnvironmentMap(p).radiance(d @ rz.T), atol=1e-12)
    np.testing.assert_allclose(turned.diffuse(d), 2.0 * EnvironmentMap(p).diffuse(d @ rz.T), atol=1e-12)


def test_bad_maps_are_refused_naming_the_field():
    with pytest.raises(ValueError, match="rotation"):
        EnvironmentMap(np.ones((4, 8, 3)), rotation=np.diag([1.0, 1.0, 2.0]))
    with pytest.raises(ValueError, match="finite"):
        EnvironmentMap(np.full((4, 8, 3), np.nan))
    with pytest.raises(ValueError, match="strength"):
        EnvironmentMap(np.ones((4, 8, 3)), strength=-1.0)


# ----------------------------------------------------------------- diffuse
def test_the_irradiance_is_within_0_3_percent_of_a_direct_quadrature_and_sh9_is_not():
    """A map with a sun 200 x the sky: the 128 x 64 irradiance table of the map without its
    key lights plus the key lights' clamped cosines, against the quadrature of the full
    256 x 128 map at 2 x 2 points per texel; the order-2 spherical harmonics of the whole map
    lose the clamped cosine's bands above 2 (measured: table alone 0.01 %, with the key
    lights 0.06 %, SH9 2.5 % of the largest irradiance)."""
    p = sky_with_sun(128, 256)
    env = EnvironmentMap(p)
    n = _random_directions(300)
    ref = env_mod.irradiance_quadrature(p, n, supersample=2)
    directions, irradiance = env.key_lights()
    assert 1 <= directions.shape[0] <= env_mod.KEY_LIGHT_MAX and (directions @ SUN).min() > 0.998
    table_only = np.abs(env.diffuse(n) * np.pi - env_mod.irradiance_quadrature(env.residual, n, supersample=2))
    keys = sum(np.maximum(n @ d, 0.0)[:, None] * e[None, :] for d, e in zip(directions, irradiance))
    ours = env.diffuse(n) * np.pi + keys
    sh = env_mod.sh9_irradiance(env_mod.sh9_coefficients(p), n)
    top = ref.max()
    table_err, err, sh_err = table_only.max() / top, np.abs(ours - ref).max() / top, np.abs(sh - ref).max() / top
    print(f"\nirradiance max error / max irradiance: table {table_err:.4f}, with key lights {err:.4f}, "
          f"SH9 {sh_err:.4f}")
    assert table_err < 1e-3 and err < 3e-3
    assert sh_err > 5 * err


def test_a_uniform_map_gives_the_uniform_world():
    env = EnvironmentMap(np.full((16, 32, 3), 0.4))
    n = _random_directions(40)
    np.testing.assert_allclose(env.diffuse(n), 0.4, rtol=1e-9)
    np.testing.assert_allclose(env.glossy(n, 0.3), 0.4, rtol=1e-9)
    np.testing.assert_allclose(env.mean_radiance(), 0.4, rtol=1e-12)


# ----------------------------------------------------------------- glossy
@pytest.mark.parametrize("roughness", [0.1, 0.15, 0.3, 0.45, 0.8])
def test_the_glossy_table_is_within_2_percent_of_the_lobe_quadrature(roughness):
    """The pre-convolved map against the same normalised GGX lobe D(h) (r . w) summed over
    every texel of the 512 x 256 map (measured at most 2.0 % of the largest value, at 0.1)."""
    p = sky_with_sun(256, 512)
    r = _random_directions(150, seed=2)
    h, w = p.shape[:2]
    dirs = env_mod._cell_directions(h, w).reshape(-1, 3)
    dw = np.repeat(env_mod._cell_solid_angles(h, w), w)
    wgt = env_mod._glossy_weights(roughness ** 2, r @ dirs.T) * dw[None, :]
    ref = (wgt @ p.reshape(-1, 3)) / wgt.sum(axis=1, keepdims=True)
    got = EnvironmentMap(p).glossy(r, roughness)
    assert np.abs(got - ref).max() / ref.max() < 0.025


# ----------------------------------------------------------------- background
def _camera(res=(32, 24), lens=30.0, eye=(0.0, -4.0, 1.0), target=(0.0, 0.0, 1.3)):
    return Camera(matrix_world=look_at(eye, target), resolution_x=res[0], resolution_y=res[1], lens=lens)


def _supersampled(env, cam, x, y, k=12):
    offs = (np.arange(k) + 0.5) / k - 0.5
    acc = 0.0
    for dy in offs:
        for dx in offs:
            acc = acc + env.radiance(pixel_rays(cam, x + dx, y + dy)[1])
    return acc / (k * k)


@pytest.mark.parametrize("interpolation, lens, res", [("Linear", 30.0, (32, 24)), ("Closest", 30.0, (32, 24)),
                                                      ("Closest", 8.0, (12, 8))])
def test_the_background_is_the_map_averaged_over_the_pixel(interpolation, lens, res):
    """Magnified (a texel over several pixels) and minified (a wide lens at 12 x 8 pixels:
    several texels per pixel) footprints against 12 x 12 point lookups per pixel."""
    env = EnvironmentMap(sky_with_sun(64, 128, sun_radiance=20.0), interpolation=interpolation)
    cam = _camera(res, lens)
    y, x = np.mgrid[0:res[1], 0:res[0]] + 0.5
    x, y = x.reshape(-1), y.reshape(-1)
    got = env_mod.background(env, lambda dx, dy: pixel_rays(cam, x + dx, y + dy)[1], "msat")
    ref = _supersampled(env, cam, x, y)
    err = float(np.sqrt(np.mean((got - ref) ** 2)))
    print(f"\nbackground {interpolation}, lens {lens}: RMSE {err:.5f} (mean {ref.mean():.3f})")
    # measured 1.6e-4 (30 mm) and 0.012 (8 mm: a pixel spans 15 degrees, its footprint is no parallelogram)
    assert err < (0.003 if lens > 10 else 0.05) * ref.mean()


# ----------------------------------------------------------------- scene file and renders
def _plane_scene(env, shading="DIFFUSE", **material):
    pos = np.array([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]], dtype=np.float64)
    plane = Mesh("plane", pos, np.array([[0, 1, 2], [0, 2, 3]]), np.zeros((2, 3, 2)))
    mat = Material(name="m", shading=shading, base_color=(0.7, 0.6, 0.5, 1.0), **material)
    cam = Camera(matrix_world=look_at((0.0, -3.0, 2.5), (0.0, 0.0, 0.0)), resolution_x=32, resolution_y=24, lens=40)
    return Scene(camera=cam, meshes=[plane], materials=[mat], environment=env, world_color=env.mean_radiance())


def test_the_scene_file_keeps_the_map_as_format_5(tmp_path):
    c, s = math.cos(0.3), math.sin(0.3)
    env = EnvironmentMap(sky_with_sun(16, 32), rotation=[[c, -s, 0], [s, c, 0], [0, 0, 1]], strength=1.7,
                         interpolation="Closest", name="sky.hdr")
    scene = _plane_scene(env)
    scene.save(tmp_path / "hdri.npz")
    with np.load(tmp_path / "hdri.npz") as data:
        assert json.loads(bytes(data["header"]))["version"] == 5  # older parasat refuses it
    back = load_scene(tmp_path / "hdri.npz").environment
    np.testing.assert_array_equal(back.pixels, env.pixels)
    np.testing.assert_array_equal(back.rotation, env.rotation)
    assert (back.strength, back.interpolation, back.name) == (1.7, "Closest", "sky.hdr")
    plain = _plane_scene(env)
    plain.environment = None
    plain.save(tmp_path / "plain.npz")
    with np.load(tmp_path / "plain.npz") as data:
        assert json.loads(bytes(data["header"]))["version"] == 1  # no map: the version it had
    assert load_scene(tmp_path / "plain.npz").environment is None


def test_a_diffuse_plane_under_a_map_is_albedo_times_irradiance_over_pi():
    env = EnvironmentMap(sky_with_sun(64, 128))
    scene = _plane_scene(env)
    img = render(scene, "msat", processes=1, edges=False).image.astype(np.float64)
    e = env_mod.irradiance_quadrature(env.pixels, np.array([[0.0, 0.0, 1.0]]), supersample=3)[0]
    np.testing.assert_allclose(img[12, 16, :3], np.array([0.7, 0.6, 0.5]) * e / np.pi, rtol=3e-3)
    sky = env.radiance(pixel_rays(scene.camera, np.array([16.5]), np.array([23.5]))[1])[0]
    assert np.all(img[23, 16, :3] > 0.3 * sky)  # the top row shows the sky behind the plane


def test_the_plan_names_the_hdri_and_its_key_lights():
    from parasat.plan import make_plan

    scene = _plane_scene(EnvironmentMap(sky_with_sun(64, 128), name="sky.exr"))
    text = str(make_plan(scene, "msat"))
    assert "environment map 'sky.exr'" in text and "key light(s) with shadow rays" in text


def test_a_world_hidden_from_the_camera_leaves_the_map_out_of_the_background():
    env = EnvironmentMap(sky_with_sun(32, 64))
    scene = _plane_scene(env)
    scene.world_camera = False
    img = render(scene, "msat", processes=1, edges=False).image
    assert np.all(img[23, :, :3] == 0.0) and img[12, 16, :3].min() > 0.05  # lit, not seen
