"""Issue 13, causes 4, 5 and 12: output files under failures and signals.

Cause 4: a failed EXR write (``ulimit -f 4``) gave a raw ``RuntimeError: Failed to write
pixel data``, exit 1. Now exit 2 with the OS message (EFBIG "File too large").
Cause 5: a failed or interrupted run replaced an existing ``--out``: ``--out out.exr
--png <300-char name>`` replaced out.exr then exited 2; Ctrl-C after the EXR but
before the PNG said "nothing was written" though out.exr was replaced. Now all
outputs of a run are renamed together at the end (parasat.commit.OutputSet).
Cause 12: SIGTERM during the EXR write left an empty hidden ``.parasat-XXXX.exr``.
Now SIGTERM raises a clean exit 143 and the temporaries are removed.

The signal tests use real signals sent by the process to itself at an exact step
(``PARASAT_TEST_SIGNAL_AT``), plus one SIGTERM from outside at an arbitrary moment.
"""
import errno
import os
import resource
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from parasat import commit
from parasat.commit import OutputSet
from parasat.errors import OutputError

from hostile_helpers import (CORE, SMALL, _as_from_a_shell, assert_clean_error, run_cli, run_cli_process, snapshot,
                             temporaries)


@pytest.fixture
def existing(tmp_path):
    """out.exr and out.png from an earlier run (placeholder bytes) that must survive."""
    (tmp_path / "out.exr").write_bytes(b"previous exr")
    (tmp_path / "out.png").write_bytes(b"previous png")
    return tmp_path


def test_exr_write_beyond_the_file_size_limit_is_exit_2_with_the_os_message(existing):
    """Cause 4: ``ulimit -f 4`` (4 KiB): exit 2, "File too large", out.exr untouched, no temporary."""
    before = snapshot(existing)

    def limit():
        resource.setrlimit(resource.RLIMIT_FSIZE, (4096, 4096))

    proc = run_cli_process("render", "--scene", "checker-plane", "--res", 128, 96, "-q",
                           "--out", existing / "out.exr", preexec_fn=limit)
    assert_clean_error(proc.returncode, proc.stderr, "out.exr", "File too large")
    assert snapshot(existing) == before and temporaries(existing) == []


@pytest.mark.parametrize("err", [errno.ENOSPC, errno.EACCES, errno.EFBIG])
def test_write_errors_are_exit_2_with_the_os_message(existing, capsys, monkeypatch, err):
    """Cause 4: ENOSPC/EACCES/EFBIG while writing the PNG -> exit 2 with strerror; nothing changed."""
    before = snapshot(existing)
    real = OutputSet.write_bytes

    def failing(self, path, data):
        def write(tmp):
            raise OSError(err, os.strerror(err))
        return self.add(path, write)

    monkeypatch.setattr(OutputSet, "write_bytes", failing)
    code, out, stderr = run_cli(capsys, *SMALL, "--out", existing / "out.exr", "--png", existing / "out.png")
    assert_clean_error(code, stderr, "out.png", os.strerror(err))
    assert snapshot(existing) == before and temporaries(existing) == []
    monkeypatch.setattr(OutputSet, "write_bytes", real)


def test_bad_png_name_does_not_replace_the_exr(existing, capsys):
    """Cause 5: --out out.exr --png <300-char name>: refused up front; out.exr byte-identical."""
    before = snapshot(existing)
    code, out, err = run_cli(capsys, *SMALL, "--out", existing / "out.exr", "--png", existing / ("a" * 300 + ".png"))
    assert_clean_error(code, err, "file name is 304 bytes")
    assert snapshot(existing) == before and temporaries(existing) == []


def test_failed_second_rename_rolls_back_the_first(existing, monkeypatch):
    """Cause 5: if the PNG's rename fails after the EXR's, the EXR gets its old bytes back."""
    before = snapshot(existing)
    real = os.replace
    calls = []

    def replace(src, dst):
        calls.append(dst)
        if str(dst).endswith("out.png"):
            raise OSError(errno.EIO, os.strerror(errno.EIO))
        return real(src, dst)

    monkeypatch.setattr(os, "replace", replace)
    with pytest.raises(OutputError, match="no output was changed"):
        with OutputSet() as outputs:
            outputs.write_bytes(existing / "out.exr", b"new exr")
            outputs.write_bytes(existing / "out.png", b"new png")
    monkeypatch.setattr(os, "replace", real)
    assert str(calls[0]).endswith("out.exr")  # the EXR had been replaced, then restored
    assert snapshot(existing) == before and temporaries(existing) == []


