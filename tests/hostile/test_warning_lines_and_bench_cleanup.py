"""Issue 13, the smaller findings: warnings printed as raw Python warning lines, and a
failed ``bench`` leaving an empty folder behind."""
import numpy as np
import pytest

from parasat.imageio import write_exr

from hostile_helpers import SMALL, run_cli


def test_warnings_are_one_clean_line_each(tmp_path, capsys):
    """A texture with NaN texels warns (BadTexelWarning): one ``parasat: warning:`` line,
    no ``file:line: Category:`` boilerplate and no source line."""
    pix = np.full((8, 8, 4), 0.5)
    pix[2, 3, 0] = np.nan
    write_exr(tmp_path / "nan.exr", pix)
    code, out, err = run_cli(capsys, *SMALL, "--texture", tmp_path / "nan.exr", "--out", tmp_path / "o.exr")
    assert code == 0, err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert lines == ["parasat: warning: texture 'nan.exr': replaced 1 NaN/Inf texel value(s) with 0.0"], err
    assert "BadTexelWarning" not in err and "warnings.warn" not in err


def test_quiet_run_still_shows_plan_warnings(tmp_path, capsys):
    """With -q the plan is not printed, but its warnings are, one line each."""
    from parasat.scenes import builtin

    scene = builtin("checker-plane", (32, 24))
    for m in scene.materials:
        m.shading = "DIFFUSE"
    scene.world_color = np.zeros(3)  # a non-black world would light it (issue 12)
    scene.save(tmp_path / "s.npz")
    code, out, err = run_cli(capsys, "render", tmp_path / "s.npz", "-q", "--out", tmp_path / "o.exr")
    assert code == 0
    assert [ln for ln in err.splitlines() if ln.strip()] == [
        "parasat: warning: DIFFUSE/PRINCIPLED material(s) visible but the scene has no lights and a black world: "
        "they render black"]


def test_failed_bench_leaves_no_empty_folder(tmp_path, monkeypatch):
    """A bench run that fails before writing anything removes the --out folder it created."""
    import parasat.bench

    def boom(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(parasat.bench, "run_bench", boom)
    from parasat import cli

    out = tmp_path / "benchout"
    assert cli.main(["bench", "--quick", "--no-cycles", "--no-oiio", "--no-scaling", "--out", str(out), "-q"]) == 130
    assert not out.exists()
    existing = tmp_path / "kept"
    existing.mkdir()
    assert cli.main(["bench", "--quick", "--no-cycles", "--no-oiio", "--no-scaling", "--out", str(existing), "-q"]) \
        == 130
    assert existing.is_dir()  # a folder that was there before stays
