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


def add_sphere_or_block(shape):
    """The active mesh of the lighting tests: a Shade Smooth UV sphere of radius 1 (*shape*
    ``"sphere"``), or (``"block"``) a 3 m ground plane joined with a 0.8 m cube standing on
    it, one mesh that shadows itself. Returns the object."""
    import bpy

    if shape == "block":
        bpy.ops.mesh.primitive_plane_add(size=3.0)
        ground = bpy.context.active_object
        bpy.ops.mesh.primitive_cube_add(size=0.8, location=(-0.3, 0.2, 0.4), rotation=(0, 0, math.radians(20)))
        ground.select_set(True)
        bpy.context.view_layer.objects.active = ground
        bpy.ops.object.join()
    else:
        bpy.ops.mesh.primitive_uv_sphere_add(radius=1.0)
        bpy.ops.object.shade_smooth()
    return bpy.context.active_object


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


def node_material(name):
    """A new material whose node tree holds only a Material Output node.

    Parameters
    ----------
    name : str
        The material's name.

    Returns
    -------
    mat : bpy.types.Material
        The material (``use_nodes`` on, default nodes removed).
    nt : bpy.types.NodeTree
        Its node tree, to add the shader nodes to.
    out : bpy.types.ShaderNodeOutputMaterial
        The output node; link a shader to ``out.inputs["Surface"]``.
    """
    import bpy

    mat = bpy.data.materials.new(name)
    mat.use_nodes = True
    nt = mat.node_tree
    for node in list(nt.nodes):
        nt.nodes.remove(node)
    out = nt.nodes.new("ShaderNodeOutputMaterial")
    return mat, nt, out


def interior(mask):
    """Pixels whose 3 x 3 neighbourhood lies wholly in *mask*.

    Parameters
    ----------
    mask : numpy.ndarray of bool, shape (H, W)
        Per-pixel mask (any row order: the test is symmetric).

    Returns
    -------
    numpy.ndarray of bool, shape (H, W)
        True where the pixel and its 8 neighbours are all in *mask*; the one-pixel
        border of the image is always False (no wrap-around).
    """
    out = np.zeros_like(mask)
    core = np.ones_like(mask[1:-1, 1:-1])
    for di in (-1, 0, 1):
        for dj in (-1, 0, 1):
            core &= mask[1 + di:mask.shape[0] - 1 + di, 1 + dj:mask.shape[1] - 1 + dj]
    out[1:-1, 1:-1] = core
    return out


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


def render_cycles_exr(path, samples, seed=0):
    """Render the current scene with Cycles under :func:`setup_cycles_box_filter` and
    read the written EXR back.

    Parameters
    ----------
    path : str or os.PathLike
        Where the 32-bit float OpenEXR is written (``render.filepath``); the file is
        left in place, the loaded image datablock is removed.
    samples : int
        Cycles samples per pixel.
    seed : int, optional
        Cycles' sampling seed (fixed, not animated), by default 0.

    Returns
    -------
    numpy.ndarray of float64, shape (H, W, 4)
        Linear RGBA as Cycles wrote it (transparent film: RGB
        premultiplied, alpha = coverage); H, W are the render resolution after
        ``resolution_percentage``; row 0 is the bottom row of the image (Blender's
        pixel order, as :func:`image_pixels`).
    """
    import bpy

    scene = bpy.context.scene
    setup_cycles_box_filter(scene, samples, seed=seed)
    scene.render.filepath = str(path)
    bpy.ops.render.render(write_still=True)
    img = bpy.data.images.load(str(path))
    px = image_pixels(img).astype(np.float64)
    bpy.data.images.remove(img)
    return px


class Recorder:
    """Stands in for ``bpy.types.UILayout`` when a panel is drawn in a test: records every
    call as ``(name, args, kwargs)`` in a shared log and returns a recorder for sub-layouts."""

    def __init__(self, log):
        object.__setattr__(self, "log", log)

    def __getattr__(self, name):
        def call(*args, **kwargs):
            self.log.append((name, args, kwargs))
            return Recorder(self.log)
        return call

    def __setattr__(self, name, value):
        pass  # layout flags (use_property_split, active ...) do not matter here


def draw_panel_log(context, panel="PARASAT_PT_render"):
    """The calls the add-on's panel class *panel* makes when drawn in *context*."""
    from addon import panel as panel_module

    log = []
    getattr(panel_module, panel).draw(type("P", (), {"layout": Recorder(log)})(), context)
    return log