def test_new_file_of_a_failed_set_is_removed(tmp_path, monkeypatch):
    """Cause 5: a destination that did not exist before is removed again on rollback."""
    real = os.replace

    def replace(src, dst):
        if str(dst).endswith("b.png"):
            raise OSError(errno.EIO, os.strerror(errno.EIO))
        return real(src, dst)

    monkeypatch.setattr(os, "replace", replace)
    with pytest.raises(OutputError):
        with OutputSet() as outputs:
            outputs.write_bytes(tmp_path / "a.exr", b"a")
            outputs.write_bytes(tmp_path / "b.png", b"b")
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("spec, code", [
    ("INT:written:1", 130),   # Ctrl-C after the EXR is written, before the PNG
    ("TERM:written:1", 143),  # SIGTERM at the same point
    ("TERM:start:2", 143),    # SIGTERM as the PNG's temporary is about to be made
    ("INT:commit:1", 130),    # both written, just before the renames
])
def test_signal_before_the_commit_changes_nothing(existing, spec, code):
    """Causes 5 and 12: a real SIGINT/SIGTERM at each step before the commit: the exit code
    says so, "nothing was written" is true, both existing files are byte-identical, no temporary."""
    before = snapshot(existing)
    proc = run_cli_process(*SMALL, "--out", existing / "out.exr", "--png", existing / "out.png",
                           env={"PARASAT_TEST_SIGNAL_AT": spec})
    assert proc.returncode == code, proc.stderr
    assert "nothing was written" in proc.stderr and "Traceback" not in proc.stderr
    assert snapshot(existing) == before and temporaries(existing) == []


def test_sigterm_during_the_exr_write_leaves_no_temporary(existing):
    """Cause 12: SIGTERM while the EXR temporary is being written (only --out): exit 143, no
    ``.parasat-*.exr`` left, out.exr unchanged."""
    before = snapshot(existing)
    proc = run_cli_process(*SMALL, "--out", existing / "out.exr", env={"PARASAT_TEST_SIGNAL_AT": "TERM:written:1"})
    assert proc.returncode == 143 and "terminated; nothing was written" in proc.stderr, proc.stderr
    assert snapshot(existing) == before and temporaries(existing) == []


def test_signal_during_the_renames_is_held_until_all_are_done(existing):
    """Cause 5: SIGINT after the first rename is held back: both files are the new, complete
    outputs (never one old and one new), and the message says what was written."""
    proc = run_cli_process(*SMALL, "--out", existing / "out.exr", "--png", existing / "out.png",
                           env={"PARASAT_TEST_SIGNAL_AT": "INT:renamed:1"})
    assert proc.returncode == 130 and "after writing" in proc.stderr, proc.stderr
    assert (existing / "out.exr").read_bytes()[:4] == b"\x76\x2f\x31\x01"
    assert (existing / "out.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert temporaries(existing) == []


def test_sigterm_from_outside_mid_run_changes_nothing(existing):
    """Cause 12: ``timeout -s TERM`` style: SIGTERM from another process while the render runs."""
    before = snapshot(existing)
    env = dict(os.environ, PYTHONPATH=CORE, PYTHONUNBUFFERED="1")  # the plan line arrives before the render
    proc = subprocess.Popen([sys.executable, "-m", "parasat.cli", "render", "--scene", "checker-plane", "--res",
                             "256", "192", "--out", str(existing / "out.exr"), "--png", str(existing / "out.png")],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env,
                            preexec_fn=_as_from_a_shell)
    try:
        line = proc.stdout.readline()  # the plan is printed before the render starts
        assert line.startswith("Render plan"), line
        proc.send_signal(signal.SIGTERM)
        out, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 143 and "Traceback" not in err, err
    assert snapshot(existing) == before and temporaries(existing) == []


def test_outputset_discards_on_any_exception(tmp_path):
    (tmp_path / "keep.exr").write_bytes(b"old")
    with pytest.raises(KeyboardInterrupt):
        with OutputSet() as outputs:
            outputs.write_bytes(tmp_path / "keep.exr", b"new")
            raise KeyboardInterrupt
    assert snapshot(tmp_path) == {"keep.exr": b"old"}
    with OutputSet() as outputs:
        outputs.write_bytes(tmp_path / "keep.exr", b"new")
    assert snapshot(tmp_path) == {"keep.exr": b"new"}
    assert oct(os.stat(tmp_path / "keep.exr").st_mode & 0o777) != "0o600"  # not mkstemp's private mode


def test_half_exr_refuses_values_it_would_store_as_inf(tmp_path):
    """An EXR written with --half never holds Inf: values beyond 65504 are refused."""
    from parasat.imageio import read_image, write_exr

    with pytest.raises(ValueError, match="beyond the half-float range"):
        write_exr(tmp_path / "h.exr", np.full((2, 2, 4), 1e5), half=True)
    assert list(tmp_path.iterdir()) == []
    write_exr(tmp_path / "h.exr", np.full((2, 2, 4), 6e4), half=True)
    assert np.all(np.isfinite(read_image(tmp_path / "h.exr")))
