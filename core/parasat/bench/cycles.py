"""Cycles renders for the benchmark, run in a subprocess (the core never imports ``bpy``).

The work is done by ``blender_scripts/bench_cycles.py`` under either a Python that has
pip ``bpy`` or the ``blender`` binary; this module writes the scene, runs that script,
relays its progress and reads its result back.

What Cycles renders: every mesh with its material as an Emission shader (EMISSION) or
a Lambert Diffuse BSDF (DIFFUSE) fed by a *Closest* Image Texture of the core texture
(its wrap mode kept), the scene's lights (ideal, casting shadows), the world lighting the surfaces, all bounces 0,
the world colour seen by camera rays only, transparent film, box pixel filter of width
1, no denoising, no adaptive sampling, Standard view transform, CPU. A pixel therefore
converges to the average over the pixel square of what the camera sees under parasat's
shading model (no shadows, no indirect or world light). Texture/material alpha is not
simulated. See the script's docstring for details.
"""
from __future__ import annotations

import collections
import dataclasses
import os
import queue
import re
import shlex
import subprocess
import sys
import tempfile
import threading
import time
from typing import Callable, Dict, Optional, Sequence, Tuple

import numpy as np

from ..errors import ParasatError

#: Lines of the child's output quoted in a :class:`CyclesError`.
TAIL_LINES = 25
#: Seconds allowed for ``import bpy`` in :func:`cycles_python_available`.
PROBE_TIMEOUT = 120.0
_PROGRESS = re.compile(r"^PROGRESS (\d+) (\d+)\s*$")
_VERSION_TAG = "PARASAT_BPY_VERSION"
#: Cycles' limits on samples per pixel and render threads (checked again by the script).
MAX_SAMPLES = 1 << 24
MAX_THREADS = 1024


class CyclesError(ParasatError):
    """The Cycles subprocess could not be started, failed, timed out or wrote an unusable result.

    The message quotes the command and the last lines of the child's output.
    """


def default_script() -> str:
    """Path of ``blender_scripts/bench_cycles.py`` in the source tree this module was imported from.

    Returns
    -------
    str
        ``<repo>/blender_scripts/bench_cycles.py`` (it may not exist when parasat was
        installed from a wheel: pass ``script=`` explicitly then).
    """
    here = os.path.dirname(os.path.abspath(__file__))
    return os.path.join(os.path.dirname(os.path.dirname(os.path.dirname(here))), "blender_scripts",
                        "bench_cycles.py")


def is_blender_binary(python: str) -> bool:
    """True if *python* names a Blender executable (its file name starts with ``blender``), which takes
    ``-b ... -P script -- args`` rather than ``script args``."""
    return os.path.basename(os.fspath(python)).lower().startswith("blender")


def _child_env(python: str) -> dict:
    env = dict(os.environ)
    if is_blender_binary(python):
        env.pop("PYTHONPATH", None)  # Blender's own Python must not pick up another interpreter's packages
    env["PYTHONUNBUFFERED"] = "1"
    return env


def cycles_python_available(python: str) -> Tuple[bool, str]:
    """Whether *python* can run the Cycles bench (it imports ``bpy``).

    Parameters
    ----------
    python : str
        A Python executable (with pip ``bpy`` for it to succeed) or a Blender binary
        (file name starting with ``blender``; probed with ``-b --python-expr``).

    Returns
    -------
    (bool, str)
        ``(True, bpy.app.version_string)``, e.g. ``(True, "4.5.4 LTS")``, or
        ``(False, reason)`` with a reason a user can act on (executable not found, no
        ``bpy`` module, timeout after :data:`PROBE_TIMEOUT` seconds, ...). Never raises
        for a bad executable.
    """
    code = (f"import bpy, os, sys; print({_VERSION_TAG!r}, bpy.app.version_string); "
            f"sys.stdout.flush(); sys.stderr.flush(); os._exit(0)")
    if is_blender_binary(python):
        cmd = [python, "-b", "--factory-startup", "--python-exit-code", "1", "--python-expr", code]
    else:
        cmd = [python, "-c", code]
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=PROBE_TIMEOUT, env=_child_env(python),
                              stdin=subprocess.DEVNULL)
    except FileNotFoundError:
        return False, f"{python}: no such executable"
    except PermissionError:
        return False, f"{python}: not executable (permission denied)"
    except OSError as exc:
        return False, f"{python}: cannot run: {exc}"
    except subprocess.TimeoutExpired:
        return False, f"{python}: `import bpy` did not finish within {PROBE_TIMEOUT:g} s"
    for line in proc.stdout.splitlines():
        if line.startswith(_VERSION_TAG + " "):
            return True, line[len(_VERSION_TAG) + 1:].strip()
    lines = [ln for ln in (proc.stderr + "\n" + proc.stdout).splitlines() if ln.strip()]
    last = lines[-1].strip() if lines else f"exit status {proc.returncode}"
    hint = " (install it with `pip install bpy==4.5.4 'numpy<2'`)" if "No module named 'bpy'" in last else ""
    return False, f"{python}: cannot import bpy: {last}{hint}"


