"""Render a parasat core scene with Cycles at several sample counts and time it (the Cycles side of `parasat bench`).

Run either under a Python with pip ``bpy`` (the project's ``.venv``) or inside Blender::

    .venv/bin/python blender_scripts/bench_cycles.py --scene SCENE.npz --out RESULT.npz \
        [--samples 1 4 16 64 256 1024] [--repeats 5] [--seed 0] [--threads 0] [--adaptive-threshold 0]
    blender -b --factory-startup --python-exit-code 1 -P blender_scripts/bench_cycles.py -- ARGS

``SCENE.npz`` is a scene written by :meth:`parasat.scene.Scene.save`. The script finds
``parasat`` itself (``REPO/core`` goes on ``sys.path`` when it is not importable, e.g. in
Blender's own Python). The driver in the core is :func:`parasat.bench.cycles.render_cycles_series`.

What Cycles renders (the estimand)
----------------------------------
Every mesh of the scene (triangles and per-corner UVs as given; per-corner normals, when
the mesh has them, as custom split normals with smooth shading) gets its material:
EMISSION as an **Emission** shader (strength = the material's ``emission_strength``),
DIFFUSE as a **Diffuse BSDF** of roughness 0 (Lambert; no specular lobe, unlike the
Principled BSDF), PRINCIPLED as a **Principled BSDF** with the material's constant
parameters (Blender 4.x sockets; parameter images, normal maps and node chains are not
carried over). The colour is an Image Texture node with the material's interpolation
(Linear: Cycles' bilinear lookup; any other: Closest) and
the texture's wrap mode (repeat, extend, clip, mirror -> REPEAT, EXTEND, CLIP, MIRROR),
reading a float (linear) image made of the core texture's texels, rows kept (core row 0
= v = 0 = Blender's first pixel row); materials without a texture use their
``base_color``. The scene's lights become Cycles lights of the same type, power, colour,
transform and spot cone, ideal (sun angle 0, point and spot radius 0), casting shadows
(parasat traces shadow rays where the plan finds the mesh can shadow itself); all
bounces are 0: parasat simulates direct light only (no indirect light). The world's
colour is the scene's, seen by camera rays and lighting the surfaces (parasat lights
DIFFUSE and PRINCIPLED surfaces by a uniform world, with the mesh's own occlusion). The film is transparent, so alpha = coverage and RGB is premultiplied by it.
Cycles is set up as the box-filter agreement tests do: CPU, box pixel filter of width 1,
no denoising, no adaptive sampling (unless ``--adaptive-threshold`` > 0: then Cycles'
adaptive sampling with that noise threshold, the sample counts being maxima), Standard
view transform, fixed seed pattern (``--seed``, not animated). With these settings a pixel converges to the average over
the pixel square of what the camera sees with parasat's shading model: the estimand of
the bench's screen-space truth.

Not simulated: the texture's and the material's alpha (the surface is opaque), the
node's Cubic and Smart interpolation (read as Closest).

Timing and output
-----------------
One untimed warm-up render at 1 sample, then ``--repeats`` timed renders per sample
count, each timed around ``bpy.ops.render.render()`` (scene sync + render, as a user
sees it). The float result is read back (saved as a 32-bit float EXR and loaded
again; not timed) for the first repeat of each count. ``RESULT.npz`` is written
atomically (temporary file + rename) with

* ``samples``: int64 (S,), the sample counts in the order given;
* ``times``: float64 (S, repeats), wall seconds of each timed render;
* ``images``: float32 (S, H, W, 4), linear RGBA, row 0 = bottom, premultiplied alpha;
* ``blender_version`` (str), ``threads`` (int, Cycles threads actually used),
  ``device`` ("CPU"), ``seed`` (int).

After every render (warm-up included) a line ``PROGRESS <done> <total>`` goes to
standard output. Everything Blender and Cycles print goes to standard error, so
standard output carries only those lines. Bad input ends the script with
``bench_cycles: error: <message>`` on standard error and exit status 1 (2 for
unparsable arguments), before any render and without leaving an output file.
"""
from __future__ import annotations

