"""``parasat render-batch`` and :mod:`parasat.batch` on a LocalCluster of 2 worker processes."""
from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest

distributed = pytest.importorskip("distributed")
pytest.importorskip("OpenEXR")

import cloudpickle  # noqa: E402

from parasat import batch, cli  # noqa: E402
from parasat.imageio import read_image  # noqa: E402

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import batch_helpers  # noqa: E402
from batch_helpers import KillOnFirstRun, write_frames  # noqa: E402

cloudpickle.register_pickle_by_value(batch_helpers)

CLI_OPTIONS = ["--filter", "msat", "--tile", "16", "-q"]
#: The render settings `parasat render ... CLI_OPTIONS` uses (the CLI's defaults: exact
#: edge coverage and the perspective split at the default tolerance).
SETTINGS = cli.render_settings(cli.build_parser().parse_args(["render", "scene.npz", *CLI_OPTIONS]))


@pytest.fixture(scope="module")
def client():
    """One LocalCluster of 2 single-threaded worker processes for the module."""
    cluster, client = batch.start_local_cluster(2, retries=2)
    yield client
    client.close()
    cluster.close()


@pytest.fixture(scope="module")
def frames(tmp_path_factory):
    """4 scene files sharing 2 textures, and their single-process `parasat render` outputs."""
    root = tmp_path_factory.mktemp("frames")
    paths = write_frames(root, count=4, textures=2)
    ref = root / "ref"
    ref.mkdir()
    for p in paths:
        out = ref / (os.path.splitext(os.path.basename(p))[0] + ".exr")
        assert cli.main(["render", p, *CLI_OPTIONS, "--out", str(out)]) == 0
    return paths, ref


def assert_same_as_reference(out_dir, ref_dir, names):
    for name in names:
        got, want = out_dir / name, ref_dir / name
        assert got.read_bytes() == want.read_bytes(), name
        a, b = read_image(got), read_image(want)
        assert a.shape == (24, 32, 4) and np.array_equal(a.view(np.uint64), b.view(np.uint64))


def exr_names(paths):
    return [os.path.splitext(os.path.basename(p))[0] + ".exr" for p in paths]


def test_batch_is_bit_for_bit_the_single_renders_and_sends_each_texture_once(client, frames, tmp_path, monkeypatch):
    paths, ref = frames
    sent = []
    real_submit = client.submit
    monkeypatch.setattr(client, "submit", lambda fn, *a, **kw: sent.append(kw.get("key")) or real_submit(fn, *a, **kw))
    # mesh arrays from 2 KiB on are shared: the checker plane's triangles (3 KiB) and uvs (6 KiB)
    summary = batch.render_batch(paths, tmp_path, SETTINGS,
                                 batch.BatchOptions(progress=False, share_min_bytes=2048), client=client)
    assert [o.status for o in summary.outcomes] == ["done"] * 4, summary.text()
    assert_same_as_reference(tmp_path, ref, exr_names(paths))
    # 4 frames, 2 distinct textures + the same triangles and uvs: 4 array tasks keyed by content hash
    shared = [k for k in sent if k.startswith("parasat-array-")]
    assert len(shared) == len(set(shared)) == 4 and summary.arrays_sent == 4
    assert summary.bytes_shared == 2 * 16 * 16 * 8 + 3072 + 6144  # two 16x16 float64 checkers, triangles, uvs
    assert len([k for k in sent if k.startswith("parasat-frame-")]) == 4
    # frames differ (the camera moves), so equality above is not trivial
    imgs = [read_image(tmp_path / n) for n in exr_names(paths)]
    assert not np.array_equal(imgs[0], imgs[2])
    # gathered: the client writes the same files
    gathered = tmp_path / "gathered"
    gathered.mkdir()
    summary = batch.render_batch(paths, gathered, SETTINGS, batch.BatchOptions(gather=True, progress=False),
                                 client=client)
    assert len(summary.done) == 4, summary.text()
    assert_same_as_reference(gathered, ref, exr_names(paths))


def test_a_worker_killed_mid_task_costs_only_its_task(client, frames, tmp_path):
    paths, ref = frames
    client.register_plugin(KillOnFirstRun("frame_0001", tmp_path), name="kill-frame-1")
    try:
        summary = batch.render_batch(paths, tmp_path, SETTINGS, batch.BatchOptions(progress=False), client=client)
    finally:
        client.unregister_worker_plugin("kill-frame-1")
    assert (tmp_path / "killed-frame_0001").is_file(), "the plugin did not kill a worker"
    assert [o.status for o in summary.outcomes] == ["done"] * 4, summary.text()
    assert_same_as_reference(tmp_path, ref, exr_names(paths))
    assert not [f for f in os.listdir(tmp_path) if f.startswith(".parasat-")]