def _reader(stream, put, done=None):
    """Thread body: call *put* with every line of *stream*, then *done* (if given) at end of file."""
    try:
        for line in iter(stream.readline, ""):
            put(line)
    finally:
        if done is not None:
            done()


def _check_samples(samples) -> list:
    try:
        values = [int(s) for s in samples]
        exact = all(int(s) == s for s in samples)
    except (TypeError, ValueError):
        raise ValueError(f"samples must be a sequence of integers, got {samples!r}")
    if not values or not exact or any(not 1 <= s <= MAX_SAMPLES for s in values):
        raise ValueError(f"samples must be a non-empty sequence of integers in 1..{MAX_SAMPLES}, got {samples!r}")
    if len(set(values)) != len(values):
        raise ValueError(f"samples must not repeat a value, got {values}")
    return values


@dataclasses.dataclass(frozen=True)
class CyclesSettings:
    """How :func:`render_cycles_series` has Cycles render (checked when it is called).

    Attributes
    ----------
    repeats : int
        Timed renders per sample count (>= 1). Only the first one's image is returned.
    seed : int
        Cycles seed (0..2**31-1), the same for every render (not animated).
    threads : int
        Cycles CPU threads, 0 = all cores.
    adaptive_threshold : float
        Cycles adaptive sampling's noise threshold in [0, 1); 0 = plain sampling (every
        pixel gets the sample count), else the sample counts are each pixel's maximum.
    """

    repeats: int = 5
    seed: int = 0
    threads: int = 0
    adaptive_threshold: float = 0.0


