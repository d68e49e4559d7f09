"""Fixtures for the headless tests: the real ``blender`` binary (3.4 on CI) run as a subprocess."""
import os
import subprocess
import sys

import pytest

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from headless_helpers import BLENDER, run_blender, script  # noqa: E402


@pytest.fixture(scope="session")
def blender_version():
    if BLENDER is None:
        pytest.skip("the `blender` binary is not on PATH (CI installs Debian's blender 3.4: .ci/run)")
    out = subprocess.run([BLENDER, "--version"], capture_output=True, text=True, timeout=60).stdout
    return out.splitlines()[0].strip() if out else "unknown"


@pytest.fixture(scope="session")
def demo_blend(tmp_path_factory, blender_version):
    """The demo scene built by make_demo_scene.py (64 x 36), shared by the session."""
    path = tmp_path_factory.mktemp("demo") / "demo.blend"
    proc = run_blender("-P", script("make_demo_scene.py"), "--", path, "--res", 64, 36)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert path.is_file()
    return path
