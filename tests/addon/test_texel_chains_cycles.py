"""Per-texel chains added for issue 23 against Cycles 4.5 (pip bpy): RGB Curves, Combine Color
of one image's channels, and the Math node's per-value operations.

Each chain runs on a 16 x 16 float image in the edge-free orthographic view (every pixel is
one Closest texel, so a few Cycles samples give the converged value): parasat's derived table
of f(texel) equals Cycles' f to float32 rounding. Texel values go outside [0, 1] where the
node's behaviour there matters (curve extrapolation, Math's domains).
"""
import numpy as np
import pytest

from addon_helpers import make_image, render_cycles_exr
from test_fidelity_cycles import edge_free_view, parasat_render
from test_nodes_cycles import chain_material


def _hdr_texels(seed=4, lo=-0.3, hi=1.6):
    """16 x 16 float RGBA texels, RGB uniform in [lo, hi], alpha 1."""
    rng = np.random.default_rng(seed)
    px = np.ones((16, 16, 4), dtype=np.float32)
    px[..., :3] = lo + (hi - lo) * rng.random((16, 16, 3))
    return px


def _check_against_cycles(tmp_path, texels, build, tolerance=1e-5):
    """Render the chain *build* on *texels* with parasat and Cycles (4 spp); the max difference."""
    edge_free_view(texels, lambda px: chain_material(make_image("t", px, float_buffer=True, colorspace="Non-Color"),
                                                     build))
    ours, ex = parasat_render()
    assert not [w for w in ex.warnings if "does not evaluate" in w or "not simulate" in w], ex.warnings
    assert ex.scene.materials[0].image is not None and ex.scene.materials[0].image.color_ops
    cycles = render_cycles_exr(tmp_path / "c.exr", 4)
    inner = cycles[..., 3] > 0.999
    err = float(np.abs(ours[..., :3] - cycles[..., :3])[inner].max())
    assert err < tolerance, err
    return err, ex


def _curves(extend, fac):
    def build(nt, colour, tex):
        node = nt.nodes.new("ShaderNodeRGBCurve")
        mapping = node.mapping
        mapping.extend = extend
        c, r, g, b = mapping.curves[3], mapping.curves[0], mapping.curves[1], mapping.curves[2]
        c.points.new(0.3, 0.45)
        r.points[1].location = (1.0, 0.7)
        r.points.new(0.5, 0.6)
        g.points[0].location = (0.0, 0.2)
        g.points.new(0.25, 0.1).handle_type = "VECTOR"
        b.points.new(0.7, 0.9)
        mapping.update()
        node.inputs["Fac"].default_value = fac
        nt.links.new(colour, node.inputs["Color"])
        return node.outputs["Color"]

    return build


@pytest.mark.parametrize("extend,fac", [("EXTRAPOLATED", 1.0), ("HORIZONTAL", 1.0), ("EXTRAPOLATED", 0.6)])
def test_rgb_curves_match_cycles(addon_module, tmp_path, extend, fac):
    err, ex = _check_against_cycles(tmp_path, _hdr_texels(), _curves(extend, fac))
    assert [op.kind for op in ex.scene.materials[0].image.color_ops] == ["CURVES"]
    print(f"RGB Curves ({extend}, Fac {fac}): max |parasat - Cycles| = {err:.2e}")


def _combine(mode, legacy=False):
    """Separate Color of the image -> (B x 2 - 0.3 | constant 0.35 | R) -> Combine Color in *mode*."""
    def build(nt, colour, tex):
        sep = nt.nodes.new("ShaderNodeSeparateRGB" if legacy else "ShaderNodeSeparateColor")
        comb = nt.nodes.new("ShaderNodeCombineRGB" if legacy else "ShaderNodeCombineColor")
        if not legacy:
            comb.mode = mode
        nt.links.new(colour, sep.inputs[0])
        madd = nt.nodes.new("ShaderNodeMath")
        madd.operation = "MULTIPLY_ADD"
        madd.inputs[1].default_value, madd.inputs[2].default_value = 2.0, -0.3
        nt.links.new(sep.outputs[2], madd.inputs[0])
        nt.links.new(madd.outputs[0], comb.inputs[0])
        comb.inputs[1].default_value = 0.35
        nt.links.new(sep.outputs[0], comb.inputs[2])
        return comb.outputs[0]

    return build