import argparse
import os
import shutil
import sys
import tempfile
import time

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PROG = "bench_cycles"
#: Cycles' own upper limit on samples per pixel.
MAX_SAMPLES = 1 << 24
#: Blender's upper limit on render threads.
MAX_THREADS = 1024
WRAP_EXTENSIONS = {"repeat": "REPEAT", "extend": "EXTEND", "clip": "CLIP", "mirror": "MIRROR"}
#: True when this file runs inside the Blender binary (``bpy`` is already loaded there).
IN_BLENDER = "bpy" in sys.modules


class ScriptError(Exception):
    """A user-facing failure: printed as ``bench_cycles: error: <message>``, exit status 1."""


# ------------------------------------------------------------------ arguments
def script_args(argv=None):
    """The script's arguments: after ``--`` inside Blender; ``sys.argv[1:]`` (an optional leading ``--`` dropped)
    under plain Python."""
    argv = sys.argv if argv is None else argv
    if IN_BLENDER:
        return list(argv[argv.index("--") + 1:]) if "--" in argv else []
    rest = list(argv[1:])
    return rest[1:] if rest[:1] == ["--"] else rest


def parse_args(args):
    """Parse and check the arguments (no file is touched except for existence/permission checks).

    Raises
    ------
    ScriptError
        On bad sample counts, repeats, seed or threads, a missing scene file or an
        output path that cannot be written.
    """
    p = argparse.ArgumentParser(prog=PROG, description="Time Cycles renders of a parasat core scene.")
    p.add_argument("--scene", required=True, help="core scene .npz (parasat.scene.Scene.save)")
    p.add_argument("--out", required=True, help="result .npz (written atomically)")
    p.add_argument("--samples", type=int, nargs="+", default=[1, 4, 16, 64, 256, 1024],
                   help="Cycles samples per pixel, one render series per value (default 1 4 16 64 256 1024)")
    p.add_argument("--repeats", type=int, default=5, help="timed renders per sample count (default 5)")
    p.add_argument("--seed", type=int, default=0, help="Cycles seed (default 0)")
    p.add_argument("--threads", type=int, default=0, help="Cycles CPU threads, 0 = all cores (default)")
    p.add_argument("--adaptive-threshold", type=float, default=0.0,
                   help="Cycles adaptive sampling's noise threshold (0 = plain sampling, the default); "
                        "--samples are then the maximum samples")
    a = p.parse_args(args)
    if not 0.0 <= a.adaptive_threshold < 1.0:
        raise ScriptError(f"--adaptive-threshold must be in [0, 1) (0 = plain sampling), got {a.adaptive_threshold}")
    bad = [s for s in a.samples if not 1 <= s <= MAX_SAMPLES]
    if bad:
        raise ScriptError(f"--samples must be integers in 1..{MAX_SAMPLES}, got {bad}")
    if len(set(a.samples)) != len(a.samples):
        raise ScriptError(f"--samples must not repeat a value, got {a.samples}")
    if a.repeats < 1:
        raise ScriptError(f"--repeats must be >= 1, got {a.repeats}")
    if not 0 <= a.seed < 2 ** 31:
        raise ScriptError(f"--seed must be in 0..{2 ** 31 - 1}, got {a.seed}")
    if not 0 <= a.threads <= MAX_THREADS:
        raise ScriptError(f"--threads must be in 0..{MAX_THREADS} (0 = all cores), got {a.threads}")
    a.scene = os.path.abspath(a.scene)
    if not os.path.isfile(a.scene):
        raise ScriptError(f"scene file {a.scene} does not exist (write one with parasat.scene.Scene.save)")
    a.out = os.path.abspath(a.out)
    out_dir = os.path.dirname(a.out)
    if os.path.isdir(a.out):
        raise ScriptError(f"output path {a.out} is a directory; give a file name such as result.npz")
    if not os.path.isdir(out_dir):
        raise ScriptError(f"cannot write {a.out}: directory {out_dir} does not exist")
    if not os.access(out_dir, os.W_OK | os.X_OK):
        raise ScriptError(f"cannot write {a.out}: directory {out_dir} is not writable")
    return a


