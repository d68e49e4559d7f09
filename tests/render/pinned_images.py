"""Pinned images of the built-in scenes: the cases, the stored references and the comparison.

The references hold across machines within stated tolerances, not bit for bit: numpy's
float64 loops (transcendentals, reductions) round differently on other CPU families
(AVX-512 against AVX2), so the same code gives other bit patterns there.

Each case renders one of :data:`parasat.scenes.NAMES` at a small resolution with one filter
setting through :func:`parasat.render.render` on the per-pixel path (one coverage sample
and one footprint per pixel: edges and the perspective split off; msat's staircase bound
``staircase_tolerance`` only where given: its cases were recorded as ``tolerance=0.02``,
when an explicit tolerance also set it). The float32 RGBA result (row 0 = bottom, C order) is compared with the stored
reference in ``pinned_images.npz`` (float32, compressed, one array per case) by
:func:`compare`:

* every pixel within :data:`ROUNDING_TOLERANCE` of the reference's value range in every
  channel (the rounding allowance), except
* at most :data:`MAX_FLIPPED_PIXELS` pixels per image (any difference): pixels where a
  threshold decision (msat's Sub rule at ``S = k T``, the error-bounded rule's ceiling,
  the small/general classification at a box of exactly one texel) can go the other way
  on another machine's rounding. Each is counted and named in the failure message.

Why these bounds. The images are float64 computations rounded to float32 (relative step
6e-8). Other rounding in float64 moves a value by about 1e-16 of the magnitudes it came
from; the largest are SAT entries (a 1024 x 1024 texture sums to ~1e6), so a box mean
moves by ~1e-10 for a footprint of one texel and less for larger ones. 1e-5 leaves five
orders of magnitude above that and still sees one 8-bit display step (4e-3) a hundred
times over. Measured: jittering every non-zero vertex coordinate and camera matrix entry
by up to 4 ulps (three seeds, ``--jitter``) moved no pixel by more than 6e-11 beyond one
float32 ulp, and flipped no pixel; ``NPY_DISABLE_CPU_FEATURES="AVX2 FMA3"`` on an AVX2
machine gave bit-identical images. msat sets Jacobian entries below 1e-12 of their
footprint to 0 (:func:`parasat.filters.msat.snap_rounding_noise`): before that, the
checker plane's structurally zero dv/dx computed as +-1e-16 on one CPU and 0 on another,
and hundreds of its pixels moved by up to 0.13 (msat's staircase changes legs with the
sign).

Re-record with ``make pin`` (this file as a script) after a deliberate change of a
filter's or the renderer's output, and say why in the commit. ``--check`` prints the
largest difference per case against the stored references without changing them.
"""
from __future__ import annotations

import argparse
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from parasat.render import render
from parasat.scenes import builtin

REFERENCES = Path(__file__).with_name("pinned_images.npz")

#: Allowed |difference| per channel, as a fraction of the reference's value range
#: (max - min over the image, at least 1).
ROUNDING_TOLERANCE = 1e-5

#: Pixels per image allowed to differ by more (threshold decisions; see the module docstring).
MAX_FLIPPED_PIXELS = 3

_FILTERS = ("msat", "sat", "exact", "ewa", "mipmap", "bilinear", "point")
_MSAT_VARIANTS = ((("k", 0.7), ("subdivisions", (4, 2))), (("staircase_tolerance", 0.02),),
                  (("jacobian", "quad"),), (("jacobian", "central"),))


def _cases():
    cases = []
    for name in ("checker-plane", "wood-cylinder", "rock-terrain"):
        # rock-terrain's exact and quad-Jacobian cases run at 16 x 12: the exact integrator's
        # cost grows with the footprint rows, which are long there
        small = name == "rock-terrain"
        for method in _FILTERS:
            cases.append((name, (16, 12) if small and method == "exact" else (96, 72), method, ()))
        for options in _MSAT_VARIANTS:
            quad = options == (("jacobian", "quad"),)
            cases.append((name, (16, 12) if small and quad else (96, 72), "msat", options))
    # checker-plane at 192 x 144 has magnified foreground pixels: the bilinear split
    cases += [("checker-plane", (192, 144), "msat", ()),
              ("checker-plane", (192, 144), "msat", (("magnification", "bilinear"),)),
              ("checker-plane", (192, 144), "ewa", (("magnification", "bilinear"),))]
    return tuple(cases)


#: ``(scene name, (width, height), method, ((option, value), ...))`` per pinned image.
CASES = _cases()


def case_id(case) -> str:
    """A readable key for *case*, e.g. ``checker-plane-96x72-msat-k=0.7-subdivisions=4,2``."""
    name, (w, h), method, options = case
    parts = [name, f"{w}x{h}", method]
    for key, value in options:
        value = ",".join(map(str, value)) if isinstance(value, tuple) else str(value)
        parts.append(f"{key}={value}")
    return "-".join(parts)


