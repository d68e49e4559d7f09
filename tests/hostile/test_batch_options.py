"""Issue 27, causes A-E and the --processes bound: ``parasat render-batch`` (and ``parasat
render``) options are checked once, before any task, through the same layer as ``parasat
render`` (:mod:`parasat.limits`): exit 2 with one ``parasat: error:`` line, no output
folder created, no cluster started (no child process of the test process left).

A: an unreachable ``--scheduler`` gave a raw ``OSError: Timed out trying to connect``
traceback after 30 s, exit 1; now it is reached within ``--connect-timeout`` (2 s here)
and refused with one line.  B: ``--workers 1000000000`` built 10^9 worker specs (a
MemoryError); now at most 2 per usable core and what the memory holds.  C: ``--out-dir
''`` or a folder that cannot be created gave a raw FileNotFoundError / PermissionError.
D: ``--res 0 0`` or a corrupt ``--texture`` failed every frame (exit 1) instead of
exiting 2 before any work.  E: ``--scheduler ''`` silently ran a local cluster.  Also:
``parasat render --processes 4096`` forked one worker per tile (24 on 2 cores were 7x
slower).
"""
import os
import socket

import pytest

from parasat import limits

from hostile_helpers import assert_clean_error, child_processes, run_cli, scene_files

#: The scheduler time-out of these tests, seconds (stated: the refusal takes about this long).
CONNECT_TIMEOUT = 2


@pytest.fixture
def batch(tmp_path):
    """Two small scene files and the output folder (not created) a batch would write."""
    return scene_files(tmp_path, 2), tmp_path / "out"


def assert_no_work(out, before_children):
    """Nothing was written (the output folder was never created) and no process was left."""
    assert not os.path.exists(out)
    assert child_processes() == before_children


