"""Build the installable add-on: ``python addon/build_addon.py [--dist DIR]`` (``make addon``).

1. Builds the parasat core (``core/``) into a pure-Python wheel
   ``addon/wheels/parasat-<core version>-py3-none-any.whl`` (standard wheel layout:
   the package, ``*.dist-info`` with METADATA, WHEEL, entry points and a RECORD of
   sha256 hashes). Built here with :mod:`zipfile`, so no network or build backend is
   needed; numpy is a dependency in METADATA and is not bundled (Blender ships it).
2. Checks that ``blender_manifest.toml`` (version, ``wheels``) and ``bl_info``
   agree with what was built.
3. Writes ``<dist>/parasat_addon-<version>.zip`` with one top-level folder
   ``parasat_addon/``: Blender 4.2+ finds the manifest in it (extension install) and
   Blender 3.4+ installs the folder as a legacy add-on (``bl_info``).

Exits with status 1 and a message on any inconsistency.
"""
from __future__ import annotations

import argparse
import ast
import base64
import hashlib
import os
import sys
import tomllib
import zipfile

ADDON_DIR = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.dirname(ADDON_DIR)
CORE = os.path.join(REPO, "core")
PACKAGE_DIR_IN_ZIP = "parasat_addon"
#: Files of addon/ that are not part of the installed add-on.
EXCLUDE = {"build_addon.py"}
#: Fixed timestamp for reproducible archives (1980-01-01 is the zip epoch).
ZIP_DATE = (1980, 1, 1, 0, 0, 0)


class BuildError(Exception):
    """Inconsistent sources; the message says what to fix."""


def _zip_write(zf: zipfile.ZipFile, arcname: str, data: bytes) -> None:
    info = zipfile.ZipInfo(arcname, date_time=ZIP_DATE)
    info.compress_type = zipfile.ZIP_DEFLATED
    info.external_attr = 0o644 << 16
    zf.writestr(info, data)


def _record_hash(data: bytes) -> str:
    digest = base64.urlsafe_b64encode(hashlib.sha256(data).digest()).rstrip(b"=").decode("ascii")
    return f"sha256={digest}"


def core_metadata() -> dict:
    """The ``[project]`` table of ``core/pyproject.toml``."""
    with open(os.path.join(CORE, "pyproject.toml"), "rb") as fh:
        return tomllib.load(fh)["project"]


def core_files():
    """``(arcname, path)`` of the core package's files (Python sources and ``py.typed``)."""
    files = []
    root = os.path.join(CORE, "parasat")
    for dirpath, dirnames, filenames in os.walk(root):
        dirnames[:] = sorted(d for d in dirnames if d != "__pycache__")
        for name in sorted(filenames):
            if name.endswith(".py") or name == "py.typed":
                path = os.path.join(dirpath, name)
                files.append((os.path.relpath(path, CORE).replace(os.sep, "/"), path))
    if not files:
        raise BuildError(f"no core sources under {root}")
    return files


def build_wheel(out_dir: str) -> str:
    """Write the core wheel into *out_dir* (removing older parasat wheels there); return its path."""
    meta = core_metadata()
    name, version = meta["name"], meta["version"]
    dist_info = f"{name}-{version}.dist-info"
    lines = ["Metadata-Version: 2.1", f"Name: {name}", f"Version: {version}",
             f"Summary: {meta.get('description', '')}", f"Requires-Python: {meta.get('requires-python', '>=3')}"]
    lines += [f"Requires-Dist: {dep}" for dep in meta.get("dependencies", [])]
    for extra, deps in sorted(meta.get("optional-dependencies", {}).items()):
        lines.append(f"Provides-Extra: {extra}")
        lines += [f'Requires-Dist: {dep}; extra == "{extra}"' for dep in deps]
    metadata = ("\n".join(lines) + "\n").encode("utf-8")
    wheel = b"Wheel-Version: 1.0\nGenerator: parasat build_addon.py\nRoot-Is-Purelib: true\nTag: py3-none-any\n"
    scripts = meta.get("scripts", {})
    entry_points = "".join(["[console_scripts]\n"] + [f"{k} = {v}\n" for k, v in sorted(scripts.items())])
    os.makedirs(out_dir, exist_ok=True)
    for old in os.listdir(out_dir):
        if old.startswith(f"{name}-") and old.endswith(".whl"):
            os.unlink(os.path.join(out_dir, old))
    path = os.path.join(out_dir, f"{name}-{version}-py3-none-any.whl")
    records = []

    def write(tmp):
        _write_wheel(tmp, dist_info, metadata, wheel, name, entry_points, records)

    _write_atomic(path, write)
    return path


def _write_wheel(tmp, dist_info, metadata, wheel, name, entry_points, records):
    with zipfile.ZipFile(tmp, "w") as zf:
        entries = [(arc, open(p, "rb").read()) for arc, p in core_files()]
        entries += [(f"{dist_info}/METADATA", metadata), (f"{dist_info}/WHEEL", wheel),
                    (f"{dist_info}/top_level.txt", f"{name}\n".encode()),
                    (f"{dist_info}/entry_points.txt", entry_points.encode())]
        for arc, data in entries:
            _zip_write(zf, arc, data)
            records.append(f"{arc},{_record_hash(data)},{len(data)}")
        records.append(f"{dist_info}/RECORD,,")
        _zip_write(zf, f"{dist_info}/RECORD", ("\n".join(records) + "\n").encode())