# ------------------------------------------------------------------ core scene
def import_parasat():
    """Import ``parasat.scene``, from ``REPO/core`` when no parasat is installed (Blender's Python)."""
    import importlib

    try:
        return importlib.import_module("parasat.scene")
    except ImportError:
        core = os.path.join(REPO, "core")
        if core not in sys.path:
            sys.path.insert(0, core)
        try:
            return importlib.import_module("parasat.scene")
        except ImportError as exc:
            raise ScriptError(f"cannot import parasat (not installed and not loadable from {core}): {exc}")


def load_scene(path):
    """Load and check the core scene at *path*.

    Raises
    ------
    ScriptError
        If the file is not a readable parasat scene, has no mesh, no textured
        material, a material index out of range, or a camera resolution < 1.
    """
    pscene = import_parasat()
    try:
        scene = pscene.Scene.load(path)
    except Exception as exc:  # zip/npz/json/key errors: all mean "not a scene we can read"
        raise ScriptError(f"cannot read scene {path}: {type(exc).__name__}: {exc}")
    if scene.camera is None:
        raise ScriptError(f"scene {path} has no camera")
    cam = scene.camera
    if int(cam.resolution_x) < 1 or int(cam.resolution_y) < 1:
        raise ScriptError(f"scene {path}: camera resolution must be >= 1 x 1, got "
                          f"{cam.resolution_x} x {cam.resolution_y}")
    meshes = [m for m in scene.meshes if m.triangles.shape[0] > 0]
    if not meshes:
        raise ScriptError(f"scene {path} has no mesh with triangles")
    if not any(mat.image is not None for mat in scene.materials):
        raise ScriptError(f"scene {path} has no image texture: the Cycles bench compares texture filtering "
                          f"and needs at least one textured material")
    for m in meshes:
        if m.material_index.min() < 0 or m.material_index.max() >= len(scene.materials):
            raise ScriptError(f"scene {path}: mesh {m.name!r} uses material index {int(m.material_index.max())} "
                              f"but the scene has {len(scene.materials)} materials")
    return scene


# ------------------------------------------------------------------ bpy scene
def texture_rgba(texture):
    """The texture's colour as float32 (H, W, 4) for a Blender float image: channels 1 -> grey,
    2 -> grey (+ alpha, dropped), 3 -> RGB, 4 -> RGB (+ alpha, dropped); alpha set to 1; rows kept."""
    import numpy as np

    px = np.asarray(texture.pixels, dtype=np.float64)
    if px.ndim == 2:
        px = px[:, :, None]
    rgba = np.ones(px.shape[:2] + (4,), dtype=np.float32)
    rgba[..., :3] = px[..., :3] if px.shape[2] >= 3 else px[..., :1]
    return rgba, px.shape[2] in (2, 4) and bool((px[..., -1] < 1.0).any())


def _single_shader_material(bpy, name, shader_type, output, colour_input, colour, image, interpolation,
                            extension, uv_map=None):
    """A material whose only shader is a *shader_type* node (its *output* to the Surface),
    its *colour_input* fed by an Image Texture node on *image* (*interpolation*,
    *extension*, optionally a UV Map node for *uv_map*), or set to the RGBA *colour*
    when *image* is None. Returns ``(material, shader node)``."""
    bmat = bpy.data.materials.new(name)
    bmat.use_nodes = True
    nodes, links = bmat.node_tree.nodes, bmat.node_tree.links
    for node in list(nodes):
        nodes.remove(node)
    out = nodes.new("ShaderNodeOutputMaterial")
    shader = nodes.new(shader_type)
    links.new(shader.outputs[output], out.inputs["Surface"])
    if image is None:
        shader.inputs[colour_input].default_value = tuple(colour)
        return bmat, shader
    node = nodes.new("ShaderNodeTexImage")
    node.image = image
    node.interpolation = interpolation
    node.extension = extension
    links.new(node.outputs["Color"], shader.inputs[colour_input])
    if uv_map is not None:
        uvn = nodes.new("ShaderNodeUVMap")
        uvn.uv_map = uv_map
        links.new(uvn.outputs["UV"], node.inputs["Vector"])
    return bmat, shader


