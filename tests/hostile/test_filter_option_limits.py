"""Issue 13, cause 1: ``--sub 257 8`` (or ``--sub 1000000000 1``) gave a raw traceback and
exit 1: the plan checked only >= 1 while msat takes at most 256. Now the filter's own
option declaration (parasat.filters.validate_options) is checked when the plan is made:
exit 2 with one line naming the option and its range, before any pixel work."""
import pytest

from parasat.plan import make_plan
from parasat.render import render
from parasat.scenes import builtin

from hostile_helpers import SMALL, assert_clean_error, run_cli


@pytest.mark.parametrize("sub", [("257", "8"), ("1000000000", "1"), ("8", "300"), ("0", "4")])
def test_sub_beyond_msat_range_is_exit_2(tmp_path, capsys, sub):
    code, out, err = run_cli(capsys, *SMALL, "--sub", *sub, "--out", tmp_path / "o.exr")
    assert_clean_error(code, err, "subdivisions", "256")
    assert list(tmp_path.iterdir()) == []


def test_option_the_filter_does_not_use_is_refused(tmp_path, capsys):
    """The CLI counterpart of cause 13: ``--filter exact --k 0.5`` is refused, not ignored."""
    code, out, err = run_cli(capsys, *SMALL, "--filter", "exact", "--k", "0.5", "--out", tmp_path / "o.exr")
    assert_clean_error(code, err, "k")
    assert list(tmp_path.iterdir()) == []


def test_plan_and_render_check_the_range_first():
    scene = builtin("checker-plane", (16, 12))
    for call in (make_plan, render):
        with pytest.raises(ValueError, match="subdivisions"):
            call(scene, "msat", subdivisions=(257, 8))
    assert make_plan(scene, "msat", subdivisions=(256, 1)).options["subdivisions"] == (256, 1)
