"""Issue 13, causes 9, 10 and 11: values that turned into tracebacks or NaN/Inf.

Cause 9: camera shift 1e300 -> ZeroDivisionError traceback.
Cause 10: NaN pixels in a successful render (exit 0): a sun with an all-zero matrix (a
sun object scaled to 0 in Blender), a NaN world colour.
Cause 11: extreme finite inputs gave Inf/NaN silently: texel values of 1e306 or
+-1e308 (sat, msat, exact, bilinear), UVs >= 1e15 under extend/clip (sat NaN), >= 1e20
under extend (EWA 0 instead of the edge texel), quad corners >= 1e154 (filter_quads NaN
under repeat/mirror).
Now: documented ranges (parasat.limits) enforced with a clear LimitError naming the
field; inside them every filter is finite and the far-out extend case is exact; a
render never returns NaN/Inf pixels.
"""
import numpy as np
import pytest

from parasat import METHODS, Texture, filter_footprints, filter_quads
from parasat.limits import MAX_TEXEL_MAGNITUDE, MAX_UV_MAGNITUDE, LimitError
from parasat.render import render
from parasat.scene import Light
from parasat.scenes import builtin

from hostile_helpers import assert_clean_error, assert_finite_image, run_cli, save_scene


def small_scene():
    return builtin("checker-plane", (32, 24))


@pytest.mark.parametrize("field", ["shift_x", "shift_y"])
def test_camera_shift_1e300_is_refused_naming_the_field(tmp_path, capsys, field):
    """Cause 9: shift 1e300 -> exit 2 naming the field (CLI and render())."""
    path = save_scene(tmp_path, lambda s: setattr(s.camera, field, 1e300))
    code, out, err = run_cli(capsys, "render", path, "-q", "--out", tmp_path / "o.exr")
    assert_clean_error(code, err, f"camera {field}")
    scene = small_scene()
    setattr(scene.camera, field, 1e300)
    with pytest.raises(LimitError, match=f"camera {field}"):
        render(scene, "point")


def test_view_plane_float64_cannot_resolve_is_refused():
    """A lens/sensor combination whose view plane has no width in float64 is refused too."""
    scene = small_scene()
    scene.camera.sensor_width = 1e-300
    scene.camera.clip_start = 1e-300
    with pytest.raises(LimitError, match="view plane"):
        render(scene, "point")


def diffuse_with_sun(matrix):
    scene = small_scene()
    for m in scene.materials:
        m.shading = "DIFFUSE"
    scene.lights = [Light(type="SUN", power=3.0, matrix_world=matrix)]
    return scene


def test_sun_with_all_zero_matrix_is_refused(tmp_path, capsys):
    """Cause 10: a sun whose matrix is all zero (an object scaled to 0) -> refused, not NaN."""
    with pytest.raises(LimitError, match=r"light 0 \(SUN\): its direction is undefined"):
        render(diffuse_with_sun(np.zeros((4, 4))), "msat")
    scaled = np.eye(4)
    scaled[:3, :3] = 0.0  # scale 0, translation kept
    path = tmp_path / "s.npz"
    diffuse_with_sun(scaled).save(path)
    code, out, err = run_cli(capsys, "render", path, "-q", "--out", tmp_path / "o.exr")
    assert_clean_error(code, err, "light 0 (SUN)", "scale")
    assert not (tmp_path / "o.exr").exists()
    ok = render(diffuse_with_sun(np.eye(4)), "msat")  # a valid sun still renders, finite
    assert np.all(np.isfinite(ok.image)) and ok.image[..., :3].max() > 0


@pytest.mark.parametrize("colour", [[np.nan, 0, 0], [0, np.inf, 0], [0, 0, 1e300]])
def test_non_finite_world_colour_is_refused(tmp_path, capsys, colour):
    """Cause 10: a NaN (or Inf, or absurd) world colour -> exit 2 naming the world colour."""
    path = save_scene(tmp_path, lambda s: setattr(s, "world_color", np.array(colour, dtype=float)))
    code, out, err = run_cli(capsys, "render", path, "-q", "--out", tmp_path / "o.exr")
    assert_clean_error(code, err, "world colour")
    assert not (tmp_path / "o.exr").exists()


def test_nan_spot_size_and_emission_strength_are_refused():
    scene = small_scene()
    scene.lights = [Light(type="SPOT", power=10.0, spot_size=float("nan"))]
    with pytest.raises(LimitError, match="spot_size"):
        render(scene, "point")
    scene = small_scene()
    scene.materials[0].emission_strength = float("nan")
    with pytest.raises(LimitError, match="emission_strength"):
        render(scene, "point")


def test_successful_render_output_is_finite(tmp_path, capsys):
    """A render that succeeds writes only finite pixels; an overflow past float32 is refused."""
    code, out, err = run_cli(capsys, "render", "--scene", "checker-plane", "--res", 32, 24, "-q",
                             "--out", tmp_path / "o.exr")
    assert code == 0
    assert_finite_image(tmp_path / "o.exr")
    scene = small_scene()
    scene.materials[0].emission_strength = 1e29  # texel 1 x 1e29 fits float64, and float32 too
    assert np.all(np.isfinite(render(scene, "point").image))
    scene.materials[0].emission_strength = 1e29
    scene.materials[0].image.texture = Texture(scene.materials[0].image.texture.pixels * 1e20, wrap="repeat")
    with pytest.raises(ValueError, match="NaN/Inf values"):  # 1e49 is beyond float32
        render(scene, "point")