def emission_material(bpy, name, image=None, color=(1.0, 1.0, 1.0, 1.0), strength=1.0, interpolation="Closest",
                      extension="REPEAT", uv_map=None):
    """A material whose only shader is Emission (*strength*), coloured by an Image Texture
    node on *image* (with *interpolation*, *extension* and optionally a UV Map node for
    *uv_map*), or by the plain RGBA *color* when *image* is None."""
    bmat, em = _single_shader_material(bpy, name, "ShaderNodeEmission", "Emission", "Color", color, image,
                                       interpolation, extension, uv_map)
    em.inputs["Strength"].default_value = float(strength)
    return bmat


def diffuse_material(bpy, name, image=None, color=(0.8, 0.8, 0.8, 1.0), extension="REPEAT",
                     interpolation="Closest"):
    """A material whose only shader is a Diffuse BSDF (roughness 0: Lambert), coloured by
    an Image Texture node on *image* (with *extension* and *interpolation*), or by the plain
    RGBA *color* when *image* is None. No specular lobe, unlike a Principled BSDF."""
    bmat, bsdf = _single_shader_material(bpy, name, "ShaderNodeBsdfDiffuse", "BSDF", "Color", color, image,
                                         interpolation, extension)
    bsdf.inputs["Roughness"].default_value = 0.0
    return bmat


def principled_material(bpy, name, mat, image=None, extension="REPEAT", interpolation="Closest"):
    """A Principled BSDF material with core material *mat*'s constant parameters (metallic,
    roughness, IOR, specular IOR level and tint, emission colour, multiscatter or single GGX),
    its Base Color from an Image Texture node on *image* (with *extension* and
    *interpolation*), or from *mat*'s base colour when *image* is None."""
    import numpy as np

    color = tuple(float(c) for c in np.asarray(mat.base_color, dtype=np.float64)[:3]) + (1.0,)
    bmat, bsdf = _single_shader_material(bpy, name, "ShaderNodeBsdfPrincipled", "BSDF", "Base Color", color,
                                         image, interpolation, extension)
    bsdf.distribution = "MULTI_GGX" if mat.glossy_multiscatter else "GGX"
    values = {"Metallic": mat.metallic, "Roughness": mat.roughness, "IOR": mat.ior,
              "Specular IOR Level": mat.specular_ior_level}
    for socket, value in values.items():
        bsdf.inputs[socket].default_value = float(value)
    tint = np.asarray(mat.specular_tint, dtype=np.float64).reshape(-1)[:3]
    bsdf.inputs["Specular Tint"].default_value = tuple(float(c) for c in tint) + (1.0,)
    emission = np.asarray(mat.emission_color, dtype=np.float64).reshape(-1)[:3]
    bsdf.inputs["Emission Color"].default_value = tuple(float(c) for c in emission) + (1.0,)
    bsdf.inputs["Emission Strength"].default_value = float(mat.emission_strength) if emission.any() else 0.0
    return bmat


def make_material(bpy, mat, index):
    """The Cycles material of core material *mat*: Emission (EMISSION), Diffuse BSDF
    (DIFFUSE) or Principled BSDF (PRINCIPLED, Blender 4.x sockets), coloured by an image
    texture of the material's interpolation or its base colour."""
    name = f"bench_{index}_{mat.name}"
    diffuse = mat.shading == "DIFFUSE"
    if mat.shading == "PRINCIPLED" and mat.image is None:
        return principled_material(bpy, name, mat)
    if mat.image is None:
        color = tuple(float(c) for c in mat.base_color[:3]) + (1.0,)
        if diffuse:
            return diffuse_material(bpy, name, color=color)
        return emission_material(bpy, name, color=color, strength=mat.emission_strength)
    tex = mat.image.texture
    rgba, has_alpha = texture_rgba(tex)
    if has_alpha or float(mat.alpha) < 1.0:
        print(f"{PROG}: warning: material {mat.name!r}: alpha is ignored, Cycles renders the surface opaque",
              file=sys.stderr)
    h, w = rgba.shape[:2]
    image = bpy.data.images.new(f"bench_tex_{index}", w, h, alpha=True, float_buffer=True)
    image.pixels.foreach_set(rgba.reshape(-1))
    image.update()
    # Cycles' own lookup of the node's interpolation: Linear is the bilinear interpolation (no
    # mip-maps on the CPU), anything else is read as Closest
    interpolation = "Linear" if mat.image.interpolation == "Linear" else "Closest"
    extension = WRAP_EXTENSIONS[tex.wrap]
    if diffuse:
        return diffuse_material(bpy, name, image, extension=extension, interpolation=interpolation)
    if mat.shading == "PRINCIPLED":
        return principled_material(bpy, name, mat, image, extension=extension, interpolation=interpolation)
    return emission_material(bpy, name, image, strength=mat.emission_strength, interpolation=interpolation,
                             extension=extension)


