"""The texel colour step (parasat.texel): alpha uses, premultiplied filtering, sRGB-encoded
interpolation, cell means, UDIM tiles; and their scene fields saved and loaded."""
import numpy as np
import pytest

from parasat import texel
from parasat.plan import make_plan
from parasat.render import render
from parasat.scene import Camera, ImageTexture, Material, Scene, load_scene
from parasat.texture import Texture
from render_helpers import need, quad_mesh

WIDE = np.array([[[1.0, 0.0], [0.0, 1.0]]])  # footprint of the whole 1 x 1 UV square


def material(pixels, use="TRANSPARENCY", alpha_mode="STRAIGHT", **kw):
    return Material(image=ImageTexture(Texture(pixels, wrap="repeat"), alpha_mode=alpha_mode, **kw),
                    texture_alpha=use)


def test_srgb_decode_and_encode_round_trip():
    v = np.linspace(0.0, 1.0, 1001)
    np.testing.assert_allclose(texel.srgb_encode(texel.srgb_decode(v)), v, atol=1e-12)
    np.testing.assert_allclose(texel.srgb_decode([0.0, 0.04045, 128 / 255, 1.0]),
                               [0.0, 0.04045 / 12.92, 0.2158605, 1.0], atol=1e-6)


def test_alpha_is_filtered_premultiplied():
    need("exact")
    # two texels: white but clear, and grey opaque; the area average over both
    px = np.array([[[1.0, 1.0, 1.0, 0.0], [0.5, 0.5, 0.5, 1.0]]])
    uv = np.array([[0.5, 0.5]])
    out = texel.surface_rgba(material(px), uv, WIDE, method="exact")
    np.testing.assert_allclose(out[0], [0.25, 0.25, 0.25, 0.5], atol=1e-12)  # not avg(c) x avg(a) = 0.375
    premul = material(px * np.array([0, 0, 0, 1.0]) + px * np.array([1, 1, 1, 0.0]) * px[..., 3:],
                      alpha_mode="PREMULTIPLIED")
    np.testing.assert_allclose(texel.surface_rgba(premul, uv, WIDE, method="exact"), out, atol=1e-12)
    assoc = texel.surface_rgba(material(px, "ASSOCIATED"), uv, WIDE, method="exact")
    np.testing.assert_allclose(assoc[0], [0.25, 0.25, 0.25, 1.0], atol=1e-12)  # opaque, colour x alpha
    straight = texel.surface_rgba(material(px, "STRAIGHT"), uv, WIDE, method="exact")
    np.testing.assert_allclose(straight[0], [0.75, 0.75, 0.75, 1.0], atol=1e-12)  # alpha ignored
    tex = material(px).image
    assert texel.filter_texture(tex, "TRANSPARENCY") is not tex.texture and "premultiplied" in tex.texture.tables_built
    assert texel.alpha_channel(tex.texture) == 3 and texel.alpha_channel(Texture(np.ones((2, 2, 3)))) is None


def test_render_composites_premultiplied_over_the_world_and_film_transparent():
    need("exact")
    px = np.array([[[1.0, 1.0, 1.0, 0.0], [0.5, 0.5, 0.5, 1.0]]])
    m = np.eye(4)
    m[2, 3] = 4.0
    cam = Camera(matrix_world=m, type="ORTHO", ortho_scale=2.0, resolution_x=2, resolution_y=2)
    mesh = quad_mesh([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]], [[0, 0], [2, 0], [2, 2], [0, 2]])
    for transparent in (False, True):
        scene = Scene(camera=cam, meshes=[mesh], materials=[material(px)], world_color=[0.0, 0.0, 1.0],
                      film_transparent=transparent)
        img = render(scene, "exact").image
        # each pixel covers one texel period: premultiplied colour 0.25, alpha 0.5
        expected = [0.25, 0.25, 0.25 + (0.0 if transparent else 0.5), 0.5 if transparent else 1.0]
        np.testing.assert_allclose(img[0, 0], expected, atol=1e-6)


def test_srgb_encoded_magnified_lookup_interpolates_encoded_values():
    enc = np.array([[[0, 0, 0], [255, 255, 255]]], dtype=np.uint8)
    lin = texel.srgb_decode(enc / 255.0)
    image = ImageTexture(Texture(lin, wrap="extend"), interpolation="Linear", srgb_encoded=Texture(enc, wrap="extend"))
    mat = Material(image=image, texture_alpha="STRAIGHT")
    uv = np.array([[0.5, 0.5]])  # half way between the texel centres
    tiny = np.full((1, 2, 2), 1e-6) * np.eye(2)
    out = texel.surface_rgba(mat, uv, tiny, magnification="bilinear")
    np.testing.assert_allclose(out[0, :3], texel.srgb_decode(0.5), atol=1e-6)  # not 0.5 (decode first)
    image.srgb_encoded = None
    np.testing.assert_allclose(texel.surface_rgba(mat, uv, tiny, magnification="bilinear")[0, :3], 0.5, atol=1e-6)


