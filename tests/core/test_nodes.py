"""Texture-space node chains in the core: Mapping as an affine UV map, per-texel colour ops."""
import numpy as np
import pytest

from parasat.nodes import (ColorOp, apply_color_ops, compose_uv_transforms, describe_image_nodes, hsv_to_rgb,
                           is_linear_chain, mapping_uv_transform, rgb_to_hsv, transform_uvs)
from parasat.render import render
from parasat.scene import load_scene, save_scene
from parasat.scenes import builtin


def test_point_mapping_scales_rotates_then_moves_and_texture_is_its_inverse():
    point = mapping_uv_transform("POINT", (0.1, 0.2, 0.0), (0.0, 0.0, np.pi / 2), (2.0, 3.0, 1.0))
    # (1, 0) -> scaled (2, 0) -> rotated 90 deg (0, 2) -> moved (0.1, 2.2)
    assert transform_uvs(np.array([1.0, 0.0]), point) == pytest.approx([0.1, 2.2])
    texture = mapping_uv_transform("TEXTURE", (0.1, 0.2, 0.0), (0.0, 0.0, np.pi / 2), (2.0, 3.0, 1.0))
    both = compose_uv_transforms(texture, point)
    assert both == pytest.approx(np.array([[1, 0, 0], [0, 1, 0]]), abs=1e-12)
    vector = mapping_uv_transform("VECTOR", (5.0, 5.0, 0.0), (0.0, 0.0, 0.0), (2.0, 2.0, 1.0))
    assert vector[:, 2] == pytest.approx([0.0, 0.0])  # VECTOR ignores location


def test_mapping_rejects_what_it_cannot_map():
    with pytest.raises(ValueError, match="vector type"):
        mapping_uv_transform("NORMAL")
    with pytest.raises(ValueError, match="zero scale"):
        mapping_uv_transform("TEXTURE", scale=(0.0, 1.0, 1.0))
    with pytest.raises(ValueError, match="finite"):
        mapping_uv_transform("POINT", location=(np.nan, 0, 0))


def test_blend_formulas_on_known_values():
    c = np.array([[0.25, 0.5, 1.0]])
    mul = ColorOp("MIX", factor=0.5, blend="MULTIPLY", color=(0.5, 0.5, 0.5))
    assert apply_color_ops((mul,), c) == pytest.approx(np.array([[0.1875, 0.375, 0.75]]))
    screen = ColorOp("MIX", factor=1.0, blend="SCREEN", color=(0.5, 0.5, 0.5))
    assert apply_color_ops((screen,), c) == pytest.approx(np.array([[0.625, 0.75, 1.0]]))
    sub = ColorOp("MIX", factor=1.0, blend="SUBTRACT", color=(0.5, 0.5, 0.5), clamp=True)
    assert apply_color_ops((sub,), c) == pytest.approx(np.array([[0.0, 0.0, 0.5]]))
    inverted = ColorOp("MIX", factor=1.0, blend="SUBTRACT", color=(1.0, 1.0, 1.0), image_first=False)
    assert apply_color_ops((inverted,), c) == pytest.approx(np.array([[0.75, 0.5, 0.0]]))
    gamma = ColorOp("GAMMA", values=(2.0,))
    assert apply_color_ops((gamma,), np.array([[-0.5, 0.5, 2.0]])) == pytest.approx(np.array([[-0.5, 0.25, 4.0]]))
    bc = ColorOp("BRIGHT_CONTRAST", values=(0.1, 0.5))
    assert apply_color_ops((bc,), c) == pytest.approx(np.maximum(1.5 * c + (0.1 - 0.25), 0.0))
    assert apply_color_ops((ColorOp("INVERT", factor=1.0),), c) == pytest.approx(1.0 - c)


