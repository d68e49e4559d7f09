"""addon/core_import.py: how the add-on finds the core (plain CPython subprocesses, no bpy needed)."""
import os
import shutil
import subprocess
import sys

from addon_helpers import REPO

NUMPY_PARENT = os.path.dirname(os.path.dirname(__import__("numpy").__file__))


def run_isolated(code, cwd, extra_path=()):
    """``python -S`` (no site-packages: the editable parasat install is invisible) with numpy only."""
    env = {"PYTHONPATH": os.pathsep.join(list(extra_path) + [NUMPY_PARENT])}
    return subprocess.run([sys.executable, "-S", "-c", code], capture_output=True, text=True, timeout=120,
                          env=env, cwd=str(cwd))


PROBE = ("import addon.core_import as ci; p = ci.ensure_core(); import parasat.scene; "
         "print('RESULT', p.__file__)")


def test_repository_core_is_used_when_not_installed(tmp_path):
    proc = run_isolated(PROBE, tmp_path, [REPO])
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.split()[-1] == os.path.join(REPO, "core", "parasat", "__init__.py")


def test_bundled_wheel_is_used_without_a_repository(tmp_path):
    build = subprocess.run([sys.executable, os.path.join(REPO, "addon", "build_addon.py"), "--dist",
                            str(tmp_path / "dist")], capture_output=True, text=True, timeout=120)
    assert build.returncode == 0, build.stderr
    installed = tmp_path / "site"
    shutil.copytree(os.path.join(REPO, "addon"), installed / "addon",
                    ignore=shutil.ignore_patterns("__pycache__"))
    proc = run_isolated(PROBE, tmp_path, [str(installed)])
    assert proc.returncode == 0, proc.stderr
    assert ".whl" in proc.stdout.split()[-1] and proc.stdout.split()[-1].startswith(str(installed))


def test_clear_error_when_no_core_anywhere(tmp_path):
    installed = tmp_path / "site"
    shutil.copytree(os.path.join(REPO, "addon"), installed / "addon",
                    ignore=shutil.ignore_patterns("__pycache__", "wheels"))
    code = ("import addon.core_import as ci\n"
            "try:\n    ci.ensure_core()\nexcept ci.CoreImportError as e:\n    print('ERROR', e)\n")
    proc = run_isolated(code, tmp_path, [str(installed)])
    assert proc.returncode == 0, proc.stderr
    assert "ERROR parasat add-on: cannot import the parasat core package" in proc.stdout
    assert "make addon" in proc.stdout