@pytest.mark.parametrize("mode,legacy", [("RGB", False), ("HSV", False), ("HSL", False), ("RGB", True)],
                         ids=["rgb", "hsv", "hsl", "legacy-combine-rgb"])
def test_combine_of_one_images_channels_matches_cycles(addon_module, tmp_path, mode, legacy):
    import bpy

    if legacy and bpy.app.version >= (5, 0):
        pytest.skip("Blender 5.0 has no Separate RGB / Combine RGB nodes")
    err, ex = _check_against_cycles(tmp_path, _hdr_texels(lo=0.0, hi=1.0), _combine(mode, legacy))
    (op,) = ex.scene.materials[0].image.color_ops
    assert op.kind == "COMBINE" and [len(b) for b in op.branches] == [2, 0, 1]
    print(f"Combine ({mode}{', legacy' if legacy else ''}): max |parasat - Cycles| = {err:.2e}")


#: (operation, the texel's input, constants of the three inputs): texels in [-2, 3].
MATH_CASES = [("MULTIPLY_ADD", 0, (0, 1.5, 0.25)), ("LOGARITHM", 0, (0, 2.0, 0)), ("LOGARITHM", 1, (3.0, 0, 0)),
              ("SQRT", 0, ()), ("INVERSE_SQRT", 0, ()), ("ABSOLUTE", 0, ()), ("EXPONENT", 0, ()),
              ("LESS_THAN", 0, (0, 0.4, 0)), ("GREATER_THAN", 1, (0.4, 0, 0)), ("SIGN", 0, ()),
              ("COMPARE", 0, (0, 0.5, 0.6)), ("SMOOTH_MIN", 0, (0, 0.3, 0.8)), ("SMOOTH_MAX", 1, (0.3, 0, 0.8)),
              ("ROUND", 0, ()), ("FLOOR", 0, ()), ("CEIL", 0, ()), ("TRUNC", 0, ()), ("FRACT", 0, ()),
              ("MODULO", 0, (0, 0.7, 0)), ("MODULO", 1, (1.3, 0, 0)), ("FLOORED_MODULO", 0, (0, 0.7, 0)),
              ("WRAP", 0, (0, 1.2, -0.4)), ("SNAP", 0, (0, 0.3, 0)), ("PINGPONG", 0, (0, 0.8, 0)),
              ("SINE", 0, ()), ("COSINE", 0, ()), ("TANGENT", 0, ()), ("ARCSINE", 0, ()), ("ARCCOSINE", 0, ()),
              ("ARCTANGENT", 0, ()), ("ARCTAN2", 0, (0, -0.5, 0)), ("SINH", 0, ()), ("COSH", 0, ()),
              ("TANH", 0, ()), ("RADIANS", 0, ()), ("DEGREES", 0, ()), ("POWER", 1, (1.7, 0, 0)),
              ("SUBTRACT", 1, (0.5, 0, 0)), ("DIVIDE", 1, (1.0, 0, 0))]


def _math(operation, slot, constants, clamp):
    """Separate Color R -> Math (*operation*, the texel on input *slot*) -> Emission colour (grey)."""
    def build(nt, colour, tex):
        sep = nt.nodes.new("ShaderNodeSeparateColor")
        nt.links.new(colour, sep.inputs[0])
        node = nt.nodes.new("ShaderNodeMath")
        node.operation = operation
        node.use_clamp = clamp
        for k, value in enumerate(constants):
            node.inputs[k].default_value = value
        nt.links.new(sep.outputs[0], node.inputs[slot])
        return node.outputs[0]

    return build


@pytest.mark.parametrize("operation,slot,constants", MATH_CASES,
                         ids=[f"{c[0].lower()}-{c[1]}" for c in MATH_CASES])
def test_math_operation_matches_cycles(addon_module, tmp_path, operation, slot, constants):
    texels = _hdr_texels(seed=6, lo=-2.0, hi=3.0)
    texels[0, :6, 0] = (0.0, 0.5, 1.0, -1.0, 2.0, 0.25)  # the operations' special points
    scale = 1.0 if operation not in ("EXPONENT", "SINH", "COSH", "DEGREES", "TANGENT") else 100.0
    err, ex = _check_against_cycles(tmp_path, texels, _math(operation, slot, constants, clamp=False),
                                    tolerance=1e-5 * scale)
    kinds = [op.kind for op in ex.scene.materials[0].image.color_ops]
    assert kinds == ["CHANNEL", "MATH"], kinds
    print(f"Math {operation} (input {slot}): max |parasat - Cycles| = {err:.2e}")


