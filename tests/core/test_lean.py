"""LEAN / Toksvig widening of the Principled specular lobe by a minified normal map (parasat.parameters)."""
import numpy as np
import pytest

from parasat.parameters import LEAN_SCALE, slope_moments, slope_variance, widened_roughness
from parasat.render import render
from parasat.scene import Camera, ImageTexture, Light, Material, Mesh, Scene
from parasat.texture import Texture


def _tilted_colour(slope):
    """The normal-map colour of a normal tilted towards +T with slope n_x / n_z = *slope*."""
    n = np.array([slope, 0.0, 1.0]) / np.hypot(slope, 1.0)
    return (n + 1.0) / 2.0


def _stripes(slope, size=64):
    """Columns of texels alternately tilted by +slope and -slope towards T."""
    texels = np.empty((size, size, 3))
    texels[:, 0::2] = _tilted_colour(slope)
    texels[:, 1::2] = _tilted_colour(-slope)
    return texels


def test_slope_moments_of_flat_tilted_and_weakened_normals():
    flat = slope_moments([[0.5, 0.5, 1.0]], 1.0)
    assert flat == pytest.approx(np.zeros((1, 3)), abs=1e-12)
    tilted = slope_moments([_tilted_colour(0.4)], 1.0)
    assert tilted == pytest.approx(np.array([[0.4, 0.0, 0.16]]), abs=1e-12)
    half = slope_moments([_tilted_colour(0.4)], 0.5)[0]  # Cycles' strength mix, then normalised
    n = np.array([0.0, 0.0, 1.0]) + 0.5 * (np.array([0.4, 0.0, 1.0]) / np.hypot(0.4, 1.0) - [0.0, 0.0, 1.0])
    assert half[0] == pytest.approx(n[0] / n[2], abs=1e-12)


def test_the_variance_over_a_footprint_of_stripes_and_inside_one_texel():
    material = Material("m", shading="PRINCIPLED", normal_map=ImageTexture(Texture(_stripes(0.3), wrap="repeat")))
    uv = np.array([[0.3, 0.4], [0.61, 0.2]])
    wide = np.tile(np.diag([6.0 / 64, 6.0 / 64]), (2, 1, 1))  # 6 texels: 3 of each tilt
    assert slope_variance(material, uv, wide, "exact", {}) == pytest.approx([0.045, 0.045], abs=1e-9)  # 0.3^2 / 2
    inside = np.tile(np.diag([0.2 / 64, 0.2 / 64]), (2, 1, 1))
    centre = (np.floor(uv * 64) + 0.5) / 64
    assert slope_variance(material, centre, inside, "exact", {}) == pytest.approx([0.0, 0.0], abs=1e-12)


def test_widened_roughness_adds_the_variance_to_alpha_squared():
    assert widened_roughness(0.3, 0.0) == pytest.approx(0.3)
    assert widened_roughness(0.3, 0.0272) == pytest.approx((0.3 ** 4 + LEAN_SCALE * 0.0272) ** 0.25)
    assert widened_roughness(0.9, 5.0) == 1.0


def _sunlit_plane(texels, roughness):
    """An orthographic Principled plane (normal +z, tangent +x) under a sun from the camera's side:
    the mirror highlight fills the frame; 8 x 8 pixels of 4 x 4 texels each."""
    positions = np.array([[-1.0, -1.0, 0.0], [1.0, -1.0, 0.0], [1.0, 1.0, 0.0], [-1.0, 1.0, 0.0]])
    triangles = np.array([[0, 1, 2], [0, 2, 3]])
    uvs = (positions[triangles][:, :, :2] + 1.0) / 2.0
    tangents = np.zeros((2, 3, 4))
    tangents[..., 0], tangents[..., 3] = 1.0, 1.0
    mesh = Mesh("plane", positions, triangles, uvs, tangents=tangents)
    cam = Camera(matrix_world=np.array([[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 3.0], [0, 0, 0, 1.0]]),
                 type="ORTHO", ortho_scale=1.0, resolution_x=8, resolution_y=8)
    material = Material("m", shading="PRINCIPLED", base_color=(0.2, 0.2, 0.2), roughness=roughness,
                        normal_map=ImageTexture(Texture(texels, wrap="repeat")))
    sun = Light(type="SUN", power=3.0, matrix_world=np.eye(4))
    return Scene(camera=cam, meshes=[mesh], materials=[material], lights=[sun])


def test_a_minified_normal_map_renders_as_the_flat_map_with_the_widened_roughness():
    # stripes of slope +-t: the mean normal is the plane's, the slope variance t^2 / 2 per axis;
    # t chosen so that (0.3^4 + 2 t^2 / 2)^(1/4) = 0.5, a roughness level (no interpolation between levels)
    t = np.sqrt((0.5 ** 4 - 0.3 ** 4) / LEAN_SCALE * 2.0)
    bumpy = render(_sunlit_plane(_stripes(t), 0.3), "msat").image
    widened = render(_sunlit_plane(np.broadcast_to([0.5, 0.5, 1.0], (64, 64, 3)).copy(), 0.5), "msat").image
    unwidened = render(_sunlit_plane(np.broadcast_to([0.5, 0.5, 1.0], (64, 64, 3)).copy(), 0.3), "msat").image
    assert np.abs(bumpy - widened).max() < 2e-5
    assert np.abs(unwidened - widened).max() > 0.05  # the widening shows


def test_a_diffuse_material_is_not_widened():
    material = Material("m", shading="DIFFUSE", normal_map=ImageTexture(Texture(_stripes(0.3))))
    from parasat.parameters import _widens

    assert not _widens(material)
    material.shading = "PRINCIPLED"
    assert _widens(material)


def test_each_part_of_the_footprint_is_shaded_at_its_own_mean_normal():
    # stripes two texels wide: each of the 2 x 2 parts of a pixel's 4 x 4 texels lies in one stripe,
    # so the pixel is the mean of the shadings at the two tilted normals (no variance inside a part),
    # not one widened lobe at the mean normal
    from parasat.parameters import NORMAL_PARTS

    assert NORMAL_PARTS == 2
    t = 0.25
    wide = np.empty((64, 64, 3))
    for k in range(0, 64, 4):
        wide[:, k:k + 2] = _tilted_colour(t)
        wide[:, k + 2:k + 4] = _tilted_colour(-t)
    got = render(_sunlit_plane(wide, 0.3), "msat").image.astype(np.float64)
    plus = render(_sunlit_plane(np.broadcast_to(_tilted_colour(t), (64, 64, 3)).copy(), 0.3), "msat").image
    minus = render(_sunlit_plane(np.broadcast_to(_tilted_colour(-t), (64, 64, 3)).copy(), 0.3), "msat").image
    expect = 0.5 * (plus.astype(np.float64) + minus)
    assert np.abs(got - expect).max() < 2e-5
    lobe = render(_sunlit_plane(_stripes(t), 0.3), "msat").image  # one-texel stripes: the widened lobe
    assert np.abs(lobe - expect).max() > 0.01
