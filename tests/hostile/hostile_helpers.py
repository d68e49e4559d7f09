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


# ------------------------------------------------------------- issue 27: processes
def child_processes(pid=None):
    """Live (not zombie) child processes of *pid* (default: this process), from /proc."""
    pid = os.getpid() if pid is None else pid
    kids = []
    try:
        tasks = os.listdir(f"/proc/{pid}/task")
    except OSError:
        return kids
    for tid in tasks:
        try:
            with open(f"/proc/{pid}/task/{tid}/children") as fh:
                kids += [int(k) for k in fh.read().split()]
        except OSError:
            continue
    return [k for k in kids if _state(k) not in (None, "Z")]


def _state(pid):
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().rsplit(")", 1)[1].split()[0]
    except (OSError, IndexError):
        return None


def group_members(pgid, grace=30.0):
    """Live processes whose process group is *pgid*, from /proc, after waiting up to
    *grace* seconds for each to exit (a process that exits on its own when its parent
    has gone, e.g. multiprocessing's resource tracker at end of file, is not left
    behind; the wait ends as soon as it exits: a pidfd, no polling)."""
    import select

    found = []
    for name in os.listdir("/proc"):
        if not name.isdigit():
            continue
        try:
            with open(f"/proc/{name}/stat") as fh:
                fields = fh.read().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[2]) == pgid and fields[0] != "Z":
            found.append(int(name))
    left = []
    for pid in found:
        try:
            fd = os.pidfd_open(pid)
        except OSError:  # already gone
            continue
        try:
            if not select.select([fd], [], [], grace)[0]:
                left.append(pid)
        finally:
            os.close(fd)
    return left


def run_cli_group(*args, env=None, timeout=180, cwd=None):
    """``python -m parasat.cli`` as the leader of its own process group (as a shell runs a
    job: a terminal's Ctrl-C reaches the whole group). Returns ``(CompletedProcess, live
    members of the group once it exited)``; the members are killed if any are left."""
    full_env = dict(os.environ)
    full_env["PYTHONPATH"] = CORE
    full_env.update(env or {})

    def new_group():
        _as_from_a_shell()
        os.setpgid(0, 0)

    proc = subprocess.Popen([sys.executable, "-m", "parasat.cli"] + [str(a) for a in args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=full_env, preexec_fn=new_group, cwd=cwd)
    try:
        out, err = proc.communicate(timeout=timeout)
    finally:
        left = group_members(proc.pid)
        for pid in left:
            try:
                os.kill(pid, signal.SIGKILL)
            except OSError:
                pass
    return subprocess.CompletedProcess(proc.args, proc.returncode, out, err), left


def scene_files(directory, count, res=(32, 24)):
    """*count* small checker-plane scene files ``frame_0000.npz`` ... in *directory* (the
    camera rises a little each frame)."""
    paths = []
    for k in range(count):
        scene = builtin("checker-plane", res)
        scene.camera.matrix_world[2, 3] += 0.25 * k
        path = os.path.join(str(directory), f"frame_{k:04d}.npz")
        scene.save(path)
        paths.append(path)
    return paths