def test_hsv_round_trip_and_hue_shift():
    rgb = np.random.default_rng(0).random((200, 3))
    assert hsv_to_rgb(rgb_to_hsv(rgb)) == pytest.approx(rgb, abs=1e-12)
    red = np.array([[1.0, 0.0, 0.0]])
    # hue 0.5 is "no change" in Blender's node; +1/3 turns red to green
    assert apply_color_ops((ColorOp("HUE_SAT", values=(0.5, 1.0, 1.0)),), red) == pytest.approx(red)
    assert apply_color_ops((ColorOp("HUE_SAT", values=(0.5 + 1 / 3, 1.0, 1.0)),), red) == pytest.approx(np.array([[0, 1, 0]]))


def test_color_op_validation_and_serialisation():
    op = ColorOp("MIX", factor=0.6, blend="OVERLAY", color=(1, 0.5, 0), image_first=False, clamp=True)
    assert ColorOp.from_dict(op.to_dict()) == op
    with pytest.raises(ValueError, match="blend mode"):
        ColorOp("MIX", blend="PLASMA")
    with pytest.raises(ValueError, match="takes 1 value"):
        ColorOp("GAMMA")
    with pytest.raises(ValueError, match="true or false"):
        ColorOp.from_dict({"kind": "MIX", "clamp": "no"})
    with pytest.raises(ValueError, match="unknown field"):
        ColorOp.from_dict({"kind": "INVERT", "strength": 2})
    assert is_linear_chain((ColorOp("MIX", blend="MULTIPLY", color=(1, 1, 1)), ColorOp("INVERT")))
    assert not is_linear_chain((ColorOp("GAMMA", values=(2.2,)),))


def _wood(transform=None, ops=()):
    scene = builtin("wood-cylinder", (48, 36))
    scene.materials[0].image.uv_transform = transform
    scene.materials[0].image.color_ops = tuple(ops)
    return scene


def test_a_mapping_renders_exactly_as_the_mapped_uvs():
    transform = mapping_uv_transform("POINT", (0.1, 0.2, 0.0), (0.0, 0.0, 0.3), (2.0, 1.5, 1.0))
    mapped = render(_wood(transform), "msat")
    baked = _wood()
    baked.meshes[0].uvs = transform_uvs(baked.meshes[0].uvs, transform)
    assert np.abs(mapped.image - render(baked, "msat").image).max() <= 1e-6
    assert np.abs(mapped.image - render(_wood(), "msat").image).max() > 0.05  # it does move the texture


def test_a_per_texel_chain_on_closest_texels_is_the_chain_of_the_average():
    # checker-plane: Closest, Non-Color, Emission, so the pixel is the texel average; an affine op
    # commutes with the average exactly
    op = ColorOp("MIX", factor=0.6, blend="MULTIPLY", color=(1.0, 0.3, 0.2))
    plain = render(builtin("checker-plane", (48, 36)), "msat").image
    scene = builtin("checker-plane", (48, 36))
    scene.materials[0].image.color_ops = (op,)
    tinted = render(scene, "msat").image
    ground = slice(0, 14)  # rows below the horizon: every pixel on the plane
    expect = apply_color_ops((op,), plain[ground, :, :3].reshape(-1, 3)).reshape(14, 48, 3)
    assert np.abs(tinted[ground, :, :3] - expect).max() <= 1e-6


def test_magnified_linear_pixels_apply_the_chain_after_the_bilinear_lookup():
    from parasat import texel

    scene = _wood(ops=(ColorOp("GAMMA", values=(3.0,)),))
    material = scene.materials[0]
    material.image.srgb_encoded = None  # plain linear interpolation
    uv = np.array([[0.3, 0.6]])
    jac = np.full((1, 2, 2), 1e-5)
    got = texel.surface_rgba(material, uv, jac, magnification="bilinear")[0, :3]
    material.image.color_ops = ()
    lerp = texel.surface_rgba(material, uv, jac, magnification="bilinear")[0, :3]
    assert got == pytest.approx(lerp ** 3.0, rel=1e-9)


