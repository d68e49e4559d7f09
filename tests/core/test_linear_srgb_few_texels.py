"""8-bit sRGB images with Linear interpolation: footprints of a few texels (parasat.texel.FEW_TEXELS)
and the edge pass reading them through the texel step (parasat.render_setup)."""
import os
import sys

import numpy as np

from parasat import texel
from parasat.plan import make_plan
from parasat.render_setup import prepare_render
from parasat.scene import ImageTexture, Material
from parasat.scenes import builtin
from parasat.texture import Texture

sys.path.insert(0, os.path.dirname(__file__))
from lookup_mean import magnified_mean  # noqa: E402


def _photo(seed=0, size=32):
    enc = np.random.default_rng(seed).integers(0, 256, size=(size, size, 3)).astype(np.uint8)
    image = ImageTexture(Texture(texel.srgb_decode(enc / 255.0), wrap="repeat"), interpolation="Linear",
                         srgb_encoded=Texture(enc, wrap="repeat"))
    return Material(image=image, texture_alpha="STRAIGHT")


def test_footprints_of_up_to_four_texels_integrate_cycles_lookup():
    assert texel.FEW_TEXELS == 4.0
    material = _photo()
    rng = np.random.default_rng(1)
    n = 60
    uv = rng.random((n, 2))
    jac = np.einsum("n,nij->nij", rng.uniform(1.2, 3.5, n) / 32, np.eye(2) + 0.2 * rng.normal(size=(n, 2, 2)))
    extent = texel._texel_extent(material.image.srgb_encoded, jac)
    keep = extent <= 4.0
    uv, jac = uv[keep], jac[keep]
    assert (extent[keep] > 2.0).sum() > 20  # footprints the cell means used to read
    err = np.abs(texel.surface_rgba(material, uv, jac, magnification="bilinear")[:, :3] - magnified_mean(material, uv, jac))
    print(f"2 .. 4 texels: mean |error| {err.mean():.1e}, max {err.max():.1e} against the dense lookup mean")
    assert err.mean() < 4e-3 and err.max() < 2.5e-2  # up to 2 texels only: 1.4e-2 and 6.4e-2


def test_edge_fragments_of_linear_srgb_images_read_through_the_texel_step():
    scene = builtin("checker-plane", (32, 24))
    image = scene.materials[0].image
    closest = prepare_render(scene, make_plan(scene, "msat")).edge_context.textures
    assert all(tex is not None for tex in closest.values())
    image.interpolation = "Linear"
    image.srgb_encoded = Texture(np.round(texel.srgb_encode(image.texture.pixels * image.texture.integer_scale)
                                          * 255).astype(np.uint8), wrap=image.texture.wrap)
    linear = prepare_render(scene, make_plan(scene, "msat")).edge_context.textures
    assert linear and all(tex is None for tex in linear.values())
