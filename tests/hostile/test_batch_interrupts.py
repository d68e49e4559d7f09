"""Issue 27, causes F, G and H: interrupts give one line and the right exit code, say
what was written, and leave no traceback, temporary or process behind.

F: SIGTERM mid-batch after 3 frames were written said "terminated; nothing was written"
(exit 143). G: Ctrl-C mid-batch printed Dask worker KeyboardInterrupt / CancelledError
tracebacks (the terminal's SIGINT reaches the whole process group, the workers too).
H: Ctrl-C just after ``parasat render --out out.exr --png out.png`` committed both
files printed a raw KeyboardInterrupt traceback from ``sigterm_raises().__exit__``.

Real signals at exact points (``PARASAT_TEST_SIGNAL_AT``, :mod:`parasat.commit`): the
batch runs as the leader of its own process group, like a shell job, and the group is
checked for live processes once the command has exited.
"""
import logging
import os
import threading

import pytest

from parasat import batch
from parasat.imageio import read_image
from parasat.scenes import builtin

from hostile_helpers import SMALL, run_cli_group, run_cli_process, scene_files, temporaries

FRAMES = 6


def exr_files(directory):
    return sorted(n for n in os.listdir(directory) if n.endswith(".exr"))


def assert_one_interrupt_line(err, needle):
    """No traceback, no Dask noise, exactly one ``parasat:`` line, containing *needle*."""
    for noise in ("Traceback", "KeyboardInterrupt", "CancelledError", "distributed."):
        assert noise not in err, err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("parasat: ") and needle in lines[0], err


@pytest.fixture
def frames(tmp_path):
    return scene_files(tmp_path, FRAMES), tmp_path / "out"


def test_sigterm_after_three_frames_says_three_were_written(frames):
    """SIGTERM to the client right after it wrote its third frame (``--gather``: the client
    writes): exit 143, "3 of 6 frame(s) written", exactly those 3 complete files."""
    paths, out = frames
    proc, left = run_cli_group("render-batch", *paths, "--out-dir", out, "-q", "--workers", 2, "--gather",
                               env={"PARASAT_TEST_SIGNAL_AT": "TERM:renamed:3"})
    assert proc.returncode == 143, proc.stderr
    assert_one_interrupt_line(proc.stderr, f"terminated; finished frames are kept: 3 of {FRAMES} frame(s) written "
                                           f"to {out}")
    written = exr_files(out)
    assert len(written) == 3 and temporaries(out) == [] and left == []
    for name in written:
        assert read_image(out / name).shape == (24, 32, 4)


def test_ctrl_c_to_the_process_group_gives_one_line_and_no_worker_tracebacks(frames):
    """SIGINT to the whole process group (a terminal's Ctrl-C) as the worker commits its
    first frame: exit 130, one line whose count matches the files on disk, no Dask
    traceback from the worker, no process left in the group."""
    paths, out = frames
    proc, left = run_cli_group("render-batch", *paths, "--out-dir", out, "-q", "--workers", 1,
                               env={"PARASAT_TEST_SIGNAL_AT": "INT:renamed:1:group"})
    assert proc.returncode == 130, proc.stderr
    written = exr_files(out)
    assert 1 <= len(written) < FRAMES
    assert_one_interrupt_line(proc.stderr, f"interrupted; finished frames are kept: {len(written)} of {FRAMES} "
                                           f"frame(s) written")
    assert temporaries(out) == [] and left == []


def test_rerun_after_the_interrupt_resumes(frames):
    """The line says "rerun the same command to resume": it does (finished frames skipped)."""
    paths, out = frames
    proc, _ = run_cli_group("render-batch", *paths, "--out-dir", out, "-q", "--workers", 1,
                            env={"PARASAT_TEST_SIGNAL_AT": "INT:renamed:1:group"})
    assert proc.returncode == 130 and "rerun the same command to resume" in proc.stderr
    kept = len(exr_files(out))
    again, left = run_cli_group("render-batch", *paths, "--out-dir", out, "-q", "--workers", 1)
    assert again.returncode == 0, again.stderr
    assert f"{FRAMES - kept} done, {kept} skipped, 0 failed" in again.stdout and left == []
    assert len(exr_files(out)) == FRAMES