def test_scene_files_carry_the_nodes_and_say_so_in_their_version(tmp_path):
    transform = mapping_uv_transform("TEXTURE", (0.5, 0.0, 0.0), (0.0, 0.0, 1.0), (3.0, 2.0, 1.0))
    ops = (ColorOp("MIX", factor=0.6, blend="MULTIPLY", color=(1.0, 0.3, 0.2)), ColorOp("GAMMA", values=(1.2,)))
    save_scene(_wood(transform, ops), tmp_path / "s.npz")
    loaded = load_scene(tmp_path / "s.npz")
    image = loaded.materials[0].image
    assert image.uv_transform == pytest.approx(transform) and image.color_ops == ops
    header = __import__("json").loads(bytes(np.load(tmp_path / "s.npz")["header"]).decode())
    assert header["version"] == 3
    save_scene(_wood(), tmp_path / "plain.npz")
    assert __import__("json").loads(bytes(np.load(tmp_path / "plain.npz")["header"]).decode())["version"] == 1


def test_the_plan_names_the_nodes_and_what_is_exact():
    transform = mapping_uv_transform("POINT", scale=(2.0, 2.0, 1.0))
    text = describe_image_nodes(_wood(transform, (ColorOp("GAMMA", values=(2.2,)),)).materials[0].image)
    assert "UV mapped" in text and "Gamma" in text and "convexity" in text
    from parasat.plan import make_plan

    assert "nodes: UV mapped" in str(make_plan(_wood(transform), "msat"))


def _painted_plane(ortho=True):
    from parasat.scene import Camera, Material, Mesh, Scene

    positions = np.array([[-1.0, -1.0, 0.0], [1.0, -1.0, 0.0], [1.0, 1.0, 0.0], [-1.0, 1.0, 0.0]])
    triangles = np.array([[0, 1, 2], [0, 2, 3]])
    vertex_colours = np.array([[1.0, 0.0, 0.0, 1.0], [0.0, 1.0, 0.0, 1.0], [0.0, 0.0, 1.0, 1.0], [1.0, 1.0, 0.0, 1.0]])
    mesh = Mesh("painted", positions, triangles, np.zeros((2, 3, 2)), colors=vertex_colours[triangles])
    cam = Camera(matrix_world=np.array([[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 3.0], [0, 0, 0, 1.0]]),
                 type="ORTHO" if ortho else "PERSP", ortho_scale=1.5, resolution_x=12, resolution_y=12)
    return Scene(camera=cam, meshes=[mesh], materials=[Material("m", shading="EMISSION", color_attribute=True)])


def test_corner_colours_render_as_their_linear_interpolation():
    image = render(_painted_plane(), "msat").image
    # orthographic, a pixel inside the quad: the colour at its centre is the pixel's average
    j, i = 6, 8  # pixel centre (8.5, 6.5) -> world x = (8.5 / 12 - 0.5) * 1.5, y = (6.5 / 12 - 0.5) * 1.5
    x, y = (8.5 / 12 - 0.5) * 1.5, (6.5 / 12 - 0.5) * 1.5
    s, t = (x + 1) / 2, (y + 1) / 2
    # triangle (0, 1, 2) when s >= t: barycentrics (1 - s, s - t, t)
    expect = (1 - s) * np.array([1, 0, 0]) + (s - t) * np.array([0, 1, 0]) + t * np.array([0, 0, 1])
    assert image[j, i, :3] == pytest.approx(expect, abs=1e-6)


def test_scene_files_carry_corner_colours(tmp_path):
    scene = _painted_plane(ortho=False)
    save_scene(scene, tmp_path / "p.npz")
    loaded = load_scene(tmp_path / "p.npz")
    assert loaded.materials[0].color_attribute is True
    assert loaded.meshes[0].colors == pytest.approx(scene.meshes[0].colors)
    assert np.array_equal(render(loaded, "msat").image, render(scene, "msat").image)