def build_scene(bpy, core):
    """Replace the current file with an empty one holding *core*'s meshes, materials and camera; return the scene."""
    import numpy as np
    from mathutils import Matrix

    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    cc = core.camera
    scene.render.resolution_x, scene.render.resolution_y = int(cc.resolution_x), int(cc.resolution_y)
    scene.render.resolution_percentage = 100
    scene.render.pixel_aspect_x, scene.render.pixel_aspect_y = float(cc.pixel_aspect_x), float(cc.pixel_aspect_y)

    world = bpy.data.worlds.new("world")
    world.use_nodes = True
    wc = tuple(float(c) for c in np.asarray(core.world_color, dtype=np.float64).reshape(3))
    bg = world.node_tree.nodes.get("Background")
    if bg is not None:
        bg.inputs["Color"].default_value = wc + (1.0,)
        bg.inputs["Strength"].default_value = 1.0
    world.color = wc
    # camera rays see the world colour and it lights the surfaces (direct light, as parasat's world light)
    scene.world = world
    make_lights(bpy, scene, core)

    materials = [make_material(bpy, mat, k) for k, mat in enumerate(core.materials)]
    for src in core.meshes:
        tris = np.asarray(src.triangles, dtype=np.int64)
        if tris.shape[0] == 0:
            continue
        mesh = bpy.data.meshes.new(src.name)
        mesh.from_pydata([tuple(p) for p in np.asarray(src.positions, dtype=np.float64)], [],
                         [tuple(int(i) for i in t) for t in tris])
        if len(mesh.polygons) != tris.shape[0] or len(mesh.loops) != 3 * tris.shape[0]:
            raise ScriptError(f"mesh {src.name!r}: Blender kept {len(mesh.polygons)} of {tris.shape[0]} triangles")
        uv = mesh.uv_layers.new(name="UVMap")
        # from_pydata keeps the polygon order and each polygon's corner order: loop 3 t + c is corner c of triangle t
        uv.data.foreach_set("uv", np.asarray(src.uvs, dtype=np.float32).reshape(-1))
        uv.active_render = True  # Cycles reads the active_render layer
        for bmat in materials:
            mesh.materials.append(bmat)
        mesh.polygons.foreach_set("material_index", np.asarray(src.material_index, dtype=np.int32))
        normals = getattr(src, "normals", None)
        if normals is not None:  # smooth shading from the per-corner normals, as parasat interpolates them
            mesh.polygons.foreach_set("use_smooth", np.ones(tris.shape[0], dtype=bool))
            if hasattr(mesh, "use_auto_smooth"):  # Blender < 4.1 needs it for custom normals
                mesh.use_auto_smooth = True
            n = np.asarray(normals, dtype=np.float64).reshape(-1, 3)
            n = n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-30)
            mesh.normals_split_custom_set([tuple(v) for v in n])
        mesh.update()
        obj = bpy.data.objects.new(src.name, mesh)
        scene.collection.objects.link(obj)

    cam_data = bpy.data.cameras.new("Camera")
    cam_data.type = cc.type
    cam_data.lens = float(cc.lens)
    cam_data.ortho_scale = float(cc.ortho_scale)
    cam_data.sensor_width, cam_data.sensor_height = float(cc.sensor_width), float(cc.sensor_height)
    cam_data.sensor_fit = cc.sensor_fit
    cam_data.shift_x, cam_data.shift_y = float(cc.shift_x), float(cc.shift_y)
    cam_data.clip_start, cam_data.clip_end = float(cc.clip_start), float(cc.clip_end)
    cam = bpy.data.objects.new("Camera", cam_data)
    scene.collection.objects.link(cam)
    cam.matrix_world = Matrix([list(r) for r in np.asarray(cc.matrix_world, dtype=np.float64)])
    scene.camera = cam
    return scene


