"""Edge pixels against Cycles' converged box-filtered image (pip bpy 4.5, in-process).

Three small core scenes (tests/edges/edge_scenes.py): a textured quad's silhouette
against the world, one mesh in front of itself, and a material border inside one
surface. Cycles renders each through the benchmark's scene builder and settings
(blender_scripts/bench_cycles.py: Emission + Closest image texture, box pixel filter
of width 1, transparent film, no denoising or adaptive sampling), so a pixel
converges to the box average of what the camera sees; parasat renders the same core
scene with its defaults (transparent film: premultiplied RGB, alpha = coverage). The
comparison is over the pixels the scene's feature edges cross.

Measured at 40 x 30 against 16384 samples (edge-pixel RMSE over RGBA): parasat
default 4.9e-4 (silhouette), 4.1e-4 (self-occlusion), 2.3e-4 (material border);
one coverage sample per pixel (``edges=False``) 0.18, 0.14, 0.093; Cycles itself at
1024 samples 1.1e-3, 1.1e-3, 7.8e-4 and at 4096 samples 4.4e-4, 3.6e-4, 2.8e-4.
The test renders 32 x 24 at 1024 samples (Cycles' own noise about 1.1e-3, fixed seed).
"""
import os
import sys

import numpy as np
import pytest

import bpy

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(os.path.dirname(HERE), "edges"))
import edge_scenes as E  # noqa: E402
from addon_helpers import _bench_cycles, setup_cycles_box_filter  # noqa: E402

from parasat.render import render  # noqa: E402

SAMPLES = 1024
RES = (32, 24)


def _cycles_render(core, path):
    """Cycles' image of *core* through the benchmark's builder. The builder reads the
    factory settings, which unregisters add-ons: the session's add-on is enabled again."""
    import addon_utils

    bc = _bench_cycles()
    try:
        scene = bc.build_scene(bpy, core)
        setup_cycles_box_filter(scene)
        bc.render_once(bpy, SAMPLES)
        return bc.read_result(bpy, scene, str(path))
    finally:
        if not hasattr(bpy.types, "PARASAT_OT_render"):
            addon_utils.enable("addon", default_set=False)
        bpy.ops.wm.read_homefile(use_factory_startup=True, use_empty=True)


@pytest.mark.parametrize("builder", ["silhouette_scene", "self_occlusion_scene", "material_border_scene"])
def test_edge_pixels_match_cycles(builder, tmp_path, addon_module):
    core = getattr(E, builder)(RES)
    mask = E.edge_mask(core)
    assert mask.sum() >= 20
    ref = _cycles_render(core, tmp_path / "cycles.exr")
    new = render(core, "msat")
    old = render(core, "msat", edges=False)
    rmse = lambda img: float(np.sqrt(((img.astype(np.float64) - ref)[mask] ** 2).mean()))  # noqa: E731
    print(f"{builder}: edge pixels {int(mask.sum())}, RMSE parasat {rmse(new.image):.2e}, "
          f"one sample per pixel {rmse(old.image):.2e}")
    assert rmse(new.image) <= 2e-3
    assert rmse(old.image) > 2e-2  # the comparison can fail
    assert new.stats["edge_pixels"] > 0
