"""Helpers of the hostile-input regression tests (issue 13): run the CLI in-process or as
a real process, and check that a failure is one clean line and left nothing behind."""
import os
import signal
import subprocess
import sys

import numpy as np

from parasat import cli
from parasat.scenes import builtin

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
CORE = os.path.join(REPO, "core")
#: The issue's reproductions use a 64 x 48 checker-plane.
RES = ("64", "48")
SMALL = ["render", "--scene", "checker-plane", "--res", *RES, "-q"]


def run_cli(capsys, *args):
    """``parasat`` in-process: (exit code, stdout, stderr)."""
    code = cli.main([str(a) for a in args])
    out = capsys.readouterr()
    return code, out.out, out.err


def _as_from_a_shell(then=None):
    """In the child before exec: SIGINT and SIGTERM at their defaults, as a shell starts
    a command (an ignored signal is inherited through exec), then *then*."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    if then is not None:
        then()


def run_cli_process(*args, env=None, preexec_fn=None, timeout=60, cwd=None):
    """``python -m parasat.cli`` as a real process (signals, rlimits, FIFOs)."""
    full_env = dict(os.environ)
    full_env["PYTHONPATH"] = CORE
    full_env.update(env or {})
    return subprocess.run([sys.executable, "-m", "parasat.cli"] + [str(a) for a in args], capture_output=True,
                          text=True, timeout=timeout, env=full_env,
                          preexec_fn=lambda: _as_from_a_shell(preexec_fn), cwd=cwd)


def assert_clean_error(code, err, *needles, exit_code=2):
    """Exit *exit_code*, no traceback, the error is one ``parasat: error:`` line naming *needles*."""
    assert code == exit_code, err
    assert "Traceback" not in err, err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    errors = [ln for ln in lines if ln.startswith("parasat: error:")]
    assert len(errors) == 1, err
    for needle in needles:
        assert needle in errors[0], err


def snapshot(directory):
    """{name: bytes} of every file in *directory* (to prove nothing changed)."""
    return {n: open(os.path.join(directory, n), "rb").read() for n in sorted(os.listdir(directory))}


def temporaries(directory):
    return [n for n in os.listdir(directory) if n.startswith(".parasat-") or n.endswith(".tmp")]


def save_scene(tmp_path, edit, name="scene.npz", res=(64, 48)):
    """The 64 x 48 checker-plane, changed by ``edit(scene)``, saved to *tmp_path/name*."""
    scene = builtin("checker-plane", res)
    edit(scene)
    path = tmp_path / name
    scene.save(path)
    return path


def assert_finite_image(path):
    from parasat.imageio import read_image

    img = read_image(path)
    assert np.all(np.isfinite(img))