@pytest.mark.parametrize("spec, code, name", [
    ("INT:leave:2", 130, "interrupted"),   # Ctrl-C as the command's own sigterm_raises block ends
    ("TERM:leave:2", 143, "terminated"),
    ("INT:leave:1", 130, "interrupted"),   # ... as the outputs' block ends, right after the commit
])
def test_an_interrupt_just_after_the_commit_is_one_line_naming_both_files(tmp_path, spec, code, name):
    exr, png = tmp_path / "out.exr", tmp_path / "out.png"
    proc = run_cli_process(*SMALL, "--out", exr, "--png", png, env={"PARASAT_TEST_SIGNAL_AT": spec})
    assert proc.returncode == code, proc.stderr
    assert_one_interrupt_line(proc.stderr, f"{name}; after writing {exr}, {png}")
    assert read_image(exr).shape == (48, 64, 4) and read_image(png).shape == (48, 64, 4)
    assert temporaries(tmp_path) == []


distributed = pytest.importorskip("distributed")
from distributed.diagnostics.plugin import WorkerPlugin  # noqa: E402

# A frame cancelled while it renders (an interrupted client on an external cluster, where a
# running task cannot be stopped) must not write its file after the client said what was written.
_STARTED, _LEFT, _DONE = threading.Event(), threading.Event(), threading.Event()
_RESULT = {}


class _LeftExecuting(WorkerPlugin):
    """Sets _LEFT when task *key* leaves the executing state on the worker (here: cancelled)."""

    def __init__(self, key):
        self.key = key

    def transition(self, key, start, finish, **kwargs):
        if str(key) == self.key and start == "executing":
            _LEFT.set()


def _run_and_signal(task, *arrays):
    _RESULT["out"] = batch.run_frame_task(task, *arrays)
    _DONE.set()


@pytest.mark.parametrize("cancel", [True, False])
def test_a_frame_cancelled_while_it_renders_writes_nothing(tmp_path, monkeypatch, cancel):
    """In-process cluster; the render waits until the task was cancelled (or, as control,
    does not wait): cancelled -> "cancelled", no file; not cancelled -> the frame is written."""
    for event in (_STARTED, _LEFT, _DONE):
        event.clear()
    real_render = batch.render_scene

    def render_after_the_cancel(scene, settings, **kwargs):
        _STARTED.set()
        if cancel:
            assert _LEFT.wait(60)
        return real_render(scene, settings, **kwargs)

    monkeypatch.setattr(batch, "render_scene", render_after_the_cancel)
    scene = builtin("checker-plane", (16, 12))
    textures, meshes, arrays = batch.split_shared(scene)
    out = tmp_path / "f.exr"
    task = batch.FrameTask("f", scene, textures, {"method": "msat"}, str(out), meshes=meshes)
    with distributed.LocalCluster(n_workers=1, processes=False, threads_per_worker=1, dashboard_address=":0",
                                  silence_logs=logging.CRITICAL) as cluster, distributed.Client(cluster) as client:
        next(iter(cluster.workers.values())).plugins["left-executing"] = _LeftExecuting("parasat-frame-f")
        shared = [client.scatter(arrays[key]) for key in task.keys]
        fut = client.submit(_run_and_signal, task, *shared, key="parasat-frame-f", pure=False)
        assert _STARTED.wait(60)
        if cancel:
            client.cancel(fut)
        assert _DONE.wait(60)
    if cancel:
        assert _RESULT["out"]["message"] == "cancelled" and list(tmp_path.iterdir()) == []
    else:
        assert _RESULT["out"]["status"] == "done" and read_image(out).shape == (12, 16, 4)