def test_rerun_skips_complete_frames_and_redoes_missing_or_broken_ones(client, frames, tmp_path):
    paths, ref = frames
    names = exr_names(paths)
    assert len(batch.render_batch(paths, tmp_path, SETTINGS, batch.BatchOptions(progress=False),
                                  client=client).done) == 4
    (tmp_path / names[1]).unlink()
    data = (tmp_path / names[2]).read_bytes()
    (tmp_path / names[2]).write_bytes(data[: len(data) // 2])  # truncated: not complete
    stamp = {n: os.stat(tmp_path / n).st_mtime_ns for n in (names[0], names[3])}
    summary = batch.render_batch(paths, tmp_path, SETTINGS, batch.BatchOptions(progress=False), client=client)
    assert [o.status for o in summary.outcomes] == ["skipped", "done", "done", "skipped"], summary.text()
    assert stamp == {n: os.stat(tmp_path / n).st_mtime_ns for n in stamp}
    assert_same_as_reference(tmp_path, ref, names)
    # a different resolution makes the existing outputs incomplete
    assert not batch.output_is_complete(tmp_path / names[0], (16, 12))
    summary = batch.render_batch(paths, tmp_path, SETTINGS, batch.BatchOptions(progress=False, overwrite=True),
                                 client=client)
    assert len(summary.done) == 4 and "4 done, 0 skipped, 0 failed" in summary.text()


def test_bad_scene_files_fail_alone_with_their_message(client, frames, tmp_path):
    paths, ref = frames
    garbage = tmp_path / "garbage.npz"
    garbage.write_bytes(b"this is not a scene file")
    from parasat.scene import Scene

    broken = Scene.load(paths[0])  # loads, but cannot be rendered: a triangle indexes a missing vertex
    broken.meshes[0].triangles = broken.meshes[0].triangles.copy()
    broken.meshes[0].triangles[0, 0] = 10 ** 6
    broken_path = tmp_path / "broken.npz"
    try:
        broken.save(broken_path)
    except Exception as exc:  # pragma: no cover - the scene model refuses it already
        pytest.skip(f"the scene model refuses the broken scene: {exc}")
    files = [paths[0], str(garbage), paths[1], str(broken_path), str(tmp_path / "missing.npz")]
    summary = batch.render_batch(files, tmp_path, SETTINGS, batch.BatchOptions(progress=False), client=client)
    status = [o.status for o in summary.outcomes]
    assert status == ["done", "failed", "done", "failed", "failed"], summary.text()
    messages = {os.path.basename(o.scene_file): o.message for o in summary.failed}
    assert "garbage.npz" in messages["garbage.npz"]
    assert "missing.npz" in messages["missing.npz"]
    assert messages["broken.npz"] and "Traceback" not in messages["broken.npz"]
    assert not (tmp_path / "garbage.exr").exists() and not (tmp_path / "broken.exr").exists()
    assert_same_as_reference(tmp_path, ref, exr_names(paths[:2]))
    text = summary.text()
    assert "2 done, 0 skipped, 3 failed" in text and text.count("FAILED") == 3


def test_cli_render_batch_end_to_end(frames, tmp_path, capsys):
    """The command itself: its own local cluster (--workers 2), a failed frame -> exit 1 and listed,
    a rerun skips, bad options exit 2 before any cluster starts."""
    paths, ref = frames
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"PK broken")
    out = tmp_path / "out"
    argv = ["render-batch", *paths, str(bad), "--out-dir", str(out), *CLI_OPTIONS, "--workers", "2"]
    assert cli.main(argv) == 1
    text = capsys.readouterr().out
    assert "4 done, 0 skipped, 1 failed" in text and f"FAILED {bad}" in text and "per frame median" in text
    assert_same_as_reference(out, ref, exr_names(paths))
    assert cli.main(["render-batch", *paths, "--out-dir", str(out), *CLI_OPTIONS]) == 0
    assert "0 done, 4 skipped, 0 failed" in capsys.readouterr().out
    assert cli.main(["render-batch", *paths, "--out-dir", str(tmp_path / "no" / "such"), "-q"]) == 2
    assert "parent directory" in capsys.readouterr().err
    assert cli.main(["render-batch", paths[0], paths[0], "--out-dir", str(out), "-q", "--overwrite"]) == 2
    assert "names must differ" in capsys.readouterr().err
    assert cli.main(["render-batch", paths[0], "--out-dir", str(out), "--workers", "0"]) == 2
    assert cli.main(["render-batch", paths[0], "--out-dir", str(out), "--k", "7", "--overwrite"]) == 2


def test_render_batch_takes_the_render_settings_as_parasat_render_does(frames, tmp_path, capsys):
    """The settings' flags (from their declaration) reach every frame as they reach a single
    render; a bad setting exits 2 naming its flag before any task (the output folder is not made)."""
    paths, _ = frames
    flags = ["--tolerance", "0.03", "--staircase-tolerance", "0.03", "--no-split", "--tile", "16", "-q"]
    single = tmp_path / "single"
    single.mkdir()
    for p in paths[:2]:
        out = single / (os.path.splitext(os.path.basename(p))[0] + ".exr")
        assert cli.main(["render", p, *flags, "--out", str(out)]) == 0
    default = tmp_path / "default.exr"
    assert cli.main(["render", paths[0], "--tile", "16", "-q", "--out", str(default)]) == 0
    assert not np.array_equal(read_image(default), read_image(single / exr_names(paths)[0]))  # the flags matter
    out = tmp_path / "out"
    assert cli.main(["render-batch", *paths[:2], "--out-dir", str(out), *flags, "--workers", "1"]) == 0
    assert_same_as_reference(out, single, exr_names(paths[:2]))
    capsys.readouterr()
    missing = tmp_path / "never"
    for bad, needle in ((["--tolerance", "2"], "--tolerance: render setting: tolerance must be None or a finite "
                                                 "number in [1e-06, 1]"),
                        (["--filter", "ewa", "--sub", "4", "4"], "--sub: option subdivisions=(4, 4) applies only")):
        assert cli.main(["render-batch", paths[0], "--out-dir", str(missing), *bad]) == 2
        assert needle in capsys.readouterr().err
        assert not missing.exists()


def test_core_imports_and_renders_without_dask(tmp_path):
    """numpy alone: parasat (cli and batch included) imports and renders; render-batch says what to install."""
    code = (
        "import sys\n"
        "sys.modules['distributed'] = None\n"
        "sys.modules['dask'] = None\n"
        "from parasat import cli, batch\n"
        f"png = {str(tmp_path / 'a.png')!r}\n"
        "assert cli.main(['render', '--scene', 'checker-plane', '--res', '8', '6', '-q', '--out', png]) == 0\n"
        f"rc = cli.main(['render-batch', 'x.npz', '--out-dir', {str(tmp_path)!r}])\n"
        "assert rc == 2, rc\n"
    )
    env = dict(os.environ)
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=120)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "pip install 'parasat[distributed]'" in proc.stderr