def make_lights(bpy, scene, core):
    """Cycles lights for the core scene's lights: same type, power (W, or W/m^2 for a sun),
    colour, transform and spot cone; sun angle and point/spot radius 0 (parasat's lights
    are ideal); they cast shadows, as parasat's shadow rays do."""
    from mathutils import Matrix
    import numpy as np

    for k, src in enumerate(core.lights):
        data = bpy.data.lights.new(f"light_{k}", type=src.type)
        data.energy = float(src.power)
        data.color = tuple(float(c) for c in src.color)
        if src.type == "SUN":
            data.angle = 0.0
        else:
            data.shadow_soft_size = 0.0
        if src.type == "SPOT":
            data.spot_size = float(src.spot_size)
            data.spot_blend = float(src.spot_blend)
        obj = bpy.data.objects.new(f"light_{k}", data)
        scene.collection.objects.link(obj)
        obj.matrix_world = Matrix([list(r) for r in np.asarray(src.matrix_world, dtype=np.float64)])


def setup_cycles(scene, seed, threads, adaptive_threshold=0.0):
    """Cycles settings of the box-filter estimand (see the module docstring) and the EXR readback format;
    *adaptive_threshold* > 0 turns on adaptive sampling with that noise threshold (samples are the maximum)."""
    scene.render.engine = "CYCLES"
    c = scene.cycles
    c.device = "CPU"
    c.use_adaptive_sampling = adaptive_threshold > 0.0
    if adaptive_threshold > 0.0:
        c.adaptive_threshold = float(adaptive_threshold)
        c.adaptive_min_samples = 0  # Cycles' automatic minimum
    c.use_denoising = False  # Debian's 3.4 has no OpenImageDenoise
    c.pixel_filter_type = "BOX"
    c.filter_width = 1.0
    c.max_bounces = 0
    c.seed = int(seed)
    c.use_animated_seed = False
    scene.render.film_transparent = True
    scene.render.use_motion_blur = False
    scene.render.use_persistent_data = False
    if threads:
        scene.render.threads_mode = "FIXED"
        scene.render.threads = int(threads)
    else:
        scene.render.threads_mode = "AUTO"
    vs = scene.view_settings
    vs.view_transform = "Standard"
    vs.look = "None"
    vs.exposure = 0.0
    vs.gamma = 1.0
    settings = scene.render.image_settings
    settings.file_format = "OPEN_EXR"
    settings.color_depth = "32"
    settings.color_mode = "RGBA"
    settings.exr_codec = "ZIP"  # lossless


def render_once(bpy, samples):
    """One Cycles render at *samples*; returns the wall seconds of ``bpy.ops.render.render()``."""
    bpy.context.scene.cycles.samples = int(samples)
    t0 = time.perf_counter()
    bpy.ops.render.render(write_still=False)
    return time.perf_counter() - t0


def read_result(bpy, scene, path):
    """The last render as float64 (H, W, 4), linear, row 0 bottom (via a 32-bit float EXR at *path*)."""
    import numpy as np

    result = bpy.data.images.get("Render Result")
    if result is None:
        raise ScriptError("Cycles produced no Render Result")
    result.save_render(path, scene=scene)
    img = bpy.data.images.load(path, check_existing=False)
    try:
        w, h = img.size
        if (w, h) != (scene.render.resolution_x, scene.render.resolution_y) or img.channels != 4:
            raise ScriptError(f"render read back as {w} x {h} x {img.channels}, expected "
                              f"{scene.render.resolution_x} x {scene.render.resolution_y} x 4")
        px = np.empty(w * h * 4, dtype=np.float32)
        img.pixels.foreach_get(px)
    finally:
        bpy.data.images.remove(img)
        os.remove(path)
    return px.reshape(h, w, 4).astype(np.float64)


