"""An HDRI world (Environment Texture into the World's Background) against Cycles 4.5
(pip bpy, in-process), whole frames with the background visible.

The map is synthetic (:func:`sky_with_sun`: a sky gradient, a darker ground and a 6 degree
"sun" about 200 times brighter than the sky; or a 0.8 degree sun 8000 times brighter on a
1024 x 512 map, :data:`SMALL_SUN`), a generated float image set on an
Environment Texture whose Vector comes from Texture Coordinate > Generated through a
Mapping node turning it about Z (and X). The scene is extracted by the add-on and rendered
by the core with the defaults; its whole-image RMSE against a 1024-sample Cycles
reference must be at or below a 16-sample Cycles render's (figures printed with
``pytest -s``). Cycles runs with the box filter and no bounces (direct light only), as in
the other agreement tests, but with an opaque film so the camera sees the map.
"""
import math

import numpy as np
import pytest

import bpy
from addon_helpers import add_sphere_or_block, image_pixels, make_camera, make_image, setup_cycles_box_filter
from parasat.environment import equirect_to_direction
from test_fidelity_cycles import parasat_render

#: Where the synthetic sun is in the map (a map direction) and its angular diameter.
SUN_DIRECTION = (-0.45, -0.55, 0.70)
SUN_DEGREES = 6.0


def sky_with_sun(h=64, w=128, sun_radiance=120.0, sun_degrees=SUN_DEGREES):
    """RGBA float32 (h, w, 4) equirectangular map, row 0 at the nadir: blue sky brightening
    to the zenith, brown ground, a round sun of *sun_radiance* and angular diameter
    *sun_degrees* at :data:`SUN_DIRECTION`."""
    v = (np.arange(h) + 0.5) / h
    u = (np.arange(w) + 0.5) / w
    d = equirect_to_direction(np.stack(np.meshgrid(u, v), axis=-1))
    z = np.clip(d[..., 2], 0.0, 1.0)[..., None]
    sky = np.array([0.25, 0.35, 0.55]) + z * np.array([0.1, 0.25, 0.5])
    sky = sky * (1.0 + 0.3 * np.cos(2.0 * np.pi * u))[None, :, None]  # brighter towards +X
    rgb = np.where(d[..., 2:3] < 0.0, np.array([0.18, 0.13, 0.09]), sky)
    s = np.asarray(SUN_DIRECTION) / np.linalg.norm(SUN_DIRECTION)
    sun = (d @ s) > math.cos(math.radians(sun_degrees / 2.0))
    rgb[sun] = sun_radiance * np.array([1.0, 0.92, 0.8])
    return np.concatenate([rgb, np.ones((h, w, 1))], axis=2).astype(np.float32)


def hdri_world(strength=1.2, rotation=(0.0, 0.0, math.radians(35.0)), pixels=None):
    """A world Background <- Environment Texture (a generated float image) <- Mapping <- Generated."""
    w = bpy.data.worlds.new("hdri")
    w.use_nodes = True
    nt = w.node_tree
    env = nt.nodes.new("ShaderNodeTexEnvironment")
    env.image = make_image("sky", sky_with_sun() if pixels is None else pixels, float_buffer=True)
    env.interpolation = "Linear"
    coord = nt.nodes.new("ShaderNodeTexCoord")
    mapping = nt.nodes.new("ShaderNodeMapping")
    mapping.vector_type = "POINT"
    mapping.inputs["Rotation"].default_value = rotation
    nt.links.new(coord.outputs["Generated"], mapping.inputs["Vector"])
    nt.links.new(mapping.outputs["Vector"], env.inputs["Vector"])
    bg = nt.nodes["Background"]
    nt.links.new(env.outputs["Color"], bg.inputs["Color"])
    bg.inputs["Strength"].default_value = strength
    bpy.context.scene.world = w
    return w


