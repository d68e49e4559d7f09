"""`make addon` packaging: the core wheel, the zip, the manifest, and installing it as a 4.2+ extension."""
import base64
import csv
import hashlib
import io
import os
import shutil
import subprocess
import sys
import textwrap
import zipfile

import pytest

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
BUILD = os.path.join(REPO, "addon", "build_addon.py")


def build(dist, script=BUILD):
    return subprocess.run([sys.executable, script, "--dist", str(dist)], capture_output=True, text=True,
                          timeout=120)


@pytest.fixture(scope="module")
def archive(tmp_path_factory):
    dist = tmp_path_factory.mktemp("dist")
    proc = build(dist)
    assert proc.returncode == 0, proc.stderr
    (path,) = dist.iterdir()
    return path


def test_zip_layout(archive):
    import tomllib

    assert archive.name == "parasat_addon-0.1.0.zip"
    with zipfile.ZipFile(archive) as zf:
        names = zf.namelist()
        manifest = tomllib.loads(zf.read("parasat_addon/blender_manifest.toml").decode())
        init = zf.read("parasat_addon/__init__.py").decode()
    assert all(n.startswith("parasat_addon/") for n in names)
    for needed in ("__init__.py", "blender_manifest.toml", "operators.py", "panel.py",
                   "properties.py", "output.py", "exr.py", "core_import.py", "LICENSE"):
        assert f"parasat_addon/{needed}" in names
    # the extract package, every module of it
    extract_sources = sorted(n for n in os.listdir(os.path.join(REPO, "addon", "extract")) if n.endswith(".py"))
    assert "__init__.py" in extract_sources and "materials.py" in extract_sources
    assert sorted(n[len("parasat_addon/extract/"):] for n in names
                  if n.startswith("parasat_addon/extract/")) == extract_sources
    assert "parasat_addon/build_addon.py" not in names and not any("__pycache__" in n for n in names)
    wheels = [n for n in names if n.endswith(".whl")]
    assert wheels == ["parasat_addon/wheels/parasat-0.1.0-py3-none-any.whl"]
    assert manifest["wheels"] == ["./wheels/parasat-0.1.0-py3-none-any.whl"]
    assert manifest["id"] == "parasat_addon" and manifest["blender_version_min"] == "4.2.0"
    assert "bl_info" in init and '"blender": (3, 4, 0)' in init
    assert not any("numpy" in n for n in names)


def test_manifest_validates_with_blenders_own_validator(archive):
    bpy = pytest.importorskip("bpy")
    cli = os.path.join(bpy.utils.system_resource("SCRIPTS"), "addons_core", "bl_pkg", "cli", "blender_ext.py")
    assert os.path.isfile(cli)
    for source in (str(archive), os.path.join(REPO, "addon")):  # the zip and the manifest's own folder
        proc = subprocess.run([sys.executable, cli, "validate", source], capture_output=True, text=True,
                              timeout=120)
        assert proc.returncode == 0, proc.stdout + proc.stderr
        assert "Success" in proc.stdout


def test_wheel_is_valid_and_imports_from_the_zip(archive, tmp_path):
    with zipfile.ZipFile(archive) as zf:
        data = zf.read("parasat_addon/wheels/parasat-0.1.0-py3-none-any.whl")
    whl = tmp_path / "parasat-0.1.0-py3-none-any.whl"
    whl.write_bytes(data)
    with zipfile.ZipFile(whl) as wz:
        record = list(csv.reader(io.StringIO(wz.read("parasat-0.1.0.dist-info/RECORD").decode())))
        for name, digest, size in record:
            if not digest:
                continue
            body = wz.read(name)
            expected = "sha256=" + base64.urlsafe_b64encode(hashlib.sha256(body).digest()).rstrip(b"=").decode()
            assert digest == expected and int(size) == len(body), name
        metadata = wz.read("parasat-0.1.0.dist-info/METADATA").decode()
        assert "Requires-Dist: numpy" in metadata and "Root-Is-Purelib: true" in wz.read(
            "parasat-0.1.0.dist-info/WHEEL").decode()
        sources = {n for n in wz.namelist() if n.endswith(".py")}
    core_sources = {os.path.relpath(os.path.join(d, f), os.path.join(REPO, "core")).replace(os.sep, "/")
                    for d, _, fs in os.walk(os.path.join(REPO, "core", "parasat")) for f in fs if f.endswith(".py")}
    assert sources == core_sources
    # zip import, as a legacy (3.4) install does it: no pip, the wheel itself on sys.path
    code = (f"import sys; sys.path.insert(0, {str(whl)!r}); import parasat, parasat.scene, parasat.render; "
            "print(parasat.__file__)")
    proc = subprocess.run([sys.executable, "-S", "-c", code], capture_output=True, text=True, timeout=120,
                          env={"PYTHONPATH": os.path.dirname(os.path.dirname(__import__("numpy").__file__))})
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip().startswith(str(whl))


