"""Fixtures for the headless tests: the real ``blender`` binary (3.4 on CI) run as a subprocess."""
import os
import shutil
import subprocess
import sys

import pytest

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
SCRIPTS = os.path.join(REPO, "blender_scripts")
BLENDER = shutil.which("blender")

#: Generous per-call limit; a headless call takes about a second on the 2-core CI machine.
TIMEOUT = 300


def run_blender(*args, blend=None, env=None, timeout=TIMEOUT):
    """Run ``blender -b [blend] --python-exit-code 1 <args>`` and return the CompletedProcess."""
    if BLENDER is None:
        pytest.skip("the `blender` binary is not on PATH (CI installs Debian's blender 3.4: .ci/run)")
    cmd = [BLENDER, "-b"] + ([str(blend)] if blend else []) + ["--factory-startup", "--python-exit-code", "1"]
    cmd += [str(a) for a in args]
    full_env = dict(os.environ)
    full_env.pop("PYTHONPATH", None)
    full_env.update(env or {})
    return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, env=full_env, cwd=REPO)


def script(name):
    return os.path.join(SCRIPTS, name)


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
