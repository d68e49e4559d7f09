"""Blender fidelity (issue 12) against Cycles 4.5 (pip bpy, in-process), on tiny scenes.

Each case builds a scene as a Blender user would, renders it with Cycles (box pixel
filter of width 1, transparent film, no bounces: ``setup_cycles_box_filter``) and with
parasat through the add-on's extraction, and compares the pixels away from geometry
edges. The criterion of the issue: parasat's error against Cycles' reference is within
the error of a 16-sample Cycles render against the same reference. Most scenes are
framed "edge-free": an orthographic camera inside the plane, texel borders on pixel
borders, so a Closest lookup is constant over every pixel and a few samples are
already the converged value; the smooth (Linear, lit, curved) cases use a reference
of more samples. The figures are printed (``pytest -s``); docs/materials.md quotes them.
"""
import math
import os

import numpy as np
import pytest

import bpy
from addon_helpers import emission_material, make_camera, make_image, make_plane, node_material, \
    render_cycles_exr

#: Pixels of the edge-free orthographic view: 14 x 14 over UV [1/16, 15/16].
EDGE_FREE = 14


def parasat_render(method="msat"):
    from addon import extract
    from parasat.render import render

    ex = extract.build_scene(bpy.context, bpy.context.scene.parasat)
    return render(ex.scene, method).image.astype(np.float64), ex


def edge_free_view(texture, material_builder, size=(EDGE_FREE, EDGE_FREE)):
    """Plane (UV 0..1) seen by an orthographic camera covering UV [1/16, 15/16]: every
    pixel is 1/16 UV, so the texels of a 4 x 4 (or 8 x 8, 16 x 16) image are whole pixels."""
    bpy.ops.wm.read_homefile(use_factory_startup=True, use_empty=True)
    scene = bpy.context.scene
    scene.render.resolution_x, scene.render.resolution_y = size
    scene.render.resolution_percentage = 100
    plane = make_plane(size=2.0, uv_scale=1.0)
    plane.data.materials.append(material_builder(texture))
    cam = make_camera(location=(0.0, 0.0, 5.0), rotation=(0.0, 0.0, 0.0))
    cam.data.type = "ORTHO"
    cam.data.ortho_scale = 2.0 * size[0] / 16.0
    bpy.context.view_layer.objects.active = plane
    return plane


def rgba_bytes(seed, alphas=(0, 64, 128, 255), shape=(4, 4)):
    """Random 8-bit RGBA texels (as floats k/255) with alphas drawn from *alphas*."""
    rng = np.random.default_rng(seed)
    px = rng.integers(0, 256, size=shape + (4,)).astype(np.float64)
    px[..., 3] = rng.choice(alphas, size=shape)
    return (px / 255.0).astype(np.float32)


def error(a, b, mask=None):
    d = np.abs(a - b)
    if mask is not None:
        d = d[mask]
    return float(d.mean()), float(d.max())


# ------------------------------------------------------------------ 1. texture alpha
ALPHA_CASES = [  # (id, alpha mode, colour space, float buffer)
    ("straight-srgb", "STRAIGHT", "sRGB", False),
    ("premul-srgb", "PREMUL", "sRGB", False),
    ("channel-packed", "CHANNEL_PACKED", "sRGB", False),
    ("none", "NONE", "sRGB", False),
    ("non-color", "STRAIGHT", "Non-Color", False),
    ("float", "STRAIGHT", None, True),
]


def image_for(case, texels):
    name, mode, space, is_float = case
    img = make_image(name, texels, float_buffer=is_float, colorspace=space)
    img.alpha_mode = mode
    return img