def write_result(path, arrays):
    """``np.savez`` *arrays* to *path* atomically (:func:`parasat.commit.write_atomic`)."""
    import numpy as np

    import_parasat()
    from parasat.commit import write_atomic
    from parasat.errors import OutputError

    def write(tmp):
        with open(tmp, "wb") as fh:
            np.savez(fh, **arrays)

    try:
        write_atomic(path, write)
    except OutputError as exc:
        raise ScriptError(str(exc))


def run(a, progress_out):
    """Build the scene, render the series and write the result; *progress_out* gets the PROGRESS lines."""
    import numpy as np

    core = load_scene(a.scene)
    try:
        import bpy
    except ImportError as exc:
        raise ScriptError(f"cannot import bpy ({exc}): run this script with a Python that has pip bpy "
                          f"(pip install bpy==4.5.4 'numpy<2', e.g. the project's .venv/bin/python) or as "
                          f"`blender -b --python-exit-code 1 -P {os.path.relpath(__file__)} -- ARGS`")
    scene = build_scene(bpy, core)
    setup_cycles(scene, a.seed, a.threads, a.adaptive_threshold)
    total = 1 + len(a.samples) * a.repeats
    done = 0

    def tick():
        nonlocal done
        done += 1
        progress_out.write(f"PROGRESS {done} {total}\n")
        progress_out.flush()

    tmpdir = tempfile.mkdtemp(prefix="bench_cycles-")
    try:
        render_once(bpy, 1)  # warm-up: kernel and image loading, not timed
        tick()
        times = np.empty((len(a.samples), a.repeats), dtype=np.float64)
        h, w = scene.render.resolution_y, scene.render.resolution_x
        images = np.empty((len(a.samples), h, w, 4), dtype=np.float32)
        for i, n in enumerate(a.samples):
            for r in range(a.repeats):
                times[i, r] = render_once(bpy, n)
                if r == 0:
                    images[i] = read_result(bpy, scene, os.path.join(tmpdir, f"render_{n}.exr"))
                tick()
    finally:
        shutil.rmtree(tmpdir, ignore_errors=True)
    write_result(a.out, {"samples": np.asarray(a.samples, dtype=np.int64), "times": times, "images": images,
                         "blender_version": np.array(bpy.app.version_string), "threads": np.int64(scene.render.threads),
                         "device": np.array("CPU"), "seed": np.int64(a.seed)})


def claim_stdout():
    """Keep standard output for the PROGRESS lines: return a line-buffered file on a copy of it and point
    descriptor 1 (Blender's, Cycles' and Python's prints) at standard error."""
    sys.stdout.flush()
    fd = os.dup(1)
    os.dup2(2, 1)
    return os.fdopen(fd, "w", buffering=1)


def main(argv=None):
    """Entry point; returns the exit status (0 ok, 1 error, 2 bad arguments)."""
    try:
        a = parse_args(script_args(argv))
    except ScriptError as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr, flush=True)
        return 1
    except SystemExit as exc:  # argparse: message already printed
        return int(exc.code or 0)
    progress_out = claim_stdout()
    try:
        run(a, progress_out)
    except ScriptError as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr, flush=True)
        return 1
    except KeyboardInterrupt:
        print(f"{PROG}: error: interrupted", file=sys.stderr, flush=True)
        return 1
    except Exception as exc:
        import traceback

        traceback.print_exc()
        print(f"{PROG}: error: {type(exc).__name__}: {exc}", file=sys.stderr, flush=True)
        return 1
    finally:
        progress_out.flush()
    return 0


if __name__ == "__main__":
    status = main()
    sys.stdout.flush()
    sys.stderr.flush()
    if not IN_BLENDER and "bpy" in sys.modules:
        # pip bpy can deadlock in its static destructors at interpreter exit (tests/conftest.py): leave directly
        os._exit(status)
    if status or not IN_BLENDER:
        sys.exit(status)