def _material(kind, roughness=0.35):
    mat = bpy.data.materials.new(kind)
    mat.use_nodes = True
    nt = mat.node_tree
    bsdf = nt.nodes["Principled BSDF"]
    if kind == "diffuse":
        diffuse = nt.nodes.new("ShaderNodeBsdfDiffuse")
        diffuse.inputs["Color"].default_value = (0.8, 0.7, 0.6, 1.0)
        nt.links.new(diffuse.outputs["BSDF"], nt.nodes["Material Output"].inputs["Surface"])
        nt.nodes.remove(bsdf)
    else:
        bsdf.inputs["Base Color"].default_value = (0.5, 0.3, 0.2, 1.0)
        bsdf.inputs["Roughness"].default_value = roughness
    return mat


def _scene(kind, resolution=(64, 48), shape="sphere", roughness=0.35):
    bpy.ops.wm.read_homefile(use_factory_startup=True, use_empty=True)
    scene = bpy.context.scene
    scene.render.resolution_x, scene.render.resolution_y = resolution
    scene.render.resolution_percentage = 100
    ob = add_sphere_or_block(shape)
    ob.data.materials.append(_material(kind, roughness))
    make_camera(location=(0.0, -4.6, 0.9 if shape == "sphere" else 1.8),
                rotation=(math.radians(82 if shape == "sphere" else 70), 0, 0), lens=32)
    bpy.context.view_layer.objects.active = ob
    ob.select_set(True)
    _opaque_film(scene)
    return ob


def _opaque_film(scene, samples=None, seed=0):
    setup_cycles_box_filter(scene, samples, seed=seed)
    scene.render.film_transparent = False  # the camera sees the world


def _cycles(path, samples, seed=0):
    scene = bpy.context.scene
    _opaque_film(scene, samples, seed)
    scene.render.filepath = str(path)
    bpy.ops.render.render(write_still=True)
    img = bpy.data.images.load(str(path))
    px = image_pixels(img).astype(np.float64)
    bpy.data.images.remove(img)
    return px


def _errors(tmp_path, ours):
    reference = _cycles(tmp_path / "ref.exr", 1024)
    cycles16 = _cycles(tmp_path / "c16.exr", 16, seed=3)

    def rmse(a, mask=None):
        diff = (a - reference)[..., :3] ** 2
        return float(np.sqrt(diff.mean() if mask is None else diff[mask].mean()))

    return rmse, reference, cycles16


def _check(tmp_path, label):
    ours, ex = parasat_render()
    assert not [w for w in ex.warnings if "not supported" in w or "not simulated" in w], ex.warnings
    assert ex.scene.environment is not None
    rmse, reference, c16 = _errors(tmp_path, ours)
    assert reference[..., :3].max() > 0.1 and reference[..., 3].min() == 1.0  # the map is loaded and seen
    print(f"\n{label}: whole-image RMSE against Cycles 1024 spp: parasat {rmse(ours):.4f}, "
          f"Cycles 16 spp {rmse(c16):.4f} (mean reference {reference[..., :3].mean():.3f})")
    return rmse(ours), rmse(c16), ex


def test_the_background_alone_matches_cycles(addon_module, tmp_path):
    """No object in view: the background is the map filtered over each pixel (Cycles'
    camera rays see the map exactly: its 16-sample noise is the pixel filter's only)."""
    ob = _scene("diffuse")
    ob.location = (0.0, 30.0, -40.0)  # out of the frame
    hdri_world()
    ours, ex = parasat_render()
    ref = _cycles(tmp_path / "bg.exr", 256)
    c16 = _cycles(tmp_path / "bg16.exr", 16, seed=3)
    err, err16 = (float(np.sqrt(np.mean((a - ref)[..., :3] ** 2))) for a in (ours, c16))
    print(f"\nbackground only: RMSE against Cycles 256 spp: parasat {err:.5f}, Cycles 16 spp {err16:.5f} "
          f"(mean {ref[..., :3].mean():.3f})")
    assert ref[..., :3].mean() > 0.2
    assert err <= err16


#: A small, very bright sun (0.8 degrees, 8000 x) on a 1024 x 512 map, as in photographed HDRIs.
SMALL_SUN = {"h": 512, "w": 1024, "sun_radiance": 8000.0, "sun_degrees": 0.8}


@pytest.mark.parametrize("kind, shape, roughness, sun", [
    ("diffuse", "sphere", 0.35, None), ("glossy", "sphere", 0.35, None), ("glossy", "sphere", 0.15, None),
    ("diffuse", "block", 0.35, None), ("glossy", "block", 0.5, None),
    ("diffuse", "block", 0.35, SMALL_SUN), ("glossy", "sphere", 0.35, SMALL_SUN)])