def render_cycles_series(scene, samples: Sequence[int], *, script: str, python: str = sys.executable,
                         settings: Optional[CyclesSettings] = None, workdir: Optional[str] = None,
                         timeout: Optional[float] = None,
                         progress: Optional[Callable[[int, int], None]] = None) -> Dict:
    """Render *scene* with Cycles at each sample count, *repeats* timed renders each, in a subprocess.

    Parameters
    ----------
    scene : parasat.scene.Scene
        The core scene (needs a camera and at least one textured material). It is
        saved to a temporary ``.npz`` that the child loads.
    samples : sequence of int
        Cycles samples per pixel, each in 1..2**24, no value twice; the order is kept.
    script : str
        Path of ``blender_scripts/bench_cycles.py`` (:func:`default_script` gives the
        one of this source tree).
    python : str
        Executable: a Python with pip ``bpy`` (run as ``[python, script, args...]``) or
        a Blender binary (file name starting with ``blender``; run as ``[blender, "-b",
        "--factory-startup", "--python-exit-code", "1", "-P", script, "--", args...]``).
        Default: this interpreter.
    settings : CyclesSettings or None
        Timed repeats per sample count, seed and threads (None: the defaults).
    workdir : str or None
        Directory for the temporary scene and result files (a private subdirectory is
        created there and removed afterwards); the system temporary directory if None.
    timeout : float or None
        Seconds allowed for the whole child run (None = no limit).
    progress : callable(done, total) or None
        Called in this thread after every child render (the untimed warm-up
        included: ``total = 1 + len(samples) * repeats``).

    Returns
    -------
    dict
        ``"samples"``: list of int, as given; ``"times"``: list (one per sample count)
        of lists of *repeats* floats, wall seconds of each ``bpy.ops.render.render()``
        (scene sync + render, readback excluded); ``"images"``: dict sample count ->
        float64 (H, W, 4) linear RGBA, row 0 = bottom, alpha = coverage with RGB
        premultiplied by it (film transparent); ``"blender_version"``: str;
        ``"threads"``: int, Cycles threads actually used; ``"device"``: ``"CPU"``;
        ``"command"``: list of str, the child's command line.

    Raises
    ------
    ValueError
        On bad *samples*, *settings* or *timeout* values.
    CyclesError
        If the script is missing, the executable cannot be started, the child fails
        (its ``bench_cycles: error: ...`` line and the last lines of its output are in
        the message), times out (the child is killed) or writes an inconsistent result.
    KeyboardInterrupt
        Re-raised after killing the child.
    """
    # 60+ lines, 8 parameters: the docstring documents the child protocol; the call signature is kept
    settings = settings or CyclesSettings()
    values = _check_samples(samples)
    _check_settings(settings, timeout)
    script = os.path.abspath(os.fspath(script))
    if not os.path.isfile(script):
        raise CyclesError(f"Cycles bench script {script} does not exist (it is blender_scripts/bench_cycles.py "
                          f"in the parasat repository)")
    python = os.fspath(python)
    if workdir is not None and not os.path.isdir(workdir):
        raise CyclesError(f"workdir {workdir} is not a directory")
    repeats = int(settings.repeats)
    with tempfile.TemporaryDirectory(prefix="parasat-cycles-", dir=workdir) as tmp:
        scene_path = os.path.join(tmp, "scene.npz")
        out_path = os.path.join(tmp, "result.npz")
        scene.save(scene_path)
        args = ["--scene", scene_path, "--out", out_path, "--samples", *map(str, values),
                "--repeats", str(repeats), "--seed", str(int(settings.seed)), "--threads", str(int(settings.threads)),
                "--adaptive-threshold", repr(float(settings.adaptive_threshold))]
        cmd = _child_command(python, script, args)
        _run_child(cmd, python, timeout, progress)
        if not os.path.isfile(out_path):
            raise CyclesError(f"{_quote(cmd)} exited 0 but wrote no result {out_path}")
        result = _read_result(out_path, cmd, values, repeats, scene)
    result["command"] = cmd
    return result


def _check_settings(settings: CyclesSettings, timeout) -> None:
    """ValueError naming the field unless the repeats, seed, threads and *timeout* are valid."""
    repeats, seed, threads = settings.repeats, settings.seed, settings.threads
    if int(repeats) != repeats or repeats < 1:
        raise ValueError(f"repeats must be an integer >= 1, got {repeats!r}")
    if int(seed) != seed or not 0 <= seed < 2 ** 31:
        raise ValueError(f"seed must be an integer in 0..{2 ** 31 - 1}, got {seed!r}")
    if int(threads) != threads or not 0 <= threads <= MAX_THREADS:
        raise ValueError(f"threads must be an integer in 0..{MAX_THREADS} (0 = all cores), got {threads!r}")
    if timeout is not None and not timeout > 0:
        raise ValueError(f"timeout must be > 0 seconds or None, got {timeout!r}")
    if not 0.0 <= float(settings.adaptive_threshold) < 1.0:
        raise ValueError(f"adaptive_threshold must be in [0, 1) (0 = plain sampling), "
                         f"got {settings.adaptive_threshold!r}")


def _child_command(python: str, script: str, args) -> list:
    """The command line running *script* with *args* under *python*: a Blender binary
    in background mode, any other executable as a plain Python."""
    if is_blender_binary(python):
        return [python, "-b", "--factory-startup", "--python-exit-code", "1", "-P", script, "--", *args]
    return [python, script, *args]


def _quote(cmd) -> str:
    return " ".join(shlex.quote(str(c)) for c in cmd)


