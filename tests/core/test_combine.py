"""Combinations of two images (parasat.combine): exact where affine, split footprints otherwise."""
import json
from dataclasses import replace

import numpy as np
import pytest

from parasat import texel
from parasat.combine import SUB, Combination, Term, constant, evaluate, is_affine, layer
from parasat.nodes import ColorOp, apply_color_ops, describe_image_nodes, mapping_uv_transform, transform_uvs
from parasat.render import render
from parasat.scene import ImageTexture, Material, load_scene, save_scene
from parasat.scenes import builtin
from parasat.texture import Texture

MAPPING = mapping_uv_transform("POINT", (0.1, 0.2, 0.0), (0.0, 0.0, 0.3), (2.0, 1.5, 1.0))


def _mix(blend, a, b, factor=0.3, clamp=False):
    return Term("MIX", (constant(factor), a, b), blend, (1.0, 1.0 if clamp else 0.0))


def _checker_combined(tree, transform=MAPPING, ops=()):
    scene = builtin("checker-plane", (48, 36))
    material = scene.materials[0]
    material.texture_alpha = "STRAIGHT"
    other = replace(material.image, uv_transform=transform, color_ops=tuple(ops))
    material.image.combination = Combination((other,), ("STRAIGHT",), tree)
    return scene


def test_an_affine_mix_of_two_mapped_images_is_the_mix_of_their_renders():
    # checker-plane: Closest, Emission: each pixel is the texel average; a Mix with a constant
    # factor of the image and the same image under a Mapping is the mix of the two renders
    plain = render(builtin("checker-plane", (48, 36)), "msat").image
    mapped_scene = builtin("checker-plane", (48, 36))
    mapped_scene.meshes[0].uvs = transform_uvs(mapped_scene.meshes[0].uvs, MAPPING)
    mapped = render(mapped_scene, "msat").image
    ground = slice(0, 14)  # rows below the horizon: interior pixels
    for blend, expect in (("MIX", 0.7 * plain + 0.3 * mapped), ("ADD", plain + 0.3 * mapped),
                          ("LINEAR_LIGHT", plain + 0.3 * (2.0 * mapped - 1.0))):
        got = render(_checker_combined(_mix(blend, layer(0), layer(1))), "msat").image
        assert np.abs(got[ground, :, :3] - expect[ground, :, :3]).max() <= 1e-6, blend
    assert np.abs(mapped - plain).max() > 0.3  # the second image does differ


def test_each_layer_keeps_its_own_per_texel_chain():
    gamma = ColorOp("GAMMA", values=(2.5,))
    scene = _checker_combined(Term("VECTOR_MATH", (layer(0), layer(1), constant(1.0)), "ADD", ()),
                              transform=None, ops=(gamma,))
    material = scene.materials[0]
    uv = np.array([[0.31, 0.47], [0.7, 0.12]])
    jac = np.tile(np.array([[0.2, 0.05], [-0.03, 0.15]]), (2, 1, 1))
    got = texel.surface_rgba(material, uv, jac, method="exact")[:, :3]
    plain = replace(material, image=replace(material.image, combination=None))
    chained = replace(plain, image=replace(plain.image, color_ops=(gamma,)))
    expect = (texel.surface_rgba(plain, uv, jac, method="exact")[:, :3]
              + texel.surface_rgba(chained, uv, jac, method="exact")[:, :3])
    assert got == pytest.approx(expect, abs=1e-9)


def _noise_material(seed, tree_of):
    rng = np.random.default_rng(seed)
    a = ImageTexture(Texture(rng.random((16, 16, 3)), wrap="repeat", name="a"))
    b = ImageTexture(Texture(rng.random((16, 16, 3)), wrap="repeat", name="b"),
                     uv_transform=mapping_uv_transform("POINT", (0.05, 0.0, 0.0), (0.0, 0.0, 0.2), (1.7, 1.3, 1.0)))
    a.combination = Combination((b,), ("STRAIGHT",), tree_of(layer(0), layer(1)))
    return Material(image=a, texture_alpha="STRAIGHT")


def _dense_reference(material, uv, jac, k=48):
    """The footprint mean of the combination evaluated point by point (k x k points per footprint)."""
    off = (np.arange(k) + 0.5) / k - 0.5
    ox, oy = (v.ravel() for v in np.meshgrid(off, off))
    pts = (uv[:, None, :] + jac[:, None, :, 0] * ox[None, :, None] + jac[:, None, :, 1] * oy[None, :, None])
    tiny = np.repeat(jac * 1e-4, k * k, axis=0)
    return texel.surface_rgba(material, pts.reshape(-1, 2), tiny, method="exact")[:, :3].reshape(
        uv.shape[0], k * k, 3).mean(axis=1)