def test_math_use_clamp_matches_cycles(addon_module, tmp_path):
    texels = _hdr_texels(seed=6, lo=-2.0, hi=3.0)
    err, _ = _check_against_cycles(tmp_path, texels, _math("MULTIPLY_ADD", 0, (0, 0.8, 0.2), clamp=True))
    print(f"Math MULTIPLY_ADD clamped: max |parasat - Cycles| = {err:.2e}")


def _photo_through(build, interpolation):
    """The perspective 64 x 48 scene of test_nodes_cycles: a plane with an 8-bit photo through *build*."""
    import math

    import bpy
    from addon_helpers import make_camera, make_plane, random_texture, setup_cycles_box_filter

    bpy.ops.wm.read_homefile(use_factory_startup=True, use_empty=True)
    scene = bpy.context.scene
    scene.render.resolution_x, scene.render.resolution_y = 64, 48
    scene.render.resolution_percentage = 100
    plane = make_plane(size=2.0, uv_scale=1.0)
    img = make_image("photo", random_texture(64, 64, seed=5, levels=255))
    plane.data.materials.append(chain_material(img, build, interpolation=interpolation))
    make_camera(location=(0.3, -2.6, 1.4), rotation=(math.radians(62.0), 0.0, math.radians(6.0)), lens=30.0)
    bpy.context.view_layer.objects.active = plane
    setup_cycles_box_filter(scene)


# Linear: decode(bilinear) then the chain, integrated over footprints of up to 4 texels by Gauss points
# (texel.FEW_TEXELS; the table of cell means alone gave 0.0132 for the curves, above Cycles' 0.0105; Gauss
# points up to 2 texels with edge fragments box-filtering decoded texels 0.0082; now 0.0018)
@pytest.mark.parametrize("chain,interpolation", [("curves", "Closest"), ("curves", "Linear"), ("combine", "Closest"),
                                                 ("math", "Closest")])
def test_chain_whole_image_at_or_below_cycles_16_spp(addon_module, tmp_path, chain, interpolation):
    from test_nodes_cycles import whole_image_errors

    build = {"curves": _curves("EXTRAPOLATED", 0.9), "combine": _combine("RGB"),
             "math": _math("PINGPONG", 0, (0, 0.35, 0), clamp=False)}[chain]
    _photo_through(build, interpolation)
    ours, ex = parasat_render()
    assert not [w for w in ex.warnings if "does not evaluate" in w or "not simulate" in w], ex.warnings
    assert ex.scene.materials[0].image.color_ops
    ours_err, cycles_err, _ = whole_image_errors(tmp_path, ours)
    print(f"{chain} ({interpolation}): whole-image RMSE against Cycles 1024 spp: parasat {ours_err:.4f}, "
          f"Cycles 16 spp {cycles_err:.4f}")
    assert ours_err <= cycles_err


def _float_node(kind):
    """Separate Color (RGB, or HSV / HSL for "separate-*") -> a float node of *kind* -> Emission (grey)."""
    def build(nt, colour, tex):
        sep = nt.nodes.new("ShaderNodeSeparateColor")
        if kind.startswith("separate-"):
            sep.mode = kind.split("-")[1].upper()
        nt.links.new(colour, sep.inputs[0])
        if kind.startswith("separate-"):
            return sep.outputs[int(kind[-1])]
        if kind.startswith("map-"):
            node = nt.nodes.new("ShaderNodeMapRange")
            node.interpolation_type = kind.split("-")[1].upper()
            ends = (0.0, 0.0, 0.2, 0.8) if kind.endswith("degenerate") else (1.2, -0.3, 0.1, 0.9)
            for name, value in zip(("From Min", "From Max", "To Min", "To Max"), ends):
                node.inputs[name].default_value = value
            node.clamp = kind.endswith("clamped")
            if "Steps" in node.inputs:
                node.inputs["Steps"].default_value = 3.0
            value, result = node.inputs["Value"], node.outputs["Result"]
        elif kind == "clamp-range":
            node = nt.nodes.new("ShaderNodeClamp")
            node.clamp_type = "RANGE"
            node.inputs["Min"].default_value, node.inputs["Max"].default_value = 0.9, 0.2
            value, result = node.inputs["Value"], node.outputs["Result"]
        else:  # float curve, extrapolated beyond its ends
            node = nt.nodes.new("ShaderNodeFloatCurve")
            curve = node.mapping.curves[0]
            curve.points[0].location = (0.1, 0.3)
            curve.points.new(0.6, 0.9)
            node.mapping.extend = "EXTRAPOLATED"
            node.mapping.update()
            node.inputs["Factor"].default_value = 0.85
            value, result = node.inputs["Value"], node.outputs["Value"]
        nt.links.new(sep.outputs[0], value)
        return result

    return build


