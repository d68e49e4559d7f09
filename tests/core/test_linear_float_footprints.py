"""Float images with Linear interpolation (Cycles' bilinear lookup): minified footprints average the
bilinear interpolation (parasat.texel._shifted_box_average, SHIFTED_TEXELS), and so do the exact
edge fragments (parasat.fragments, EdgeContext.linear_images), not the texels' box reconstruction."""
import dataclasses
import os
import sys

import numpy as np

from parasat import texel
from parasat.plan import make_plan
from parasat.render import render
from parasat.render_setup import prepare_render
from parasat.scene import ImageTexture, Material
from parasat.scenes import builtin
from parasat.texture import Texture

sys.path.insert(0, os.path.dirname(__file__))
sys.path.insert(0, os.path.join(os.path.dirname(os.path.dirname(__file__)), "bench"))
from lookup_mean import magnified_mean  # noqa: E402
from screen_truth import crop_camera, screen_truth  # noqa: E402


def _noise(seed=0, size=32):
    image = ImageTexture(Texture(np.random.default_rng(seed).random((size, size, 3)), wrap="repeat"),
                         interpolation="Linear")
    return Material(image=image, texture_alpha="STRAIGHT")


def test_minified_footprints_average_the_bilinear_interpolation():
    material = _noise()
    rng = np.random.default_rng(1)
    n = 80
    uv = rng.random((n, 2))
    jac = np.einsum("n,nij->nij", rng.uniform(1.2, 8.0, n) / 32, np.eye(2) + 0.3 * rng.normal(size=(n, 2, 2)))
    keep = ~texel.filt.is_magnified(jac * 32.0) & (texel._texel_extent(material.image.texture, jac)
                                                   <= texel.SHIFTED_TEXELS)
    uv, jac = uv[keep], jac[keep]
    assert uv.shape[0] > 40
    dense = magnified_mean(material, uv, jac)
    new = np.abs(texel.surface_rgba(material, uv, jac, magnification="bilinear")[:, :3] - dense)
    box = np.abs(texel.surface_rgba(material, uv, jac, magnification="filter")[:, :3] - dense)
    print(f"mean |error| against the dense lookup mean: {new.mean():.1e} (box of the texels {box.mean():.1e})")
    assert new.mean() < 0.25 * box.mean() and new.max() < 0.5 * box.max()


def test_edge_fragments_of_float_linear_images_average_the_interpolation():
    scene = builtin("torus-knot", (48, 36))
    assert scene.materials[0].image.interpolation == "Linear" and scene.materials[0].image.srgb_encoded is None
    ctx = prepare_render(scene, make_plan(scene, "msat")).edge_context
    assert ctx.linear_images == frozenset({0})
    forced = prepare_render(scene, make_plan(scene, "msat", magnification="filter")).edge_context
    assert forced.linear_images == frozenset()


def test_knot_matches_its_supersampled_bilinear_truth_better():
    """A crop of the knot against its 8 x 8 supersampled render (the bilinear lookup at every
    magnified sub-pixel): the default reads the interpolation (measured at 512 x 384 on two
    96 x 64 crops against k = 16: RMSE 2.2e-3 -> 1.0e-3)."""
    scene = builtin("torus-knot")
    box = (260, 160, 32, 24)
    truth = screen_truth(scene, *box, k=8)
    crop = dataclasses.replace(scene, camera=crop_camera(scene.camera, *box, 1))
    new = render(crop, "msat").image
    old = render(crop, "msat", magnification="filter").image
    e_new, e_old = (float(np.sqrt(((img - truth) ** 2).mean())) for img in (new, old))
    print(f"crop RMSE against the truth: {e_new:.1e} (texel box {e_old:.1e})")
    assert e_new < 0.7 * e_old
