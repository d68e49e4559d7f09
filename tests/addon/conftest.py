"""Fixtures for the add-on tests (pip ``bpy`` 4.5, in-process).

The add-on is enabled once per session from the repository folder ``addon/`` (module
name ``addon``) and disabled at the end: a pip-bpy process hangs at exit while add-on
classes are still registered. Every test starts from an empty factory scene
(``read_homefile(use_factory_startup=True, use_empty=True)`` keeps add-ons enabled).
"""
import os
import sys

import pytest

bpy = pytest.importorskip("bpy", reason="pip bpy (4.5) is not installed: `make test` installs it")

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
if REPO not in sys.path:
    sys.path.insert(0, REPO)
HERE = os.path.dirname(os.path.abspath(__file__))
if HERE not in sys.path:
    sys.path.insert(0, HERE)


@pytest.fixture(scope="session")
def addon_module():
    """The enabled add-on module (``addon``); disabled after the session."""
    import addon_utils

    bpy.ops.wm.read_factory_settings(use_empty=True)
    errors = []
    mod = addon_utils.enable("addon", default_set=False, handle_error=errors.append)
    if mod is None or errors:
        pytest.fail(f"cannot enable the add-on: {errors}")
    yield mod
    addon_utils.disable("addon", default_set=False)
    assert not hasattr(bpy.types, "PARASAT_OT_render"), "add-on classes still registered after disable"


@pytest.fixture
def clean(addon_module):
    """An empty scene with the add-on registered; returns ``bpy.context``."""
    bpy.ops.wm.read_homefile(use_factory_startup=True, use_empty=True)
    yield bpy.context
    bpy.ops.wm.read_homefile(use_factory_startup=True, use_empty=True)