def test_corner_colours_of_the_wrong_shape_are_refused():
    from parasat.scene import Mesh

    with pytest.raises(ValueError, match=r"colors must be finite, shape \(1, 3, 4\)"):
        Mesh("m", np.eye(3), np.array([[0, 1, 2]]), np.zeros((1, 3, 2)), colors=np.ones((1, 3, 3)))


def test_color_ramp_reads_cycles_table_at_the_luminance():
    from parasat.nodes import LUMINANCE, RAMP_TABLE_SIZE

    positions = np.arange(RAMP_TABLE_SIZE) / (RAMP_TABLE_SIZE - 1)
    table = np.stack([positions, positions ** 2, 1.0 - positions], axis=1)  # any per-entry colours
    linear = ColorOp("RAMP", values=(1.0, *table.ravel()))
    constant = ColorOp("RAMP", values=(0.0, *table.ravel()))
    grey = np.array([[0.3, 0.3, 0.3], [2.0, 2.0, 2.0], [-1.0, -1.0, -1.0]])
    fac = np.clip(grey @ np.asarray(LUMINANCE), 0.0, 1.0)
    f = fac * (RAMP_TABLE_SIZE - 1)
    k = np.floor(f).astype(int)
    expect = table[k] + (f - k)[:, None] * (table[np.minimum(k + 1, RAMP_TABLE_SIZE - 1)] - table[k])
    assert apply_color_ops((linear,), grey) == pytest.approx(expect, abs=1e-12)
    assert apply_color_ops((constant,), grey) == pytest.approx(table[k], abs=1e-12)
    assert apply_color_ops((ColorOp("RGB_TO_BW"),), np.array([[1.0, 0.0, 0.0]])) == pytest.approx(
        np.full((1, 3), LUMINANCE[0]))
    own = ColorOp("RGB_TO_BW", luminance=(0.3, 0.6, 0.1))
    assert apply_color_ops((own,), np.array([[0.5, 1.0, 0.0]])) == pytest.approx(np.full((1, 3), 0.75))
    assert ColorOp.from_dict(own.to_dict()) == own
    with pytest.raises(ValueError, match="takes 772 value"):
        ColorOp("RAMP", values=(1.0, 0.5))


@pytest.mark.parametrize("operation,other,first,expect", [
    ("ADD", 0.25, 1.0, [0.75, -0.25]), ("SUBTRACT", 0.25, 0.0, [-0.25, 0.75]), ("MULTIPLY", 2.0, 1.0, [1.0, -1.0]),
    ("DIVIDE", 0.0, 1.0, [0.0, 0.0]), ("DIVIDE", 2.0, 0.0, [4.0, -4.0]), ("POWER", 0.5, 1.0, [0.5 ** 0.5, 0.0]),
    ("POWER", 2.0, 1.0, [0.25, 0.25]), ("MINIMUM", 0.1, 1.0, [0.1, -0.5]), ("MAXIMUM", 0.1, 1.0, [0.5, 0.1])])
def test_math_on_a_float_as_cycles(operation, other, first, expect):
    from parasat.nodes import MATH_OPERATIONS

    op = ColorOp("MATH", values=(float(MATH_OPERATIONS.index(operation)), other, first, 0.0))
    v = np.array([[0.5, 0.5, 0.5], [-0.5, -0.5, -0.5]])
    assert apply_color_ops((op,), v)[:, 0] == pytest.approx(np.array(expect))
    clamped = ColorOp("MATH", values=(float(MATH_OPERATIONS.index(operation)), other, first, 1.0))
    assert apply_color_ops((clamped,), v)[:, 0] == pytest.approx(np.clip(expect, 0.0, 1.0))


