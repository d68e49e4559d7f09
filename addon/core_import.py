"""Find and import the parasat core package from wherever this add-on runs.

The add-on itself holds no rendering code: everything numeric lives in the core
package ``parasat`` (pure Python + numpy). Depending on how the add-on was installed,
the core is found in one of these places, tried in order:

1. already importable (``import parasat``): a Blender 4.2+ extension install (Blender
   installs the bundled wheel into the extension's site-packages), or a Python
   environment with parasat installed (the pip ``bpy`` test environment);
2. the repository's ``core/`` directory next to this add-on folder (running the
   add-on straight from a checkout: tests and ``blender_scripts/``);
3. the pure-Python wheel(s) in this add-on's ``wheels/`` folder, put on ``sys.path``
   (zip import): a legacy (Blender < 4.2) install, which does not unpack wheels.

This module does not import ``bpy``.
"""
from __future__ import annotations

import glob
import importlib
import os
import sys

ADDON_DIR = os.path.dirname(os.path.abspath(__file__))
REPO_CORE_DIR = os.path.join(os.path.dirname(ADDON_DIR), "core")
WHEELS_DIR = os.path.join(ADDON_DIR, "wheels")

#: Core modules the add-on needs; importing them proves the core is usable.
REQUIRED_MODULES = ("parasat", "parasat.scene", "parasat.texture")


class CoreImportError(ImportError):
    """The parasat core package could not be found or imported."""


def candidate_paths():
    """Directories or wheel files that may hold the core, in the order they are tried.

    Returns
    -------
    list of str
        The repository ``core/`` directory (if it contains ``parasat/__init__.py``)
        followed by the wheels in ``wheels/`` (newest version last, as sorted by name).
    """
    paths = []
    if os.path.isfile(os.path.join(REPO_CORE_DIR, "parasat", "__init__.py")):
        paths.append(REPO_CORE_DIR)
    paths.extend(sorted(glob.glob(os.path.join(WHEELS_DIR, "parasat-*.whl"))))
    return paths


def _try_import():
    for name in REQUIRED_MODULES:
        importlib.import_module(name)
    return sys.modules["parasat"]


def _forget_parasat():
    for name in [n for n in sys.modules if n == "parasat" or n.startswith("parasat.")]:
        del sys.modules[name]


def ensure_core():
    """Import and return the ``parasat`` core package, extending ``sys.path`` if needed.

    Returns
    -------
    module
        The imported ``parasat`` package.

    Raises
    ------
    CoreImportError
        If no candidate location provides an importable core; the message lists the
        places tried and the last import error (e.g. numpy missing).
    """
    try:
        return _try_import()
    except ImportError as exc:
        errors = [f"installed package: {exc}"]
    for path in candidate_paths():
        _forget_parasat()
        added = path not in sys.path
        if added:
            sys.path.insert(0, path)
        try:
            return _try_import()
        except ImportError as exc:
            errors.append(f"{path}: {exc}")
            if added:
                sys.path.remove(path)
    _forget_parasat()
    raise CoreImportError(
        "parasat add-on: cannot import the parasat core package. Tried: " + "; ".join(errors)
        + ". Build the add-on with `make addon` (it bundles the core as a wheel) or install the core "
        "with `pip install ./core`.")