FLOAT_NODES = ["map-linear", "map-linear-clamped", "map-stepped", "map-smoothstep", "map-smootherstep",
               "map-linear-degenerate", "clamp-range", "float-curve", "separate-hsv-0", "separate-hsv-1",
               "separate-hsl-0", "separate-hsl-2"]


@pytest.mark.parametrize("kind", FLOAT_NODES)
def test_float_node_matches_cycles(addon_module, tmp_path, kind):
    hdr = kind in ("float-curve", "map-linear", "map-stepped", "clamp-range")
    texels = _hdr_texels(seed=9, lo=-0.5 if hdr else 0.0, hi=1.5 if hdr else 1.0)
    err, ex = _check_against_cycles(tmp_path, texels, _float_node(kind))
    kinds = [op.kind for op in ex.scene.materials[0].image.color_ops]
    assert kinds[0] == "CHANNEL" and len(kinds) == (1 if kind.startswith("separate") else 2), kinds
    print(f"{kind}: max |parasat - Cycles| = {err:.2e}")


def _mix_of(kind):
    """Mix nodes whose factor or both colours come from the image (with constants elsewhere)."""
    def build(nt, colour, tex):
        from test_nodes_cycles import mix_node

        blend = {"mask": "MIX", "self": "SCREEN", "factor-and-colour": "MULTIPLY", "legacy-mask": "MIX"}[kind]
        if kind == "legacy-mask":
            mix = nt.nodes.new("ShaderNodeMixRGB")
            mix.blend_type = blend
            a, b, fac, result = mix.inputs["Color1"], mix.inputs["Color2"], mix.inputs["Fac"], mix.outputs[0]
        else:
            mix, a, result = mix_node(nt, blend, (0.1, 0.3, 0.9, 1.0), factor=0.4)
            sockets = {s.identifier: s for s in mix.inputs}
            b, fac = sockets["B_Color"], sockets["Factor_Float"]
            mix.clamp_factor = kind != "factor-and-colour"
        a.default_value, b.default_value = (0.9, 0.2, 0.1, 1.0), (0.1, 0.3, 0.9, 1.0)
        if kind in ("mask", "legacy-mask", "factor-and-colour"):
            sep = nt.nodes.new("ShaderNodeSeparateColor")
            nt.links.new(colour, sep.inputs[0])
            remap = nt.nodes.new("ShaderNodeMath")  # a factor outside [0, 1] too
            remap.operation = "MULTIPLY_ADD"
            remap.inputs[1].default_value, remap.inputs[2].default_value = 1.6, -0.3
            nt.links.new(sep.outputs[1], remap.inputs[0])
            nt.links.new(remap.outputs[0], fac)
        if kind in ("self", "factor-and-colour"):
            nt.links.new(colour, a)
        if kind == "self":
            inv = nt.nodes.new("ShaderNodeInvert")
            nt.links.new(colour, inv.inputs["Color"])
            nt.links.new(inv.outputs[0], b)
        return result

    return build


@pytest.mark.parametrize("kind", ["mask", "legacy-mask", "self", "factor-and-colour"])
def test_mix_of_one_images_factor_or_colours_matches_cycles(addon_module, tmp_path, kind):
    import bpy

    if kind == "legacy-mask" and bpy.app.version >= (5, 0):
        pytest.skip("Blender 5.0 has no MixRGB node")
    err, ex = _check_against_cycles(tmp_path, _hdr_texels(seed=13, lo=0.0, hi=1.0), _mix_of(kind))
    (op,) = ex.scene.materials[0].image.color_ops
    assert op.kind == "MIX_OF", op
    print(f"Mix of the image ({kind}): max |parasat - Cycles| = {err:.2e}")
