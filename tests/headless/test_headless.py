"""The headless scripts in the real Blender binary (blender_scripts/*.py)."""
import os
import sys
import zipfile

import numpy as np
import pytest

from headless_helpers import REPO, run_blender, script


def read_exr(path):
    from parasat.imageio import read_image

    return read_image(str(path), colorspace="linear")


def test_demo_scene_content(demo_blend, tmp_path):
    probe = tmp_path / "probe.py"
    probe.write_text(
        "import bpy\n"
        "s = bpy.context.scene\n"
        "ob = bpy.context.view_layer.objects.active\n"
        "mat = ob.material_slots[0].material\n"
        "tex = [n for n in mat.node_tree.nodes if n.type == 'TEX_IMAGE'][0]\n"
        "print('RESULT', ob.name, s.camera.name, s.render.resolution_x, s.render.resolution_y, tex.interpolation,"
        " tex.extension, tex.image.packed_file is not None, tex.image.size[0],"
        " max(l.uv[0] for l in ob.data.uv_layers.active.data))\n")
    proc = run_blender("-P", probe, blend=demo_blend)
    assert proc.returncode == 0, proc.stderr
    line = [l for l in proc.stdout.splitlines() if l.startswith("RESULT")][0].split()
    assert line[1:9] == ["CheckerPlane", "Camera", "64", "36", "Closest", "REPEAT", "True", "128"]
    assert float(line[9]) == pytest.approx(50.0)


def test_render_writes_exr_with_sane_values(demo_blend, tmp_path):
    out = tmp_path / "out.exr"
    proc = run_blender("-P", script("render.py"), "--", "--out", out, "--filter", "msat", "--sub", 2, 4, "--k", 0.5,
                       "--res", 64, 36, "--frame", 1, "--jacobian", "analytic", blend=demo_blend)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "parasat render plan:" in proc.stdout and "parasat render time:" in proc.stdout
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.exr"]
    img = read_exr(out)
    assert img.shape == (36, 64, 4) and np.all(np.isfinite(img))
    rgb = img[..., :3]
    assert rgb.min() >= -1e-6 and rgb.max() <= 1 + 1e-6
    np.testing.assert_allclose(img[..., 3], 1.0)
    # grey world: R = G = B everywhere (black/white checker, black world)
    np.testing.assert_allclose(rgb[..., 0], rgb[..., 1], atol=1e-6)
    # the top rows look above the horizon: black world; the bottom rows are near checker squares
    assert rgb[-3:].max() <= 1e-6
    bottom = rgb[:4, :, 0]
    assert bottom.max() > 0.9 and bottom.min() < 0.1
    # towards the horizon the checker averages out to grey (anti-aliasing), not to black/white noise
    horizon_rows = [j for j in range(36) if rgb[j].max() > 0][-2:]
    near_horizon = rgb[horizon_rows[0], 16:48, 0]
    assert abs(near_horizon.mean() - 0.5) < 0.15 and near_horizon.std() < 0.2


def test_export_scene_renders_the_same_without_blender(demo_blend, tmp_path):
    from parasat.render import render
    from parasat.scene import load_scene

    npz = tmp_path / "scene.npz"
    proc = run_blender("-P", script("export_scene.py"), "--", "--out", npz, "--res", 32, 18, blend=demo_blend)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    out = tmp_path / "out.exr"
    proc = run_blender("-P", script("render.py"), "--", "--out", out, "--filter", "sat", "--res", 32, 18,
                       blend=demo_blend)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    scene = load_scene(npz)
    assert (scene.camera.resolution_x, scene.camera.resolution_y) == (32, 18)
    ours = render(scene, "sat").image
    np.testing.assert_allclose(read_exr(out), ours, atol=1e-6)