def render_case(case, scene=None) -> np.ndarray:
    """The float32 (H, W, 4) image of *case* (row 0 = bottom); *scene* overrides the built-in one."""
    name, resolution, method, options = case
    scene = builtin(name, resolution) if scene is None else scene
    result = render(scene, method, **{"tolerance": None, "edges": False, "split": False, **dict(options)})
    return np.asarray(result.image)


@dataclass
class Comparison:
    """How an image differs from its reference (see :func:`compare`)."""

    max_abs: float
    bound: float
    flipped: list = field(default_factory=list)  # (row, column, |d|) beyond the bound, worst first
    shape_ok: bool = True

    @property
    def passed(self) -> bool:
        """Same shape, and at most :data:`MAX_FLIPPED_PIXELS` pixels beyond the bound."""
        return self.shape_ok and len(self.flipped) <= MAX_FLIPPED_PIXELS

    def describe(self) -> str:
        """One paragraph for a failure message."""
        if not self.shape_ok:
            return "image shape differs from the reference"
        worst = ", ".join(f"({r}, {c}): {d:.3g}" for r, c, d in self.flipped[:8])
        return (f"max |d| = {self.max_abs:.3g} (bound {self.bound:.3g}); {len(self.flipped)} pixel(s) beyond "
                f"the bound (at most {MAX_FLIPPED_PIXELS} allowed){': ' + worst if worst else ''}")


def compare(image, reference) -> Comparison:
    """Compare *image* with *reference* (both (H, W, C)) within the pinned tolerances.

    The bound is :data:`ROUNDING_TOLERANCE` times the reference's value range (max - min
    over all channels, at least 1); a pixel is *flipped* when any channel differs by more
    (NaN against a number counts as infinitely far).
    """
    image = np.asarray(image, dtype=np.float64)
    reference = np.asarray(reference, dtype=np.float64)
    if image.shape != reference.shape:
        return Comparison(np.inf, 0.0, shape_ok=False)
    span = max(float(np.nanmax(reference) - np.nanmin(reference)), 1.0)
    bound = ROUNDING_TOLERANCE * span
    diff = np.abs(image - reference)
    diff[np.isnan(image) != np.isnan(reference)] = np.inf
    diff[np.isnan(diff)] = 0.0  # NaN in both
    per_pixel = diff.max(axis=-1)
    rows, cols = np.nonzero(per_pixel > bound)
    order = np.argsort(-per_pixel[rows, cols], kind="stable")
    flipped = [(int(rows[i]), int(cols[i]), float(per_pixel[rows[i], cols[i]])) for i in order]
    return Comparison(float(per_pixel.max(initial=0.0)), bound, flipped)


def load_references() -> dict:
    """Case id -> float32 reference image, from :data:`REFERENCES`."""
    with np.load(REFERENCES) as data:
        return {key: data[key] for key in data.files}


def record(path=REFERENCES) -> None:
    """Render every case and write the references to *path* (float32, compressed)."""
    images = {case_id(case): render_case(case).astype(np.float32) for case in CASES}
    tmp = Path(path).with_suffix(".tmp.npz")
    np.savez_compressed(tmp, **images)
    tmp.replace(path)


def _jittered_scene(case, rng, ulps=4):
    """The case's scene with every non-zero vertex coordinate and camera entry moved by up to
    *ulps* ulps: another CPU's rounding, emulated."""
    scene = builtin(case[0], case[1])

    def jitter(a):
        a = np.asarray(a, dtype=np.float64)
        return a + rng.integers(-ulps, ulps + 1, a.shape) * np.spacing(a) * (a != 0)

    scene.camera.matrix_world = jitter(scene.camera.matrix_world)
    for mesh in scene.meshes:
        mesh.positions = jitter(mesh.positions)
    return scene


def _check(jitter_seed=None) -> bool:
    references = load_references()
    rng = None if jitter_seed is None else np.random.default_rng(jitter_seed)
    worst, ok = 0.0, True
    for case in CASES:
        scene = None if rng is None else _jittered_scene(case, rng)
        result = compare(render_case(case, scene), references[case_id(case)])
        worst, ok = max(worst, result.max_abs), ok and result.passed
        print(f"{'ok  ' if result.passed else 'FAIL'} {case_id(case)}: {result.describe()}")
    print(f"largest |d| over all cases: {worst:.3g}")
    return ok


def main(argv=None) -> int:
    """``make pin``: re-record the references; ``--check``: compare without writing."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--check", action="store_true", help="compare with the stored references, write nothing")
    parser.add_argument("--jitter", type=int, metavar="SEED",
                        help="with --check: jitter the scenes' geometry by a few ulps first")
    args = parser.parse_args(argv)
    if args.check:
        return 0 if _check(args.jitter) else 1
    record()
    print(f"wrote {len(CASES)} references to {REFERENCES}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