def test_map_range_and_clamp_on_a_float():
    v = np.repeat(np.array([[-0.5], [0.25], [2.0]]), 3, axis=1)
    remap = ColorOp("MAP_RANGE", values=(0.0, 1.0, 1.0, 0.5, 0.0))  # reversed target range
    assert apply_color_ops((remap,), v)[:, 0] == pytest.approx(np.array([1.25, 0.875, 0.0]))
    clamped = ColorOp("MAP_RANGE", values=(0.0, 1.0, 1.0, 0.5, 1.0))
    assert apply_color_ops((clamped,), v)[:, 0] == pytest.approx(np.array([1.0, 0.875, 0.5]))
    degenerate = ColorOp("MAP_RANGE", values=(0.3, 0.3, 0.2, 0.8, 0.0))  # from min = from max: 0, as Cycles
    assert apply_color_ops((degenerate,), v)[:, 0] == pytest.approx(np.zeros(3))
    assert apply_color_ops((ColorOp("CLAMP", values=(0.0, 1.0)),), v)[:, 0] == pytest.approx(np.array([0, 0.25, 1]))
    with pytest.raises(ValueError, match="operation must index"):
        ColorOp("MATH", values=(99.0, 0.0, 1.0, 0.0))


def _curves_op(extrapolate, fac=1.0, n=5):
    """A CURVES op over x in [-1, 1] whose table is R = x^2, G = x, B = 1 - x at n entries."""
    x = np.linspace(-1.0, 1.0, n)
    table = np.stack([x ** 2, x, 1.0 - x], axis=1).ravel()
    return ColorOp("CURVES", factor=fac, values=(-1.0, 1.0, 1.0 if extrapolate else 0.0, *table))


def test_rgb_curves_read_each_channel_in_its_column_and_extrapolate_as_cycles():
    rgb = np.array([[0.25, -0.5, 0.0], [2.0, -3.0, 1.0]])
    got = apply_color_ops((_curves_op(True),), rgb)
    # inside: linear between the entries at x = -1, -0.5, 0, 0.5, 1 (R 0.25 -> between 0 and 0.25)
    assert got[0] == pytest.approx([0.125, -0.5, 1.0])
    # beyond max x: the last entries' slope (R: 1 + (1 - 0.25) * (2 - 1) / 0.5 = 2.5); below min x likewise
    assert got[1] == pytest.approx([2.5, -3.0, 0.0])
    held = apply_color_ops((_curves_op(False),), rgb)
    assert held[1] == pytest.approx([1.0, -1.0, 0.0])  # the ends held
    half = apply_color_ops((_curves_op(True, fac=0.5),), rgb)
    assert half == pytest.approx(0.5 * rgb + 0.5 * got)
    with pytest.raises(ValueError, match="CURVES takes"):
        ColorOp("CURVES", values=(0.0, 1.0, 0.0, 1.0, 1.0, 1.0))


def test_combine_builds_a_colour_from_branches_and_constants_in_rgb_hsv_and_hsl():
    from parasat.nodes import hsl_to_rgb

    red = (ColorOp("CHANNEL", values=(0.0,)),)
    doubled_blue = (ColorOp("CHANNEL", values=(2.0,)), ColorOp("MATH", values=(2.0, 0.0, 2.0, 0.0, 0.0, 0.0)))
    rgb = np.array([[0.2, 0.5, 0.3], [0.9, 0.1, 0.4]])
    for mode, convert in ((0.0, lambda c: c), (1.0, hsv_to_rgb), (2.0, hsl_to_rgb)):
        op = ColorOp("COMBINE", values=(mode, 0.0, 0.35, 0.0), branches=(doubled_blue, (), red))
        want = convert(np.stack([2.0 * rgb[:, 2], np.full(2, 0.35), rgb[:, 0]], axis=1))
        assert apply_color_ops((op,), rgb) == pytest.approx(want)
    want = np.array([[1, 0, 0], [0.3, 0.3, 0.3]])
    assert hsl_to_rgb(np.array([[0.0, 1.0, 0.5], [0.5, 0.0, 0.3]])) == pytest.approx(want)
    op = ColorOp("COMBINE", values=(0.0, 0.0, 0.35, 0.0), branches=(doubled_blue, (), red))
    assert ColorOp.from_dict(op.to_dict()) == op
    assert is_linear_chain((ColorOp("COMBINE", values=(0.0, 0, 0, 0), branches=(red, (), red)),))
    assert not is_linear_chain((op,))  # MATH in a branch
    with pytest.raises(ValueError, match="have branches"):
        ColorOp("INVERT", branches=((), (), ()))
    with pytest.raises(ValueError, match="mode must index"):
        ColorOp("COMBINE", values=(7.0, 0, 0, 0))