@pytest.mark.parametrize("case", ALPHA_CASES, ids=[c[0] for c in ALPHA_CASES])
def test_colour_only_wiring_is_associated_alpha(addon_module, tmp_path, case):
    """Only Color wired to an Emission: alpha-0 texels black, partial alpha as Cycles associates it."""
    texels = rgba_bytes(1)
    edge_free_view(texels, lambda t: emission_material("m", image_for(case, t)))
    ref = render_cycles_exr(tmp_path / "c.exr", 4)
    ours, ex = parasat_render()
    mean, worst = error(ours, ref)
    stored = ex.scene.materials[0].texture_alpha
    print(f"\ncolour-only {case[0]}: texture_alpha {stored}, mean |error| {mean:.2e}, max {worst:.2e}")
    assert np.all(ref[..., 3] == 1.0) and np.all(ours[..., 3] == 1.0)
    assert worst < 2e-3, (mean, worst)
    if case[0] in ("straight-srgb", "premul-srgb", "float"):
        assert stored == "ASSOCIATED"
    if case[0] in ("straight-srgb", "premul-srgb"):  # alpha-0 texels black, not their stored RGB
        clear = np.repeat(np.repeat(texels[..., 3] == 0, 4, axis=0), 4, axis=1)[1:15, 1:15]
        assert clear.any() and np.all(ref[clear, :3] == 0.0) and np.all(ours[clear, :3] == 0.0)
    if case[0] == "float":  # a float buffer is associated already: shown as stored
        np.testing.assert_allclose(ours[..., :3], np.repeat(np.repeat(texels[..., :3], 4, axis=0), 4,
                                                            axis=1)[1:15, 1:15], atol=1e-6)


def cutout_material(image, fac=None, principled=False):
    """The usual cut-out: Mix Shader(Transparent BSDF, Emission) with Fac = image Alpha (or a constant)."""
    mat, nt, out = node_material("cutout")
    tex = nt.nodes.new("ShaderNodeTexImage")
    tex.image = image
    tex.interpolation = "Closest"
    if principled:
        bsdf = nt.nodes.new("ShaderNodeBsdfPrincipled")
        bsdf.inputs["Base Color"].default_value = (0.0, 0.0, 0.0, 1.0)
        bsdf.inputs["Emission Strength"].default_value = 1.0
        nt.links.new(tex.outputs["Color"], bsdf.inputs["Emission Color"])
        nt.links.new(tex.outputs["Alpha"], bsdf.inputs["Alpha"])
        nt.links.new(bsdf.outputs[0], out.inputs["Surface"])
        return mat
    em = nt.nodes.new("ShaderNodeEmission")
    clear = nt.nodes.new("ShaderNodeBsdfTransparent")
    mix = nt.nodes.new("ShaderNodeMixShader")
    nt.links.new(tex.outputs["Color"], em.inputs["Color"])
    if fac is None:
        nt.links.new(tex.outputs["Alpha"], mix.inputs["Fac"])
    else:
        mix.inputs["Fac"].default_value = fac
    nt.links.new(clear.outputs[0], mix.inputs[1])
    nt.links.new(em.outputs[0], mix.inputs[2])
    nt.links.new(mix.outputs[0], out.inputs["Surface"])
    if hasattr(mat, "blend_method"):
        mat.blend_method = "OPAQUE"  # an EEVEE setting: Cycles (and parasat) ignore it
    return mat


CUTOUT_CASES = [("mix-alpha", None, False, "STRAIGHT", False), ("mix-constant", 0.3, False, "STRAIGHT", False),
                ("principled-alpha", None, True, "STRAIGHT", False), ("mix-alpha-float", None, False, "STRAIGHT", True),
                ("mix-alpha-channel-packed", None, False, "CHANNEL_PACKED", False)]