def test_an_hdri_lit_scene_at_or_below_cycles_16_spp(addon_module, tmp_path, kind, shape, roughness, sun):
    _scene(kind, shape=shape, roughness=roughness)
    hdri_world(pixels=None if sun is None else sky_with_sun(**sun))
    label = (f"HDRI world{', small sun' if sun else ''}, {kind} {shape}"
             + (f" roughness {roughness}" if kind == "glossy" else ""))
    ours, c16, _ = _check(tmp_path, label)
    assert ours <= c16


def test_the_world_is_read_as_an_environment_map(addon_module):
    _scene("diffuse")
    hdri_world(strength=2.5, rotation=(math.radians(10.0), 0.0, math.radians(35.0)))
    _, ex = parasat_render()
    env = ex.scene.environment
    assert env.strength == pytest.approx(2.5) and env.pixels.shape == (64, 128, 3)
    np.testing.assert_allclose(env.pixels, sky_with_sun()[..., :3], rtol=1e-6)
    c, s = math.cos(math.radians(35.0)), math.sin(math.radians(35.0))
    rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    c, s = math.cos(math.radians(10.0)), math.sin(math.radians(10.0))
    rx = np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])
    np.testing.assert_allclose(env.rotation, rz @ rx, atol=1e-6)
    np.testing.assert_allclose(ex.scene.world_color, env.mean_radiance())
    bpy.context.scene.world.node_tree.nodes["Mapping"].vector_type = "TEXTURE"  # the inverse transform
    np.testing.assert_allclose(parasat_render()[1].scene.environment.rotation, (rz @ rx).T, atol=1e-6)


def test_unsupported_world_setups_are_named(addon_module):
    _scene("diffuse")
    w = hdri_world()
    env = w.node_tree.nodes["Environment Texture"]
    env.projection = "MIRROR_BALL"
    _, ex = parasat_render()
    assert ex.scene.environment is None
    assert any("'Environment Texture'" in m and "MIRROR_BALL" in m for m in ex.warnings), ex.warnings
    env.projection = "EQUIRECTANGULAR"
    mapping = w.node_tree.nodes["Mapping"]
    mapping.inputs["Location"].default_value = (0.5, 0.0, 0.0)
    _, ex = parasat_render()
    assert any("Mapping" in m and "location" in m for m in ex.warnings), ex.warnings
    mix = w.node_tree.nodes.new("ShaderNodeMixRGB")
    w.node_tree.links.new(env.outputs["Color"], mix.inputs["Color1"])
    w.node_tree.links.new(mix.outputs["Color"], w.node_tree.nodes["Background"].inputs["Color"])
    _, ex = parasat_render()
    assert ex.scene.environment is None
    assert any("Mix" in m for m in ex.warnings), ex.warnings


@pytest.mark.parametrize("file_format, ext, rtol", [("OPEN_EXR", "exr", 1e-6), ("HDR", "hdr", 0.01)])
def test_an_hdri_file_is_read_linear(addon_module, tmp_path, file_format, ext, rtol):
    """An OpenEXR or Radiance HDR file on disk (the usual HDRI) loads as a float image whose
    pixels are linear already: the map is those values (RGBE keeps about 1 % of a pixel's
    largest channel: its channels share one exponent)."""
    _scene("diffuse")
    pixels = sky_with_sun()
    img = make_image("to_save", pixels, float_buffer=True, colorspace="Non-Color")  # written as stored
    img.filepath_raw = str(tmp_path / f"sky.{ext}")
    img.file_format = file_format
    img.save()
    w = hdri_world()
    loaded = bpy.data.images.load(str(tmp_path / f"sky.{ext}"))
    w.node_tree.nodes["Environment Texture"].image = loaded
    _, ex = parasat_render()
    env = ex.scene.environment
    assert loaded.is_float and env.pixels.shape == (64, 128, 3)
    scale = pixels[..., :3].max(axis=2, keepdims=True)
    assert np.all(np.abs(env.pixels - pixels[..., :3]) <= rtol * scale)