@pytest.mark.parametrize("operation,inputs,expect", [
    ("MULTIPLY_ADD", (0.5, 3.0, 1.0), 2.5), ("LOGARITHM", (8.0, 2.0, 0), 3.0), ("LOGARITHM", (-1.0, 2.0, 0), 0.0),
    ("SQRT", (-4.0, 0, 0), 0.0), ("INVERSE_SQRT", (4.0, 0, 0), 0.5), ("INVERSE_SQRT", (0.0, 0, 0), 0.0),
    ("COMPARE", (0.5, 0.6, 0.15), 1.0), ("COMPARE", (0.5, 0.7, 0.15), 0.0), ("SMOOTH_MIN", (0.2, 0.3, 0.0), 0.2),
    ("SMOOTH_MIN", (0.2, 0.2, 0.6), 0.1), ("SMOOTH_MAX", (0.2, 0.2, 0.6), 0.3), ("SIGN", (0.0, 0, 0), 0.0),
    ("MODULO", (-1.25, 1.0, 0), -0.25), ("FLOORED_MODULO", (-1.25, 1.0, 0), 0.75), ("MODULO", (1.0, 0.0, 0), 0.0),
    ("WRAP", (1.5, 1.0, 0.0), 0.5), ("WRAP", (0.3, 0.5, 0.5), 0.5), ("SNAP", (0.74, 0.25, 0), 0.5),
    ("PINGPONG", (1.25, 1.0, 0), 0.75), ("PINGPONG", (1.25, 0.0, 0), 0.0), ("ROUND", (-0.5, 0, 0), 0.0),
    ("TRUNC", (-1.5, 0, 0), -1.0), ("FRACT", (-1.25, 0, 0), 0.75), ("ARCSINE", (2.0, 0, 0), np.pi / 2),
    ("ARCTAN2", (0.0, 0.0, 0), 0.0), ("POWER", (0.0, 0.0, 0), 1.0), ("POWER", (-8.0, 1 / 3, 0), 0.0),
    ("LESS_THAN", (0.1, 0.2, 0), 1.0), ("GREATER_THAN", (0.1, 0.2, 0), 0.0)])
def test_more_math_operations_as_cycles_defines_them(operation, inputs, expect):
    from parasat.nodes import MATH_OPERATIONS

    for slot in range(3):  # the float on any input, the others constants
        values = (float(MATH_OPERATIONS.index(operation)), *inputs, float(slot), 0.0)
        v = np.full((1, 3), inputs[slot])
        assert apply_color_ops((ColorOp("MATH", values=values),), v)[0, 0] == pytest.approx(expect)


def test_the_old_four_value_math_form_is_read_as_the_six_value_one():
    old = ColorOp("MATH", values=(1.0, 0.25, 0.0, 1.0))  # SUBTRACT, 0.25 first, clamped
    assert old.values == (1.0, 0.25, 0.25, 0.0, 1.0, 1.0)
    assert apply_color_ops((old,), np.full((1, 3), 0.1))[0, 0] == pytest.approx(0.15)
    with pytest.raises(ValueError, match="float's input"):
        ColorOp("MATH", values=(1.0, 0.0, 0.0, 0.0, 3.0, 0.0))