@pytest.mark.parametrize("case", CUTOUT_CASES, ids=[c[0] for c in CUTOUT_CASES])
def test_cutout_with_film_transparent(addon_module, tmp_path, case):
    """Film Transparent: alpha = coverage x material alpha, RGB premultiplied, as Cycles."""
    name, fac, principled, mode, is_float = case
    texels = rgba_bytes(2)
    edge_free_view(texels, lambda t: cutout_material(image_for((name, mode, "sRGB", is_float), t), fac, principled))
    # Cycles picks the Principled BSDF's transparency stochastically: its alpha needs samples
    ref = render_cycles_exr(tmp_path / "c.exr", 256 if principled else 4)
    ours, ex = parasat_render()
    assert not ex.warnings, ex.warnings
    rgb, alpha = error(ours[..., :3], ref[..., :3]), error(ours[..., 3], ref[..., 3])
    print(f"\ncut-out {name}: RGB mean |error| {rgb[0]:.2e} max {rgb[1]:.2e}; alpha mean {alpha[0]:.2e} "
          f"max {alpha[1]:.2e}; Cycles alpha range {ref[..., 3].min():.3f}..{ref[..., 3].max():.3f}")
    assert ref[..., 3].min() < 0.5  # the cut-out really is transparent somewhere
    if principled:
        c16 = render_cycles_exr(tmp_path / "c16.exr", 16, seed=5)
        e16 = error(c16, ref)[0]
        print(f"  Cycles 16 spp mean |error| {e16:.2e}")
        assert rgb[1] < 2e-3 and alpha[0] < e16
    else:
        assert rgb[1] < 2e-3 and alpha[1] < 2e-3


def test_cutout_minified_is_filtered_premultiplied(addon_module, tmp_path):
    """A minified cut-out (many texels per pixel): the pixel is the area average of colour x alpha."""
    texels = rgba_bytes(3, alphas=(0, 255), shape=(64, 64))
    edge_free_view(texels, lambda t: cutout_material(image_for(("min", "STRAIGHT", "sRGB", False), t)), size=(4, 4))
    ref = render_cycles_exr(tmp_path / "ref.exr", 1024)
    c16 = render_cycles_exr(tmp_path / "c16.exr", 16, seed=7)
    ours, _ = parasat_render("exact")
    e16, e = error(c16, ref)[0], error(ours, ref)[0]
    print(f"\nminified cut-out: parasat mean |error| {e:.2e} vs Cycles 16 spp {e16:.2e}")
    assert e < max(e16, 2e-3)


# --------------------------------------------------------- 2. interpolation colour space
def linear_material(image):
    return emission_material("lin", image, interpolation="Linear", extension="REPEAT")


@pytest.mark.parametrize("case", [("srgb", "sRGB"), ("non-color", "Non-Color")], ids=["srgb", "non-color"])
def test_srgb_linear_interpolation_magnified(addon_module, tmp_path, case):
    """8-bit sRGB, Linear interpolation, magnified (a texel over 2 x 2 pixels): Cycles interpolates the
    encoded bytes and decodes after; parasat now does the same (decoding first was 0.008 brighter)."""
    rng = np.random.default_rng(4)
    texels = np.ones((8, 8, 4), dtype=np.float32)
    texels[..., :3] = rng.integers(0, 256, size=(8, 8, 3)) / 255.0
    edge_free_view(texels, lambda t: linear_material(make_image("enc", t, colorspace=case[1])), size=(14, 14))
    ref = render_cycles_exr(tmp_path / "ref.exr", 256)
    c16 = render_cycles_exr(tmp_path / "c16.exr", 16, seed=3)
    ours, ex = parasat_render()
    assert (ex.scene.materials[0].image.srgb_encoded is not None) == (case[0] == "srgb")
    e16, e = error(c16, ref)[0], error(ours, ref)[0]
    # the old rule (decode, then interpolate) for comparison
    ex.scene.materials[0].image.srgb_encoded = None
    from parasat.render import render

    decoded_first = error(render(ex.scene, "msat").image.astype(np.float64), ref)[0]
    print(f"\nLinear magnified {case[0]}: parasat mean |error| {e:.2e}, Cycles 16 spp {e16:.2e}, "
          f"decode-then-interpolate {decoded_first:.2e}")
    assert e < e16
    if case[0] == "srgb":
        assert decoded_first > 3 * e16