def addon_version() -> str:
    """The manifest version, checked against ``bl_info['version']``."""
    with open(os.path.join(ADDON_DIR, "blender_manifest.toml"), "rb") as fh:
        manifest = tomllib.load(fh)
    with open(os.path.join(ADDON_DIR, "__init__.py"), encoding="utf-8") as fh:
        tree = ast.parse(fh.read())
    bl_info = None
    for node in tree.body:
        if isinstance(node, ast.Assign) and any(getattr(t, "id", None) == "bl_info" for t in node.targets):
            bl_info = ast.literal_eval(node.value)
    if bl_info is None:
        raise BuildError("addon/__init__.py has no bl_info")
    version = manifest["version"]
    if ".".join(map(str, bl_info["version"])) != version:
        raise BuildError(f"bl_info version {bl_info['version']} differs from blender_manifest.toml version "
                         f"{version!r}; make them equal")
    return version


def check_manifest_wheels(wheel_path: str) -> None:
    """The manifest must list exactly the wheel that was built."""
    with open(os.path.join(ADDON_DIR, "blender_manifest.toml"), "rb") as fh:
        listed = tomllib.load(fh).get("wheels", [])
    expected = [f"./wheels/{os.path.basename(wheel_path)}"]
    if listed != expected:
        raise BuildError(f"blender_manifest.toml lists wheels = {listed}, but the build made {expected}; update "
                         f"the manifest")


def _subpackage_files(name):
    """``(arcname, path)`` of the ``.py`` files of the add-on's subpackage *name* (e.g. ``extract``)."""
    folder = os.path.join(ADDON_DIR, name)
    return [(f"{PACKAGE_DIR_IN_ZIP}/{name}/{py}", os.path.join(folder, py))
            for py in sorted(os.listdir(folder)) if py.endswith(".py") and os.path.isfile(os.path.join(folder, py))]


def addon_files():
    """``(arcname, path)`` of the add-on's own files (sources and subpackages, manifest, wheels)."""
    files = []
    for name in sorted(os.listdir(ADDON_DIR)):
        path = os.path.join(ADDON_DIR, name)
        if name in EXCLUDE or name.startswith("."):
            continue
        if os.path.isfile(path) and (name.endswith(".py") or name in ("blender_manifest.toml", "LICENSE")):
            files.append((f"{PACKAGE_DIR_IN_ZIP}/{name}", path))
        elif os.path.isfile(os.path.join(path, "__init__.py")):  # a subpackage (addon/extract/)
            files.extend(_subpackage_files(name))
    wheels = os.path.join(ADDON_DIR, "wheels")
    for name in sorted(os.listdir(wheels)):
        if name.endswith(".whl"):
            files.append((f"{PACKAGE_DIR_IN_ZIP}/wheels/{name}", os.path.join(wheels, name)))
    return files


def build_zip(dist_dir: str, version: str) -> str:
    """Write ``parasat_addon-<version>.zip`` into *dist_dir*; return its path."""
    os.makedirs(dist_dir, exist_ok=True)
    path = os.path.join(dist_dir, f"parasat_addon-{version}.zip")

    def write(tmp):
        with zipfile.ZipFile(tmp, "w") as zf:
            for arc, src in addon_files():
                with open(src, "rb") as fh:
                    _zip_write(zf, arc, fh.read())
            license_path = os.path.join(REPO, "LICENSE")
            if os.path.isfile(license_path):
                with open(license_path, "rb") as fh:
                    _zip_write(zf, f"{PACKAGE_DIR_IN_ZIP}/LICENSE", fh.read())

    _write_atomic(path, write)
    return path


#: Private package name the core's stdlib-only modules are loaded under (see :func:`core_commit`).
_CORE_ALIAS = "_parasat_build_core"


def core_commit():
    """The core's :mod:`parasat.commit` (atomic writes), loaded with the standard library alone.

    ``parasat/__init__.py`` imports numpy; ``commit`` and the ``errors`` it imports do not. They
    are loaded from ``core/parasat/`` as submodules of a private package whose ``__init__`` is
    not run, so the build needs no numpy and no installed core (and never picks up another
    installed parasat).
    """
    import importlib
    import types

    if _CORE_ALIAS not in sys.modules:
        package = types.ModuleType(_CORE_ALIAS)
        package.__path__ = [os.path.join(CORE, "parasat")]
        sys.modules[_CORE_ALIAS] = package
    return importlib.import_module(f"{_CORE_ALIAS}.commit")


def _write_atomic(path, write):
    """Write one build product atomically with the core's :func:`parasat.commit.write_atomic`."""
    core_commit().write_atomic(path, write)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description="Build the parasat add-on zip (core wheel + add-on sources).")
    parser.add_argument("--dist", default=os.path.join(REPO, "dist"), help="output folder (default: dist/)")
    args = parser.parse_args(argv)
    try:
        version = addon_version()
        wheel = build_wheel(os.path.join(ADDON_DIR, "wheels"))
        check_manifest_wheels(wheel)
        archive = build_zip(args.dist, version)
    except (BuildError, OSError, KeyError) as exc:
        print(f"build_addon: error: {exc}", file=sys.stderr)
        return 1
    print(f"built {os.path.relpath(wheel, REPO)}")
    print(f"built {archive}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
