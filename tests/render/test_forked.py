"""render(processes=...): tiles shared among forked workers give the same image and
stats as one process (parasat.forked)."""
import json
import os
import subprocess
import sys
import threading

import pytest

from parasat import forked
from parasat.render import render
from parasat.scenes import builtin

HERE = os.path.dirname(os.path.abspath(__file__))


@pytest.fixture(scope="module")
def report():
    # a fresh interpreter: this one may have bpy imported or threads running, where
    # render() never forks
    env = dict(os.environ)
    core = os.path.join(os.path.dirname(os.path.dirname(HERE)), "core")
    env["PYTHONPATH"] = core + os.pathsep + env.get("PYTHONPATH", "")
    res = subprocess.run([sys.executable, os.path.join(HERE, "forked_check.py")], capture_output=True, text=True,
                         timeout=600, env=env)
    assert res.returncode == 0, res.stderr[-3000:]
    return json.loads(res.stdout.strip().splitlines()[-1])


@pytest.mark.parametrize("name", ["wood", "checker"])
def test_two_processes_same_image_and_stats(report, name):
    r = report[name]
    assert r["processes"] == [1, 2]
    assert r["identical"] and r["again_identical"]
    assert r["stats_differ"] == []
    assert r["edge_pixels"] > 0 and r["pixels_split"] > 0  # the edge pass and the split ran in the workers
    assert r["stages"][0] == r["stages"][1]
    progress = r["progress"]
    assert progress == sorted(progress) and progress[-1] == 1.0 and len(progress) == 30


def test_world_visibility_traced_in_workers_is_kept(report):
    first, again = report["wood"]["world_rays"]  # wood-cylinder: an open mesh lit by the world
    assert first > 0 and again == 0


@pytest.mark.parametrize("name", ["wood", "checker"])
def test_tables_built_in_workers_are_kept(report, name):
    one, two, again_built, again_existing = report[name]["tables"]
    assert two == one and one  # the same tables, reported as built by this render
    assert again_built == [] and again_existing == one  # the next render finds them in this process


def test_worker_warnings_errors_and_cancel_reach_the_caller(report):
    f = report["failures"]
    assert f["warnings"] == ["tile 3 says hello"]
    assert f["error"] == ["SceneError", "tile 5 cannot be rendered"]
    assert f["cancelled"].startswith("render cancelled after ") and f["cancelled"].endswith(" of 30 tiles")
    kind, message = f["died"]  # a worker killed mid-tile: an error, not a render waiting for ever
    assert kind == "RenderWorkerError" and "exit code 3" in message and "processes=1" in message


@pytest.mark.parametrize("bad", [0, -2, 1.5, True, "2"])
def test_bad_processes_rejected(bad):
    with pytest.raises(ValueError, match="processes"):
        render(builtin("checker-plane", (16, 12)), "msat", processes=bad)


def test_processes_rules(monkeypatch):
    monkeypatch.delitem(sys.modules, "bpy", raising=False)
    monkeypatch.setattr(threading, "active_count", lambda: 1)
    monkeypatch.setattr(forked, "cpu_cores", lambda: 3)
    assert forked.processes_for(1, 50) == 1
    assert forked.processes_for(4, 1) == 1  # one tile: nothing to share
    assert forked.processes_for(8, 5) == 5  # at most one per tile
    assert forked.processes_for(None, 50) == 3  # one per core
    assert forked.processes_for(None, forked.MIN_TILES_FOR_PROCESSES - 1) == 1
    monkeypatch.setattr(threading, "active_count", lambda: 2)
    assert "2 threads" in forked.fork_unsafe_reason()
    assert forked.processes_for(4, 50) == 1
    monkeypatch.setattr(threading, "active_count", lambda: 1)
    monkeypatch.setitem(sys.modules, "bpy", object())
    assert "Blender" in forked.fork_unsafe_reason()
    assert forked.processes_for(None, 50) == 1


def test_one_process_in_a_threaded_process():
    # this test's own thread makes forking unsafe: the render stays in this process
    stop = threading.Event()
    t = threading.Thread(target=stop.wait)
    t.start()
    try:
        r = render(builtin("checker-plane", (96, 72)), "msat", tile_size=16, processes=2)
    finally:
        stop.set()
        t.join()
    assert r.processes == 1