@pytest.mark.parametrize("texels_per_pixel", [4, 16])
def test_srgb_linear_interpolation_minified_rule(addon_module, tmp_path, texels_per_pixel):
    """Minified 8-bit sRGB with Linear interpolation: Cycles averages decode(bilinear(encoded)) over the
    pixel; parasat area-averages a table of that lookup's mean over each cell between texel centres
    (piecewise constant: the cells the pixel border cuts are the residual, shrinking with the
    footprint). Averaging the decoded texels instead is measured for comparison (docs/materials.md)."""
    rng = np.random.default_rng(5)
    side = 16 * texels_per_pixel
    texels = np.ones((side, side, 4), dtype=np.float32)
    texels[..., :3] = rng.integers(0, 256, size=(side, side, 3)) / 255.0
    edge_free_view(texels, lambda t: linear_material(make_image("enc", t)), size=(4, 4))
    ref = render_cycles_exr(tmp_path / "ref.exr", 1024)
    c16 = render_cycles_exr(tmp_path / "c16.exr", 16, seed=3)
    ours, ex = parasat_render("exact")
    e16, e = error(c16, ref)[0], error(ours, ref)
    # the other rule: average the decoded texels (what Closest interpolation gives)
    from parasat.render import render

    ex.scene.materials[0].image.srgb_encoded = None
    decoded = render(ex.scene, "exact").image.astype(np.float64)
    print(f"\nLinear minified sRGB ({texels_per_pixel} texels per pixel side): parasat mean |error| {e[0]:.2e} "
          f"(max {e[1]:.2e}), Cycles 16 spp {e16:.2e}; averaging the decoded texels instead "
          f"{error(decoded, ref)[0]:.2e} (signed {float((decoded - ref)[..., :3].mean()):+.2e})")
    assert error(decoded, ref)[0] > 2 * e[0]
    assert e[0] < max(e16, 2e-3)


# ------------------------------------------------------------- 3. render-level modifiers
def test_subdivision_render_level(addon_module, tmp_path):
    """A bumped grid (one UV island: no texture seams inside the view) with Subdivision Surface at
    Blender's defaults (viewport 1, render 2): parasat renders level 2, as Cycles."""
    bpy.ops.wm.read_homefile(use_factory_startup=True, use_empty=True)
    scene = bpy.context.scene
    scene.render.resolution_x, scene.render.resolution_y = 32, 32
    bpy.ops.mesh.primitive_grid_add(x_subdivisions=4, y_subdivisions=4, size=3.0)
    cube = bpy.context.active_object
    co = np.empty(len(cube.data.vertices) * 3, dtype=np.float32)
    cube.data.vertices.foreach_get("co", co)
    co = co.reshape(-1, 3)
    co[:, 2] = 0.8 * np.cos(co[:, 0] * 1.7) * np.cos(co[:, 1] * 1.3)
    cube.data.vertices.foreach_set("co", co.reshape(-1))
    cube.data.update()
    rng = np.random.default_rng(6)
    texels = np.ones((8, 8, 4), dtype=np.float32)
    texels[..., :3] = rng.integers(0, 256, size=(8, 8, 3)) / 255.0
    cube.data.materials.append(emission_material("m", make_image("t", texels), interpolation="Closest"))
    sub = cube.modifiers.new("Subdivision", "SUBSURF")
    assert (sub.levels, sub.render_levels) == (1, 2)
    make_camera(location=(0.0, -3.2, 3.0), rotation=(math.radians(45), 0.0, 0.0), lens=50.0)
    bpy.context.view_layer.objects.active = cube
    ref = render_cycles_exr(tmp_path / "ref.exr", 512)
    c16 = render_cycles_exr(tmp_path / "c16.exr", 16, seed=3)
    ours, ex = parasat_render("exact")
    assert ex.scene.meshes[0].triangles.shape[0] == len(cube.data.polygons) * 16 * 2
    sub.render_levels = 1  # what the viewport evaluation gave before
    viewport, _ = parasat_render("exact")
    sub.render_levels = 2
    interior = interior_mask(ref[..., 3])
    e16, e, ev = error(c16, ref, interior)[0], error(ours, ref, interior)[0], error(viewport, ref, interior)[0]
    print(f"\nsubdivision render level 2: parasat mean |error| {e:.2e}, Cycles 16 spp {e16:.2e}, viewport "
          f"level {ev:.2e} over {interior.sum()} interior pixels")
    assert interior.sum() > 80
    assert e < e16 and ev > 2 * e