def test_render_py_takes_the_render_settings_as_parasat_render_does(demo_blend, tmp_path):
    """The settings' flags of render.py are parasat render's (one declaration): the same flags
    on the exported scene give the same image, and the plan lists them; bad ones exit 2."""
    from parasat import cli

    flags = ["--filter", "msat", "--tolerance", "0.03", "--staircase-tolerance", "0.03", "--no-split", "--tile", "16",
             "--magnification", "bilinear", "--sub", "8", "4"]
    npz, out, ref = tmp_path / "scene.npz", tmp_path / "out.exr", tmp_path / "ref.exr"
    proc = run_blender("-P", script("export_scene.py"), "--", "--out", npz, "--res", 32, 18, blend=demo_blend)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    proc = run_blender("-P", script("render.py"), "--", "--out", out, "--res", 32, 18, *flags, blend=demo_blend)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    line = next(x for x in proc.stdout.splitlines() if x.startswith("  settings "))
    for part in ("tolerance=0.03", "staircase_tolerance=0.03", "split=False", "tile_size=16",
                 "magnification=bilinear", "subdivisions=(8, 4)"):
        assert part in line, (part, line)
    assert cli.main(["render", str(npz), *flags, "-q", "--out", str(ref)]) == 0
    np.testing.assert_allclose(read_exr(out), read_exr(ref), atol=1e-6, rtol=0)
    for bad, needle in ((["--tolerance", "2"], "--tolerance: render setting: tolerance must be None or a finite"),
                        (["--ewa-alpha", "3"], "--ewa-alpha: option alpha=3.0 applies only to filter method(s) ewa")):
        proc = run_blender("-P", script("render.py"), "--", "--out", tmp_path / "bad.exr", *bad, blend=demo_blend)
        assert proc.returncode == 2 and needle in proc.stderr, proc.stderr
        assert not (tmp_path / "bad.exr").exists()


def test_help_exits_zero(blender_version):
    proc = run_blender("-P", script("render.py"), "--", "--help")
    assert proc.returncode == 0, proc.stderr
    for option in ("--out", "--object", "--filter", "--sub", "--k", "--res", "--frame", "--jacobian"):
        assert option in proc.stdout


@pytest.mark.parametrize("args, code, message", [
    (["--out", "{tmp}/o.exr", "--filter", "fancy"], 2, "invalid choice: 'fancy'"),
    (["--filter", "msat"], 2, "the following arguments are required: --out"),
    (["--out", "{tmp}/o.exr", "--res", "0", "10"], 2, "--res W H must be >= 1"),
    (["--out", "{tmp}/o.exr", "--object", "Nope"], 1, "no object called 'Nope'"),
    (["--out", "{tmp}/o.exr", "--object", "Camera"], 1, "active object 'Camera' is a camera, not a mesh"),
    (["--out", "{tmp}/missing_dir/o.exr"], 1, "does not exist"),
    (["--out", "{tmp}"], 1, "is a directory"),
    (["--out", "{tmp}/o.exr", "--res", "9000", "9000"], 1, "exceeds parasat's memory limit"),
])
def test_bad_inputs_fail_with_message_and_leave_nothing(demo_blend, tmp_path, args, code, message):
    args = [a.replace("{tmp}", str(tmp_path)) for a in args]
    proc = run_blender("-P", script("render.py"), "--", *args, blend=demo_blend)
    assert proc.returncode == code, proc.stdout + proc.stderr
    assert message in proc.stderr
    assert list(tmp_path.iterdir()) == []


def test_missing_image_file_fails(tmp_path, blender_version):
    blend = tmp_path / "broken.blend"
    make = tmp_path / "make.py"
    make.write_text(
        "import sys, bpy\n"
        f"sys.path.insert(0, {os.path.join(REPO, 'blender_scripts')!r})\n"
        "import make_demo_scene\n"
        "make_demo_scene.build_demo_scene((16, 9), pack=False)\n"
        "img = bpy.data.images['checker']\n"
        "img.source = 'FILE'\n"
        f"img.filepath = {str(tmp_path / 'gone.png')!r}\n"
        f"bpy.ops.wm.save_as_mainfile(filepath={str(blend)!r})\n")
    proc = run_blender("-P", make)
    assert proc.returncode == 0, proc.stderr
    out = tmp_path / "o.exr"
    proc = run_blender("-P", script("render.py"), "--", "--out", out, blend=blend)
    assert proc.returncode == 1 and "gone.png' is missing" in proc.stderr
    assert not out.exists()