def test_cli_on_a_running_scheduler_with_gather(client, frames, tmp_path, capsys):
    """The cluster form: --scheduler ADDRESS of a running cluster (here the module's), images gathered."""
    paths, ref = frames
    address = client.scheduler.address
    assert cli.main(["render-batch", *paths, "--out-dir", str(tmp_path), *CLI_OPTIONS, "--scheduler", address,
                     "--gather"]) == 0
    assert "4 done, 0 skipped, 0 failed" in capsys.readouterr().out
    assert_same_as_reference(tmp_path, ref, exr_names(paths))
    assert cli.main(["render-batch", paths[0], "--out-dir", str(tmp_path), "--scheduler", address,
                     "--workers", "2"]) == 2  # one or the other


def test_ctrl_c_stops_the_batch_keeps_finished_frames_and_a_rerun_resumes(client, frames, tmp_path, capsys,
                                                                          monkeypatch):
    """KeyboardInterrupt (Ctrl-C) while the third scene file is read: exit 130, tasks cancelled,
    no temporary files; the same command again renders what is missing."""
    paths, ref = frames
    real_load = cli._load_scene

    def load(args):
        if args.scene_file == paths[2]:
            raise KeyboardInterrupt
        return real_load(args)

    monkeypatch.setattr(cli, "_load_scene", load)
    argv = ["render-batch", *paths, "--out-dir", str(tmp_path), *CLI_OPTIONS, "--scheduler", client.scheduler.address]
    assert cli.main(argv) == 130
    assert "interrupted; finished frames are kept" in capsys.readouterr().err
    assert not [f for f in os.listdir(tmp_path) if f.startswith(".parasat-")]
    written = sorted(os.listdir(tmp_path))
    assert set(written) <= set(exr_names(paths[:2]))
    if written:
        assert_same_as_reference(tmp_path, ref, written)
    monkeypatch.setattr(cli, "_load_scene", real_load)
    assert cli.main(argv) == 0
    assert f"{4 - len(written)} done, {len(written)} skipped, 0 failed" in capsys.readouterr().out
    assert_same_as_reference(tmp_path, ref, exr_names(paths))
