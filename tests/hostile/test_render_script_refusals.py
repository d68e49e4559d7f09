"""Issue 13, cause 13: headless ``render.py`` silently changed what it was asked:
``--sub 300 1`` was clamped to 64, ``--filter exact --k 0.5`` ignored ``--k``, and
``--out x.png`` wrote EXR data into x.png. Now options are honoured exactly or refused
(exit 2 with one line), and ``--out`` writes the format its extension names (.exr or
.png; others are refused). Runs the real ``blender`` binary (3.4 on CI).
"""
import os
import re
import sys

import numpy as np
import pytest

sys.path.insert(0, os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "headless"))
from headless_helpers import SCRIPTS, run_blender, script  # noqa: E402

from parasat.imageio import read_image  # noqa: E402


@pytest.fixture(scope="module")
def blend(tmp_path_factory):
    path = tmp_path_factory.mktemp("h13") / "demo.blend"
    proc = run_blender("-P", script("make_demo_scene.py"), "--", path, "--res", 32, 18)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    return path


@pytest.mark.parametrize("args, message", [
    (["--sub", "300", "1"], "--sub: msat: subdivisions must be two integers in [1, 256]"),
    (["--filter", "exact", "--k", "0.5"], "--k: option k=0.5 applies only to filter method(s) msat, not 'exact'"),
])
def test_render_script_refuses_options_it_cannot_honour(blend, tmp_path, args, message):
    proc = run_blender("-P", script("render.py"), "--", "--out", tmp_path / "o.exr", *args, blend=blend)
    assert proc.returncode == 2, proc.stdout + proc.stderr
    assert message in proc.stderr and "Traceback" not in proc.stderr
    assert list(tmp_path.iterdir()) == []


class FakeSettings:
    """Stands in for ``scene.parasat`` (the checks read ``method``)."""
    method = "msat"


@pytest.mark.parametrize("argv, method, message", [
    (["--sub", "1000000000", "1"], "msat", "subdivisions must be two integers in [1, 256]"),
    (["--sub", "4", "257"], "msat", "got (4, 257)"),
    (["--k", "1.5"], "msat", "--k: msat: k must be"),
    (["--k", "0.5"], "ewa", "--k: option k=0.5 applies only to filter method(s) msat, not 'ewa'"),  # scene's filter
    (["--filter", "sat", "--sub", "4", "4"], "msat", "--sub: option subdivisions=(4, 4) applies only to"),
    (["--res", "99999999999999999999", "1"], "msat", "--res W must be an integer in [1, 65536]"),
])
def test_render_script_request_checks_without_blender(argv, method, message):
    """The same checks, called directly (no Blender needed): the filter may come from the scene."""
    sys.path.insert(0, SCRIPTS)
    import _common
    import render as render_script

    settings = FakeSettings()
    settings.method = method
    args = render_script.parse_args(["--out", "o.exr"] + argv)
    with pytest.raises(_common.OptionError, match=re.escape(message)):
        render_script.check_request(settings, args)


def test_render_script_refuses_other_extensions(blend, tmp_path):
    proc = run_blender("-P", script("render.py"), "--", "--out", tmp_path / "o.tif", blend=blend)
    assert proc.returncode == 2 and "extension must be .exr (OpenEXR) or .png" in proc.stderr, proc.stderr
    assert list(tmp_path.iterdir()) == []


def test_render_script_png_out_is_a_png_and_large_sub_is_honoured(blend, tmp_path):
    """``--out x.png`` writes a real PNG; ``--sub 200 8`` (above the old clamp of 64) is used as given."""
    out = tmp_path / "x.png"
    proc = run_blender("-P", script("render.py"), "--", "--out", out, "--filter", "msat", "--sub", 200, 8,
                       "--res", 16, 9, blend=blend)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "subdivisions=(200, 8)" in proc.stdout
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    img = read_image(out)
    assert img.shape == (9, 16, 4) and np.all(np.isfinite(img)) and img[..., :3].max() > 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["x.png"]