def test_scene_files_carry_curves_and_combine_ops(tmp_path):
    red = (ColorOp("CHANNEL", values=(0.0,)),)
    ops = (_curves_op(True, fac=0.7), ColorOp("COMBINE", values=(1.0, 0.1, 0.2, 0.3), branches=((), red, ())))
    save_scene(_wood(None, ops), tmp_path / "s.npz")
    assert load_scene(tmp_path / "s.npz").materials[0].image.color_ops == ops


def test_map_range_interpolations_clamp_range_float_curve_and_hsv_channels():
    from parasat.nodes import rgb_to_hsl

    v = np.repeat(np.array([[-0.5], [0.25], [0.5], [2.0]]), 3, axis=1)
    stepped = ColorOp("MAP_RANGE", values=(0.0, 1.0, 0.0, 1.0, 0.0, 1.0, 4.0))  # floor(f * 5) / 4
    assert apply_color_ops((stepped,), v)[:, 0] == pytest.approx(np.array([-0.75, 0.25, 0.5, 2.5]))
    smooth = ColorOp("MAP_RANGE", values=(1.0, 0.0, 0.0, 1.0, 0.0, 2.0, 0.0))  # reversed: 1 - smoothstep(0, 1, v)
    assert apply_color_ops((smooth,), v)[:, 0] == pytest.approx(np.array([1.0, 1 - 0.15625, 0.5, 0.0]))
    swapped = ColorOp("CLAMP", values=(0.9, 0.2, 1.0))  # RANGE: min > max swaps them
    assert apply_color_ops((swapped,), v)[:, 0] == pytest.approx(np.array([0.2, 0.25, 0.5, 0.9]))
    assert apply_color_ops((ColorOp("CLAMP", values=(0.9, 0.2, 0.0)),), v)[:, 0] == pytest.approx(np.full(4, 0.2))
    curve = ColorOp("FLOAT_CURVE", factor=1.0, values=(0.0, 1.0, 1.0, 0.0, 0.5, 2.0))  # two segments, extrapolated
    assert apply_color_ops((curve,), v)[:, 0] == pytest.approx(np.array([-0.5, 0.25, 0.5, 5.0]))
    rgb = np.array([[0.8, 0.4, 0.2]])
    hue = ColorOp("CHANNEL", values=(0.0, 1.0))
    assert apply_color_ops((hue,), rgb)[0, 0] == pytest.approx(rgb_to_hsv(rgb)[0, 0])
    assert rgb_to_hsl(rgb)[0] == pytest.approx([1 / 18, 0.6, 0.5])
    with pytest.raises(ValueError, match="interpolation must index"):
        ColorOp("MAP_RANGE", values=(0, 1, 0, 1, 0, 9.0, 0))


def test_mix_of_blends_branches_and_constants_and_travels_in_scene_files(tmp_path):
    green = (ColorOp("CHANNEL", values=(1.0,)),)
    rgb = np.array([[0.2, 0.5, 0.3], [0.9, 1.4, 0.4]])
    mask = ColorOp("MIX_OF", factor=0.0, blend="MIX", values=(1.0, 1, 0, 0, 0, 0, 1), branches=(green, (), ()))
    t = np.clip(rgb[:, 1:2], 0.0, 1.0)  # the factor clamped
    assert apply_color_ops((mask,), rgb) == pytest.approx((1 - t) * np.array([1, 0, 0]) + t * np.array([0, 0, 1]))
    both = ColorOp("MIX_OF", factor=0.25, blend="ADD", values=(0.0, 0, 0, 0, 0, 0, 0),
                   branches=((), (ColorOp("IMAGE"),), (ColorOp("INVERT"),)))
    assert apply_color_ops((both,), rgb) == pytest.approx(rgb + 0.25 * (1.0 - rgb))
    assert is_linear_chain((both,)) and not is_linear_chain((mask,))
    save_scene(_wood(None, (mask, both)), tmp_path / "m.npz")
    assert load_scene(tmp_path / "m.npz").materials[0].image.color_ops == (mask, both)