def test_cell_means_average_the_encoded_bilinear_lookup():
    rng = np.random.default_rng(0)
    enc = rng.integers(0, 256, size=(6, 5, 3)).astype(np.uint8)
    image = ImageTexture(Texture(texel.srgb_decode(enc / 255.0)), interpolation="Linear", srgb_encoded=Texture(enc))
    cells = texel.cell_mean_texture(image, "STRAIGHT")
    assert cells.shape == (6, 5, 3) and "cell-mean-straight" in image.srgb_encoded.tables_built
    # brute force: the mean of decode(bilinear(encoded)) over the whole (periodic) image
    n = 400
    u, v = np.meshgrid((np.arange(n) + 0.5) / n, (np.arange(n) + 0.5) / n)
    x, y = u.ravel() * 5 - 0.5, v.ravel() * 6 - 0.5
    j0, i0 = np.floor(x).astype(int), np.floor(y).astype(int)
    fx, fy = (x - j0)[:, None], (y - i0)[:, None]
    e = enc / 255.0
    g = lambda i, j: e[i % 6, j % 5]
    bil = (1 - fx) * (1 - fy) * g(i0, j0) + fx * (1 - fy) * g(i0, j0 + 1) + (1 - fx) * fy * g(i0 + 1, j0) \
        + fx * fy * g(i0 + 1, j0 + 1)
    np.testing.assert_allclose(cells.pixels.mean(axis=(0, 1)), texel.srgb_decode(bil).mean(axis=0), atol=2e-4)
    # and it is darker than the decoded texels' mean (decode is convex)
    assert np.all(cells.pixels.mean(axis=(0, 1)) < image.texture.pixels.mean(axis=(0, 1)))


def test_udim_tiles_are_looked_up_by_tile_and_missing_tiles_are_clear():
    tiles = {1001: ImageTexture(Texture(np.full((2, 2, 3), 0.2))), 1002: ImageTexture(Texture(np.full((2, 2, 3), 0.7))),
             1011: ImageTexture(Texture(np.full((2, 2, 3), 0.9)))}
    image = ImageTexture(tiles[1001].texture, udim_tiles=tiles)
    mat = Material(image=image, texture_alpha="TRANSPARENCY")
    uv = np.array([[0.5, 0.5], [1.5, 0.5], [0.25, 1.5], [2.5, 0.5], [-0.5, 0.5]])
    jac = np.repeat(np.eye(2)[None] * 0.01, 5, axis=0)
    need("point")
    out = texel.surface_rgba(mat, uv, jac, method="point")
    np.testing.assert_allclose(out[:, 0], [0.2, 0.7, 0.9, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(out[:, 3], [1, 1, 1, 0, 0], atol=1e-12)
    np.testing.assert_array_equal(texel.udim_tile_of(uv), [1001, 1002, 1011, 1003, -1])
    assert len(texel.textures_of(mat)) == 3
    with pytest.raises(ValueError, match="UDIM tile numbers"):
        ImageTexture(tiles[1001].texture, udim_tiles={7: tiles[1001]})


def test_plan_alpha_stage_follows_the_texture_alpha_use():
    from render_helpers import textured

    rgba = np.ones((4, 4, 4))
    rgba[..., 3] = 0.5
    m = np.eye(4)
    m[2, 3] = 4.0
    cam = Camera(matrix_world=m, resolution_x=8, resolution_y=8)
    mesh = quad_mesh([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]], [[0, 0], [1, 0], [1, 1], [0, 1]])
    for use, expect in (("TRANSPARENCY", True), ("ASSOCIATED", False), ("STRAIGHT", False)):
        scene = Scene(camera=cam, meshes=[mesh], materials=[textured(rgba, texture_alpha=use)])
        plan = make_plan(scene, "point")
        assert plan.alpha is expect and plan.materials[0]["texture_alpha"] == use


def test_new_fields_save_and_load(tmp_path):
    enc = np.random.default_rng(1).integers(0, 256, size=(3, 4, 4)).astype(np.uint8)
    lin = texel.srgb_decode(enc / 255.0)
    tile = ImageTexture(Texture(lin), interpolation="Linear", alpha_mode="PREMULTIPLIED", srgb_encoded=Texture(enc),
                        srgb_encoded_alpha_mode="PREMULTIPLIED")
    image = ImageTexture(tile.texture, interpolation="Linear", alpha_mode="PREMULTIPLIED", srgb_encoded=Texture(enc),
                         srgb_encoded_alpha_mode="PREMULTIPLIED", udim_tiles={1001: tile, 1005: tile})
    scene = Scene(camera=Camera(), materials=[Material(image=image, texture_alpha="ASSOCIATED")],
                  warnings=["Glass BSDF is not simulated"])
    scene.save(tmp_path / "s.npz")
    back = load_scene(tmp_path / "s.npz")
    im = back.materials[0].image
    assert back.warnings == ["Glass BSDF is not simulated"] and back.materials[0].texture_alpha == "ASSOCIATED"
    assert im.alpha_mode == "PREMULTIPLIED" and im.srgb_encoded_alpha_mode == "PREMULTIPLIED"
    np.testing.assert_array_equal(im.srgb_encoded.integer_pixels, enc)
    assert sorted(im.udim_tiles) == [1001, 1005]
    np.testing.assert_array_equal(im.udim_tiles[1005].srgb_encoded.integer_pixels, enc)
    with pytest.raises(ValueError, match="texture_alpha"):
        Material(texture_alpha="SOMETIMES")
    with pytest.raises(ValueError, match="alpha_mode"):
        ImageTexture(Texture(lin), alpha_mode="BOTH")
