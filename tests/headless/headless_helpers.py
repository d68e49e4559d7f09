"""Helpers of the headless tests: run the real ``blender`` binary (3.4 on CI) as a subprocess."""
import os
import shutil
import subprocess
import sys

import pytest

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
SCRIPTS = os.path.join(REPO, "blender_scripts")
BLENDER = shutil.which("blender")

#: Generous per-call limit; a headless call takes about a second on the 2-core CI machine.
TIMEOUT = 300


def run_blender(*args, blend=None, env=None, timeout=TIMEOUT):
    """Run ``blender -b [blend] --python-exit-code 1 <args>`` and return the CompletedProcess."""
    if BLENDER is None:
        pytest.skip("the `blender` binary is not on PATH (CI installs Debian's blender 3.4: .ci/run)")
    cmd = [BLENDER, "-b"] + ([str(blend)] if blend else []) + ["--factory-startup", "--python-exit-code", "1"]
    cmd += [str(a) for a in args]
    full_env = dict(os.environ)
    full_env.pop("PYTHONPATH", None)
    full_env.update(env or {})
    return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, env=full_env, cwd=REPO)


def script(name):
    return os.path.join(SCRIPTS, name)


#: The start of a :func:`run_blender_result` script: the add-on enabled from this checkout, an
#: empty 24 x 18 scene with a 2 m plane (``plane``), a camera looking down at it and a sun.
SUNLIT_PLANE = r'''
import json, math, sys, bpy
import numpy as np
sys.path.insert(0, {repo!r})
sys.path.insert(0, {scripts!r})
import _common
_common.enable_addon()
from addon import extract
from parasat.render import render
bpy.ops.wm.read_homefile(use_empty=True)
scene = bpy.context.scene
scene.render.resolution_x, scene.render.resolution_y = 24, 18
bpy.ops.mesh.primitive_plane_add(size=2.0)
plane = bpy.context.active_object
cam = bpy.data.objects.new("Camera", bpy.data.cameras.new("Camera"))
cam.location = (0.0, -2.5, 1.5)
cam.rotation_euler = (math.radians(60), 0.0, 0.0)
scene.collection.objects.link(cam)
scene.camera = cam
sun = bpy.data.objects.new("Sun", bpy.data.lights.new("Sun", "SUN"))
scene.collection.objects.link(sun)
'''


def run_blender_result(tmp_path, template):
    """Run *template* (a Python script for Blender with ``{repo}`` and ``{scripts}`` fields) in
    ``blender -b --factory-startup`` and return the JSON the script printed after ``RESULT ``;
    the test fails with Blender's output when the script fails or prints none."""
    import json

    make = tmp_path / "make.py"
    make.write_text(template.format(repo=REPO, scripts=SCRIPTS))
    proc = run_blender("--factory-startup", "-P", make)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    line = [l for l in proc.stdout.splitlines() if l.startswith("RESULT ")]
    assert line, proc.stdout[-3000:] + proc.stderr[-3000:]
    return json.loads(line[0][len("RESULT "):])