def interior_mask(alpha, erode=1):
    """Pixels fully covered in Cycles whose neighbours (within *erode*) are fully covered too."""
    full = alpha >= 1.0 - 1e-6
    out = full.copy()
    for dy in range(-erode, erode + 1):
        for dx in range(-erode, erode + 1):
            out &= np.roll(np.roll(full, dy, axis=0), dx, axis=1)
    out[:erode], out[-erode:], out[:, :erode], out[:, -erode:] = False, False, False, False
    return out


# ------------------------------------------------------------------- 4. smooth shading
def test_smooth_shading_diffuse_sphere(addon_module, tmp_path):
    """UV sphere, Shade Smooth, Diffuse BSDF under a sun: parasat's shading is smooth where Cycles' is."""
    bpy.ops.wm.read_homefile(use_factory_startup=True, use_empty=True)
    scene = bpy.context.scene
    scene.render.resolution_x, scene.render.resolution_y = 32, 32
    bpy.ops.mesh.primitive_uv_sphere_add(segments=16, ring_count=8, radius=1.0)
    sphere = bpy.context.active_object
    bpy.ops.object.shade_smooth()
    mat, nt, out = node_material("d")
    bsdf = nt.nodes.new("ShaderNodeBsdfDiffuse")
    bsdf.inputs["Roughness"].default_value = 0.0
    bsdf.inputs["Color"].default_value = (0.8, 0.6, 0.4, 1.0)
    nt.links.new(bsdf.outputs[0], out.inputs["Surface"])
    sphere.data.materials.append(mat)
    sun = bpy.data.objects.new("Sun", bpy.data.lights.new("Sun", "SUN"))
    sun.data.energy, sun.data.angle = 3.0, 0.0
    sun.rotation_euler = (math.radians(20), math.radians(10), 0.0)
    scene.collection.objects.link(sun)
    make_camera(location=(0.0, -4.0, 1.2), rotation=(math.radians(78), 0.0, 0.0), lens=50.0)
    bpy.context.view_layer.objects.active = sphere
    ref = render_cycles_exr(tmp_path / "ref.exr", 256)
    c16 = render_cycles_exr(tmp_path / "c16.exr", 16, seed=3)
    ours, ex = parasat_render()
    assert ex.scene.meshes[0].normals is not None
    ex.scene.meshes[0].normals = None  # flat, as before
    from parasat.render import render

    flat = render(ex.scene, "msat").image.astype(np.float64)
    interior = interior_mask(ref[..., 3], erode=2)
    e16, e, ef = error(c16, ref, interior)[0], error(ours, ref, interior)[0], error(flat, ref, interior)[0]
    print(f"\nsmooth sphere: parasat mean |error| {e:.2e}, Cycles 16 spp {e16:.2e}, flat normals {ef:.2e} "
          f"over {interior.sum()} interior pixels")
    assert interior.sum() > 150
    assert e < max(e16, 2e-3) and ef > 3 * e