@pytest.mark.parametrize("value", [1e306, 1e308, -1e308, 2 * MAX_TEXEL_MAGNITUDE])
def test_texels_beyond_the_range_are_refused(value):
    """Cause 11: |texel| > 1e30 is refused (it made sat, msat, exact and bilinear Inf/NaN)."""
    pix = np.ones((4, 4))
    pix[1, 2] = value
    with pytest.raises(LimitError, match=r"texel value\(s\) beyond \+-1e\+30"):
        Texture(pix)


TEX = np.array([[3.0, -7.0], [5.0, 11.0]])  # row 0 = v in [0, 0.5)


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("wrap", ["repeat", "mirror", "extend", "clip"])
def test_every_filter_is_finite_at_the_limits(method, wrap):
    """Cause 11: texels of +-1e30 and centres out to +-1e150 UV give finite values everywhere."""
    tex = Texture(TEX * (MAX_TEXEL_MAGNITUDE / 11.0), wrap=wrap)
    m = MAX_UV_MAGNITUDE
    uv = np.array([[0.3, 0.6], [m, -m], [-m, m], [m, 0.25], [0.5, 0.5]])
    jac = np.array([[[0.7, 0.1], [0.2, 0.5]]] * 4 + [[[1e12, 0.0], [0.0, 1e12]]])
    out = filter_footprints(tex, uv, jac, method)
    assert np.all(np.isfinite(out)), out


@pytest.mark.parametrize("far", [1e9, 1e15, 1e20, 1e300])
@pytest.mark.parametrize("method", ["point", "bilinear", "mipmap", "sat", "msat", "exact"])
def test_far_out_under_extend_and_clip_is_exact(method, far):
    """Cause 11: under extend, a small footprint far to the right of the texture (or below
    it) averages only the clamped edge texel, which it returns exactly (sat gave NaN from
    1e15 UV); under clip it is exactly 0."""
    uv = np.array([[far, 0.25], [far, -far], [-far, 0.75]])
    jac = np.array([[[0.01, 0.003], [0.002, 0.01]]] * 3)
    out = filter_footprints(Texture(TEX, wrap="extend"), uv, jac, method)[:, 0]
    np.testing.assert_allclose(out, [TEX[0, 1], TEX[0, 1], TEX[1, 0]], rtol=1e-12)
    out = filter_footprints(Texture(TEX, wrap="clip"), uv, jac, method)[:, 0]
    np.testing.assert_allclose(out, 0.0, atol=1e-12)


@pytest.mark.parametrize("far", [1e20, 1e40, 1e300])
def test_ewa_far_out_under_extend_is_the_edge_not_zero(far):
    """Cause 11: EWA returned 0 instead of the edge texel from 1e20 UV under extend. Now a
    footprint far out gives exactly what it gives just outside the texture at the same
    texel phase (6 UV here), which is the edge texel up to EWA's Gaussian tail."""
    tex = Texture(TEX, wrap="extend")
    jac = np.array([[[0.01, 0.003], [0.002, 0.01]]] * 2)
    out = filter_footprints(tex, np.array([[far, 0.25], [6.0, 0.25]]), jac, "ewa")[:, 0]
    assert out[0] == out[1] and abs(out[0] - TEX[0, 1]) < 0.01, out


@pytest.mark.parametrize("wrap", ["repeat", "mirror", "extend", "clip"])
def test_quad_corners_beyond_the_range_are_refused_and_finite_within(wrap):
    """Cause 11: quad corners >= 1e154 gave NaN under repeat/mirror: beyond 1e150 they are
    refused; up to it the integral is finite (and exact: a small quad there is one texel)."""
    tex = Texture(TEX, wrap=wrap)
    square = np.array([[[0, 0], [1, 0], [1, 1], [0, 1]]], dtype=float)
    with pytest.raises(LimitError, match="quad corners"):
        filter_quads(tex, square * 1e154)
    out = filter_quads(tex, square * 0.3 + MAX_UV_MAGNITUDE / 2)
    assert np.all(np.isfinite(out))
    small = filter_quads(tex, square * 0.3 + 1e9)  # (1e9, 1e9) + [0, 0.3]^2: texel (0, 0) or the far corner
    assert small[0, 0] == (TEX[0, 0] if wrap in ("repeat", "mirror") else TEX[1, 1] if wrap == "extend" else 0.0)


def test_mesh_uvs_beyond_the_range_are_refused(tmp_path, capsys):
    """Mesh UVs beyond +-1e150 (where the exact quad integrals overflow) are refused by name."""
    path = save_scene(tmp_path, lambda s: setattr(s.meshes[0], "uvs", s.meshes[0].uvs + 1e160))
    code, out, err = run_cli(capsys, "render", path, "-q", "--out", tmp_path / "o.exr")
    assert_clean_error(code, err, "UVs", "1e+150")