def closed_port():
    """A local TCP port with nothing listening (bound, then released)."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_an_unreachable_scheduler_is_one_line_within_the_stated_timeout(batch, capsys):
    paths, out = batch
    before = child_processes()
    address = f"tcp://127.0.0.1:{closed_port()}"
    code, _, err = run_cli(capsys, "render-batch", *paths, "--out-dir", out, "-q", "--scheduler", address,
                           "--connect-timeout", CONNECT_TIMEOUT)
    assert_clean_error(code, err, f"cannot reach the Dask scheduler at {address} within {CONNECT_TIMEOUT} s")
    assert_no_work(out, before)


@pytest.mark.parametrize("address, needle", [
    ("", "the address is empty"),                           # cause E: was a silent local cluster
    ("   ", "the address is empty"),
    ("tcp://", "not a scheduler address"),
    ("tcp://127.0.0.1", "not a scheduler address"),          # no port
    ("http://127.0.0.1:8786", "unknown scheme 'http'"),
    ("tcp://127.0.0.1:99999", "Port out of range"),
    ("tcp://127.0.0.1:8786/path", "not a scheduler address"),
])
def test_malformed_or_empty_scheduler_address_is_refused_before_connecting(batch, capsys, address,
                                                                                      needle):
    paths, out = batch
    before = child_processes()
    code, _, err = run_cli(capsys, "render-batch", *paths, "--out-dir", out, "-q", "--scheduler", address)
    assert_clean_error(code, err, "--scheduler", needle)
    assert_no_work(out, before)


@pytest.mark.parametrize("workers", ["1000000000", "0", "-3", str(10 ** 30)])
def test_worker_counts_are_bounded_by_the_machine(batch, capsys, workers):
    paths, out = batch
    before = child_processes()
    code, _, err = run_cli(capsys, "render-batch", *paths, "--out-dir", out, "-q", "--workers", workers)
    assert_clean_error(code, err, "--workers must be an integer in [1, ", "the most this machine holds")
    assert_no_work(out, before)


def test_the_process_bound_is_two_per_core_and_what_memory_holds(monkeypatch):
    """The bound itself: 2 per usable core, or fewer when memory is short (named in the message)."""
    monkeypatch.setattr(limits, "usable_cores", lambda: 3)
    monkeypatch.setattr(limits, "available_memory_bytes", lambda: 64 * limits.WORKER_PROCESS_BYTES)
    assert limits.check_process_count("--workers", 6) == 6
    with pytest.raises(limits.LimitError, match=r"\[1, 6\], got 7 \(the most this machine holds: 3 usable CPU"):
        limits.check_process_count("--workers", 7)
    monkeypatch.setattr(limits, "available_memory_bytes", lambda: 2.5 * limits.WORKER_PROCESS_BYTES)
    with pytest.raises(limits.LimitError, match=r"\[1, 2\], got 3 \(the most this machine holds: .* of memory"):
        limits.check_process_count("--workers", 3)


@pytest.mark.parametrize("processes", ["4096", "0"])
def test_render_processes_are_bounded_by_the_machine(tmp_path, capsys, processes):
    """``parasat render --processes 4096`` (was accepted: one worker per tile)."""
    before = child_processes()
    code, _, err = run_cli(capsys, "render", "--scene", "checker-plane", "--res", 64, 48, "-q",
                           "--processes", processes, "--out", tmp_path / "o.png")
    assert_clean_error(code, err, "--processes must be an integer in [1, ", "the most this machine holds")
    assert list(tmp_path.iterdir()) == [] and child_processes() == before


def test_an_empty_out_dir_is_refused(batch, capsys):
    paths, _ = batch
    before = child_processes()
    code, _, err = run_cli(capsys, "render-batch", *paths, "--out-dir", "", "-q")
    assert_clean_error(code, err, "--out-dir: the path is empty")
    assert child_processes() == before


@pytest.mark.skipif(not os.path.isdir("/sys"), reason="needs Linux /sys (a folder nobody may create entries in)")
def test_an_out_dir_that_cannot_be_created_is_one_line(batch, capsys):
    """A new folder inside one that refuses it (``/sys``: even root gets EPERM)."""
    paths, _ = batch
    out = "/sys/parasat-hostile-27-out"
    before = child_processes()
    code, _, err = run_cli(capsys, "render-batch", *paths, "--out-dir", out, "-q")
    assert_clean_error(code, err, f"--out-dir {out}: cannot create the directory: Operation not permitted")
    assert_no_work(out, before)


def test_an_out_dir_created_for_a_failed_batch_is_removed_again(batch, capsys):
    """The batch fails after the folder was made (an unreachable scheduler): the empty
    folder it created does not stay behind."""
    paths, out = batch
    code, _, err = run_cli(capsys, "render-batch", *paths, "--out-dir", out, "-q", "--scheduler",
                           f"tcp://127.0.0.1:{closed_port()}", "--connect-timeout", CONNECT_TIMEOUT)
    assert_clean_error(code, err, "cannot reach the Dask scheduler")
    assert not os.path.exists(out)


@pytest.mark.parametrize("res, needle", [
    (("0", "0"), "--res W must be an integer in [1, 65536], got 0"),
    (("64", "-1"), "--res H must be an integer in [1, 65536], got -1"),
    (("70000", "8"), "--res W must be an integer in [1, 65536], got 70000"),
])
def test_bad_res_exits_2_before_any_task(batch, capsys, res, needle):
    paths, out = batch
    before = child_processes()
    code, _, err = run_cli(capsys, "render-batch", *paths, "--out-dir", out, "-q", "--res", *res)
    assert_clean_error(code, err, needle)
    assert_no_work(out, before)


def test_corrupt_texture_exits_2_before_any_task(batch, tmp_path, capsys):
    paths, out = batch
    bad = tmp_path / "corrupt.png"
    bad.write_bytes(b"\x89PNG\r\n\x1a\n" + b"\x00\x00\x00\x0dIHDR" + b"\x01" * 5)  # IHDR runs past the end
    before = child_processes()
    code, _, err = run_cli(capsys, "render-batch", *paths, "--out-dir", out, "-q", "--texture", bad)
    assert_clean_error(code, err, f"cannot read texture {bad}", "truncated PNG")
    assert_no_work(out, before)


@pytest.mark.parametrize("address", ["tcp://127.0.0.1:8786", " 127.0.0.1:8786 ", "tls://render-host:8786",
                                     "tcp://[::1]:8786", "ws://host:80"])
def test_well_formed_scheduler_addresses_pass_the_check(address):
    assert limits.check_scheduler_address(address) == address.strip()


def test_usable_cores_is_this_process_affinity():
    cores = limits.usable_cores()
    assert 1 <= cores <= (os.cpu_count() or 1)
    if hasattr(os, "sched_getaffinity"):
        assert cores == len(os.sched_getaffinity(0))
