"""Scenes built in code for the add-on tests (pip bpy), and read-back helpers."""
import math
import os

import numpy as np

#: The repository root.
REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def make_image(name, pixels, float_buffer=False, colorspace=None):
    """A generated image with *pixels* (H, W, 4) float32 (row 0 bottom)."""
    import bpy

    h, w = pixels.shape[:2]
    img = bpy.data.images.new(name, w, h, alpha=True, float_buffer=float_buffer)
    if colorspace is not None:
        img.colorspace_settings.name = colorspace
    img.pixels.foreach_set(np.ascontiguousarray(pixels, dtype=np.float32).reshape(-1))
    img.update()
    return img


def random_texture(h=16, w=16, seed=0, levels=None):
    """RGBA float32 random texels; with *levels* quantised to k/levels (exact 8-bit values for 255)."""
    rng = np.random.default_rng(seed)
    px = rng.random((h, w, 4)).astype(np.float64)
    if levels is not None:
        px = np.round(px * levels) / levels
    px[..., 3] = 1.0
    return px.astype(np.float32)


def _bench_cycles():
    """The benchmark's Cycles script as a module (its scene builders are shared with these tests)."""
    import sys

    scripts = os.path.join(REPO, "blender_scripts")
    if scripts not in sys.path:
        sys.path.insert(0, scripts)
    import bench_cycles

    return bench_cycles


def emission_material(name, image=None, color=(1.0, 0.5, 0.25, 1.0), interpolation="Closest",
                      extension="REPEAT", uv_map=None):
    """Emission material whose colour is an Image Texture node (or a plain colour):
    :func:`bench_cycles.emission_material` with strength 1."""
    import bpy

    return _bench_cycles().emission_material(bpy, name, image, color=color, strength=1.0,
                                             interpolation=interpolation, extension=extension, uv_map=uv_map)


def make_plane(name="Plane", size=2.0, uv_scale=3.0, location=(0.0, 0.0, 0.0), rotation=(0.0, 0.0, 0.0),
               uv_offset=(0.0, 0.0)):
    """A quad mesh object in the XY plane with UVs spanning *uv_scale* periods."""
    import bpy

    h = size / 2.0
    me = bpy.data.meshes.new(name)
    me.from_pydata([(-h, -h, 0.0), (h, -h, 0.0), (h, h, 0.0), (-h, h, 0.0)], [], [(0, 1, 2, 3)])
    me.update()
    uv = me.uv_layers.new(name="UVMap")
    corner = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], dtype=np.float64) * uv_scale + np.asarray(uv_offset)
    lv = np.empty(len(me.loops), dtype=np.int32)
    me.loops.foreach_get("vertex_index", lv)
    uv.data.foreach_set("uv", corner[lv].astype(np.float32).reshape(-1))
    ob = bpy.data.objects.new(name, me)
    ob.location = location
    ob.rotation_euler = rotation
    bpy.context.scene.collection.objects.link(ob)
    return ob


def make_camera(location=(0.0, -3.0, 1.6), rotation=(math.radians(62.0), 0.0, math.radians(8.0)), lens=35.0):
    """A perspective camera set as the scene camera."""
    import bpy

    cam = bpy.data.cameras.new("Camera")
    cam.lens = lens
    ob = bpy.data.objects.new("Camera", cam)
    ob.location = location
    ob.rotation_euler = rotation
    bpy.context.scene.collection.objects.link(ob)
    bpy.context.scene.camera = ob
    return ob


def textured_scene(resolution=(48, 36), texture=None, float_buffer=False, colorspace=None, **material):
    """Plane + camera + generated image + emission material; the plane is active. Returns the plane."""
    import bpy

    scene = bpy.context.scene
    scene.render.resolution_x, scene.render.resolution_y = resolution
    scene.render.resolution_percentage = 100
    px = random_texture(levels=255) if texture is None else texture
    img = make_image("tex", px, float_buffer=float_buffer, colorspace=colorspace)
    plane = make_plane()
    plane.data.materials.append(emission_material("mat", img, **material))
    make_camera()
    bpy.context.view_layer.objects.active = plane
    return plane


def image_pixels(image):
    """Pixels of a Blender image as float32 (H, W, C), row 0 bottom."""
    w, h = image.size
    flat = np.empty(w * h * image.channels, dtype=np.float32)
    image.pixels.foreach_get(flat)
    return flat.reshape(h, w, image.channels)


def setup_cycles_box_filter(scene, samples=None, seed=0):
    """Cycles settings under which a pixel is the box-filtered average of what the camera
    sees (CPU, box pixel filter of width 1, no adaptive sampling, no denoising, no
    bounces, Standard view transform, transparent film, 32-bit float EXR output): the
    benchmark's own settings, :func:`bench_cycles.setup_cycles`, so the agreement tests
    and ``parasat bench`` measure the same estimand."""
    _bench_cycles().setup_cycles(scene, seed, threads=0)
    if samples is not None:
        scene.cycles.samples = samples
