"""Issue 13, causes 2 and 3: render sizes and integers beyond every limit.

Cause 2: ``--res 100000 100000`` (or a scene file with that resolution; also 20000 x
20000 under a 3 GiB address-space cap) printed the plan, then a raw MemoryError.
Cause 3: ``--res 99999999999999999999 1`` gave an OverflowError traceback and
``--tile 99999999999999999999`` a TypeError traceback.
Now: integers are range-checked on their exact value before any conversion, and the
size (67.1 Mpx unless --max-pixels raises it) and the memory estimate before anything
is allocated; exit 2 with one line naming the input.
"""
import resource

import numpy as np
import pytest

from parasat import limits
from parasat.limits import LimitError
from parasat.render import render
from parasat.scenes import builtin

from hostile_helpers import SMALL, assert_clean_error, run_cli, run_cli_process, save_scene


def test_res_beyond_the_largest_side_is_refused(tmp_path, capsys):
    """Cause 2: --res 100000 100000 -> exit 2 naming --res, no plan printed, nothing written."""
    code, out, err = run_cli(capsys, "render", "--scene", "checker-plane", "--res", 100000, 100000,
                             "--out", tmp_path / "o.exr")
    assert_clean_error(code, err, "--res W", "65536")
    assert "Render plan" not in out and list(tmp_path.iterdir()) == []


def test_res_over_the_pixel_limit_says_the_memory_it_needs(tmp_path, capsys):
    """Cause 2: 20000 x 20000 = 400 Mpx is over the 67.1 Mpx limit; the message gives the memory."""
    code, out, err = run_cli(capsys, "render", "--scene", "checker-plane", "--res", 20000, 20000,
                             "--out", tmp_path / "o.exr")
    assert_clean_error(code, err, "20000 x 20000", "67.1 Mpx", "GiB", "--max-pixels")
    assert list(tmp_path.iterdir()) == []


def test_scene_file_with_a_huge_resolution_is_refused(tmp_path, capsys):
    """Cause 2: the same limit for a scene file's own resolution (the plan is never made)."""
    def edit(scene):
        scene.camera.resolution_x = scene.camera.resolution_y = 60000
    path = save_scene(tmp_path, edit)
    code, out, err = run_cli(capsys, "render", path, "--out", tmp_path / "o.exr")
    assert_clean_error(code, err, "60000 x 60000", "memory limit")
    assert "Render plan" not in out


def test_raised_limit_still_checks_memory_under_a_3gib_cap(tmp_path):
    """Cause 2: with --max-pixels raised, a 3 GiB address-space cap refuses 20000 x 20000 up front."""
    cap = 3 * 2 ** 30

    def limit():
        resource.setrlimit(resource.RLIMIT_AS, (cap, cap))

    proc = run_cli_process("render", "--scene", "checker-plane", "--res", 20000, 20000, "--max-pixels", 10 ** 9,
                           "--out", tmp_path / "o.exr", preexec_fn=limit)
    assert_clean_error(proc.returncode, proc.stderr, "would need about", "available")
    assert "MemoryError" not in proc.stderr and list(tmp_path.iterdir()) == []


def test_render_api_refuses_before_allocating():
    """Cause 2: render() applies the same limit (and max_pixels raises it)."""
    scene = builtin("checker-plane", (64, 48))
    scene.camera.resolution_x = scene.camera.resolution_y = 20000
    with pytest.raises(LimitError, match="exceeds parasat's memory limit of 67.1 Mpx"):
        render(scene, "point")
    scene.camera.resolution_x, scene.camera.resolution_y = 64, 48
    with pytest.raises(LimitError, match="limit of 0.0 Mpx"):
        render(scene, "point", max_pixels=1000)
    assert limits.MAX_RENDER_PIXELS == 8192 * 8192


@pytest.mark.parametrize("args, needle", [
    (["--res", "99999999999999999999", "1"], "--res W"),
    (["--res", "1", "-99999999999999999999"], "--res H"),
    (["--tile", "99999999999999999999"], "--tile"),
    (["--tile", "0"], "--tile"),
])
def test_huge_integers_are_range_checked_before_conversion(tmp_path, capsys, args, needle):
    """Cause 3: 20-digit integers -> exit 2 naming the option (no OverflowError/TypeError)."""
    base = ["render", "--scene", "checker-plane", "-q", "--out", tmp_path / "o.exr"]
    if "--res" not in args:
        base += ["--res", "64", "48"]
    code, out, err = run_cli(capsys, *base, *args)
    assert_clean_error(code, err, needle, "must be an integer in [1, 65536]")
    assert list(tmp_path.iterdir()) == []


def test_scene_file_with_a_20_digit_or_infinite_resolution_is_refused(tmp_path, capsys):
    """Cause 3: a saved scene whose resolution is 10**20 (or inf) is refused naming the field."""
    for value, name in ((10 ** 20, "big.npz"), (float("inf"), "inf.npz")):
        def edit(scene, value=value):
            scene.camera.resolution_x = value
        path = save_scene(tmp_path, edit, name=name)
        code, out, err = run_cli(capsys, "render", path, "-q", "--out", tmp_path / "o.exr")
        assert_clean_error(code, err, "resolution")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["big.npz", "inf.npz"]


def test_check_int_takes_exact_values():
    assert limits.check_int("n", "12", 1, 20) == 12 and limits.check_int("n", np.int64(5), 1, 20) == 5
    assert limits.check_int("n", 7.0, 1, 20) == 7
    for bad in ("x", 7.5, float("nan"), float("inf"), True, None, 10 ** 30, "-3"):
        with pytest.raises(LimitError, match="n must be an integer"):
            limits.check_int("n", bad, 1, 20)