# ---------------------------------------------------------------------------- 8. UDIM
def test_udim_tiles(addon_module, tmp_path):
    """A plane spanning UDIM tiles 1001 and 1002 (tile files on disk): each tile its own texture."""
    bpy.ops.wm.read_homefile(use_factory_startup=True, use_empty=True)
    rng = np.random.default_rng(8)
    for number in (1001, 1002):
        px = np.ones((4, 4, 4), dtype=np.float32)
        px[..., :3] = rng.integers(0, 256, size=(4, 4, 3)) / 255.0
        img = make_image(f"t{number}", px)
        img.filepath_raw = str(tmp_path / f"tiles.{number}.png")
        img.file_format = "PNG"
        img.save()
        bpy.data.images.remove(img)
    tiled = bpy.data.images.load(str(tmp_path / "tiles.1001.png"))
    tiled.source = "TILED"
    assert [t.number for t in tiled.tiles] == [1001, 1002]
    scene = bpy.context.scene
    scene.render.resolution_x, scene.render.resolution_y = 28, 14
    me_plane = make_plane(size=2.0, uv_scale=1.0)
    me_plane.scale = (2.0, 1.0, 1.0)
    uv = me_plane.data.uv_layers[0]
    data = np.empty(len(me_plane.data.loops) * 2, dtype=np.float32)
    uv.data.foreach_get("uv", data)
    data = data.reshape(-1, 2)
    data[:, 0] *= 2.0  # u from 0 to 2: tiles 1001 and 1002
    uv.data.foreach_set("uv", data.reshape(-1))
    me_plane.data.materials.append(emission_material("udim", tiled, interpolation="Closest"))
    cam = make_camera(location=(0.0, 0.0, 5.0), rotation=(0.0, 0.0, 0.0))
    cam.data.type = "ORTHO"
    cam.data.ortho_scale = 4.0 * 28 / 32
    bpy.context.view_layer.objects.active = me_plane
    ref = render_cycles_exr(tmp_path / "c.exr", 4)
    ours, ex = parasat_render()
    image = ex.scene.materials[0].image
    assert sorted(image.udim_tiles) == [1001, 1002] and not ex.warnings
    mean, worst = error(ours, ref)
    print(f"\nUDIM 2 tiles: mean |error| {mean:.2e}, max {worst:.2e}")
    assert worst < 2e-3
    # and the exported scene keeps its tiles
    path = tmp_path / "udim.npz"
    ex.scene.save(path)
    from parasat.scene import load_scene

    back = load_scene(path).materials[0].image
    assert sorted(back.udim_tiles) == [1001, 1002]
    np.testing.assert_array_equal(back.udim_tiles[1002].texture.pixels, image.udim_tiles[1002].texture.pixels)
    # the tile border through pixel centres: seam pixels take both tiles, area-weighted
    cam.location.x += 0.0625
    cam.location.y += 0.0625
    ref = render_cycles_exr(tmp_path / "ref.exr", 256)
    c16 = render_cycles_exr(tmp_path / "c16.exr", 16, seed=3)
    ours, _ = parasat_render("exact")
    from parasat import texel

    seam = np.zeros(ours.shape[:2], dtype=bool)
    seam[:, 13] = True  # the column the border u = 1 (x = 0) crosses
    split_rule = texel.UDIM_SPLIT
    try:
        texel.UDIM_SPLIT = 1  # the centre's tile only
        centre, _ = parasat_render("exact")
    finally:
        texel.UDIM_SPLIT = split_rule
    e16, e, ec = error(c16, ref)[0], error(ours, ref)[0], error(centre, ref, seam)[0]
    print(f"UDIM border through pixel centres: mean |error| {e:.2e} (seam column {error(ours, ref, seam)[0]:.2e}), "
          f"Cycles 16 spp {e16:.2e}; centre-tile rule on the seam column {ec:.2e}")
    assert e < e16 and error(ours, ref, seam)[0] < ec / 3


def test_udim_tile_files_missing_is_a_clear_error(addon_module, tmp_path):
    from addon import extract

    bpy.ops.wm.read_homefile(use_factory_startup=True, use_empty=True)
    img = make_image("t", np.ones((4, 4, 4), dtype=np.float32))
    img.filepath_raw = str(tmp_path / "gone.1001.png")
    img.file_format = "PNG"
    img.save()
    bpy.data.images.remove(img)
    tiled = bpy.data.images.load(str(tmp_path / "gone.1001.png"))
    tiled.source = "TILED"
    tiled.tiles.new(1002)
    plane = make_plane(size=2.0, uv_scale=1.0)
    plane.data.materials.append(emission_material("m", tiled))
    make_camera()
    bpy.context.view_layer.objects.active = plane
    with pytest.raises(extract.ExtractionError, match="tile 1002"):
        extract.build_scene(bpy.context, bpy.context.scene.parasat)
    os.remove(tmp_path / "gone.1001.png")
