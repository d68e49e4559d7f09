"""parasat Blender add-on: render the active mesh with anti-aliased texture filtering.

A thin adapter: the Blender scene is read into the parasat core's scene model, the
core renders it (summed-area tables, the modified SAT, EWA, exact integrals), and the
result lands in a float image datablock. Works as a Blender 4.2+ extension
(``blender_manifest.toml``, the core bundled as a wheel) and as a legacy add-on
(``bl_info``, Blender 3.4+). Settings: Properties editor > Render > parasat, and the same
panel in the 3D viewport's sidebar (N) > parasat tab.

This file does not import ``bpy`` at module level, so plain Python can import the
package's bpy-free parts (``core_import``).
"""

bl_info = {
    "name": "parasat",
    "author": "parasat contributors",
    "version": (0, 1, 0),
    "blender": (3, 4, 0),
    "location": "Properties > Render > parasat; 3D Viewport > Sidebar > parasat",
    "description": "Anti-aliased texture rendering of the active mesh (modified summed-area tables)",
    "category": "Render",
}

_SUBMODULES = ("properties", "operators", "panel")


def _modules():
    import importlib

    return [importlib.import_module(f"{__package__}.{name}") for name in _SUBMODULES]


def register():
    """Register the settings, the operator and the panel (imports the core first)."""
    from .core_import import ensure_core

    ensure_core()
    registered = []
    try:
        for module in _modules():
            module.register()
            registered.append(module)
    except Exception:
        for module in reversed(registered):
            module.unregister()
        raise


def unregister():
    """Unregister everything :func:`register` registered."""
    for module in reversed(_modules()):
        try:
            module.unregister()
        except (RuntimeError, AttributeError):
            pass  # already unregistered (e.g. a failed register)