def test_legacy_install_of_the_built_zip(tmp_path, blender_version):
    """`make addon`'s zip installs in Blender 3.4 as a legacy add-on; the core comes from the bundled wheel."""
    import subprocess

    dist = tmp_path / "dist"
    proc = subprocess.run([sys.executable, os.path.join(REPO, "addon", "build_addon.py"), "--dist", str(dist)],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    (archive,) = dist.iterdir()
    probe = tmp_path / "install.py"
    probe.write_text(
        "import sys, bpy, addon_utils\n"
        f"bpy.ops.preferences.addon_install(filepath={str(archive)!r})\n"
        "mod = addon_utils.enable('parasat_addon', default_set=False)\n"
        "import parasat\n"
        "print('RESULT', mod is not None, hasattr(bpy.ops.parasat, 'render'), parasat.__file__)\n"
        "addon_utils.enable('parasat_addon', default_set=True)\n"
        "# the headless scripts switch an installed copy off before loading the checkout's add-on\n"
        f"sys.path.insert(0, {os.path.join(REPO, 'blender_scripts')!r})\n"
        "import _common\n"
        "_common.enable_addon()\n"
        "print('SWITCHED', addon_utils.check('parasat_addon')[1], bpy.types.PARASAT_OT_render.__module__)\n"
        "_common.disable_addon()\n")
    env = {"BLENDER_USER_SCRIPTS": str(tmp_path / "scripts"), "BLENDER_USER_CONFIG": str(tmp_path / "config")}
    proc = run_blender("-P", probe, env=env)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    line = [l for l in proc.stdout.splitlines() if l.startswith("RESULT")][0].split()
    assert line[1:3] == ["True", "True"]
    assert ".whl" in line[3] and line[3].startswith(str(tmp_path / "scripts")), line[3]
    switched = [l for l in proc.stdout.splitlines() if l.startswith("SWITCHED")][0]
    assert switched == "SWITCHED False addon.operators", switched


def test_blender_34_principled_materials_and_lights_export(tmp_path, blender_version):
    """3.x socket names (Principled 'Emission'), a sun light and a world colour, read by the real binary."""
    from parasat.scene import load_scene

    blend = tmp_path / "principled.blend"
    make = tmp_path / "make.py"
    make.write_text(
        "import sys, bpy\n"
        f"sys.path.insert(0, {os.path.join(REPO, 'blender_scripts')!r})\n"
        "import make_demo_scene\n"
        "scene, plane, camera = make_demo_scene.build_demo_scene((16, 9))\n"
        "img = bpy.data.images['checker']\n"
        "def principled(name, emit):\n"
        "    mat = bpy.data.materials.new(name)\n"
        "    mat.use_nodes = True\n"
        "    nt = mat.node_tree\n"
        "    bsdf = [n for n in nt.nodes if n.type == 'BSDF_PRINCIPLED'][0]\n"
        "    tex = nt.nodes.new('ShaderNodeTexImage')\n"
        "    tex.image = img\n"
        "    if emit:\n"
        "        bsdf.inputs['Base Color'].default_value = (0, 0, 0, 1)\n"
        "        sock = bsdf.inputs.get('Emission Color') or bsdf.inputs['Emission']\n"
        "        bsdf.inputs['Emission Strength'].default_value = 2.5\n"
        "        nt.links.new(tex.outputs['Color'], sock)\n"
        "    else:\n"
        "        nt.links.new(tex.outputs['Color'], bsdf.inputs['Base Color'])\n"
        "    return mat\n"
        "plane.data.materials[0] = principled('emit', True)\n"
        "other = plane.copy(); other.data = plane.data.copy(); other.name = 'Lit'\n"
        "scene.collection.objects.link(other)\n"
        "other.data.materials[0] = principled('lit', False)\n"
        "sun = bpy.data.objects.new('Sun', bpy.data.lights.new('Sun', 'SUN'))\n"
        "sun.data.energy = 4.0\n"
        "scene.collection.objects.link(sun)\n"
        "scene.world.node_tree.nodes['Background'].inputs['Color'].default_value = (0.1, 0.2, 0.3, 1)\n"
        f"bpy.ops.wm.save_as_mainfile(filepath={str(blend)!r})\n")
    proc = run_blender("-P", make)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    for obj, shading, strength in (("CheckerPlane", "EMISSION", 2.5), ("Lit", "PRINCIPLED", 1.0)):
        npz = tmp_path / f"{obj}.npz"
        proc = run_blender("-P", script("export_scene.py"), "--", "--out", npz, "--object", obj, "--occluders", "none",
                           blend=blend)  # each plane alone: the other lies on top of it
        assert proc.returncode == 0, proc.stdout + proc.stderr
        scene = load_scene(npz)
        (mat,) = scene.materials
        assert mat.shading == shading and mat.emission_strength == pytest.approx(strength)
        assert mat.image is not None and mat.image.texture.shape == (128, 128, 3)
        if shading == "PRINCIPLED":  # Blender 3.4's names: Specular 0.5 -> IOR level 0.5 at IOR 1.5, GGX
            assert (mat.metallic, mat.roughness, mat.ior, mat.specular_ior_level) == pytest.approx((0, 0.5, 1.5, 0.5))
            assert not mat.glossy_multiscatter
        assert [(l.type, l.power) for l in scene.lights] == [("SUN", pytest.approx(4.0))]
        np.testing.assert_allclose(scene.world_color, [0.1, 0.2, 0.3], atol=1e-6)


def test_occluders_option_of_render_and_export(tmp_path, blender_version):
    """--occluders in the real binary: export stores the cube as a holdout (or leaves it out), render.py agrees."""
    from parasat.render import render
    from parasat.scene import load_scene

    blend = tmp_path / "occluded.blend"
    make = tmp_path / "make.py"
    make.write_text(
        "import sys, bpy\n"
        f"sys.path.insert(0, {os.path.join(REPO, 'blender_scripts')!r})\n"
        "import make_demo_scene\n"
        "scene, plane, camera = make_demo_scene.build_demo_scene((32, 18))\n"
        "loc = camera.location\n"
        "bpy.ops.mesh.primitive_cube_add(size=1.0, location=(loc.x, loc.y + 6.0, 0.5))\n"
        "bpy.context.view_layer.objects.active = plane\n"
        f"bpy.ops.wm.save_as_mainfile(filepath={str(blend)!r})\n")
    proc = run_blender("-P", make)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    scenes = {}
    for mode in ("none", "holdout"):
        npz = tmp_path / f"{mode}.npz"
        proc = run_blender("-P", script("export_scene.py"), "--", "--out", npz, "--occluders", mode, blend=blend)
        assert proc.returncode == 0, proc.stdout + proc.stderr
        scenes[mode] = load_scene(npz)
    assert [m.holdout for m in scenes["none"].meshes] == [False]
    assert [(m.name, m.holdout) for m in scenes["holdout"].meshes] == [("CheckerPlane", False), ("Cube", True)]
    out = tmp_path / "holdout.exr"
    proc = run_blender("-P", script("render.py"), "--", "--out", out, "--filter", "sat", "--occluders", "holdout",
                       blend=blend)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "holdout (hides what is behind it" in proc.stdout
    ours = render(scenes["holdout"], "sat")
    assert ours.stats["pixels_holdout"] > 0
    theirs = read_exr(out)
    # the same renderer on the same scene; a few edge pixels may take the other side of
    # a discrete rule (a cell resolved exactly or by 16 x 16 points) from float rounding
    # of the geometry between the two routes (measured: 8 values in 576 pixels, <= 5.8e-3)
    diff = np.abs(theirs - ours.image)
    off = (diff.max(axis=2) > 1e-6).sum()
    assert diff.mean() < 1e-4 and diff.max() < 2e-2 and off <= 0.02 * diff[..., 0].size, (diff.max(), off)
    proc = run_blender("-P", script("render.py"), "--", "--out", out, "--occluders", "hide", blend=blend)
    assert proc.returncode == 2
