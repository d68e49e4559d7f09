"""The add-on in the real Blender 3.4 UI under Xvfb, driven by simulated clicks and keys.

One Blender session (tests/gui/gui_driver.py, about 50 s on 2 cores): the built zip is
installed through the Preferences operators, *Render Active Mesh* is clicked in the
Properties editor, a second click at the same place (pointer not moved) starts a slow
render that Esc cancels, a third click renders again; the Full Plan button's operator opens
the plan; Render Animation of 60 frames asks first, runs once confirmed, and Esc stops it. Needs ``xvfb-run`` and ``blender`` (``.ci/run`` installs both); skipped without them.
"""
import json
import os
import shutil
import subprocess
import sys

import pytest

HERE = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.dirname(os.path.dirname(HERE))
BLENDER = shutil.which("blender")
XVFB_RUN = shutil.which("xvfb-run")


@pytest.fixture(scope="module")
def session(tmp_path_factory):
    """Run the driver once; return what it saw (the JSON it wrote)."""
    if BLENDER is None or XVFB_RUN is None:
        pytest.skip("needs `blender` and `xvfb-run` on PATH (.ci/run installs blender and xvfb)")
    tmp = tmp_path_factory.mktemp("gui")
    build = subprocess.run([sys.executable, os.path.join(REPO, "addon", "build_addon.py"), "--dist", str(tmp)],
                           capture_output=True, text=True, timeout=120)
    assert build.returncode == 0, build.stderr
    (archive,) = tmp.glob("*.zip")
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    for name in ("CONFIG", "SCRIPTS", "DATAFILES"):  # throw-away preferences and installed add-ons
        env[f"BLENDER_USER_{name}"] = str(tmp / name.lower())
    out = tmp / "seen.json"
    cmd = [XVFB_RUN, "-a", "-s", "-screen 0 1600x1000x24", BLENDER, "--factory-startup", "--enable-event-simulate",
           "-P", os.path.join(HERE, "gui_driver.py"), "--", str(archive), str(out)]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=600, env=env, cwd=str(tmp))
    assert out.is_file(), proc.stdout[-3000:] + proc.stderr[-3000:]
    seen = json.loads(out.read_text())
    assert "error" not in seen, seen["error"] + proc.stdout[-2000:]
    seen["install_dir"] = str(tmp / "scripts")
    return seen


def test_installed_through_preferences(session):
    assert session["enabled"]
    assert os.path.isfile(os.path.join(session["install_dir"], "addons", "parasat_addon", "__init__.py"))


def test_click_renders_and_shows_the_image(session):
    first = session["first"]
    assert session["running_seen"]  # the click started the modal render
    image = first["image"]
    assert image["size"] == [64, 48] and image["owned"]
    assert image["covered"] == pytest.approx(1.0) and image["rgb_ptp"] > 0.3  # a textured picture
    # no Image Editor in the Layout workspace: Render In (factory: New Window) opened one showing it
    assert first["windows"] == 2 and [1, "parasat_render"] in first["shown"]
    summary = first["summary"].splitlines()
    assert summary[0] == "parasat_render: 64 x 48 px" and summary[1].startswith("msat filter, ")
    assert first["plan_text"] == "parasat plan"


def test_esc_cancels_a_second_render_and_keeps_the_image(session):
    assert session["second"]["image"] == session["first"]["image"]  # same size and same pixels
    assert "parasat: render cancelled; the previous result is unchanged" in session["reports"]


def test_button_is_usable_again_without_moving_the_pointer(session):
    third = session["third"]["image"]
    assert third["size"] == [40, 30] and third["digest"] != session["first"]["image"]["digest"]
    # the Image Editor the first render opened is reused: no further window
    assert session["third"]["windows"] == 2 and [1, "parasat_render"] in session["third"]["shown"]
    assert "rendered 'Plane' at 40 x 30 with point" in session["reports"]
    assert session["reports"].count("rendered 'Plane' at 64 x 48 with msat") >= 1
    assert "already running" not in session["reports"]


def test_full_plan_opens_the_plan_text(session):
    assert session["texts_shown"] == ["parasat plan"]


def test_long_animation_asks_first_then_esc_stops_it(session):
    assert not session["animation_before_confirm"]  # the click only asked
    files = session["animation_files"]
    assert 1 <= len(files) < 60 and files[0] == "f_0001.exr"  # confirmed, started, stopped by Esc
    assert f"animation cancelled after {len(files)} of 60 frames" in session["reports"]


def test_render_in_image_editor_takes_over_the_largest_area(session):
    fourth = session["fourth"]
    assert fourth["windows"] == 1 and fourth["shown"] == [[0, "parasat_render"]]
    assert "VIEW_3D" not in fourth["areas"]  # the 3D viewport, the largest area, became the Image Editor