def test_version_mismatch_is_refused(tmp_path):
    fake = tmp_path / "repo"
    shutil.copytree(os.path.join(REPO, "addon"), fake / "addon", ignore=shutil.ignore_patterns("wheels", "__pycache__"))
    shutil.copytree(os.path.join(REPO, "core"), fake / "core",
                    ignore=shutil.ignore_patterns("__pycache__", "*.egg-info"))
    manifest = fake / "addon" / "blender_manifest.toml"
    manifest.write_text(manifest.read_text().replace('version = "0.1.0"', 'version = "0.2.0"'))
    proc = build(tmp_path / "dist", script=str(fake / "addon" / "build_addon.py"))
    assert proc.returncode == 1 and "differs from blender_manifest.toml version '0.2.0'" in proc.stderr
    assert not (tmp_path / "dist").exists()


def test_installs_and_renders_as_a_blender_4_extension(archive, tmp_path):
    """Install from Disk as an extension (pip bpy 4.5, throw-away user resources), then render with it."""
    pytest.importorskip("bpy")
    script = tmp_path / "install.py"
    script.write_text(textwrap.dedent(f"""
        import sys, bpy, addon_utils, numpy as np
        sys.path.insert(0, {os.path.join(REPO, "tests", "addon")!r})
        bpy.ops.wm.read_homefile(use_factory_startup=True, use_empty=True)
        r = bpy.ops.extensions.package_install_files(filepath={str(archive)!r}, repo="user_default",
                                                     enable_on_install=True)
        assert r == {{"FINISHED"}}, r
        import parasat
        from addon_helpers import textured_scene
        textured_scene(resolution=(16, 12))
        assert bpy.ops.parasat.render() == {{"FINISHED"}}
        img = bpy.data.images["parasat_render"]
        print("RESULT", parasat.__file__, tuple(img.size), bool(img.get("parasat_owned")))
        addon_utils.disable("bl_ext.user_default.parasat_addon", default_set=True)
    """))
    env = dict(os.environ, BLENDER_USER_RESOURCES=str(tmp_path / "res"))
    proc = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=300, env=env,
                          cwd=str(tmp_path))
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    line = [l for l in proc.stdout.splitlines() if l.startswith("RESULT")][0].split(maxsplit=1)[1]
    assert line.startswith(str(tmp_path / "res" / "extensions")), line  # the bundled wheel, installed by Blender
    assert line.endswith("(16, 12) True")


def test_build_needs_only_the_standard_library(tmp_path):
    """`python3 addon/build_addon.py` on a Python without numpy or the core installed (-S:
    no site-packages; -I: no PYTHONPATH, no user site)."""
    bare = [sys.executable, "-I", "-S"]
    assert subprocess.run(bare + ["-c", "import numpy"], capture_output=True).returncode != 0
    proc = subprocess.run(bare + [BUILD, "--dist", str(tmp_path / "dist")], capture_output=True, text=True,
                          timeout=120, cwd=str(tmp_path))
    assert proc.returncode == 0, proc.stderr
    (zip_path,) = (tmp_path / "dist").iterdir()
    with zipfile.ZipFile(zip_path) as zf:
        assert "parasat_addon/wheels/parasat-0.1.0-py3-none-any.whl" in zf.namelist()
    assert not [p for p in os.listdir(tmp_path / "dist") if p.startswith(".parasat-")]  # no temporaries left