def _run_child(cmd, python, timeout, progress):
    """Run *cmd*, relay its PROGRESS lines, raise CyclesError on failure/timeout, kill it on any exception."""
    try:
        proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, stdin=subprocess.DEVNULL,
                                text=True, errors="replace", bufsize=1, env=_child_env(python))
    except OSError as exc:
        raise CyclesError(f"cannot start {cmd[0]}: {exc} (pass python= a Python with pip bpy or a blender binary)")
    lines = queue.Queue()
    tail = collections.deque(maxlen=TAIL_LINES)
    err_tail = collections.deque(maxlen=TAIL_LINES)
    readers = [threading.Thread(target=_reader, args=(proc.stdout, lines.put, lambda: lines.put(None)), daemon=True),
               threading.Thread(target=_reader, args=(proc.stderr, err_tail.append), daemon=True)]
    for t in readers:
        t.start()
    deadline = None if timeout is None else time.monotonic() + float(timeout)
    timed_out = False
    try:
        while True:
            wait = 0.5 if deadline is None else min(0.5, deadline - time.monotonic())
            if wait <= 0:
                timed_out = True
                break
            try:
                line = lines.get(timeout=wait)
            except queue.Empty:
                continue
            if line is None:
                break
            m = _PROGRESS.match(line)
            if m:
                if progress is not None:
                    progress(int(m.group(1)), int(m.group(2)))
            else:
                tail.append(line)
        if timed_out:
            proc.kill()
        else:
            remaining = None if deadline is None else max(deadline - time.monotonic(), 0.0)
            try:
                proc.wait(timeout=remaining)
            except subprocess.TimeoutExpired:
                timed_out = True
                proc.kill()
        proc.wait()
    finally:
        if proc.poll() is None:  # an exception (KeyboardInterrupt, a failing progress callback): kill the child
            proc.kill()
            proc.wait()
        for t in readers:
            t.join(timeout=5)
        proc.stdout.close()
        proc.stderr.close()
    if timed_out:
        raise CyclesError(f"{_quote(cmd)} did not finish within {timeout:g} s and was killed"
                          + _tail_text(err_tail, tail))
    if proc.returncode != 0:
        errors = [ln.strip() for ln in err_tail if "bench_cycles: error:" in ln]
        head = errors[-1] if errors else f"exit status {proc.returncode}"
        raise CyclesError(f"Cycles bench failed: {head}\ncommand: {_quote(cmd)} (exit status {proc.returncode})"
                          + _tail_text(err_tail, tail))


def _tail_text(err_tail, out_tail) -> str:
    text = ""
    if err_tail:
        text += "\nlast lines of stderr:\n" + "".join(err_tail).rstrip("\n")
    if out_tail:
        text += "\nlast lines of stdout:\n" + "".join(out_tail).rstrip("\n")
    return text


def _read_result(path, cmd, samples, repeats, scene) -> Dict:
    """Load the child's RESULT.npz and check it against what was asked."""
    try:
        with np.load(path, allow_pickle=False) as data:
            got = {k: data[k] for k in ("samples", "times", "images", "blender_version", "threads", "device")}
    except Exception as exc:
        raise CyclesError(f"cannot read the Cycles result {path} written by {_quote(cmd)}: {exc}")
    h, w = int(scene.camera.resolution_y), int(scene.camera.resolution_x)
    n = len(samples)
    problems = []
    if [int(s) for s in got["samples"]] != samples:
        problems.append(f"samples {got['samples'].tolist()} != {samples}")
    if got["times"].shape != (n, repeats):
        problems.append(f"times shape {got['times'].shape} != {(n, repeats)}")
    if got["images"].shape != (n, h, w, 4):
        problems.append(f"images shape {got['images'].shape} != {(n, h, w, 4)}")
    if problems:
        raise CyclesError(f"the Cycles result {path} does not match the request: {'; '.join(problems)}")
    images = got["images"]
    return {"samples": list(samples),
            "times": [[float(t) for t in row] for row in got["times"]],
            "images": {s: images[i].astype(np.float64) for i, s in enumerate(samples)},
            "blender_version": str(got["blender_version"]),
            "threads": int(got["threads"]),
            "device": str(got["device"])}