def test_a_multiply_of_two_images_is_read_on_parts_of_the_footprint_and_nears_the_true_mean():
    material = _noise_material(3, lambda a, b: _mix("MULTIPLY", a, b, factor=1.0))
    assert not material.image.combination.exact
    rng = np.random.default_rng(7)
    n = 40
    uv = rng.random((n, 2))
    jac = np.einsum("n,nij->nij", rng.uniform(0.05, 0.25, n), rng.normal(size=(n, 2, 2)) * 0.5 + np.eye(2))
    got = texel.surface_rgba(material, uv, jac, method="exact")[:, :3]
    truth = _dense_reference(material, uv, jac)
    whole = replace(material, image=replace(material.image, combination=None))
    other = replace(material, image=replace(material.image.combination.layers[0], combination=None))
    # the product of the two whole-footprint averages (the host image has no Mapping)
    b_uv = transform_uvs(uv, other.image.uv_transform)
    b_jac = np.einsum("ij,njk->nik", other.image.uv_transform[:, :2], jac)
    naive = (texel.surface_rgba(whole, uv, jac, method="exact")[:, :3]
             * texel.surface_rgba(replace(other, image=replace(other.image, uv_transform=None)), b_uv, b_jac,
                                  method="exact")[:, :3])
    err_split, err_naive = np.abs(got - truth).mean(), np.abs(naive - truth).mean()
    print(f"multiply of two images: mean error {err_split:.2e} on {SUB} x {SUB} parts, {err_naive:.2e} whole")
    assert err_split < 0.35 * err_naive, (err_split, err_naive)
    assert np.abs(got - truth).max() < 0.05


def test_which_trees_are_affine():
    a, b = layer(0), layer(1)
    assert is_affine(_mix("MIX", a, b)) and is_affine(_mix("SUBTRACT", a, b))
    assert is_affine(_mix("MULTIPLY", a, constant((0.2, 0.5, 1.0))))
    assert not is_affine(_mix("MULTIPLY", a, b)) and not is_affine(_mix("SCREEN", a, b))
    assert not is_affine(_mix("MIX", a, b, clamp=True))
    assert not is_affine(Term("MIX", (b, a, constant(1.0)), "MIX", (1.0, 0.0)))  # factor from an image
    assert is_affine(Term("MATH", (a, b, constant(0.0)), "SUBTRACT", (0.0,)))
    assert not is_affine(Term("MATH", (a, b, constant(0.0)), "MULTIPLY", (0.0,)))
    assert is_affine(Term("COMBINE", (a, b, constant(0.5)), "RGB", ()))
    assert not is_affine(Term("COMBINE", (a, b, constant(0.5)), "HSV", ()))
    assert not is_affine(Term("VECTOR_MATH", (a, b, constant(1.0)), "ADD", (),
                              after=(ColorOp("GAMMA", values=(2.0,)),)))


def test_evaluate_follows_the_node_formulas():
    x = np.array([[0.2, 0.4, 0.8]])
    y = np.array([[0.5, 0.25, 1.0]])
    colours = [x, y]
    assert evaluate(_mix("MULTIPLY", layer(0), layer(1), factor=1.0), colours) == pytest.approx(x * y)
    assert evaluate(_mix("MIX", layer(0), layer(1), factor=0.25), colours) == pytest.approx(0.75 * x + 0.25 * y)
    combine = Term("COMBINE", (layer(1), layer(0), constant(0.3)), "RGB", ())
    assert evaluate(combine, colours) == pytest.approx(np.array([[0.5, 0.2, 0.3]]))
    scaled = Term("VECTOR_MATH", (layer(0), constant(0.0), layer(1)), "SCALE", ())
    assert evaluate(scaled, colours) == pytest.approx(x * 0.5)
    math = Term("MATH", (layer(0), layer(1), constant(0.0)), "POWER", (0.0,), after=(ColorOp("INVERT"),))
    assert evaluate(math, colours) == pytest.approx(np.full((1, 3), 1.0 - 0.2 ** 0.5))
    tinted = Term("LAYER", values=(0.0,), after=(ColorOp("MIX", blend="MULTIPLY", color=(1.0, 0.5, 0.0)),))
    assert evaluate(tinted, colours) == pytest.approx(apply_color_ops(tinted.after, x))


def test_terms_and_combinations_refuse_what_they_cannot_mean():
    with pytest.raises(ValueError, match="takes 3 Term inputs"):
        Term("MIX", (layer(0), layer(1)), "MIX", (1.0, 0.0))
    with pytest.raises(ValueError, match="operation must be one of"):
        Term("MIX", (constant(0.5), layer(0), layer(1)), "NOPE", (1.0, 0.0))
    with pytest.raises(ValueError, match="integer >= 0"):
        Term("LAYER", values=(1.5,))
    image = ImageTexture(Texture(np.zeros((2, 2, 3)), name="z"))
    with pytest.raises(ValueError, match="reads layer"):
        Combination((image,), ("STRAIGHT",), _mix("MIX", layer(0), layer(2)))
    with pytest.raises(ValueError, match="uses must give"):
        Combination((image,), ("TRANSPARENCY",), _mix("MIX", layer(0), layer(1)))
    host = ImageTexture(Texture(np.zeros((2, 2, 3)), name="h"),
                        combination=Combination((image,), ("STRAIGHT",), _mix("MIX", layer(0), layer(1))))
    with pytest.raises(ValueError, match="texture_alpha must be ASSOCIATED or STRAIGHT"):
        Material(image=host)


def test_scene_files_carry_the_combination_and_say_so_in_their_version(tmp_path):
    tree = Term("MIX", (constant(0.4), layer(0), layer(1)), "MULTIPLY", (1.0, 0.0),
                after=(ColorOp("GAMMA", values=(1.3,)),))
    scene = _checker_combined(tree, ops=(ColorOp("INVERT"),))
    save_scene(scene, tmp_path / "c.npz")
    header = json.loads(bytes(np.load(tmp_path / "c.npz")["header"]).decode())
    assert header["version"] == 6  # older parasat refuses it instead of rendering the first image alone
    loaded = load_scene(tmp_path / "c.npz")
    comb = loaded.materials[0].image.combination
    assert comb.tree == tree and comb.uses == ("STRAIGHT",)
    assert comb.layers[0].uv_transform == pytest.approx(MAPPING) and comb.layers[0].color_ops == (ColorOp("INVERT"),)
    assert np.abs(render(loaded, "msat").image - render(scene, "msat").image).max() == 0.0


def test_the_plan_says_what_is_combined_and_what_is_exact():
    exact = describe_image_nodes(_checker_combined(_mix("MIX", layer(0), layer(1))).materials[0].image)
    assert "combines 2 images" in exact and "exact: affine" in exact and "own Mapping" in exact
    approx = _checker_combined(_mix("MULTIPLY", layer(0), layer(1))).materials[0].image
    assert f"approximated: not affine in the images, combined on {SUB} x {SUB} parts" in describe_image_nodes(approx)
    from parasat.plan import make_plan

    assert "combines 2 images" in str(make_plan(_checker_combined(_mix("MIX", layer(0), layer(1))), "msat"))


def test_footprints_inside_one_texel_of_each_image_combine_exactly_and_split_parts_read_the_same_values():
    material = _noise_material(5, lambda a, b: _mix("MULTIPLY", a, b, factor=1.0))
    host, other = material.image, material.image.combination.layers[0]
    # inside one texel of both images: the product of the two texels, whatever the tree
    centre = np.array([[5.5 / 16, 9.5 / 16]])
    b_uv = transform_uvs(centre, other.uv_transform)
    b_texel = (np.floor(b_uv * 16) + 0.5) / 16
    inverse = np.linalg.inv(other.uv_transform[:, :2])
    uv = (b_texel - other.uv_transform[:, 2]) @ inverse.T  # the host UV landing on that texel centre
    tiny = np.tile(np.eye(2) * 1e-4, (1, 1, 1))
    got = texel.surface_rgba(material, uv, tiny, method="msat")[0, :3]
    a_value = host.texture.pixels[int(uv[0, 1] * 16), int(uv[0, 0] * 16)]
    b_value = other.texture.pixels[int(b_texel[0, 1] * 16), int(b_texel[0, 0] * 16)]
    assert got == pytest.approx(a_value * b_value, abs=1e-12)
    stats = {}
    rng = np.random.default_rng(2)
    uvs, jac = rng.random((30, 2)), np.tile(np.eye(2) * 0.09, (30, 1, 1))
    with_points = texel.surface_rgba(material, uvs, jac, method="msat", stats=stats)
    assert stats["pixels_combined_split"] == 30 and stats["pixels_filtered"] == 30
    # the split parts read inside one texel by a point lookup: the filter's own value there
    readers = texel._layer_readers(material)
    rule = ["filter", "filter"]
    k = SUB
    parts = texel._layer_colours(readers, rule, texel._LookupSpec("STRAIGHT", "msat", {}, "filter", None),
                                 uvs, jac / k, None, None, points=True)
    filtered = texel._layer_colours(readers, rule, texel._LookupSpec("STRAIGHT", "msat", {}, "filter", None),
                                    uvs, jac / k, None, None, points=False)
    assert np.abs(parts[0] - filtered[0]).max() < 1e-9 and np.abs(parts[1] - filtered[1]).max() < 1e-9
    assert np.isfinite(with_points).all()


def test_an_emission_map_combining_two_images_renders_and_travels_in_scene_files(tmp_path):
    scene = builtin("wood-cylinder", (32, 24))
    material = scene.materials[0]
    material.shading, material.emission_strength = "PRINCIPLED", 1.5
    rng = np.random.default_rng(4)
    glow = ImageTexture(Texture(rng.random((8, 8, 3)), name="glow"))
    dirt = ImageTexture(Texture(rng.random((8, 8, 3)), name="dirt"), uv_transform=MAPPING)
    glow.combination = Combination((dirt,), ("STRAIGHT",), _mix("MULTIPLY", layer(0), layer(1), factor=1.0))
    material.parameter_images = {"emission": glow}
    combined = render(scene, "msat").image
    save_scene(scene, tmp_path / "e.npz")
    assert json.loads(bytes(np.load(tmp_path / "e.npz")["header"]).decode())["version"] == 6
    loaded = load_scene(tmp_path / "e.npz")
    assert loaded.materials[0].parameter_images["emission"].combination.tree == glow.combination.tree
    assert np.array_equal(render(loaded, "msat").image, combined)
    glow.combination = None
    assert np.abs(render(scene, "msat").image - combined).max() > 0.05  # the second image does count
